/*
 * rotorblade_host.c -- a plain C FMI 2.0 co-simulation importer for the tests (and users).
 *
 *   cc -o rotorblade_host rotorblade_host.c -ldl
 *   rotorblade_host [-s] FMU_DIR STOP_TIME STEP [name=value ...] [-- output ...]
 *
 * FMU_DIR is an unzipped FMU.  The host reads modelIdentifier and the value
 * references from FMU_DIR/modelDescription.xml, dlopen()s
 * FMU_DIR/binaries/linux64/<modelIdentifier>.so and runs fmi2Instantiate,
 * fmi2SetupExperiment, fmi2EnterInitializationMode, fmi2Set* (name=value:
 * parameters and inputs, typed from the XML), fmi2ExitInitializationMode, then
 * fmi2DoStep from 0 to STOP_TIME in steps STEP, printing "time,<outputs>" rows
 * (%.17g), then fmi2Terminate and fmi2FreeInstance.  Default outputs: omega,
 * phi, theta, tip_defl_y, hub_torque, energy.
 *
 * -s: also checks the FMU state functions: at half time fmi2GetFMUstate and
 *     fmi2SerializeFMUstate, run to the end, fmi2DeSerializeFMUstate +
 *     fmi2SetFMUstate, run the second half again and compare (prints
 *     "# state round trip: identical" or fails).
 *
 * Exit status: 0 success, 2 usage/XML, 3 loading, 4 an FMI call failed.
 * No FMI headers needed.
 */
#include <dlfcn.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *fmi2Component;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef int fmi2Boolean;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef void (*Logger)(void *, const char *, fmi2Status, const char *, const char *, ...);
typedef struct {
    Logger logger;
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(void *, fmi2Status);
    void *componentEnvironment;
} Callbacks;

typedef fmi2Component (*Instantiate_t)(const char *, int, const char *, const char *, const Callbacks *,
                                       fmi2Boolean, fmi2Boolean);
typedef void (*FreeInstance_t)(fmi2Component);
typedef fmi2Status (*Setup_t)(fmi2Component, fmi2Boolean, double, double, fmi2Boolean, double);
typedef fmi2Status (*Comp_t)(fmi2Component);
typedef fmi2Status (*GetReal_t)(fmi2Component, const fmi2ValueReference *, size_t, double *);
typedef fmi2Status (*SetReal_t)(fmi2Component, const fmi2ValueReference *, size_t, const double *);
typedef fmi2Status (*SetInt_t)(fmi2Component, const fmi2ValueReference *, size_t, const int *);
typedef fmi2Status (*SetString_t)(fmi2Component, const fmi2ValueReference *, size_t, const char *const *);
typedef fmi2Status (*DoStep_t)(fmi2Component, double, double, fmi2Boolean);
typedef fmi2Status (*GetState_t)(fmi2Component, fmi2FMUstate *);
typedef fmi2Status (*SetState_t)(fmi2Component, fmi2FMUstate);
typedef fmi2Status (*StateSize_t)(fmi2Component, fmi2FMUstate, size_t *);
typedef fmi2Status (*Serialize_t)(fmi2Component, fmi2FMUstate, char *, size_t);
typedef fmi2Status (*Deserialize_t)(fmi2Component, const char *, size_t, fmi2FMUstate *);

static const char *status_name(fmi2Status s)
{
    static const char *n[] = {"OK", "Warning", "Discard", "Error", "Fatal", "Pending"};
    return (s >= 0 && s <= 5) ? n[s] : "?";
}

static void logger(void *env, const char *name, fmi2Status status, const char *category, const char *message, ...)
{
    (void)env;
    va_list ap;
    va_start(ap, message);
    fprintf(stderr, "[%s] %s (%s): ", status_name(status), name ? name : "", category ? category : "");
    vfprintf(stderr, message, ap);
    fprintf(stderr, "\n");
    va_end(ap);
}

