/*
 * rotorblade_shim.c -- the FMU's binaries/linux64/<modelIdentifier>.so
 *
 * pythonfmu's stock library (shipped inside the FMU as
 * binaries/linux64/pythonfmu-export.so) leaves every Py* symbol undefined: it
 * works inside a Python process (fmpy) but a plain C importer fails with
 * "undefined symbol: _Py_NoneStruct".  This shim is what importers load.  On
 * the first fmi2Instantiate it
 *
 *   1. makes libpython available with RTLD_NOW | RTLD_GLOBAL, unless the
 *      process already has a Python (Py_IsInitialized is found in the global
 *      scope, e.g. fmpy): the path is $ROTOR_FMU_LIBPYTHON, else the libpython
 *      of the Python that built the FMU (ROTOR_FMU_DEFAULT_LIBPYTHON, compiled
 *      in by build_fmu.py), else the plain soname (ld.so search path);
 *   2. starts the interpreter itself if it is not running (Py_InitializeEx(0),
 *      GIL released; never finalized, see load_inner), with the program name
 *      $ROTOR_FMU_PYTHON, else the building Python's executable
 *      (ROTOR_FMU_DEFAULT_PYTHON; see choose_program_name), so that sys.prefix,
 *      the stdlib and site-packages are those of that Python;
 *   3. dlopen()s pythonfmu-export.so from the directory this shim was loaded
 *      from (found with dladdr) and forwards every fmi2* function to it.
 *
 * It also fixes two status mappings of pythonfmu 0.7.0 that the FMU needs:
 *
 *   - pythonfmu passes log messages to the importer only when loggingOn is
 *     true.  The shim always instantiates the inner library with logging on and
 *     filters itself: messages with a status other than fmi2OK (warning,
 *     discard, error, fatal) always reach the importer, fmi2OK messages only
 *     when the importer enabled debug logging (fmi2Instantiate loggingOn or
 *     fmi2SetDebugLogging, with its category filter).
 *   - pythonfmu can only return fmi2OK, fmi2Discard (do_step returned False)
 *     or fmi2Fatal (a Python exception).  The Python slave never raises; it
 *     reports an error by logging a message with status fmi2Error, and the
 *     shim returns fmi2Error from the FMI call during which such a message was
 *     logged.  So bad parameters give fmi2Error, not fmi2Fatal.
 *
 * Message texts are passed on as FMI logger format strings with '%' escaped.
 * Plain C, no FMI headers needed; compiled by build_fmu.py with the system cc:
 *   cc -shared -fPIC -O2 -o RotorBlade.so rotorblade_shim.c -ldl
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <pthread.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include <wchar.h>

#ifdef ROTOR_FMU_SHIM_CONFIG
#include ROTOR_FMU_SHIM_CONFIG /* defines ROTOR_FMU_DEFAULT_LIBPYTHON */
#endif
#ifndef ROTOR_FMU_DEFAULT_LIBPYTHON
#define ROTOR_FMU_DEFAULT_LIBPYTHON ""
#endif
#ifndef ROTOR_FMU_DEFAULT_PYTHON
#define ROTOR_FMU_DEFAULT_PYTHON ""
#endif
#ifndef ROTOR_FMU_LIBPYTHON_SONAME
#define ROTOR_FMU_LIBPYTHON_SONAME ""
#endif
#ifndef ROTOR_FMU_INNER_LIBRARY
#define ROTOR_FMU_INNER_LIBRARY "pythonfmu-export.so"
#endif

#define EXPORT __attribute__((visibility("default")))

