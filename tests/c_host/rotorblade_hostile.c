/*
 * rotorblade_hostile.c -- a C importer that misuses the FMU on purpose (tests/test_fmu_robustness.py).
 *
 *   cc -O1 -o rotorblade_hostile rotorblade_hostile.c -ldl -lpthread
 *   rotorblade_hostile CASE FMU_DIR [FMU_DIR2]
 *
 * Every CASE checks that the FMU answers each misuse with the right status, never a
 * crash, and prints "ok CASE" (exit 0) or the first failed check (exit 1).  The logger
 * fails the run if a message comes with a NULL or undeclared category.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <ctype.h>
#include <unistd.h>

typedef void *fmi2Component;
typedef void *fmi2FMUstate;
typedef unsigned int VR;
typedef enum { OK, WARNING, DISCARD, ERROR, FATAL, PENDING } Status;
typedef void (*Logger)(void *, const char *, Status, const char *, const char *, ...);
typedef struct {
    Logger logger;
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(void *, Status);
    void *componentEnvironment;
} Callbacks;

static struct {
    fmi2Component (*instantiate)(const char *, int, const char *, const char *, const Callbacks *, int, int);
    void (*free_instance)(fmi2Component);
    Status (*debug)(fmi2Component, int, size_t, const char *const *);
    Status (*setup)(fmi2Component, int, double, double, int, double);
    Status (*enter)(fmi2Component);
    Status (*exit_init)(fmi2Component);
    Status (*terminate)(fmi2Component);
    Status (*reset)(fmi2Component);
    Status (*get_real)(fmi2Component, const VR *, size_t, double *);
    Status (*set_real)(fmi2Component, const VR *, size_t, const double *);
    Status (*get_integer)(fmi2Component, const VR *, size_t, int *);
    Status (*get_string)(fmi2Component, const VR *, size_t, const char **);
    Status (*set_string)(fmi2Component, const VR *, size_t, const char *const *);
    Status (*do_step)(fmi2Component, double, double, int);
    Status (*get_state)(fmi2Component, fmi2FMUstate *);
    Status (*set_state)(fmi2Component, fmi2FMUstate);
    Status (*free_state)(fmi2Component, fmi2FMUstate *);
    Status (*state_size)(fmi2Component, fmi2FMUstate, size_t *);
    Status (*serialize)(fmi2Component, fmi2FMUstate, char *, size_t);
    Status (*deserialize)(fmi2Component, const char *, size_t, fmi2FMUstate *);
    Status (*bool_status)(fmi2Component, int, int *);
    Status (*real_status)(fmi2Component, int, double *);
    Status (*dir_der)(fmi2Component, const VR *, size_t, const VR *, size_t, const double *, double *);
    Status (*cancel)(fmi2Component);
} F;

static char guid[128], categories[4096];
static int bad_category = 0;
static char last_message[8192];
static int n_messages = 0;

static void logger(void *env, const char *name, Status status, const char *category, const char *message, ...)
{
    (void)env;
    (void)name;
    char buf[8192];
    va_list ap;
    va_start(ap, message);
    vsnprintf(buf, sizeof buf, message, ap);
    va_end(ap);
    char key[300];
    snprintf(key, sizeof key, "|%s|", category ? category : "");
    if (!category || !strstr(categories, key)) {
        fprintf(stderr, "BAD CATEGORY %s for: %s\n", category ? category : "(NULL)", buf);
        bad_category = 1;
    }
    snprintf(last_message, sizeof last_message, "%s", buf);
    n_messages++;
    if (getenv("HOSTILE_VERBOSE")) fprintf(stderr, "[%d] %s: %s\n", (int)status, category, buf);
}
static Callbacks cb = {logger, calloc, free, NULL, NULL};

#define CHECK(cond)                                                                            \
    do {                                                                                       \
        if (!(cond)) {                                                                         \
            fprintf(stderr, "FAILED %s:%d: %s (last message: %s)\n", __FILE__, __LINE__, #cond, last_message); \
            exit(1);                                                                           \
        }                                                                                      \
    } while (0)

static char *slurp(const char *path)
{
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    char *b = (char *)malloc((size_t)n + 1);
    if (fread(b, 1, (size_t)n, f) != (size_t)n) n = 0;
    b[n] = 0;
    fclose(f);
    return b;
}

static char *xml;
static char model_identifier[256] = "RotorBlade";
/* the variable's ScalarVariable tag has this attribute (e.g. causality="parameter") */
static int has_attribute(const char *name, const char *attribute)
{
    char pat[300];
    snprintf(pat, sizeof pat, "name=\"%s\"", name);
    const char *p = strstr(xml, pat);
    const char *end = p ? strchr(p, '>') : NULL;
    const char *a = p ? strstr(p, attribute) : NULL;
    return a && end && a < end;
}
static VR vr_of(const char *name)
{
    char pat[300];
    snprintf(pat, sizeof pat, "name=\"%s\"", name);
    const char *p = strstr(xml, pat);
    if (!p) {
        fprintf(stderr, "no variable %s\n", name);
        exit(2);
    }
    const char *v = strstr(p, "valueReference=\"");
    return (VR)strtoul(v + 16, NULL, 10);
}