/* ---- a minimal scan of modelDescription.xml --------------------------------- */
typedef struct {
    char name[256];
    unsigned vr;
    char type[16]; /* Real, Integer, Boolean, String */
} Var;

static int attr(const char *tag, const char *tag_end, const char *key, char *out, size_t n)
{
    char pat[64];
    snprintf(pat, sizeof pat, " %s=\"", key);
    const char *p = tag;
    while ((p = strstr(p, pat)) && p < tag_end) {
        p += strlen(pat);
        const char *q = strchr(p, '"');
        if (!q || q > tag_end) return 0;
        size_t len = (size_t)(q - p) < n - 1 ? (size_t)(q - p) : n - 1;
        memcpy(out, p, len);
        out[len] = 0;
        return 1;
    }
    return 0;
}

static char *read_file(const char *path)
{
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    char *buf = (char *)malloc((size_t)n + 1);
    if (buf && fread(buf, 1, (size_t)n, f) != (size_t)n) {
        free(buf);
        buf = NULL;
    }
    if (buf) buf[n] = 0;
    fclose(f);
    return buf;
}

static int scan_variables(const char *xml, Var **vars_out)
{
    int cap = 64, n = 0;
    Var *vars = (Var *)malloc(sizeof(Var) * cap);
    const char *p = xml;
    while ((p = strstr(p, "<ScalarVariable"))) {
        const char *end = strchr(p, '>');
        if (!end) break;
        if (n == cap) vars = (Var *)realloc(vars, sizeof(Var) * (cap *= 2));
        Var *v = &vars[n];
        char vr[32] = "";
        if (!attr(p, end, "name", v->name, sizeof v->name) || !attr(p, end, "valueReference", vr, sizeof vr)) {
            p = end;
            continue;
        }
        v->vr = (unsigned)strtoul(vr, NULL, 10);
        const char *t = strchr(end, '<');
        v->type[0] = 0;
        if (t) sscanf(t + 1, "%15[A-Za-z]", v->type);
        n++;
        p = end;
    }
    *vars_out = vars;
    return n;
}

static const Var *find(const Var *vars, int n, const char *name)
{
    for (int i = 0; i < n; i++)
        if (strcmp(vars[i].name, name) == 0) return &vars[i];
    return NULL;
}