/* ---- FMI 2.0 types (fmi2TypesPlatform.h / fmi2FunctionTypes.h) ---------- */
typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;
typedef char fmi2Byte;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef enum { fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated } fmi2StatusKind;
typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef void *(*fmi2CallbackAllocateMemory)(size_t, size_t);
typedef void (*fmi2CallbackFreeMemory)(void *);
typedef void (*fmi2StepFinished)(fmi2ComponentEnvironment, fmi2Status);
typedef struct {
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory allocateMemory;
    fmi2CallbackFreeMemory freeMemory;
    fmi2StepFinished stepFinished;
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

/* ---- the inner (pythonfmu) library ---------------------------------------- */
#define FMI2_FUNCTIONS(X)                                                                              \
    X(fmi2Component, fmi2Instantiate, (fmi2String, fmi2Type, fmi2String, fmi2String,                   \
                                       const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean))       \
    X(void, fmi2FreeInstance, (fmi2Component))                                                         \
    X(fmi2Status, fmi2SetDebugLogging, (fmi2Component, fmi2Boolean, size_t, const fmi2String[]))       \
    X(fmi2Status, fmi2SetupExperiment, (fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean,   \
                                        fmi2Real))                                                     \
    X(fmi2Status, fmi2EnterInitializationMode, (fmi2Component))                                       \
    X(fmi2Status, fmi2ExitInitializationMode, (fmi2Component))                                        \
    X(fmi2Status, fmi2Terminate, (fmi2Component))                                                     \
    X(fmi2Status, fmi2Reset, (fmi2Component))                                                         \
    X(fmi2Status, fmi2GetReal, (fmi2Component, const fmi2ValueReference[], size_t, fmi2Real[]))      \
    X(fmi2Status, fmi2GetInteger, (fmi2Component, const fmi2ValueReference[], size_t, fmi2Integer[])) \
    X(fmi2Status, fmi2GetBoolean, (fmi2Component, const fmi2ValueReference[], size_t, fmi2Boolean[])) \
    X(fmi2Status, fmi2GetString, (fmi2Component, const fmi2ValueReference[], size_t, fmi2String[]))  \
    X(fmi2Status, fmi2SetReal, (fmi2Component, const fmi2ValueReference[], size_t, const fmi2Real[])) \
    X(fmi2Status, fmi2SetInteger, (fmi2Component, const fmi2ValueReference[], size_t,                 \
                                   const fmi2Integer[]))                                               \
    X(fmi2Status, fmi2SetBoolean, (fmi2Component, const fmi2ValueReference[], size_t,                 \
                                   const fmi2Boolean[]))                                               \
    X(fmi2Status, fmi2SetString, (fmi2Component, const fmi2ValueReference[], size_t,                  \
                                  const fmi2String[]))                                                 \
    X(fmi2Status, fmi2GetFMUstate, (fmi2Component, fmi2FMUstate *))                                   \
    X(fmi2Status, fmi2SetFMUstate, (fmi2Component, fmi2FMUstate))                                     \
    X(fmi2Status, fmi2FreeFMUstate, (fmi2Component, fmi2FMUstate *))                                  \
    X(fmi2Status, fmi2SerializedFMUstateSize, (fmi2Component, fmi2FMUstate, size_t *))                \
    X(fmi2Status, fmi2SerializeFMUstate, (fmi2Component, fmi2FMUstate, fmi2Byte[], size_t))           \
    X(fmi2Status, fmi2DeSerializeFMUstate, (fmi2Component, const fmi2Byte[], size_t, fmi2FMUstate *)) \
    X(fmi2Status, fmi2GetDirectionalDerivative, (fmi2Component, const fmi2ValueReference[], size_t,   \
                                                 const fmi2ValueReference[], size_t, const fmi2Real[], \
                                                 fmi2Real[]))                                          \
    X(fmi2Status, fmi2SetRealInputDerivatives, (fmi2Component, const fmi2ValueReference[], size_t,    \
                                                const fmi2Integer[], const fmi2Real[]))                \
    X(fmi2Status, fmi2GetRealOutputDerivatives, (fmi2Component, const fmi2ValueReference[], size_t,   \
                                                 const fmi2Integer[], fmi2Real[]))                     \
    X(fmi2Status, fmi2DoStep, (fmi2Component, fmi2Real, fmi2Real, fmi2Boolean))                       \
    X(fmi2Status, fmi2CancelStep, (fmi2Component))                                                    \
    X(fmi2Status, fmi2GetStatus, (fmi2Component, const fmi2StatusKind, fmi2Status *))                \
    X(fmi2Status, fmi2GetRealStatus, (fmi2Component, const fmi2StatusKind, fmi2Real *))               \
    X(fmi2Status, fmi2GetIntegerStatus, (fmi2Component, const fmi2StatusKind, fmi2Integer *))         \
    X(fmi2Status, fmi2GetBooleanStatus, (fmi2Component, const fmi2StatusKind, fmi2Boolean *))         \
    X(fmi2Status, fmi2GetStringStatus, (fmi2Component, const fmi2StatusKind, fmi2String *))

#define DECLARE_POINTER(ret, name, args) typedef ret(*name##_t) args;
FMI2_FUNCTIONS(DECLARE_POINTER)
#undef DECLARE_POINTER

static struct {
#define FIELD(ret, name, args) name##_t name;
    FMI2_FUNCTIONS(FIELD)
#undef FIELD
} inner;

static pthread_mutex_t load_lock = PTHREAD_MUTEX_INITIALIZER;
static int loaded = 0;            /* 1: inner resolved */
static char load_error[4096] = ""; /* why loading failed (kept for later calls) */

/* ---- one instance ---------------------------------------------------------- */
typedef struct {
    fmi2Component inner;
    fmi2CallbackFunctions user;  /* the importer's callbacks (copied) */
    fmi2CallbackFunctions mine;  /* handed to pythonfmu; componentEnvironment = this */
    char *name;
    int logging_on;              /* importer's debug logging switch */
    size_t n_categories;         /* 0: every category */
    char **categories;
    fmi2Status logged;           /* worst status logged during the current call */
} Shim;

static char *dup_string(const char *s)
{
    size_t n = strlen(s ? s : "") + 1;
    char *d = (char *)malloc(n);
    if (d) memcpy(d, s ? s : "", n);
    return d;
}

static void free_categories(Shim *s)
{
    for (size_t i = 0; i < s->n_categories; i++) free(s->categories[i]);
    free(s->categories);
    s->categories = NULL;
    s->n_categories = 0;
}

static int category_enabled(const Shim *s, const char *category)
{
    if (!s->logging_on) return 0;
    if (s->n_categories == 0) return 1;
    for (size_t i = 0; i < s->n_categories; i++)
        if (category && strcmp(category, s->categories[i]) == 0) return 1;
    return 0;
}

/* pass a literal text to the importer's logger, '%' escaped (the FMI logger
 * treats message as a printf format) */
static void forward_text(const fmi2CallbackFunctions *cb, const char *name, fmi2Status status,
                         const char *category, const char *text)
{
    if (!cb || !cb->logger) return;
    size_t n = strlen(text), extra = 0;
    for (size_t i = 0; i < n; i++) extra += text[i] == '%';
    if (!extra) {
        cb->logger(cb->componentEnvironment, name, status, category, text);
        return;
    }
    char *buf = (char *)malloc(n + extra + 1);
    if (!buf) return;
    size_t j = 0;
    for (size_t i = 0; i < n; i++) {
        buf[j++] = text[i];
        if (text[i] == '%') buf[j++] = '%';
    }
    buf[j] = 0;
    cb->logger(cb->componentEnvironment, name, status, category, buf);
    free(buf);
}

/* logger handed to pythonfmu: pythonfmu passes the message text with no
 * format arguments, so the text is taken literally. */
static void shim_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                        fmi2String category, fmi2String message, ...)
{
    Shim *s = (Shim *)env;
    if (!s) return;
    if (status > s->logged && status <= fmi2Fatal) s->logged = status;
    if (status != fmi2OK || category_enabled(s, category))
        forward_text(&s->user, name ? name : s->name, status, category, message ? message : "");
}