static void *lib_load(const char *dir)
{
    char path[4096];
    snprintf(path, sizeof path, "%s/modelDescription.xml", dir);
    xml = slurp(path);
    if (!xml) exit(2);
    const char *g = strstr(xml, "guid=\"");
    sscanf(g + 6, "%127[^\"]", guid);
    strcpy(categories, "|");
    for (const char *c = xml; (c = strstr(c, "<Category name=\"")); c++) {
        char name[256];
        sscanf(c + 16, "%255[^\"]", name);
        strcat(categories, name);
        strcat(categories, "|");
    }
    const char *cs = strstr(xml, "modelIdentifier=\"");
    if (cs) sscanf(cs + 17, "%255[^\"]", model_identifier);
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, model_identifier);
    void *h = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!h) {
        fprintf(stderr, "dlopen: %s\n", dlerror());
        exit(3);
    }
#define S(field, name) *(void **)&F.field = dlsym(h, name)
    S(instantiate, "fmi2Instantiate"); S(free_instance, "fmi2FreeInstance"); S(debug, "fmi2SetDebugLogging");
    S(setup, "fmi2SetupExperiment"); S(enter, "fmi2EnterInitializationMode"); S(exit_init, "fmi2ExitInitializationMode");
    S(terminate, "fmi2Terminate"); S(reset, "fmi2Reset"); S(get_real, "fmi2GetReal"); S(set_real, "fmi2SetReal");
    S(get_integer, "fmi2GetInteger"); S(get_string, "fmi2GetString"); S(set_string, "fmi2SetString");
    S(do_step, "fmi2DoStep"); S(get_state, "fmi2GetFMUstate"); S(set_state, "fmi2SetFMUstate");
    S(free_state, "fmi2FreeFMUstate"); S(state_size, "fmi2SerializedFMUstateSize");
    S(serialize, "fmi2SerializeFMUstate"); S(deserialize, "fmi2DeSerializeFMUstate");
    S(bool_status, "fmi2GetBooleanStatus"); S(real_status, "fmi2GetRealStatus");
    S(dir_der, "fmi2GetDirectionalDerivative"); S(cancel, "fmi2CancelStep");
#undef S
    return h;
}

/* file:// URI of dir/resources, percent-encoding everything but unreserved characters */
static void uri_of(const char *dir, char *out, size_t n, int encode)
{
    size_t j = (size_t)snprintf(out, n, "file://");
    char path[4096];
    snprintf(path, sizeof path, "%s/resources", dir);
    for (const unsigned char *c = (const unsigned char *)path; *c && j + 4 < n; c++) {
        if (encode && !(isalnum(*c) || strchr("/-._~", *c))) j += (size_t)snprintf(out + j, n - j, "%%%02X", *c);
        else out[j++] = (char)*c;
    }
    out[j] = 0;
}

static fmi2Component ready(const char *dir, const char *name)
{
    char uri[8192];
    uri_of(dir, uri, sizeof uri, 1);
    fmi2Component c = F.instantiate(name, 1, guid, uri, &cb, 0, 0);
    CHECK(c);
    const char *rigid[2] = {"rigid", "rk4"};
    VR vs[2] = {vr_of("fidelity"), vr_of("integrator")};
    CHECK(F.setup(c, 0, 0, 0, 0, 0) == OK);
    CHECK(F.enter(c) == OK);
    /* a quick model where the parameters can be set (RotorBlade; RotorBladeNative has them baked) */
    if (has_attribute("fidelity", "causality=\"parameter\"")) CHECK(F.set_string(c, vs, 2, rigid) == OK);
    CHECK(F.exit_init(c) == OK);
    return c;
}