#define CHECK(call)                                                                          \
    do {                                                                                     \
        fmi2Status s_ = (call);                                                              \
        if (s_ > fmi2Warning) {                                                              \
            fprintf(stderr, "host: %s returned fmi2%s\n", #call, status_name(s_));           \
            return 4;                                                                        \
        }                                                                                    \
    } while (0)

static void *sym(void *h, const char *name)
{
    void *f = dlsym(h, name);
    if (!f) {
        fprintf(stderr, "host: missing %s: %s\n", name, dlerror());
        exit(3);
    }
    return f;
}

int main(int argc, char **argv)
{
    int argi = 1, state_check = 0;
    if (argi < argc && strcmp(argv[argi], "-s") == 0) {
        state_check = 1;
        argi++;
    }
    if (argc - argi < 3) {
        fprintf(stderr, "usage: %s [-s] FMU_DIR STOP_TIME STEP [name=value ...] [-- output ...]\n", argv[0]);
        return 2;
    }
    char dir[PATH_MAX];
    if (!realpath(argv[argi], dir)) {
        fprintf(stderr, "host: no such directory %s\n", argv[argi]);
        return 2;
    }
    double stop = atof(argv[argi + 1]), h = atof(argv[argi + 2]);
    argi += 3;

    char path[PATH_MAX + 64];
    snprintf(path, sizeof path, "%s/modelDescription.xml", dir);
    char *xml = read_file(path);
    if (!xml) {
        fprintf(stderr, "host: cannot read %s\n", path);
        return 2;
    }
    char model[256] = "", guid[128] = "";
    const char *cs = strstr(xml, "<CoSimulation");
    const char *root = strstr(xml, "<fmiModelDescription");
    if (!cs || !attr(cs, strchr(cs, '>'), "modelIdentifier", model, sizeof model) || !root ||
        !attr(root, strchr(root, '>'), "guid", guid, sizeof guid)) {
        fprintf(stderr, "host: no CoSimulation/modelIdentifier/guid in %s\n", path);
        return 2;
    }
    Var *vars;
    int nvars = scan_variables(xml, &vars);

    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, model);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "host: dlopen failed: %s\n", dlerror());
        return 3;
    }
    Instantiate_t instantiate = (Instantiate_t)sym(lib, "fmi2Instantiate");
    FreeInstance_t free_instance = (FreeInstance_t)sym(lib, "fmi2FreeInstance");
    Setup_t setup = (Setup_t)sym(lib, "fmi2SetupExperiment");
    Comp_t enter_init = (Comp_t)sym(lib, "fmi2EnterInitializationMode");
    Comp_t exit_init = (Comp_t)sym(lib, "fmi2ExitInitializationMode");
    Comp_t terminate = (Comp_t)sym(lib, "fmi2Terminate");
    GetReal_t get_real = (GetReal_t)sym(lib, "fmi2GetReal");
    SetReal_t set_real = (SetReal_t)sym(lib, "fmi2SetReal");
    SetInt_t set_integer = (SetInt_t)sym(lib, "fmi2SetInteger");
    SetInt_t set_boolean = (SetInt_t)sym(lib, "fmi2SetBoolean");
    SetString_t set_string = (SetString_t)sym(lib, "fmi2SetString");
    DoStep_t do_step = (DoStep_t)sym(lib, "fmi2DoStep");
    GetState_t get_state = (GetState_t)sym(lib, "fmi2GetFMUstate");
    SetState_t set_state = (SetState_t)sym(lib, "fmi2SetFMUstate");
    GetState_t free_state = (GetState_t)sym(lib, "fmi2FreeFMUstate");
    StateSize_t state_size = (StateSize_t)sym(lib, "fmi2SerializedFMUstateSize");
    Serialize_t serialize = (Serialize_t)sym(lib, "fmi2SerializeFMUstate");
    Deserialize_t deserialize = (Deserialize_t)sym(lib, "fmi2DeSerializeFMUstate");

    char uri[PATH_MAX * 3 + 32] = "file://";
    for (const char *c = dir; *c; c++) {
        size_t l = strlen(uri);
        if (*c == ' ' || *c == '%' || *c == '#') snprintf(uri + l, sizeof uri - l, "%%%02X", (unsigned char)*c);
        else { uri[l] = *c; uri[l + 1] = 0; }
    }
    strncat(uri, "/resources", sizeof uri - strlen(uri) - 1);

    Callbacks cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = instantiate("c_host", 1 /* fmi2CoSimulation */, guid, uri, &cb, 0, 0);
    if (!c) {
        fprintf(stderr, "host: fmi2Instantiate failed\n");
        return 3;
    }
    CHECK(setup(c, 0, 0.0, 0.0, 1, stop));
    CHECK(enter_init(c));

    /* name=value assignments, then outputs after "--" */
    const char *outs_default[] = {"omega", "phi", "theta", "tip_defl_y", "hub_torque", "energy"};
    const char **outs = outs_default;
    int nouts = 6;
    for (; argi < argc; argi++) {
        if (strcmp(argv[argi], "--") == 0) {
            outs = (const char **)&argv[argi + 1];
            nouts = argc - argi - 1;
            break;
        }
        char name[256];
        const char *eq = strchr(argv[argi], '=');
        if (!eq || (size_t)(eq - argv[argi]) >= sizeof name) {
            fprintf(stderr, "host: expected name=value, got %s\n", argv[argi]);
            return 2;
        }
        memcpy(name, argv[argi], (size_t)(eq - argv[argi]));
        name[eq - argv[argi]] = 0;
        const char *value = eq + 1;
        const Var *v = find(vars, nvars, name);
        if (!v) {
            fprintf(stderr, "host: no variable %s\n", name);
            return 2;
        }
        if (strcmp(v->type, "Real") == 0) {
            double x = strtod(value, NULL);
            CHECK(set_real(c, &v->vr, 1, &x));
        } else if (strcmp(v->type, "Integer") == 0) {
            int x = atoi(value);
            CHECK(set_integer(c, &v->vr, 1, &x));
        } else if (strcmp(v->type, "Boolean") == 0) {
            int x = strcmp(value, "true") == 0 || strcmp(value, "1") == 0;
            CHECK(set_boolean(c, &v->vr, 1, &x));
        } else {
            CHECK(set_string(c, &v->vr, 1, &value));
        }
    }
    CHECK(exit_init(c));

    fmi2ValueReference *ovr = (fmi2ValueReference *)malloc(sizeof(fmi2ValueReference) * (nouts ? nouts : 1));
    double *y = (double *)malloc(sizeof(double) * (nouts ? nouts : 1));
    printf("time");
    for (int i = 0; i < nouts; i++) {
        const Var *v = find(vars, nvars, outs[i]);
        if (!v || strcmp(v->type, "Real") != 0) {
            fprintf(stderr, "host: no Real variable %s\n", outs[i]);
            return 2;
        }
        ovr[i] = v->vr;
        printf(",%s", outs[i]);
    }
    printf("\n");

    long n = lround(stop / h), half = n / 2;
    double t = 0.0, t_half = 0.0;
    fmi2FMUstate saved = NULL;
    char *blob = NULL;
    size_t blob_size = 0;
    double *second = state_check ? (double *)malloc(sizeof(double) * (size_t)(n - half + 1) * (nouts ? nouts : 1)) : NULL;
    CHECK(get_real(c, ovr, (size_t)nouts, y));
    printf("%.17g", t);
    for (int i = 0; i < nouts; i++) printf(",%.17g", y[i]);
    printf("\n");
    for (long k = 0; k < n; k++) {
        if (state_check && k == half) {
            CHECK(get_state(c, &saved));
            CHECK(state_size(c, saved, &blob_size));
            blob = (char *)malloc(blob_size ? blob_size : 1);
            CHECK(serialize(c, saved, blob, blob_size));
            t_half = t;
        }
        CHECK(do_step(c, t, h, 1));
        t += h;
        CHECK(get_real(c, ovr, (size_t)nouts, y));
        if (state_check && k >= half) memcpy(second + (size_t)(k - half) * nouts, y, sizeof(double) * nouts);
        printf("%.17g", t);
        for (int i = 0; i < nouts; i++) printf(",%.17g", y[i]);
        printf("\n");
    }
    if (state_check) {
        fmi2FMUstate restored = NULL;
        CHECK(deserialize(c, blob, blob_size, &restored));
        CHECK(set_state(c, restored));
        t = t_half;
        for (long k = half; k < n; k++) {
            CHECK(do_step(c, t, h, 1));
            t += h;
            CHECK(get_real(c, ovr, (size_t)nouts, y));
            for (int i = 0; i < nouts; i++) {
                double a = second[(size_t)(k - half) * nouts + i];
                if (!(a == y[i] || (isnan(a) && isnan(y[i])))) {
                    fprintf(stderr, "host: state round trip differs at t = %.17g, %s: %.17g vs %.17g\n", t,
                            outs[i], a, y[i]);
                    return 4;
                }
            }
        }
        CHECK(free_state(c, &saved));
        CHECK(free_state(c, &restored));
        printf("# state round trip: identical (%zu bytes)\n", blob_size);
        free(blob);
        free(second);
    }
    CHECK(terminate(c));
    free_instance(c);
    dlclose(lib);
    free(ovr);
    free(y);
    free(vars);
    free(xml);
    return 0;
}