static void *shim_allocate(size_t n, size_t size) { return calloc(n ? n : 1, size ? size : 1); }
static void shim_free(void *p) { free(p); }

/* ---- loading --------------------------------------------------------------- */
/* The interpreter derives sys.prefix (stdlib, site-packages, a venv's
 * pyvenv.cfg) from its program name; left alone it searches PATH for
 * "python3", which may be another Python than the libpython loaded (e.g.
 * /usr/bin/python3 with a pyenv libpython: "No module named 'math'").  So name
 * the executable: $ROTOR_FMU_PYTHON; else, unless $ROTOR_FMU_LIBPYTHON chose
 * another libpython, the Python that built the FMU; else PREFIX/bin/pythonX.Y
 * beside the libpython loaded.  PYTHONHOME, if set, still takes precedence. */
static void choose_program_name(void)
{
    static char exe[4096];
    static wchar_t *wide = NULL; /* Py_SetProgramName keeps the pointer */
    const char *env = getenv("ROTOR_FMU_PYTHON");
    const char *lib_env = getenv("ROTOR_FMU_LIBPYTHON");
    exe[0] = 0;
    if (env && env[0]) snprintf(exe, sizeof exe, "%s", env);
    else if (!(lib_env && lib_env[0]) && ROTOR_FMU_DEFAULT_PYTHON[0] && access(ROTOR_FMU_DEFAULT_PYTHON, X_OK) == 0)
        snprintf(exe, sizeof exe, "%s", ROTOR_FMU_DEFAULT_PYTHON);
    else {
        Dl_info info;
        void *sym = dlsym(RTLD_DEFAULT, "Py_InitializeEx");
        if (sym && dladdr(sym, &info) && info.dli_fname) {
            char lib[4096];
            snprintf(lib, sizeof lib, "%s", info.dli_fname);
            char *base = strrchr(lib, '/');
            const char *ver = base ? strstr(base, "libpython") : NULL;
            if (base && ver) {
                char version[32] = "";
                sscanf(ver + strlen("libpython"), "%31[0-9.]", version);
                size_t n = strlen(version);
                while (n && version[n - 1] == '.') version[--n] = 0;
                *base = 0; /* PREFIX/lib */
                char *up = strrchr(lib, '/');
                if (up && n) {
                    *up = 0; /* PREFIX */
                    snprintf(exe, sizeof exe, "%s/bin/python%s", lib, version);
                    if (access(exe, X_OK) != 0) exe[0] = 0;
                }
            }
        }
    }
    if (!exe[0]) return;
    wchar_t *(*decode)(const char *, size_t *) = (wchar_t * (*)(const char *, size_t *))dlsym(RTLD_DEFAULT, "Py_DecodeLocale");
    void (*set_name)(const wchar_t *) = (void (*)(const wchar_t *))dlsym(RTLD_DEFAULT, "Py_SetProgramName");
    if (!decode || !set_name) return;
    wide = decode(exe, NULL);
    if (wide) set_name(wide);
}