static long rss_kb(void)
{
    long pages = 0, resident = 0;
    FILE *f = fopen("/proc/self/statm", "r");
    if (f) {
        if (fscanf(f, "%ld %ld", &pages, &resident) != 2) resident = 0;
        fclose(f);
    }
    return resident * (sysconf(_SC_PAGESIZE) / 1024);
}

/* ---- cases -------------------------------------------------------------------------------- */
static void case_uris(const char *dir)
{
    char uri[8192], plain[8192];
    uri_of(dir, uri, sizeof uri, 1);
    uri_of(dir, plain, sizeof plain, 0);
    const char *path = plain + 7;
    static char forms[6][16384];
    snprintf(forms[0], 16384, "%s", uri);                       /* percent-encoded, as fmpy */
    snprintf(forms[1], 16384, "%s", plain);                     /* raw characters */
    snprintf(forms[2], 16384, "file:%s", path);                 /* file:/path (RFC 8089) */
    snprintf(forms[3], 16384, "file://localhost%s", path);
    snprintf(forms[4], 16384, "%s/", uri);                      /* trailing slash */
    snprintf(forms[5], 16384, "file:%s", uri + 7);              /* file:/ + encoded */
    for (int i = 0; i < 6; i++) {
        fmi2Component c = F.instantiate(i == 1 ? NULL : "inst", 1, guid, forms[i], &cb, 0, 0);
        if (!c) fprintf(stderr, "form %d: %s\n", i, forms[i]);
        CHECK(c);
        F.free_instance(c);
    }
    char missing[8192];
    snprintf(missing, sizeof missing, "file://%s/no-such-dir", path);
    const char *bad[] = {"", missing, "http://example.com/resources", "file://otherhost/x", "relative/path",
                         "file:///%zz", "file:///%00", "file:"};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) CHECK(F.instantiate("inst", 1, guid, bad[i], &cb, 0, 0) == NULL);
    CHECK(F.instantiate("inst", 1, guid, NULL, &cb, 0, 0) == NULL);
    CHECK(F.instantiate("inst", 1, "{wrong-guid}", uri, &cb, 0, 0) == NULL);
    CHECK(strstr(last_message, "GUID"));
    CHECK(F.instantiate("inst", 1, NULL, uri, &cb, 0, 0) == NULL);
    CHECK(F.instantiate("inst", 0 /* model exchange */, guid, uri, &cb, 0, 0) == NULL);
    fmi2Component c = F.instantiate("quiet", 1, guid, uri, NULL, 0, 0); /* no callbacks: runs, silently */
    CHECK(c);
    F.free_instance(c);
}

static void case_pointers(const char *dir)
{
    fmi2Component c = ready(dir, "p");
    VR vr = vr_of("omega"), vs = vr_of("fidelity");
    double x;
    const char *s = NULL;
    char garbage[64];
    memset(garbage, 0x5a, sizeof garbage);
    fmi2Component junk[3] = {NULL, (fmi2Component)garbage, (fmi2Component)(uintptr_t)0x10};
    for (int i = 0; i < 3; i++) {
        CHECK(F.get_real(junk[i], &vr, 1, &x) == ERROR);
        CHECK(F.do_step(junk[i], 0, 1e-3, 1) == ERROR);
        CHECK(F.setup(junk[i], 0, 0, 0, 0, 0) == ERROR);
        CHECK(F.terminate(junk[i]) == ERROR);
        F.free_instance(junk[i]); /* ignored */
    }
    CHECK(F.get_real(c, NULL, 1, &x) == ERROR);
    CHECK(F.get_real(c, &vr, 1, NULL) == ERROR);
    CHECK(F.get_real(c, NULL, 0, NULL) == OK);
    CHECK(F.set_real(c, NULL, 3, &x) == ERROR);
    const char *nul[1] = {NULL};
    CHECK(F.set_string(c, &vs, 1, nul) == ERROR);
    CHECK(F.get_string(c, &vs, 1, &s) == OK && s &&
          strcmp(s, has_attribute("fidelity", "causality=\"parameter\"") ? "rigid" : "modal") == 0);
    CHECK(F.get_state(c, NULL) == ERROR);
    fmi2FMUstate bogus = (fmi2FMUstate)garbage;
    CHECK(F.get_state(c, &bogus) == ERROR);      /* neither NULL nor a state */
    CHECK(F.set_state(c, NULL) == ERROR);
    CHECK(F.set_state(c, (fmi2FMUstate)garbage) == ERROR);
    CHECK(F.free_state(c, NULL) == ERROR);
    fmi2FMUstate none = NULL;
    CHECK(F.free_state(c, &none) == OK);
    CHECK(F.deserialize(c, NULL, 10, &none) == ERROR);
    CHECK(F.deserialize(c, garbage, sizeof garbage, &none) == ERROR && none == NULL);
    CHECK(F.bool_status(c, 3, NULL) == ERROR);
    CHECK(F.bool_status(c, 77, (int *)&x) == ERROR);
    CHECK(F.dir_der(c, &vr, 1, &vr, 1, &x, &x) == ERROR);
    CHECK(F.cancel(c) == ERROR);
    CHECK(F.do_step(c, 0.0, 1e-3, 1) == OK);    /* still fine */
    F.free_instance(c);
    CHECK(F.get_real(c, &vr, 1, &x) == ERROR);   /* freed instance */
    CHECK(F.do_step(c, 1e-3, 1e-3, 1) == ERROR);
    F.free_instance(c);                          /* double free: ignored */
}