static int load_inner(void)
{
    pthread_mutex_lock(&load_lock);
    if (loaded || load_error[0]) {
        int ok = loaded;
        pthread_mutex_unlock(&load_lock);
        return ok;
    }
    /* 1. libpython */
    if (!dlsym(RTLD_DEFAULT, "Py_IsInitialized")) {
        const char *env = getenv("ROTOR_FMU_LIBPYTHON");
        const char *candidates[3] = {NULL, NULL, NULL};
        int n = 0;
        if (env && env[0]) candidates[n++] = env;
        else {
            if (ROTOR_FMU_DEFAULT_LIBPYTHON[0]) candidates[n++] = ROTOR_FMU_DEFAULT_LIBPYTHON;
            if (ROTOR_FMU_LIBPYTHON_SONAME[0]) candidates[n++] = ROTOR_FMU_LIBPYTHON_SONAME;
        }
        void *py = NULL;
        char errors[3000] = "";
        for (int i = 0; i < n && !py; i++) {
            py = dlopen(candidates[i], RTLD_NOW | RTLD_GLOBAL);
            if (!py) {
                const char *e = dlerror();
                size_t used = strlen(errors);
                snprintf(errors + used, sizeof errors - used, "%s%s", used ? "; " : "", e ? e : candidates[i]);
            }
        }
        if (!py) {
            snprintf(load_error, sizeof load_error,
                     "RotorBlade FMU: cannot load libpython (%s). Set ROTOR_FMU_LIBPYTHON to the path of a "
                     "libpython3.x.so whose Python has numpy and scipy installed.",
                     n ? errors : "no candidate: built by a Python without a shared libpython");
            pthread_mutex_unlock(&load_lock);
            return 0;
        }
    }
    /* 1b. start the interpreter here, not in pythonfmu: pythonfmu finalizes an
     * interpreter it started from its library destructor at process exit, when
     * extension modules' own destructors may already have run (Py_FinalizeEx
     * then crashes, e.g. in scipy).  An interpreter this shim starts is never
     * finalized; it is started without signal handlers and the GIL released, so
     * pythonfmu's PyGILState_Ensure works from any thread. */
    {
        int (*is_initialized)(void) = (int (*)(void))dlsym(RTLD_DEFAULT, "Py_IsInitialized");
        void (*initialize_ex)(int) = (void (*)(int))dlsym(RTLD_DEFAULT, "Py_InitializeEx");
        void *(*save_thread)(void) = (void *(*)(void))dlsym(RTLD_DEFAULT, "PyEval_SaveThread");
        if (!is_initialized || !initialize_ex || !save_thread) {
            snprintf(load_error, sizeof load_error, "RotorBlade FMU: libpython lacks Py_InitializeEx");
            pthread_mutex_unlock(&load_lock);
            return 0;
        }
        if (!is_initialized()) {
            choose_program_name();
            initialize_ex(0);
            save_thread();
        }
    }
    /* 2. pythonfmu's library, beside this file */
    Dl_info info;
    char path[4096];
    if (!dladdr((void *)&load_inner, &info) || !info.dli_fname) {
        snprintf(load_error, sizeof load_error, "RotorBlade FMU: dladdr failed to locate the FMU library");
        pthread_mutex_unlock(&load_lock);
        return 0;
    }
    snprintf(path, sizeof path, "%s", info.dli_fname);
    char *slash = strrchr(path, '/');
    if (slash) slash[1] = 0;
    else path[0] = 0;
    strncat(path, ROTOR_FMU_INNER_LIBRARY, sizeof path - strlen(path) - 1);
    void *h = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!h) {
        const char *e = dlerror();
        snprintf(load_error, sizeof load_error, "RotorBlade FMU: cannot load %s: %s", path, e ? e : "?");
        pthread_mutex_unlock(&load_lock);
        return 0;
    }
#define RESOLVE(ret, name, args)                                                                     \
    inner.name = (name##_t)dlsym(h, #name);                                                          \
    if (!inner.name) {                                                                               \
        snprintf(load_error, sizeof load_error, "RotorBlade FMU: %s lacks %s", path, #name);         \
        pthread_mutex_unlock(&load_lock);                                                            \
        return 0;                                                                                    \
    }
    FMI2_FUNCTIONS(RESOLVE)
#undef RESOLVE
    loaded = 1;
    pthread_mutex_unlock(&load_lock);
    return 1;
}

/* ---- FMI 2.0 API ------------------------------------------------------------ */
EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                     fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                                     fmi2Boolean visible, fmi2Boolean loggingOn)
{
    const char *name = instanceName ? instanceName : "";
    if (fmuType != fmi2CoSimulation) {
        forward_text(functions, name, fmi2Error, "logStatusError",
                     "RotorBlade FMU: only co-simulation is supported");
        return NULL;
    }
    if (!load_inner()) {
        forward_text(functions, name, fmi2Fatal, "logStatusFatal", load_error);
        return NULL;
    }
    Shim *s = (Shim *)calloc(1, sizeof(Shim));
    if (!s) return NULL;
    if (functions) s->user = *functions;
    s->mine.logger = shim_logger;
    s->mine.allocateMemory = shim_allocate;
    s->mine.freeMemory = shim_free;
    s->mine.stepFinished = NULL;
    s->mine.componentEnvironment = s;
    s->name = dup_string(name);
    s->logging_on = loggingOn ? 1 : 0;
    s->logged = fmi2OK;
    s->inner = inner.fmi2Instantiate(instanceName, fmuType, fmuGUID, fmuResourceLocation, &s->mine, visible,
                                     1 /* filtered here */);
    if (!s->inner) {
        free(s->name);
        free(s);
        return NULL;
    }
    return (fmi2Component)s;
}

EXPORT void fmi2FreeInstance(fmi2Component c)
{
    Shim *s = (Shim *)c;
    if (!s) return;
    inner.fmi2FreeInstance(s->inner);
    free_categories(s);
    free(s->name);
    free(s);
}

EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                                      const fmi2String categories[])
{
    Shim *s = (Shim *)c;
    if (!s) return fmi2Error;
    free_categories(s);
    s->logging_on = loggingOn ? 1 : 0;
    if (loggingOn && nCategories > 0 && categories) {
        s->categories = (char **)calloc(nCategories, sizeof(char *));
        if (!s->categories) return fmi2Error;
        for (size_t i = 0; i < nCategories; i++) s->categories[i] = dup_string(categories[i]);
        s->n_categories = nCategories;
    }
    return fmi2OK; /* the inner library keeps logging everything; the shim filters */
}