static void case_states(const char *dir)
{
    fmi2Component c = ready(dir, "s");
    fmi2FMUstate st = NULL;
    CHECK(F.get_state(c, &st) == OK && st);
    fmi2FMUstate first = st;
    for (int i = 0; i < 300; i++) CHECK(F.get_state(c, &st) == OK && st == first); /* warm-up */
    long before = rss_kb();
    for (int i = 0; i < 3000; i++) {
        CHECK(F.get_state(c, &st) == OK && st == first); /* update in place, no new state */
        if (i % 100 == 0) CHECK(F.do_step(c, i / 100 * 1e-3, 1e-3, 0) == OK);
    }
    long grown = rss_kb() - before;
    printf("rss growth over 3000 in-place fmi2GetFMUstate: %ld kB\n", grown);
    CHECK(grown < 8000);
    size_t n = 0;
    CHECK(F.state_size(c, st, &n) == OK && n > 0);
    char *blob = (char *)malloc(n);
    CHECK(F.serialize(c, st, blob, n - 1) == ERROR); /* too small */
    CHECK(F.serialize(c, st, blob, n) == OK);
    fmi2FMUstate copy = NULL;
    CHECK(F.deserialize(c, blob, n, &copy) == OK && copy && copy != st);
    CHECK(F.set_state(c, copy) == OK);
    fmi2FMUstate old = st;
    CHECK(F.free_state(c, &st) == OK && st == NULL);
    CHECK(F.free_state(c, &old) == ERROR);       /* double free */
    CHECK(F.set_state(c, old) == ERROR);         /* use after free */
    CHECK(F.state_size(c, old, &n) == ERROR);
    CHECK(F.free_state(c, &copy) == OK && copy == NULL);
    /* states left unfreed are released with the instance */
    fmi2FMUstate leak = NULL;
    CHECK(F.get_state(c, &leak) == OK);
    F.free_instance(c);
    free(blob);
}

static void case_vr(const char *dir)
{
    fmi2Component c = ready(dir, "v");
    VR rtol = vr_of("rtol"), big[4] = {4294967294u, 2147483648u, 2147483647u, 100000u};
    double x = 0.5, r0, r1;
    CHECK(F.get_real(c, &rtol, 1, &r0) == OK);
    for (int i = 0; i < 4; i++) {
        CHECK(F.get_real(c, &big[i], 1, &x) == ERROR);
        CHECK(F.set_real(c, &big[i], 1, &x) == ERROR);
    }
    CHECK(F.get_real(c, &rtol, 1, &r1) == OK && r0 == r1);
    int n;
    VR nb = vr_of("n_blades");
    CHECK(F.get_integer(c, &nb, 1, &n) == OK && n >= 1);
    CHECK(F.get_real(c, &nb, 1, &x) == ERROR); /* wrong type */
    F.free_instance(c);
}

static void case_cycles(const char *dir)
{
    char uri[8192];
    uri_of(dir, uri, sizeof uri, 1);
    long before = 0;
    for (int i = 0; i < 250; i++) {
        if (i == 50) before = rss_kb();
        fmi2Component c = F.instantiate("cycle", 1, guid, uri, &cb, 0, 0);
        CHECK(c);
        F.free_instance(c);
    }
    long grown = rss_kb() - before;
    printf("rss growth over 200 instantiate/free cycles: %ld kB\n", grown);
    CHECK(grown < 4000);
}

static void case_logging(const char *dir)
{
    char uri[8192];
    uri_of(dir, uri, sizeof uri, 1);
    fmi2Component c = F.instantiate("log", 1, guid, uri, &cb, 0, 1);
    CHECK(c);
    const char *unknown[1] = {"noSuchCategory"};
    CHECK(F.debug(c, 1, 1, unknown) == ERROR);
    CHECK(F.debug(c, 1, 1, NULL) == ERROR);
    CHECK(F.debug(c, 1, 0, NULL) == OK);
    n_messages = 0;
    CHECK(F.setup(c, 0, 0, 0, 0, 0) == OK && F.enter(c) == OK && F.exit_init(c) == OK);
    CHECK(F.do_step(c, 0, 1e-3, 1) == OK);
    CHECK(n_messages >= 2); /* start-up summary, step statistics */
    const char *off[1] = {"logStatusError"};
    CHECK(F.debug(c, 0, 1, off) == OK);
    n_messages = 0;
    VR big = 4294967294u;
    double x;
    CHECK(F.get_real(c, &big, 1, &x) == ERROR);
    CHECK(n_messages == 0); /* the category was switched off */
    F.free_instance(c);
}

static const char *thread_dir[2];
static pthread_barrier_t barrier;
static struct {
    fmi2Component (*inst)(const char *, int, const char *, const char *, const Callbacks *, int, int);
    void (*free_instance)(fmi2Component);
    Status (*do_step)(fmi2Component, double, double, int);
    Status (*enter)(fmi2Component);
    Status (*exit_init)(fmi2Component);
} G[2];

static void *thread_run(void *arg)
{
    int k = (int)(intptr_t)arg;
    char uri[8192];
    uri_of(thread_dir[k], uri, sizeof uri, 1);
    pthread_barrier_wait(&barrier);
    return G[k].inst(k ? "t1" : "t0", 1, guid, uri, &cb, 0, 0);
}

/* two copies of the FMU (two unzipped directories: two libraries, each with its own
 * statics), instantiated at the same moment from two threads: one Python starts */
static void case_threads(const char *dir0, const char *dir1)
{
    const char *dirs[2] = {dir0, dir1};
    for (int k = 0; k < 2; k++) {
        lib_load(dirs[k]);
        G[k].inst = F.instantiate;
        G[k].free_instance = F.free_instance;
        G[k].do_step = F.do_step;
        G[k].enter = F.enter;
        G[k].exit_init = F.exit_init;
        thread_dir[k] = dirs[k];
    }
    CHECK(G[0].inst != G[1].inst);
    pthread_barrier_init(&barrier, NULL, 2);
    pthread_t t[2];
    for (int k = 0; k < 2; k++) pthread_create(&t[k], NULL, thread_run, (void *)(intptr_t)k);
    fmi2Component c[2];
    for (int k = 0; k < 2; k++) {
        void *r;
        pthread_join(t[k], &r);
        c[k] = (fmi2Component)r;
        CHECK(c[k]);
    }
    for (int k = 0; k < 2; k++) {
        CHECK(G[k].enter(c[k]) == OK && G[k].exit_init(c[k]) == OK);
        CHECK(G[k].do_step(c[k], 0.0, 1e-3, 1) == OK);
        CHECK(G[1 - k].do_step(c[k], 1e-3, 1e-3, 1) == ERROR); /* the other copy's instance */
    }
    for (int k = 0; k < 2; k++) G[k].free_instance(c[k]);
}

int main(int argc, char **argv)
{
    if (argc < 3) {
        fprintf(stderr, "usage: %s CASE FMU_DIR [FMU_DIR2]\n", argv[0]);
        return 2;
    }
    const char *what = argv[1], *dir = argv[2];
    if (strcmp(what, "threads") == 0) {
        if (argc < 4) return 2;
        case_threads(dir, argv[3]);
    } else {
        lib_load(dir);
        if (!strcmp(what, "uris")) case_uris(dir);
        else if (!strcmp(what, "pointers")) case_pointers(dir);
        else if (!strcmp(what, "states")) case_states(dir);
        else if (!strcmp(what, "vr")) case_vr(dir);
        else if (!strcmp(what, "cycles")) case_cycles(dir);
        else if (!strcmp(what, "logging")) case_logging(dir);
        else {
            fprintf(stderr, "unknown case %s\n", what);
            return 2;
        }
    }
    CHECK(!bad_category);
    printf("ok %s\n", what);
    return 0;
}