/* forward a status-returning call; an fmi2Error logged by the slave makes the
 * call return (at least) fmi2Error */
#define FORWARD(c, call)                                                    \
    do {                                                                    \
        Shim *s_ = (Shim *)(c);                                             \
        if (!s_) return fmi2Error;                                          \
        s_->logged = fmi2OK;                                                \
        fmi2Status r_ = inner.call;                                         \
        if (s_->logged == fmi2Error && r_ < fmi2Error) r_ = fmi2Error;      \
        s_->logged = fmi2OK;                                                \
        return r_;                                                          \
    } while (0)
#define IN(c) (((Shim *)(c))->inner)

EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                                      fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{ FORWARD(c, fmi2SetupExperiment(IN(c), toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime)); }
EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) { FORWARD(c, fmi2EnterInitializationMode(IN(c))); }
EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) { FORWARD(c, fmi2ExitInitializationMode(IN(c))); }
EXPORT fmi2Status fmi2Terminate(fmi2Component c) { FORWARD(c, fmi2Terminate(IN(c))); }
EXPORT fmi2Status fmi2Reset(fmi2Component c) { FORWARD(c, fmi2Reset(IN(c))); }

EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{ FORWARD(c, fmi2GetReal(IN(c), vr, nvr, value)); }
EXPORT fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{ FORWARD(c, fmi2GetInteger(IN(c), vr, nvr, value)); }
EXPORT fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{ FORWARD(c, fmi2GetBoolean(IN(c), vr, nvr, value)); }
EXPORT fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{ FORWARD(c, fmi2GetString(IN(c), vr, nvr, value)); }
EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{ FORWARD(c, fmi2SetReal(IN(c), vr, nvr, value)); }
EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                 const fmi2Integer value[])
{ FORWARD(c, fmi2SetInteger(IN(c), vr, nvr, value)); }
EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                 const fmi2Boolean value[])
{ FORWARD(c, fmi2SetBoolean(IN(c), vr, nvr, value)); }
EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                const fmi2String value[])
{ FORWARD(c, fmi2SetString(IN(c), vr, nvr, value)); }

EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{ FORWARD(c, fmi2GetFMUstate(IN(c), state)); }
EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{ FORWARD(c, fmi2SetFMUstate(IN(c), state)); }
EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{ FORWARD(c, fmi2FreeFMUstate(IN(c), state)); }
EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{ FORWARD(c, fmi2SerializedFMUstateSize(IN(c), state, size)); }
EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size)
{ FORWARD(c, fmi2SerializeFMUstate(IN(c), state, bytes, size)); }
EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size,
                                          fmi2FMUstate *state)
{ FORWARD(c, fmi2DeSerializeFMUstate(IN(c), bytes, size, state)); }

EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vu[], size_t nu,
                                               const fmi2ValueReference vk[], size_t nk, const fmi2Real dvk[],
                                               fmi2Real dvu[])
{ FORWARD(c, fmi2GetDirectionalDerivative(IN(c), vu, nu, vk, nk, dvk, dvu)); }
EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                              const fmi2Integer order[], const fmi2Real value[])
{ FORWARD(c, fmi2SetRealInputDerivatives(IN(c), vr, nvr, order, value)); }
EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                               const fmi2Integer order[], fmi2Real value[])
{ FORWARD(c, fmi2GetRealOutputDerivatives(IN(c), vr, nvr, order, value)); }

EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                             fmi2Boolean noSetFMUStatePriorToCurrentCommunicationPoint)
{
    FORWARD(c, fmi2DoStep(IN(c), currentCommunicationPoint, communicationStepSize,
                          noSetFMUStatePriorToCurrentCommunicationPoint));
}
EXPORT fmi2Status fmi2CancelStep(fmi2Component c) { FORWARD(c, fmi2CancelStep(IN(c))); }
EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{ FORWARD(c, fmi2GetStatus(IN(c), s, value)); }
EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{ FORWARD(c, fmi2GetRealStatus(IN(c), s, value)); }
EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{ FORWARD(c, fmi2GetIntegerStatus(IN(c), s, value)); }
EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{ FORWARD(c, fmi2GetBooleanStatus(IN(c), s, value)); }
EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{ FORWARD(c, fmi2GetStringStatus(IN(c), s, value)); }
