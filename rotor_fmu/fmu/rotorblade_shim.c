/*
 * rotorblade_shim.c -- the FMU's native library binaries/linux64/<modelIdentifier>.so
 *
 * The FMI 2.0 co-simulation entry points of the RotorBlade FMU, in plain C, calling
 * the Python slave (rotor_fmu/fmu/rotorblade_slave.py, class RotorBladeInstance)
 * through the CPython C API.  No C++ and no link to libpython: every Py* function is
 * looked up with dlsym once a libpython is in the process, so the library loads in
 * any importer and needs only glibc 2.28 (see docs/fmu.md, "Portability").
 *
 * On the first fmi2Instantiate in a process (serialized process-wide, across every
 * copy of this library, see process_lock):
 *
 *   - inside a Python process (the global scope has an initialised libpython: fmpy,
 *     libcosimpy, ...) that interpreter runs the FMU;
 *   - otherwise candidate interpreters are tried in this order, each first *probed*
 *     in a child process (rotorblade_boot.py --probe: Python version, numpy, scipy,
 *     import of the bundled model, location of its shared libpython):
 *       1. $ROTOR_FMU_PYTHON (an executable), with $ROTOR_FMU_LIBPYTHON if set;
 *          $ROTOR_FMU_LIBPYTHON alone: the python3.X beside that library;
 *       2. the interpreter that built the FMU, if it still exists and is trusted
 *          (every directory on its path owned by root or the user, not writable by
 *          others: see trusted_path);
 *       3. python3, python3.13 ... python3.10 in each absolute directory of $PATH;
 *     the first usable one is started in this process with the PyConfig API
 *     (isolated configuration: the importer's PYTHONHOME, PYTHONPATH and user site
 *     are ignored unless ROTOR_FMU_PYTHON_ENV=inherit), its status checked, never
 *     finalized.  If none is usable, fmi2Instantiate logs (fmi2Error) every
 *     candidate and what it lacked, and returns NULL: nothing exits the process.
 *
 * Then each instance is a RotorBladeInstance object; every fmi2 call takes the
 * instance's lock and the GIL, calls one method with its arguments packed as bytes,
 * and passes the slave's log messages (each with a declared category) to the logger.
 * Instance and FMU-state pointers are checked against live registries, so a stale,
 * foreign or double-freed pointer gives fmi2Error instead of a crash.
 *
 * build_fmu.py compiles it with a generated header (ROTOR_FMU_SHIM_CONFIG: GUID,
 * the builder's interpreter, log categories, build hash).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <link.h>
#include <locale.h>
#include <math.h>
#include <poll.h>
#include <pthread.h>
#include <signal.h>
#include <spawn.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "rotorblade_glibc_compat.h"

#ifdef ROTOR_FMU_SHIM_CONFIG
#include ROTOR_FMU_SHIM_CONFIG
#endif
#ifndef ROTOR_FMU_GUID
#define ROTOR_FMU_GUID ""
#endif
#ifndef ROTOR_FMU_BUILD_PYTHON
#define ROTOR_FMU_BUILD_PYTHON ""
#endif
#ifndef ROTOR_FMU_BUILD_HASH
#define ROTOR_FMU_BUILD_HASH "0"
#endif
#ifndef ROTOR_FMU_LOG_CATEGORIES
#define ROTOR_FMU_LOG_CATEGORIES(X)                                                                    \
    X("logStatusWarning", 1) X("logStatusDiscard", 1) X("logStatusError", 1) X("logStatusFatal", 1)   \
    X("logPython", 0)
#endif

#define EXPORT __attribute__((visibility("default")))
#define MODEL "RotorBlade FMU"

/* ---- FMI 2.0 types ------------------------------------------------------------------ */
#include "fmi2_types.h"

/* ---- log categories ----------------------------------------------------------------- */
#define CATEGORY_NAME(name, is_status) name,
#define CATEGORY_STATUS(name, is_status) is_status,
static const char *const category_names[] = {ROTOR_FMU_LOG_CATEGORIES(CATEGORY_NAME)};
static const int category_is_status[] = {ROTOR_FMU_LOG_CATEGORIES(CATEGORY_STATUS)};
#define N_CATEGORIES ((int)(sizeof category_names / sizeof category_names[0]))

static int category_index(const char *name)
{
    for (int i = 0; i < N_CATEGORIES; i++)
        if (name && strcmp(name, category_names[i]) == 0) return i;
    return -1;
}
static int enabled(unsigned mask, const char *category)
{
    int i = category_index(category);
    return i >= 0 && (mask >> i & 1);
}
static int isdigit_safe(char c) { return c >= '0' && c <= '9'; }
static unsigned status_mask(void)
{
    unsigned m = 0;
    for (int i = 0; i < N_CATEGORIES; i++)
        if (category_is_status[i]) m |= 1u << i;
    return m;
}
static const char *status_category(fmi2Status s)
{
    switch (s) {
    case fmi2Warning: return "logStatusWarning";
    case fmi2Discard: return "logStatusDiscard";
    case fmi2Error: return "logStatusError";
    case fmi2Fatal: return "logStatusFatal";
    default: return "logPython";
    }
}

/* ---- a growable text -------------------------------------------------------------------- */
typedef struct {
    char *s;
    size_t n, cap;
} Text;

static void text_add(Text *t, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void text_add(Text *t, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    char small[1];
    va_list aq;
    va_copy(aq, ap);
    int need = vsnprintf(small, 0, fmt, aq);
    va_end(aq);
    if (need > 0) {
        if (t->n + (size_t)need + 1 > t->cap) {
            size_t cap = (t->cap ? t->cap * 2 : 256) + (size_t)need;
            char *s = (char *)realloc(t->s, cap);
            if (!s) {
                va_end(ap);
                return;
            }
            t->s = s;
            t->cap = cap;
        }
        vsnprintf(t->s + t->n, t->cap - t->n, fmt, ap);
        t->n += (size_t)need;
    }
    va_end(ap);
}
static const char *text_str(const Text *t) { return t->s ? t->s : ""; }
static void text_free(Text *t)
{
    free(t->s);
    t->s = NULL;
    t->n = t->cap = 0;
}

/* pass a literal text to the importer's logger, '%' escaped (the message is a printf
 * format); the category is never NULL */
static void emit(const fmi2CallbackFunctions *cb, const char *instance, fmi2Status status,
                 const char *category, const char *text)
{
    if (!cb || !cb->logger) return;
    if (!category) category = status_category(status);
    size_t n = strlen(text), extra = 0;
    for (size_t i = 0; i < n; i++) extra += text[i] == '%';
    char *buf = (char *)malloc(n + extra + 1);
    if (!buf) return;
    size_t j = 0;
    for (size_t i = 0; i < n; i++) {
        buf[j++] = text[i];
        if (text[i] == '%') buf[j++] = '%';
    }
    buf[j] = 0;
    cb->logger(cb->componentEnvironment, instance ? instance : "", status, category, buf);
    free(buf);
}

/* ---- the CPython API, looked up at run time -------------------------------------------- */
typedef struct _object PyObject;
typedef ssize_t Py_ssize_t;
typedef struct {
    enum { PyStatus_OK = 0, PyStatus_ERROR = 1, PyStatus_EXIT = 2 } type;
    const char *func;
    const char *err_msg;
    int exitcode;
} PyStatus; /* layout of CPython 3.8 ... 3.13 */
typedef int PyGILState_STATE;

#define PYTHON_API(X)                                                                              \
    X(int, Py_IsInitialized, (void))                                                               \
    X(void, PyConfig_InitIsolatedConfig, (void *))                                                 \
    X(void, PyConfig_InitPythonConfig, (void *))                                                   \
    X(PyStatus, PyConfig_SetBytesArgv, (void *, Py_ssize_t, char *const *))                        \
    X(void, PyConfig_Clear, (void *))                                                              \
    X(PyStatus, Py_InitializeFromConfig, (const void *))                                           \
    X(void *, PyEval_SaveThread, (void))                                                           \
    X(PyGILState_STATE, PyGILState_Ensure, (void))                                                 \
    X(void, PyGILState_Release, (PyGILState_STATE))                                                \
    X(PyObject *, Py_CompileString, (const char *, const char *, int))                             \
    X(PyObject *, PyImport_ExecCodeModule, (const char *, PyObject *))                             \
    X(PyObject *, PyImport_ImportModule, (const char *))                                           \
    X(PyObject *, PyUnicode_InternFromString, (const char *))                                      \
    X(PyObject *, PyObject_GetAttrString, (PyObject *, const char *))                              \
    X(PyObject *, PyObject_CallFunctionObjArgs, (PyObject *, ...))                                 \
    X(PyObject *, PyObject_CallMethodObjArgs, (PyObject *, PyObject *, ...))                       \
    X(PyObject *, PyObject_Str, (PyObject *))                                                      \
    X(PyObject *, PyUnicode_FromString, (const char *))                                            \
    X(PyObject *, PyUnicode_DecodeUTF8, (const char *, Py_ssize_t, const char *))                  \
    X(PyObject *, PyUnicode_DecodeFSDefault, (const char *))                                       \
    X(const char *, PyUnicode_AsUTF8AndSize, (PyObject *, Py_ssize_t *))                           \
    X(PyObject *, PyBytes_FromStringAndSize, (const char *, Py_ssize_t))                           \
    X(int, PyBytes_AsStringAndSize, (PyObject *, char **, Py_ssize_t *))                           \
    X(PyObject *, PyLong_FromLong, (long))                                                         \
    X(long, PyLong_AsLong, (PyObject *))                                                           \
    X(PyObject *, PyFloat_FromDouble, (double))                                                    \
    X(double, PyFloat_AsDouble, (PyObject *))                                                      \
    X(PyObject *, PyTuple_New, (Py_ssize_t))                                                       \
    X(int, PyTuple_SetItem, (PyObject *, Py_ssize_t, PyObject *))                                  \
    X(PyObject *, PyTuple_GetItem, (PyObject *, Py_ssize_t))                                       \
    X(Py_ssize_t, PyTuple_Size, (PyObject *))                                                      \
    X(void, Py_IncRef, (PyObject *))                                                               \
    X(void, Py_DecRef, (PyObject *))                                                               \
    X(PyObject *, PyErr_Occurred, (void))                                                          \
    X(void, PyErr_Fetch, (PyObject **, PyObject **, PyObject **))                                  \
    X(void, PyErr_Clear, (void))

#define PY_FIELD(ret, name, args) ret(*name) args;
static struct {
    PYTHON_API(PY_FIELD)
} py;
#undef PY_FIELD
#define Py_file_input 257

/* ---- process state (per copy of this library) ------------------------------------------- */
static pthread_mutex_t copy_lock = PTHREAD_MUTEX_INITIALIZER; /* python state, registries */
static int python_ready = 0;         /* py.* resolved, interpreter running, bootstrap compiled */
static int python_broken = 0;        /* a libpython was loaded or started and failed: final */
static char python_error[8192] = ""; /* why (when python_broken) */
static PyObject *fn_new = NULL;      /* bootstrap: new(resources, alias, own, name, mask) */
static PyObject *fn_describe = NULL; /* bootstrap: describe() */
static int own_interpreter = 0;      /* this copy started the interpreter */
static PyObject *name_cache[40];     /* interned method names */

/* ---- a lock shared by every copy of this library in the process ---------------------------
 * Two copies of the FMU (two unzipped directories) are two loaded libraries with their own
 * statics, so a pthread mutex cannot keep them from starting Python at the same time.  An
 * abstract UNIX socket name bound by the holder is process-wide (the name has the pid),
 * needs no file, and is released by the kernel if the process dies. */
static int process_lock(void)
{
    int fd = socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
    if (fd < 0) return -1; /* no sockets (sandbox): the per-copy mutex still serializes */
    struct sockaddr_un a;
    memset(&a, 0, sizeof a);
    a.sun_family = AF_UNIX;
    int n = snprintf(a.sun_path + 1, sizeof a.sun_path - 1, "rotor-fmu-python-start-%ld", (long)getpid());
    socklen_t len = (socklen_t)(offsetof(struct sockaddr_un, sun_path) + 1 + (size_t)n);
    for (;;) {
        if (bind(fd, (struct sockaddr *)&a, len) == 0) return fd;
        if (errno != EADDRINUSE) {
            close(fd);
            return -1;
        }
        struct timespec ts = {0, 2000000};
        nanosleep(&ts, NULL);
    }
}
static void process_unlock(int fd)
{
    if (fd >= 0) close(fd);
}

/* ---- file URI of the resources directory -> path ------------------------------------------ */
static int hexval(int c)
{
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

/* file:///p, file:/p, file://localhost/p (and a plain absolute path).  decoded: the path
 * percent-decoded ("" if the escapes are invalid); raw: the path as written, for
 * importers that pass unencoded paths containing '%' */
static int uri_to_path(const char *uri, char *decoded, char *raw, size_t n, Text *why)
{
    decoded[0] = raw[0] = 0;
    if (!uri || !uri[0]) {
        text_add(why, "fmuResourceLocation is %s", uri ? "empty" : "NULL");
        return 0;
    }
    const char *p = uri;
    if (strncmp(p, "file:", 5) == 0) {
        p += 5;
        if (strncmp(p, "//", 2) == 0) {
            p += 2;
            if (strncmp(p, "localhost/", 10) == 0) p += 9;
            else if (*p != '/') {
                text_add(why, "fmuResourceLocation '%s' names a remote host", uri);
                return 0;
            }
        }
    } else if (strstr(p, "://")) {
        text_add(why, "fmuResourceLocation '%s' is not a file: URI", uri);
        return 0;
    }
    if (*p != '/') {
        text_add(why, "fmuResourceLocation '%s' is not an absolute path", uri);
        return 0;
    }
    if (strlen(p) >= n) {
        text_add(why, "fmuResourceLocation is too long");
        return 0;
    }
    strcpy(raw, p);
    size_t j = 0;
    int valid = 1;
    for (; *p && valid; p++) {
        int c = (unsigned char)*p;
        if (c == '%') {
            int hi = hexval((unsigned char)p[1]), lo = hi < 0 ? -1 : hexval((unsigned char)p[2]);
            c = hi * 16 + lo;
            if (hi < 0 || lo < 0 || c == 0) valid = 0;
            p += 2;
        }
        decoded[j++] = (char)c;
    }
    decoded[valid ? j : 0] = 0;
    for (char *s = decoded; s; s = s == decoded ? raw : NULL) {
        size_t k = strlen(s);
        while (k > 1 && s[k - 1] == '/') s[--k] = 0;
    }
    return 1;
}

/* ---- trust ------------------------------------------------------------------------------------ */
/* A path is trusted if it and every directory above it (also after resolving links) is
 * owned by root or this user and not writable by group or others, except sticky
 * directories like /tmp (there only the owner can replace an entry, and the entry itself
 * must pass).  The builder's interpreter is compiled in; without this check another
 * user could recreate a vanished build venv and run code in every host that loads the FMU. */
static int trusted_components(const char *path, Text *why)
{
    char buf[PATH_MAX];
    if (strlen(path) >= sizeof buf) return 0;
    strcpy(buf, path);
    uid_t me = geteuid();
    for (size_t i = 1;; i++) {
        char c = buf[i];
        if (c == '/' || c == 0) {
            buf[i] = 0;
            struct stat st;
            if (lstat(buf, &st) != 0) {
                text_add(why, "%s: %s", buf, strerror(errno));
                return 0;
            }
            if (st.st_uid != 0 && st.st_uid != me) {
                text_add(why, "not trusted: %s is owned by uid %ld", buf, (long)st.st_uid);
                return 0;
            }
            if ((st.st_mode & 022) && !(S_ISDIR(st.st_mode) && (st.st_mode & S_ISVTX)) && !S_ISLNK(st.st_mode)) {
                text_add(why, "not trusted: %s is writable by %s", buf, (st.st_mode & 002) ? "everyone" : "its group");
                return 0;
            }
            buf[i] = c;
            if (c == 0) break;
        }
    }
    return 1;
}
static int trusted_path(const char *path, Text *why)
{
    char real[PATH_MAX];
    if (!realpath(path, real)) {
        text_add(why, "%s", strerror(errno));
        return 0;
    }
    return trusted_components(path, why) && trusted_components(real, why);
}

/* ---- probing a candidate interpreter in a child process ---------------------------------------- */
typedef struct {
    int ok;
    char executable[PATH_MAX], version[32], libpython[PATH_MAX], reason[2048];
} Probe;

extern char **environ;

static void probe_field(Probe *pr, const char *line)
{
    const char *tab = strchr(line, '\t');
    if (!tab) return;
    size_t k = (size_t)(tab - line);
    const char *v = tab + 1;
#define FIELD(name, dst)                                                                    \
    if (k == strlen(name) && strncmp(line, name, k) == 0) {                                 \
        snprintf(dst, sizeof dst, "%s", v);                                                 \
        return;                                                                             \
    }
    FIELD("executable", pr->executable)
    FIELD("version", pr->version)
    FIELD("libpython", pr->libpython)
    FIELD("reason", pr->reason)
#undef FIELD
    if (k == 2 && strncmp(line, "ok", 2) == 0) pr->ok = strcmp(v, "1") == 0;
}

/* runs EXE [-I] BOOT --probe RESOURCES; fills pr; 0 if it could not be run at all */
static int run_probe(const char *exe, const char *boot, const char *resources, int inherit, Probe *pr)
{
    memset(pr, 0, sizeof *pr);
    int out[2], err[2];
    if (pipe2(out, O_CLOEXEC) != 0) {
        snprintf(pr->reason, sizeof pr->reason, "pipe: %s", strerror(errno));
        return 0;
    }
    if (pipe2(err, O_CLOEXEC) != 0) {
        close(out[0]);
        close(out[1]);
        snprintf(pr->reason, sizeof pr->reason, "pipe: %s", strerror(errno));
        return 0;
    }
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_adddup2(&fa, out[1], 1);
    posix_spawn_file_actions_adddup2(&fa, err[1], 2);
    posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", O_RDONLY, 0);
    /* the child: one BLAS thread unless the user chose (start-up on a busy machine) */
    size_t n_env = 0;
    int has_threads = 0;
    for (char **e = environ; e && *e; e++, n_env++)
        if (!strncmp(*e, "OPENBLAS_NUM_THREADS=", 21) || !strncmp(*e, "OMP_NUM_THREADS=", 16) ||
            !strncmp(*e, "MKL_NUM_THREADS=", 16))
            has_threads = 1;
    char **env = (char **)calloc(n_env + 2, sizeof(char *));
    if (!env) {
        snprintf(pr->reason, sizeof pr->reason, "out of memory");
        return 0;
    }
    for (size_t i = 0; i < n_env; i++) env[i] = environ[i];
    if (!has_threads) env[n_env++] = (char *)"OPENBLAS_NUM_THREADS=1";
    char *argv[6];
    int a = 0;
    argv[a++] = (char *)exe;
    if (!inherit) argv[a++] = (char *)"-I";
    argv[a++] = (char *)boot;
    argv[a++] = (char *)"--probe";
    argv[a++] = (char *)resources;
    argv[a] = NULL;
    pid_t pid;
    int rc = posix_spawn(&pid, exe, &fa, NULL, argv, env);
    posix_spawn_file_actions_destroy(&fa);
    free(env);
    close(out[1]);
    close(err[1]);
    if (rc != 0) {
        close(out[0]);
        close(err[0]);
        snprintf(pr->reason, sizeof pr->reason, "cannot run it: %s", strerror(rc));
        return 0;
    }
    Text o = {0}, e = {0};
    struct pollfd fds[2] = {{out[0], POLLIN, 0}, {err[0], POLLIN, 0}};
    struct timespec start, now;
    clock_gettime(CLOCK_MONOTONIC, &start);
    int open_fds = 2, timed_out = 0;
    while (open_fds > 0) {
        clock_gettime(CLOCK_MONOTONIC, &now);
        long left = 120000 - (long)((now.tv_sec - start.tv_sec) * 1000 + (now.tv_nsec - start.tv_nsec) / 1000000);
        if (left <= 0) {
            timed_out = 1;
            break;
        }
        int r = poll(fds, 2, (int)left);
        if (r < 0 && errno == EINTR) continue;
        if (r <= 0) continue;
        for (int i = 0; i < 2; i++) {
            if (fds[i].fd < 0 || !(fds[i].revents & (POLLIN | POLLHUP | POLLERR))) continue;
            char buf[4096];
            ssize_t k = read(fds[i].fd, buf, sizeof buf - 1);
            if (k <= 0) {
                close(fds[i].fd);
                fds[i].fd = -1;
                open_fds--;
            } else if ((i == 0 ? o.n : e.n) < 65536) {
                buf[k] = 0;
                text_add(i == 0 ? &o : &e, "%s", buf);
            }
        }
    }
    for (int i = 0; i < 2; i++)
        if (fds[i].fd >= 0) close(fds[i].fd);
    if (timed_out) kill(pid, SIGKILL);
    int status = 0;
    pid_t w;
    do w = waitpid(pid, &status, 0);
    while (w < 0 && errno == EINTR);
    /* parse key<TAB>value lines */
    char *s = o.s;
    while (s && *s) {
        char *nl = strchr(s, '\n');
        if (nl) *nl = 0;
        probe_field(pr, s);
        if (!nl) break;
        s = nl + 1;
    }
    if (timed_out) {
        pr->ok = 0;
        snprintf(pr->reason, sizeof pr->reason, "no answer within 120 s (killed)");
    } else if (!pr->ok && !pr->reason[0]) {
        /* did not get to report: say how it ended, with its last line of stderr */
        const char *last = text_str(&e);
        size_t len = strlen(last);
        while (len && (last[len - 1] == '\n' || last[len - 1] == ' ')) len--;
        size_t begin = len;
        while (begin && last[begin - 1] != '\n') begin--;
        if (w > 0 && WIFSIGNALED(status))
            snprintf(pr->reason, sizeof pr->reason, "killed by signal %d", WTERMSIG(status));
        else
            snprintf(pr->reason, sizeof pr->reason, "exit status %d%s%.*s", w > 0 ? WEXITSTATUS(status) : -1,
                     len > begin ? ": " : "", (int)(len - begin), last + begin);
    }
    text_free(&o);
    text_free(&e);
    return 1;
}

/* ---- starting the interpreter ---------------------------------------------------------------- */
static int resolve_python(void *handle, Text *why)
{
#define PY_RESOLVE(ret, name, args)                                                        \
    *(void **)&py.name = dlsym(handle, #name);                                             \
    if (!py.name) {                                                                        \
        text_add(why, "libpython lacks %s (needs CPython >= 3.8)", #name);                 \
        return 0;                                                                          \
    }
    PYTHON_API(PY_RESOLVE)
#undef PY_RESOLVE
    return 1;
}

static int find_mapped_libpython(struct dl_phdr_info *info, size_t size, void *data)
{
    (void)size;
    const char *name = info->dlpi_name, *base = name ? strrchr(name, '/') : NULL;
    if (base && strncmp(base + 1, "libpython3", 10) == 0) {
        snprintf((char *)data, PATH_MAX, "%s", name);
        return 1;
    }
    return 0;
}

/* starts libpython (path) as the interpreter exe; 1 on success, else why */
static int start_python(const char *libpython, const char *exe, int inherit, Text *why)
{
    void *h = dlopen(libpython, RTLD_NOW | RTLD_GLOBAL);
    if (!h) {
        const char *e = dlerror();
        text_add(why, "cannot load %s: %s", libpython, e ? e : "?");
        return 0;
    }
    if (!resolve_python(h, why)) return 0;
    if (py.Py_IsInitialized()) return 1;
    /* from here on a failure is final for this process: a libpython is in it */
    static char config[16384] __attribute__((aligned(64))); /* > sizeof(PyConfig) of 3.8 ... 3.13 */
    memset(config, 0, sizeof config);
    struct sigaction saved[3];
    const int sigs[3] = {SIGINT, SIGPIPE, SIGXFSZ};
    char saved_locale[256] = "";
    if (inherit) {
        /* the standard configuration installs signal handlers and sets LC_CTYPE: keep the
         * importer's */
        for (int i = 0; i < 3; i++) sigaction(sigs[i], NULL, &saved[i]);
        const char *l = setlocale(LC_CTYPE, NULL);
        if (l) snprintf(saved_locale, sizeof saved_locale, "%s", l);
        py.PyConfig_InitPythonConfig(config);
    } else {
        py.PyConfig_InitIsolatedConfig(config);
    }
    char *argv[2] = {(char *)exe, NULL};
    PyStatus st = py.PyConfig_SetBytesArgv(config, 1, argv);
    if (st.type == PyStatus_OK) st = py.Py_InitializeFromConfig(config);
    py.PyConfig_Clear(config);
    if (inherit) {
        for (int i = 0; i < 3; i++) sigaction(sigs[i], &saved[i], NULL);
        if (saved_locale[0]) setlocale(LC_CTYPE, saved_locale);
    }
    if (st.type != PyStatus_OK) {
        python_broken = 1;
        text_add(why, "the interpreter did not start (%s%s%s", st.func ? st.func : "", st.func ? ": " : "",
                 st.err_msg ? st.err_msg : "no message");
        if (st.type == PyStatus_EXIT) text_add(why, ", exit code %d", st.exitcode);
        text_add(why, ")");
        return 0;
    }
    py.PyEval_SaveThread(); /* release the GIL: calls come from any thread */
    own_interpreter = 1;
    return 1;
}

static int same_file(const char *a, const char *b)
{
    struct stat sa, sb;
    return stat(a, &sa) == 0 && stat(b, &sb) == 0 && sa.st_dev == sb.st_dev && sa.st_ino == sb.st_ino;
}

/* the python3.X executable beside PREFIX/lib/libpython3.X.so */
static void exe_beside_libpython(const char *lib, char *exe, size_t n)
{
    exe[0] = 0;
    char dir[PATH_MAX];
    snprintf(dir, sizeof dir, "%s", lib);
    char *base = strrchr(dir, '/');
    if (!base) return;
    char version[32] = "";
    if (sscanf(base + 1, "libpython%31[0-9.]", version) != 1) return;
    size_t k = strlen(version);
    while (k && version[k - 1] == '.') version[--k] = 0;
    *base = 0;
    char *up = strrchr(dir, '/');
    if (!up) return;
    *up = 0;
    if (snprintf(exe, n, "%.3900s/bin/python%s", dir, version) >= (int)n || access(exe, X_OK) != 0) exe[0] = 0;
}

typedef struct {
    char path[PATH_MAX];
    char origin[64];
    char libpython[PATH_MAX]; /* explicit override, else from the probe */
} Candidate;

/* the same interpreter file reached through the same directory (after resolving links:
 * /bin -> /usr/bin, python3 -> python3.11) is the same environment; a venv's python is
 * not the same as its base interpreter (another directory) */
static void identity(const char *path, char *out, size_t n)
{
    char dir[PATH_MAX], rdir[PATH_MAX], rfile[PATH_MAX];
    snprintf(dir, sizeof dir, "%s", path);
    char *slash = strrchr(dir, '/');
    if (slash) *slash = 0;
    if (!realpath(dir[0] ? dir : "/", rdir)) snprintf(rdir, sizeof rdir, "%s", dir);
    if (!realpath(path, rfile)) snprintf(rfile, sizeof rfile, "%s", path);
    snprintf(out, n, "%.2000s|%.2000s", rdir, rfile);
}

static int add_candidate(Candidate *list, int n, int max, const char *path, const char *origin, const char *lib)
{
    if (n >= max || !path || !path[0] || strlen(path) >= PATH_MAX) return n;
    char id[4096], other[4096];
    identity(path, id, sizeof id);
    for (int i = 0; i < n; i++) {
        identity(list[i].path, other, sizeof other);
        if (strcmp(id, other) == 0 && strcmp(list[i].libpython, lib ? lib : "") == 0) return n;
    }
    snprintf(list[n].path, PATH_MAX, "%s", path);
    snprintf(list[n].origin, sizeof list[n].origin, "%s", origin);
    snprintf(list[n].libpython, PATH_MAX, "%s", lib ? lib : "");
    return n + 1;
}

static const char bootstrap_code[] =
    "import importlib.util, os, sys\n"
    "def _boot(resources, alias, own):\n"
    "    if own and not any(k in os.environ for k in\n"
    "                       ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS')):\n"
    "        os.environ['OPENBLAS_NUM_THREADS'] = '1'\n"
    "    mod = sys.modules.get(alias)\n"
    "    if mod is None:\n"
    "        path = os.path.join(resources, 'rotor_fmu', 'fmu', 'rotorblade_boot.py')\n"
    "        spec = importlib.util.spec_from_file_location(alias, path)\n"
    "        mod = importlib.util.module_from_spec(spec)\n"
    "        spec.loader.exec_module(mod)\n"
    "        sys.modules[alias] = mod\n"
    "    return mod.load(resources)\n"
    "def new(resources, alias, own, name, mask):\n"
    "    return _boot(resources, alias, own).RotorBladeInstance(name, resources, mask)\n"
    "def describe():\n"
    "    return '%s (Python %s, prefix %s, OPENBLAS_NUM_THREADS=%s)' % (sys.executable or 'embedded',\n"
    "        sys.version.split()[0], sys.prefix, os.environ.get('OPENBLAS_NUM_THREADS', 'unset'))\n";

static void py_error_text(Text *t)
{
    PyObject *type = NULL, *value = NULL, *tb = NULL;
    py.PyErr_Fetch(&type, &value, &tb);
    PyObject *s = value ? py.PyObject_Str(value) : (type ? py.PyObject_Str(type) : NULL);
    const char *c = s ? py.PyUnicode_AsUTF8AndSize(s, NULL) : NULL;
    text_add(t, "%s", c ? c : "unknown Python error");
    if (s) py.Py_DecRef(s);
    if (py.PyErr_Occurred()) py.PyErr_Clear();
    if (type) py.Py_DecRef(type);
    if (value) py.Py_DecRef(value);
    if (tb) py.Py_DecRef(tb);
}

static int compile_bootstrap(Text *why)
{
    PyGILState_STATE g = py.PyGILState_Ensure();
    int ok = 0;
    /* the module survives an unload of this library (fmpy dlcloses it after every
     * instance): reuse it rather than run it again */
    PyObject *code = NULL, *mod = py.PyImport_ImportModule("_rotorblade_shim_" ROTOR_FMU_BUILD_HASH);
    if (!mod) {
        py.PyErr_Clear();
        code = py.Py_CompileString(bootstrap_code, "<rotorblade_shim>", Py_file_input);
        mod = code ? py.PyImport_ExecCodeModule("_rotorblade_shim_" ROTOR_FMU_BUILD_HASH, code) : NULL;
    }
    if (mod) {
        fn_new = py.PyObject_GetAttrString(mod, "new");
        fn_describe = py.PyObject_GetAttrString(mod, "describe");
        ok = fn_new && fn_describe;
    }
    if (!ok) {
        text_add(why, "the FMU's bootstrap code failed: ");
        py_error_text(why);
    }
    if (code) py.Py_DecRef(code);
    if (mod) py.Py_DecRef(mod);
    py.PyGILState_Release(g);
    return ok;
}

/* makes a Python available (once per process); 1 if ready.  The candidate report goes to
 * `report` (logPython, debug), a failure's full text to `why`. */
static int ensure_python(const char *resources, Text *report, Text *why, Text *warning)
{
    pthread_mutex_lock(&copy_lock);
    if (python_ready) {
        pthread_mutex_unlock(&copy_lock);
        return 1;
    }
    if (python_broken) {
        text_add(why, "%s", python_error);
        pthread_mutex_unlock(&copy_lock);
        return 0;
    }
    int plock = process_lock();
    int ok = 0;
    const char *env_mode = getenv("ROTOR_FMU_PYTHON_ENV");
    int inherit = env_mode && strcmp(env_mode, "inherit") == 0;

    /* 1. a Python already in the process (Python importer, or another copy of this FMU) */
    void *loaded = dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    char mapped[PATH_MAX] = "";
    if (!loaded && dl_iterate_phdr(find_mapped_libpython, mapped) && mapped[0]) {
        void *h = dlopen(mapped, RTLD_NOW | RTLD_GLOBAL | RTLD_NOLOAD); /* make it global */
        loaded = h ? dlsym(h, "Py_IsInitialized") : NULL;
    }
    if (loaded && ((int (*)(void))loaded)()) {
        if (!resolve_python(RTLD_DEFAULT, why)) goto done;
        text_add(report, "using the Python already running in this process\n");
        ok = 1;
        goto bootstrap;
    }
    if (loaded) { /* a libpython is loaded but not started: only that one can be used */
        Dl_info info;
        if (dladdr(loaded, &info) && info.dli_fname) snprintf(mapped, sizeof mapped, "%s", info.dli_fname);
    }

    /* 2. candidates */
    {
        enum { MAX_CANDIDATES = 24 };
        Candidate *cands = (Candidate *)calloc(MAX_CANDIDATES, sizeof(Candidate));
        if (!cands) {
            text_add(why, "out of memory");
            goto done;
        }
        int n = 0;
        const char *env_py = getenv("ROTOR_FMU_PYTHON"), *env_lib = getenv("ROTOR_FMU_LIBPYTHON");
        Text tried = {0};
        if (env_py && env_py[0]) {
            n = add_candidate(cands, n, MAX_CANDIDATES, env_py, "ROTOR_FMU_PYTHON", env_lib);
        } else if (env_lib && env_lib[0]) {
            char exe[PATH_MAX];
            exe_beside_libpython(env_lib, exe, sizeof exe);
            if (exe[0]) n = add_candidate(cands, n, MAX_CANDIDATES, exe, "beside ROTOR_FMU_LIBPYTHON", env_lib);
            else text_add(&tried, "  - ROTOR_FMU_LIBPYTHON=%s: no bin/python3.X beside it (set ROTOR_FMU_PYTHON too)\n", env_lib);
        }
        if (ROTOR_FMU_BUILD_PYTHON[0]) {
            Text t = {0};
            if (access(ROTOR_FMU_BUILD_PYTHON, X_OK) != 0)
                text_add(&tried, "  - %s (the Python that built the FMU): %s\n", ROTOR_FMU_BUILD_PYTHON, strerror(errno));
            else if (!trusted_path(ROTOR_FMU_BUILD_PYTHON, &t))
                text_add(&tried, "  - %s (the Python that built the FMU): %s\n", ROTOR_FMU_BUILD_PYTHON, text_str(&t));
            else
                n = add_candidate(cands, n, MAX_CANDIDATES, ROTOR_FMU_BUILD_PYTHON, "the Python that built the FMU", NULL);
            text_free(&t);
        }
        const char *path_env = getenv("PATH");
        char *path = strdup(path_env ? path_env : "/usr/local/bin:/usr/bin:/bin");
        static const char *const names[] = {"python3", "python3.13", "python3.12", "python3.11", "python3.10"};
        for (char *save = NULL, *dir = path ? strtok_r(path, ":", &save) : NULL; dir; dir = strtok_r(NULL, ":", &save)) {
            if (dir[0] != '/') continue; /* relative PATH entries depend on the working directory */
            for (size_t k = 0; k < sizeof names / sizeof names[0]; k++) {
                char exe[PATH_MAX];
                if (snprintf(exe, sizeof exe, "%s/%s", dir, names[k]) >= (int)sizeof exe) continue;
                if (access(exe, X_OK) == 0) n = add_candidate(cands, n, MAX_CANDIDATES, exe, "PATH", NULL);
            }
        }
        free(path);
        char boot[PATH_MAX + 64];
        snprintf(boot, sizeof boot, "%s/rotor_fmu/fmu/rotorblade_boot.py", resources);
        for (int i = 0; i < n && !ok; i++) {
            Probe pr;
            if (!run_probe(cands[i].path, boot, resources, inherit, &pr) || !pr.ok) {
                text_add(&tried, "  - %s (%s)%s%s: %s\n", cands[i].path, cands[i].origin, pr.version[0] ? " Python " : "",
                         pr.version, pr.reason[0] ? pr.reason : "not usable");
                continue;
            }
            const char *lib = cands[i].libpython[0] ? cands[i].libpython : pr.libpython;
            if (mapped[0] && !same_file(mapped, lib)) {
                text_add(&tried, "  - %s (%s) Python %s: uses %s, but %s is already loaded in this process\n",
                         cands[i].path, cands[i].origin, pr.version, lib, mapped);
                continue;
            }
            /* the library's X.Y must be the interpreter's */
            char want[40];
            const char *dot = strchr(pr.version, '.');
            const char *dot2 = dot ? strchr(dot + 1, '.') : NULL;
            snprintf(want, sizeof want, "libpython%.*s", dot2 ? (int)(dot2 - pr.version) : (int)strlen(pr.version), pr.version);
            const char *base = strrchr(lib, '/');
            if (!base || strncmp(base + 1, want, strlen(want)) != 0 || isdigit_safe(base[1 + strlen(want)])) {
                text_add(&tried, "  - %s (%s) Python %s: libpython %s is not %s\n", cands[i].path, cands[i].origin,
                         pr.version, lib, want);
                continue;
            }
            Text t = {0};
            if (start_python(lib, pr.executable[0] ? pr.executable : cands[i].path, inherit, &t)) {
                text_add(report, "running on %s (%s, Python %s, %s), %s environment\n", pr.executable, cands[i].origin,
                         pr.version, lib, inherit ? "inherited (ROTOR_FMU_PYTHON_ENV=inherit)" : "isolated");
                ok = 1;
            } else {
                text_add(&tried, "  - %s (%s) Python %s: %s\n", cands[i].path, cands[i].origin, pr.version, text_str(&t));
                if (python_broken) {
                    text_free(&t);
                    break;
                }
            }
            text_free(&t);
        }
        if (tried.n) text_add(report, "candidates rejected:\n%s", text_str(&tried));
        if (ok && ((env_py && env_py[0]) || (env_lib && env_lib[0])) && strstr(text_str(&tried), "ROTOR_FMU_"))
            text_add(warning, MODEL ": the Python chosen with ROTOR_FMU_PYTHON/ROTOR_FMU_LIBPYTHON is not usable, "
                     "using the next candidate instead:\n%s%s", text_str(&tried), text_str(report));
        if (!ok) {
            text_add(why,
                     "no usable Python interpreter. The FMU needs CPython >= 3.10 with a shared libpython, numpy and scipy "
                     "(see documentation/index.html in the FMU). Tried, in order:\n%s"
                     "Set ROTOR_FMU_PYTHON to the python executable of such an installation or virtual environment.",
                     n || tried.n ? text_str(&tried) : "  (no candidate: ROTOR_FMU_PYTHON unset, no python3 on PATH)\n");
            if (python_broken) snprintf(python_error, sizeof python_error, "%s", text_str(why));
        }
        text_free(&tried);
        free(cands);
    }
bootstrap:
    if (ok) {
        ok = compile_bootstrap(why);
        if (!ok) {
            python_broken = 1;
            snprintf(python_error, sizeof python_error, "%s", text_str(why));
        }
    }
    if (ok) python_ready = 1;
done:
    process_unlock(plock);
    pthread_mutex_unlock(&copy_lock);
    return ok;
}

/* ---- instances and states ----------------------------------------------------------------- */
#define INSTANCE_MAGIC 0x52424931u /* "RBI1" */
#define STATE_MAGIC 0x52425331u    /* "RBS1" */

typedef struct Instance {
    unsigned magic;
    struct Instance *next;
    pthread_mutex_t lock; /* recursive: a logger may call back into the FMU */
    fmi2CallbackFunctions cb;
    char *name;
    unsigned log_mask;
    PyObject *py;
    char *strings; /* fmi2GetString results, valid until the next call that returns strings */
    const char **string_ptrs;
} Instance;

typedef struct State {
    unsigned magic;
    struct State *next;
    Instance *owner;
    PyObject *obj;   /* the slave's FmuState */
    PyObject *bytes; /* its serialization, once asked for */
} State;

static Instance *instances = NULL;
static State *states = NULL;

static Instance *lookup(fmi2Component c)
{
    Instance *found = NULL;
    pthread_mutex_lock(&copy_lock);
    for (Instance *i = instances; i; i = i->next)
        if ((void *)i == c) {
            found = i;
            break;
        }
    pthread_mutex_unlock(&copy_lock);
    return found && found->magic == INSTANCE_MAGIC ? found : NULL;
}

static State *find_state(void *p)
{
    State *found = NULL;
    pthread_mutex_lock(&copy_lock);
    for (State *s = states; s; s = s->next)
        if ((void *)s == p) {
            found = s;
            break;
        }
    pthread_mutex_unlock(&copy_lock);
    return found;
}

static void unlink_state(State *st)
{
    pthread_mutex_lock(&copy_lock);
    for (State **p = &states; *p; p = &(*p)->next)
        if (*p == st) {
            *p = st->next;
            break;
        }
    pthread_mutex_unlock(&copy_lock);
    st->magic = 0;
}

/* method names, interned once (GIL held) */
enum {
    M_get_real, M_get_integer, M_get_boolean, M_get_string, M_set_real, M_set_integer, M_set_boolean,
    M_set_string, M_setup_experiment, M_enter_initialization_mode, M_exit_initialization_mode, M_do_step,
    M_terminate, M_reset, M_free, M_get_status, M_get_real_status, M_get_boolean_status, M_get_state,
    M_set_state, M_serialize, M_deserialize, M_take_log, M_set_log_mask, M_set_input_derivatives, M_COUNT
};
static const char *const method_names[M_COUNT] = {
    "get_real", "get_integer", "get_boolean", "get_string", "set_real", "set_integer", "set_boolean",
    "set_string", "setup_experiment", "enter_initialization_mode", "exit_initialization_mode", "do_step",
    "terminate", "reset", "free", "get_status", "get_real_status", "get_boolean_status", "get_state",
    "set_state", "serialize", "deserialize", "take_log", "set_log_mask", "set_real_input_derivatives"};

static PyObject *method(int m)
{
    if (!name_cache[m]) name_cache[m] = py.PyUnicode_InternFromString(method_names[m]);
    return name_cache[m];
}

/* ---- one call into the slave ------------------------------------------------------------------ */
typedef struct {
    Instance *in;
    PyGILState_STATE gil;
    Text log;           /* messages to pass on after the GIL is released */
    fmi2Status status;
} Call;

static void call_begin(Call *c, Instance *in)
{
    memset(c, 0, sizeof *c);
    c->in = in;
    pthread_mutex_lock(&in->lock);
    c->gil = py.PyGILState_Ensure();
}

/* a message of the shim itself (GIL held or not); queued, filtered by the instance's mask */
static void call_log(Call *c, fmi2Status status, const char *category, const char *fmt, ...)
    __attribute__((format(printf, 4, 5)));
static void call_log(Call *c, fmi2Status status, const char *category, const char *fmt, ...)
{
    int idx = category_index(category);
    if (!enabled(c->in->log_mask, category)) return;
    char buf[4096];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    if (idx < 0) idx = category_index(status_category(status));
    text_add(&c->log, "%c%c%s", (char)(status + 1), (char)(idx + 1), buf);
    text_add(&c->log, "%c", 0); /* the NUL stays inside the text: one message per NUL */
}

/* interpret a result (int code, or (code, payload)); returns payload (borrowed) */
static PyObject *call_result(Call *c, PyObject *r, int m)
{
    if (!r) {
        Text t = {0};
        py_error_text(&t);
        call_log(c, fmi2Error, "logStatusError", "internal error in %s: %s", method_names[m], text_str(&t));
        text_free(&t);
        c->status = fmi2Error;
        return NULL;
    }
    long code;
    PyObject *payload = NULL;
    Py_ssize_t k = py.PyTuple_Size(r); /* -1 (and an error) if r is an int */
    if (k == 2) {
        code = py.PyLong_AsLong(py.PyTuple_GetItem(r, 0));
        payload = py.PyTuple_GetItem(r, 1);
    } else {
        py.PyErr_Clear();
        code = py.PyLong_AsLong(r);
    }
    if (py.PyErr_Occurred()) {
        py.PyErr_Clear();
        code = fmi2Error;
    }
    c->status = (fmi2Status)(code & 7) > fmi2Fatal ? fmi2Error : (fmi2Status)(code & 7);
    if (code & 8) { /* messages waiting */
        PyObject *b = py.PyObject_CallMethodObjArgs(c->in->py, method(M_take_log), NULL);
        char *data;
        Py_ssize_t n;
        if (b && py.PyBytes_AsStringAndSize(b, &data, &n) == 0) {
            for (Py_ssize_t i = 0; i + 2 < n;) {
                int status = (unsigned char)data[i], cat = (unsigned char)data[i + 1];
                const char *text = data + i + 2;
                size_t len = strnlen(text, (size_t)(n - i - 2));
                if (cat < N_CATEGORIES && c->in->log_mask >> cat & 1) {
                    text_add(&c->log, "%c%c", (char)(status + 1), (char)(cat + 1));
                    text_add(&c->log, "%.*s", (int)len, text);
                    text_add(&c->log, "%c", 0);
                }
                i += 2 + (Py_ssize_t)len + 1;
            }
        }
        if (!b) py.PyErr_Clear();
        else py.Py_DecRef(b);
    }
    return payload;
}

static fmi2Status call_end(Call *c, PyObject *r)
{
    if (r) py.Py_DecRef(r);
    py.PyGILState_Release(c->gil);
    /* pass the messages on without the GIL (the logger may be Python, or call the FMU) */
    for (size_t i = 0; i + 2 < c->log.n;) {
        fmi2Status status = (fmi2Status)((unsigned char)c->log.s[i] - 1);
        int cat = (unsigned char)c->log.s[i + 1] - 1;
        const char *text = c->log.s + i + 2;
        emit(&c->in->cb, c->in->name, status, cat >= 0 && cat < N_CATEGORIES ? category_names[cat] : NULL, text);
        i += 2 + strlen(text) + 1;
    }
    text_free(&c->log);
    fmi2Status s = c->status;
    pthread_mutex_unlock(&c->in->lock);
    return s;
}

/* a call without Python (bad pointer arguments): log and return fmi2Error */
static fmi2Status reject(Instance *in, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static fmi2Status reject(Instance *in, const char *fmt, ...)
{
    if (enabled(in->log_mask, "logStatusError")) {
        char buf[1024];
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(buf, sizeof buf, fmt, ap);
        va_end(ap);
        emit(&in->cb, in->name, fmi2Error, "logStatusError", buf);
    }
    return fmi2Error;
}

#define MAX_VALUES (1u << 24) /* more value references in one call is a caller's bug */

#define GET_INSTANCE(c, fn)                                                                            \
    Instance *in = lookup(c);                                                                          \
    if (!in) return fmi2Error; /* not an instance of this FMU (or freed): nothing to log to */         \
    (void)fn

/* ---- FMI 2.0 API ---------------------------------------------------------------------------------- */
EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                     fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                                     fmi2Boolean visible, fmi2Boolean loggingOn)
{
    (void)visible;
    const char *name = instanceName ? instanceName : "";
    fmi2CallbackFunctions cb;
    memset(&cb, 0, sizeof cb);
    if (functions) cb = *functions;
    unsigned mask = status_mask();
    for (int i = 0; i < N_CATEGORIES; i++)
        if (!category_is_status[i] && loggingOn) mask |= 1u << i;
    Text why = {0}, report = {0}, warning = {0};
    char resources[PATH_MAX];
    Instance *in = NULL;
    if (fmuType != fmi2CoSimulation) {
        text_add(&why, "only co-simulation is supported (fmuType = %d)", (int)fmuType);
        goto fail;
    }
    if (!fmuGUID || strcmp(fmuGUID, ROTOR_FMU_GUID) != 0) {
        text_add(&why, "GUID '%s' is not this FMU's %s (modelDescription.xml and binary differ)",
                 fmuGUID ? fmuGUID : "(NULL)", ROTOR_FMU_GUID);
        goto fail;
    }
    {
        char raw[PATH_MAX], boot[PATH_MAX + 64];
        if (!uri_to_path(fmuResourceLocation, resources, raw, sizeof resources, &why)) goto fail;
        int found = 0;
        for (int k = 0; k < 2 && !found; k++) {
            const char *dir = k ? raw : resources;
            snprintf(boot, sizeof boot, "%s/rotor_fmu/fmu/rotorblade_boot.py", dir);
            if (dir[0] && access(boot, R_OK) == 0) {
                found = 1;
                if (k) strcpy(resources, raw);
            }
        }
        if (!found) {
            text_add(&why, "fmuResourceLocation '%s' is not this FMU's resources directory (no %s/rotor_fmu/fmu/"
                     "rotorblade_boot.py)", fmuResourceLocation, resources[0] ? resources : raw);
            goto fail;
        }
    }
    if (!ensure_python(resources, &report, &why, &warning)) goto fail;
    in = (Instance *)calloc(1, sizeof(Instance));
    if (!in) {
        text_add(&why, "out of memory");
        goto fail;
    }
    in->magic = INSTANCE_MAGIC;
    in->cb = cb;
    in->name = strdup(name);
    in->log_mask = mask;
    pthread_mutexattr_t attr;
    pthread_mutexattr_init(&attr);
    pthread_mutexattr_settype(&attr, PTHREAD_MUTEX_RECURSIVE);
    pthread_mutex_init(&in->lock, &attr);
    pthread_mutexattr_destroy(&attr);
    {
        PyGILState_STATE g = py.PyGILState_Ensure();
        PyObject *res = py.PyUnicode_DecodeFSDefault(resources);
        PyObject *alias = py.PyUnicode_FromString("_rotorblade_boot_" ROTOR_FMU_BUILD_HASH);
        PyObject *own = py.PyLong_FromLong(own_interpreter);
        PyObject *pname = py.PyUnicode_DecodeUTF8(name, (Py_ssize_t)strlen(name), "replace");
        PyObject *pmask = py.PyLong_FromLong((long)mask);
        PyObject *obj = NULL;
        if (res && alias && own && pname && pmask) obj = py.PyObject_CallFunctionObjArgs(fn_new, res, alias, own, pname, pmask, NULL);
        if (!obj) {
            Text err = {0};
            py_error_text(&err); /* first: describe() must not run with the exception set */
            PyObject *d = py.PyObject_CallFunctionObjArgs(fn_describe, NULL);
            const char *ds = d ? py.PyUnicode_AsUTF8AndSize(d, NULL) : NULL;
            text_add(&why, "cannot start the model in %s: %s", ds ? ds : "this Python", text_str(&err));
            if (d) py.Py_DecRef(d);
            else py.PyErr_Clear();
            text_free(&err);
        } else if (enabled(mask, "logPython")) {
            PyObject *d = py.PyObject_CallFunctionObjArgs(fn_describe, NULL);
            const char *ds = d ? py.PyUnicode_AsUTF8AndSize(d, NULL) : NULL;
            text_add(&report, "interpreter: %s\n", ds ? ds : "?");
            if (d) py.Py_DecRef(d);
            else py.PyErr_Clear();
        }
        PyObject *objs[5] = {res, alias, own, pname, pmask};
        for (int i = 0; i < 5; i++)
            if (objs[i]) py.Py_DecRef(objs[i]);
        in->py = obj;
        py.PyGILState_Release(g);
    }
    if (!in->py) goto fail;
    pthread_mutex_lock(&copy_lock);
    in->next = instances;
    instances = in;
    pthread_mutex_unlock(&copy_lock);
    if (report.n && enabled(mask, "logPython"))
        emit(&cb, name, fmi2OK, "logPython", text_str(&report));
    if (warning.n && enabled(mask, "logStatusWarning"))
        emit(&cb, name, fmi2Warning, "logStatusWarning", text_str(&warning));
    text_free(&report);
    text_free(&warning);
    return (fmi2Component)in;
fail:
    if (report.n && enabled(mask, "logPython")) emit(&cb, name, fmi2OK, "logPython", text_str(&report));
    {
        Text msg = {0};
        text_add(&msg, MODEL ": fmi2Instantiate failed: %s", text_str(&why));
        emit(&cb, name, fmi2Error, "logStatusError", text_str(&msg));
        text_free(&msg);
    }
    if (in) {
        pthread_mutex_destroy(&in->lock);
        free(in->name);
        free(in);
    }
    text_free(&why);
    text_free(&report);
    text_free(&warning);
    return NULL;
}

EXPORT void fmi2FreeInstance(fmi2Component c)
{
    Instance *in = lookup(c);
    if (!in) return;
    pthread_mutex_lock(&copy_lock);
    for (Instance **p = &instances; *p; p = &(*p)->next)
        if (*p == in) {
            *p = in->next;
            break;
        }
    State *mine = NULL;
    for (State **p = &states; *p;) {
        if ((*p)->owner == in) {
            State *s = *p;
            *p = s->next;
            s->next = mine;
            mine = s;
        } else {
            p = &(*p)->next;
        }
    }
    pthread_mutex_unlock(&copy_lock);
    pthread_mutex_lock(&in->lock);
    PyGILState_STATE g = py.PyGILState_Ensure();
    PyObject *r = py.PyObject_CallMethodObjArgs(in->py, method(M_free), NULL);
    if (r) py.Py_DecRef(r);
    else py.PyErr_Clear();
    py.Py_DecRef(in->py);
    while (mine) {
        State *next = mine->next;
        if (mine->obj) py.Py_DecRef(mine->obj);
        if (mine->bytes) py.Py_DecRef(mine->bytes);
        mine->magic = 0;
        free(mine);
        mine = next;
    }
    py.PyGILState_Release(g);
    in->magic = 0;
    pthread_mutex_unlock(&in->lock);
    pthread_mutex_destroy(&in->lock);
    free(in->strings);
    free(in->string_ptrs);
    free(in->name);
    free(in);
}

EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                                      const fmi2String categories[])
{
    GET_INSTANCE(c, 0);
    if (nCategories > 0 && !categories) return reject(in, "fmi2SetDebugLogging: categories is NULL");
    pthread_mutex_lock(&in->lock);
    unsigned mask = in->log_mask;
    Text unknown = {0};
    if (nCategories == 0) {
        for (int i = 0; i < N_CATEGORIES; i++)
            if (!category_is_status[i]) mask = loggingOn ? mask | 1u << i : mask & ~(1u << i);
    } else {
        for (size_t k = 0; k < nCategories && k < 1024; k++) {
            int i = category_index(categories[k]);
            if (i < 0) text_add(&unknown, "%s'%s'", unknown.n ? ", " : "", categories[k] ? categories[k] : "(NULL)");
            else mask = loggingOn ? mask | 1u << i : mask & ~(1u << i);
        }
    }
    in->log_mask = mask;
    Call call;
    call_begin(&call, in);
    PyObject *m = py.PyLong_FromLong((long)mask);
    PyObject *r = m ? py.PyObject_CallMethodObjArgs(in->py, method(M_set_log_mask), m, NULL) : NULL;
    if (m) py.Py_DecRef(m);
    call_result(&call, r, M_set_log_mask);
    if (unknown.n) {
        Text all = {0};
        for (int i = 0; i < N_CATEGORIES; i++) text_add(&all, "%s%s", i ? ", " : "", category_names[i]);
        call_log(&call, fmi2Error, "logStatusError", "fmi2SetDebugLogging: unknown log categor%s %s (this FMU has: %s)",
                 strchr(unknown.s, ',') ? "ies" : "y", text_str(&unknown), text_str(&all));
        call.status = fmi2Error;
        text_free(&all);
    }
    text_free(&unknown);
    fmi2Status s = call_end(&call, r);
    pthread_mutex_unlock(&in->lock);
    return s;
}

/* a method with no arguments, or with float/int arguments */
static fmi2Status simple_call(Instance *in, int m, PyObject *a1, PyObject *a2, PyObject *a3, PyObject *a4, PyObject *a5)
{
    Call call;
    call_begin(&call, in);
    PyObject *r = py.PyObject_CallMethodObjArgs(in->py, method(m), a1, a2, a3, a4, a5, NULL);
    call_result(&call, r, m);
    return call_end(&call, r);
}

EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                                      fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    GET_INSTANCE(c, 0);
    pthread_mutex_lock(&in->lock);
    PyGILState_STATE g = py.PyGILState_Ensure();
    PyObject *a[5] = {py.PyLong_FromLong(toleranceDefined != 0), py.PyFloat_FromDouble(tolerance),
                      py.PyFloat_FromDouble(startTime), py.PyLong_FromLong(stopTimeDefined != 0),
                      py.PyFloat_FromDouble(stopTime)};
    py.PyGILState_Release(g);
    fmi2Status s = simple_call(in, M_setup_experiment, a[0], a[1], a[2], a[3], a[4]);
    g = py.PyGILState_Ensure();
    for (int i = 0; i < 5; i++)
        if (a[i]) py.Py_DecRef(a[i]);
    py.PyGILState_Release(g);
    pthread_mutex_unlock(&in->lock);
    return s;
}

EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    GET_INSTANCE(c, 0);
    return simple_call(in, M_enter_initialization_mode, NULL, NULL, NULL, NULL, NULL);
}
EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    GET_INSTANCE(c, 0);
    return simple_call(in, M_exit_initialization_mode, NULL, NULL, NULL, NULL, NULL);
}
EXPORT fmi2Status fmi2Terminate(fmi2Component c)
{
    GET_INSTANCE(c, 0);
    return simple_call(in, M_terminate, NULL, NULL, NULL, NULL, NULL);
}
EXPORT fmi2Status fmi2Reset(fmi2Component c)
{
    GET_INSTANCE(c, 0);
    return simple_call(in, M_reset, NULL, NULL, NULL, NULL, NULL);
}

EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                             fmi2Boolean noSetFMUStatePriorToCurrentCommunicationPoint)
{
    GET_INSTANCE(c, 0);
    pthread_mutex_lock(&in->lock);
    PyGILState_STATE g = py.PyGILState_Ensure();
    PyObject *a[3] = {py.PyFloat_FromDouble(currentCommunicationPoint), py.PyFloat_FromDouble(communicationStepSize),
                      py.PyLong_FromLong(noSetFMUStatePriorToCurrentCommunicationPoint != 0)};
    py.PyGILState_Release(g);
    fmi2Status s = simple_call(in, M_do_step, a[0], a[1], a[2], NULL, NULL);
    g = py.PyGILState_Ensure();
    for (int i = 0; i < 3; i++)
        if (a[i]) py.Py_DecRef(a[i]);
    py.PyGILState_Release(g);
    pthread_mutex_unlock(&in->lock);
    return s;
}

/* ---- getters and setters ---------------------------------------------------------------------- */
static fmi2Status get_values(fmi2Component c, int m, const fmi2ValueReference vr[], size_t nvr, void *value,
                             size_t elem, const char *fn)
{
    GET_INSTANCE(c, 0);
    if (nvr == 0) return fmi2OK;
    if (!vr || !value) return reject(in, "%s: %s is NULL", fn, !vr ? "vr" : "value");
    if (nvr > MAX_VALUES) return reject(in, "%s: nvr = %zu is implausible", fn, nvr);
    Call call;
    call_begin(&call, in);
    PyObject *b = py.PyBytes_FromStringAndSize((const char *)vr, (Py_ssize_t)(nvr * sizeof(fmi2ValueReference)));
    PyObject *r = b ? py.PyObject_CallMethodObjArgs(in->py, method(m), b, NULL) : NULL;
    if (b) py.Py_DecRef(b);
    PyObject *payload = call_result(&call, r, m);
    if (call.status <= fmi2Warning) {
        if (m == M_get_string) {
            /* a tuple of bytes: copy into the instance's string buffer */
            Py_ssize_t k = payload ? py.PyTuple_Size(payload) : -1;
            size_t total = 0;
            int bad = k != (Py_ssize_t)nvr;
            for (Py_ssize_t i = 0; !bad && i < k; i++) {
                char *s;
                Py_ssize_t n;
                if (py.PyBytes_AsStringAndSize(py.PyTuple_GetItem(payload, i), &s, &n) != 0) bad = 1;
                else total += (size_t)n + 1;
            }
            char *buf = bad ? NULL : (char *)malloc(total ? total : 1);
            const char **ptrs = bad ? NULL : (const char **)malloc(nvr * sizeof(char *));
            if (bad || !buf || !ptrs) {
                if (py.PyErr_Occurred()) py.PyErr_Clear();
                free(buf);
                free(ptrs);
                call_log(&call, fmi2Error, "logStatusError", "%s: the slave returned no strings", fn);
                call.status = fmi2Error;
            } else {
                size_t off = 0;
                for (Py_ssize_t i = 0; i < k; i++) {
                    char *s;
                    Py_ssize_t n;
                    py.PyBytes_AsStringAndSize(py.PyTuple_GetItem(payload, i), &s, &n);
                    memcpy(buf + off, s, (size_t)n);
                    buf[off + (size_t)n] = 0;
                    ptrs[i] = buf + off;
                    off += (size_t)n + 1;
                }
                free(in->strings);
                free(in->string_ptrs);
                in->strings = buf;
                in->string_ptrs = ptrs;
                memcpy(value, ptrs, nvr * sizeof(char *));
            }
        } else {
            char *data;
            Py_ssize_t n;
            if (!payload || py.PyBytes_AsStringAndSize(payload, &data, &n) != 0 || (size_t)n != nvr * elem) {
                if (py.PyErr_Occurred()) py.PyErr_Clear();
                call_log(&call, fmi2Error, "logStatusError", "%s: the slave returned no values", fn);
                call.status = fmi2Error;
            } else {
                memcpy(value, data, (size_t)n);
            }
        }
    }
    return call_end(&call, r);
}

EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{ return get_values(c, M_get_real, vr, nvr, value, sizeof(fmi2Real), "fmi2GetReal"); }
EXPORT fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{ return get_values(c, M_get_integer, vr, nvr, value, sizeof(fmi2Integer), "fmi2GetInteger"); }
EXPORT fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{ return get_values(c, M_get_boolean, vr, nvr, value, sizeof(fmi2Boolean), "fmi2GetBoolean"); }
EXPORT fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{ return get_values(c, M_get_string, vr, nvr, (void *)value, sizeof(char *), "fmi2GetString"); }

static fmi2Status set_values(fmi2Component c, int m, const fmi2ValueReference vr[], size_t nvr, const void *value,
                             size_t elem, const char *fn)
{
    GET_INSTANCE(c, 0);
    if (nvr == 0) return fmi2OK;
    if (!vr || !value) return reject(in, "%s: %s is NULL", fn, !vr ? "vr" : "value");
    if (nvr > MAX_VALUES) return reject(in, "%s: nvr = %zu is implausible", fn, nvr);
    if (m == M_set_string)
        for (size_t i = 0; i < nvr; i++)
            if (!((const char *const *)value)[i]) return reject(in, "%s: value[%zu] is NULL", fn, i);
    Call call;
    call_begin(&call, in);
    PyObject *b = py.PyBytes_FromStringAndSize((const char *)vr, (Py_ssize_t)(nvr * sizeof(fmi2ValueReference)));
    PyObject *v = NULL;
    if (m == M_set_string) {
        v = py.PyTuple_New((Py_ssize_t)nvr);
        for (size_t i = 0; v && i < nvr; i++) {
            const char *s = ((const char *const *)value)[i];
            py.PyTuple_SetItem(v, (Py_ssize_t)i, py.PyBytes_FromStringAndSize(s, (Py_ssize_t)strlen(s)));
        }
    } else {
        v = py.PyBytes_FromStringAndSize((const char *)value, (Py_ssize_t)(nvr * elem));
    }
    PyObject *r = b && v ? py.PyObject_CallMethodObjArgs(in->py, method(m), b, v, NULL) : NULL;
    if (b) py.Py_DecRef(b);
    if (v) py.Py_DecRef(v);
    call_result(&call, r, m);
    return call_end(&call, r);
}

EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{ return set_values(c, M_set_real, vr, nvr, value, sizeof(fmi2Real), "fmi2SetReal"); }
EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{ return set_values(c, M_set_integer, vr, nvr, value, sizeof(fmi2Integer), "fmi2SetInteger"); }
EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{ return set_values(c, M_set_boolean, vr, nvr, value, sizeof(fmi2Boolean), "fmi2SetBoolean"); }
EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{ return set_values(c, M_set_string, vr, nvr, (const void *)value, sizeof(char *), "fmi2SetString"); }

/* canInterpolateInputs="true": first derivatives of the inputs over the next step */
EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                              const fmi2Integer order[], const fmi2Real value[])
{
    GET_INSTANCE(c, 0);
    if (nvr == 0) return fmi2OK;
    if (!vr || !order || !value)
        return reject(in, "fmi2SetRealInputDerivatives: %s is NULL", !vr ? "vr" : !order ? "order" : "value");
    if (nvr > MAX_VALUES) return reject(in, "fmi2SetRealInputDerivatives: nvr = %zu is implausible", nvr);
    Call call;
    call_begin(&call, in);
    PyObject *b = py.PyBytes_FromStringAndSize((const char *)vr, (Py_ssize_t)(nvr * sizeof(fmi2ValueReference)));
    PyObject *o = py.PyBytes_FromStringAndSize((const char *)order, (Py_ssize_t)(nvr * sizeof(fmi2Integer)));
    PyObject *v = py.PyBytes_FromStringAndSize((const char *)value, (Py_ssize_t)(nvr * sizeof(fmi2Real)));
    PyObject *r = b && o && v ? py.PyObject_CallMethodObjArgs(in->py, method(M_set_input_derivatives), b, o, v, NULL)
                              : NULL;
    if (b) py.Py_DecRef(b);
    if (o) py.Py_DecRef(o);
    if (v) py.Py_DecRef(v);
    call_result(&call, r, M_set_input_derivatives);
    return call_end(&call, r);
}

/* ---- FMU state ----------------------------------------------------------------------------------- */
/* *state: NULL -> a new state; a live state of this FMU -> updated in place (FMI 2.0) */
static fmi2Status store_state(Call *call, fmi2FMUstate *state, PyObject *obj)
{
    State *st = *state ? find_state(*state) : NULL;
    if (st) {
        if (st->obj) py.Py_DecRef(st->obj);
        if (st->bytes) py.Py_DecRef(st->bytes);
        st->bytes = NULL;
    } else {
        st = (State *)calloc(1, sizeof(State));
        if (!st) {
            call_log(call, fmi2Error, "logStatusError", "out of memory for an FMU state");
            return fmi2Error;
        }
        st->magic = STATE_MAGIC;
        st->owner = call->in;
        pthread_mutex_lock(&copy_lock);
        st->next = states;
        states = st;
        pthread_mutex_unlock(&copy_lock);
    }
    py.Py_IncRef(obj);
    st->obj = obj;
    *state = (fmi2FMUstate)st;
    return fmi2OK;
}

EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    GET_INSTANCE(c, 0);
    if (!state) return reject(in, "fmi2GetFMUstate: FMUstate is NULL");
    if (*state && !find_state(*state))
        return reject(in, "fmi2GetFMUstate: *FMUstate is neither NULL nor a state of this FMU");
    Call call;
    call_begin(&call, in);
    PyObject *r = py.PyObject_CallMethodObjArgs(in->py, method(M_get_state), NULL);
    PyObject *obj = call_result(&call, r, M_get_state);
    if (call.status <= fmi2Warning) call.status = obj ? store_state(&call, state, obj) : fmi2Error;
    return call_end(&call, r);
}

EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    GET_INSTANCE(c, 0);
    State *st = state ? find_state(state) : NULL;
    if (!st) return reject(in, "fmi2SetFMUstate: %s", state ? "not a state of this FMU (freed?)" : "FMUstate is NULL");
    Call call;
    call_begin(&call, in);
    PyObject *r = py.PyObject_CallMethodObjArgs(in->py, method(M_set_state), st->obj, NULL);
    call_result(&call, r, M_set_state);
    return call_end(&call, r);
}

EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    GET_INSTANCE(c, 0);
    if (!state) return reject(in, "fmi2FreeFMUstate: FMUstate is NULL");
    if (!*state) return fmi2OK; /* FMI 2.0: ignored */
    State *st = find_state(*state);
    if (!st) return reject(in, "fmi2FreeFMUstate: not a state of this FMU (already freed?)");
    unlink_state(st);
    pthread_mutex_lock(&in->lock);
    PyGILState_STATE g = py.PyGILState_Ensure();
    if (st->obj) py.Py_DecRef(st->obj);
    if (st->bytes) py.Py_DecRef(st->bytes);
    py.PyGILState_Release(g);
    pthread_mutex_unlock(&in->lock);
    free(st);
    *state = NULL;
    return fmi2OK;
}

/* the serialization of a state, made once (GIL held) */
static int state_bytes(Call *call, State *st, char **data, Py_ssize_t *n)
{
    if (!st->bytes) {
        PyObject *r = py.PyObject_CallMethodObjArgs(call->in->py, method(M_serialize), st->obj, NULL);
        PyObject *payload = call_result(call, r, M_serialize);
        if (call->status <= fmi2Warning && payload) {
            py.Py_IncRef(payload);
            st->bytes = payload;
        }
        if (r) py.Py_DecRef(r);
    }
    if (!st->bytes || py.PyBytes_AsStringAndSize(st->bytes, data, n) != 0) {
        if (py.PyErr_Occurred()) py.PyErr_Clear();
        if (call->status <= fmi2Warning) call_log(call, fmi2Error, "logStatusError", "the state cannot be serialized");
        call->status = fmi2Error;
        return 0;
    }
    return 1;
}

EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    GET_INSTANCE(c, 0);
    State *st = state ? find_state(state) : NULL;
    if (!st || !size) return reject(in, "fmi2SerializedFMUstateSize: %s", !size ? "size is NULL" : "not a state of this FMU");
    Call call;
    call_begin(&call, in);
    char *data;
    Py_ssize_t n;
    if (state_bytes(&call, st, &data, &n)) *size = (size_t)n;
    return call_end(&call, NULL);
}

EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte serializedState[], size_t size)
{
    GET_INSTANCE(c, 0);
    State *st = state ? find_state(state) : NULL;
    if (!st || !serializedState)
        return reject(in, "fmi2SerializeFMUstate: %s", !serializedState ? "serializedState is NULL" : "not a state of this FMU");
    Call call;
    call_begin(&call, in);
    char *data;
    Py_ssize_t n;
    if (state_bytes(&call, st, &data, &n)) {
        if ((size_t)n > size) {
            call_log(&call, fmi2Error, "logStatusError",
                     "fmi2SerializeFMUstate: size %zu is smaller than fmi2SerializedFMUstateSize (%zu)", size, (size_t)n);
            call.status = fmi2Error;
        } else {
            memcpy(serializedState, data, (size_t)n);
        }
    }
    return call_end(&call, NULL);
}

EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                          fmi2FMUstate *state)
{
    GET_INSTANCE(c, 0);
    if (!state || (!serializedState && size))
        return reject(in, "fmi2DeSerializeFMUstate: %s is NULL", !state ? "FMUstate" : "serializedState");
    if (*state && !find_state(*state))
        return reject(in, "fmi2DeSerializeFMUstate: *FMUstate is neither NULL nor a state of this FMU");
    if (size > ((size_t)256 << 20)) return reject(in, "fmi2DeSerializeFMUstate: %zu bytes is more than any state of this FMU", size);
    Call call;
    call_begin(&call, in);
    PyObject *b = py.PyBytes_FromStringAndSize(serializedState ? serializedState : "", (Py_ssize_t)size);
    PyObject *r = b ? py.PyObject_CallMethodObjArgs(in->py, method(M_deserialize), b, NULL) : NULL;
    if (b) py.Py_DecRef(b);
    PyObject *obj = call_result(&call, r, M_deserialize);
    if (call.status <= fmi2Warning) call.status = obj ? store_state(&call, state, obj) : fmi2Error;
    return call_end(&call, r);
}

/* ---- not supported ----------------------------------------------------------------------------- */
EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vu[], size_t nu,
                                               const fmi2ValueReference vk[], size_t nk, const fmi2Real dvk[],
                                               fmi2Real dvu[])
{
    (void)vu, (void)nu, (void)vk, (void)nk, (void)dvk, (void)dvu;
    GET_INSTANCE(c, 0);
    return reject(in, "fmi2GetDirectionalDerivative is not supported (providesDirectionalDerivative=\"false\")");
}
EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                               const fmi2Integer order[], fmi2Real value[])
{
    (void)vr, (void)nvr, (void)order, (void)value;
    GET_INSTANCE(c, 0);
    return reject(in, "fmi2GetRealOutputDerivatives is not supported (maxOutputDerivativeOrder=\"0\")");
}
EXPORT fmi2Status fmi2CancelStep(fmi2Component c)
{
    GET_INSTANCE(c, 0);
    return reject(in, "fmi2CancelStep: there is no asynchronous step to cancel");
}

/* ---- status ------------------------------------------------------------------------------------- */
static fmi2Status status_call(fmi2Component c, int m, fmi2StatusKind s, void *value, int is_real, const char *fn)
{
    GET_INSTANCE(c, 0);
    if (!value) return reject(in, "%s: value is NULL", fn);
    if ((int)s < 0 || (int)s > 3) return reject(in, "%s: %d is not an fmi2StatusKind", fn, (int)s);
    Call call;
    call_begin(&call, in);
    PyObject *k = py.PyLong_FromLong((long)s);
    PyObject *r = k ? py.PyObject_CallMethodObjArgs(in->py, method(m), k, NULL) : NULL;
    if (k) py.Py_DecRef(k);
    PyObject *payload = call_result(&call, r, m);
    if (call.status <= fmi2Discard && payload) {
        if (is_real) *(fmi2Real *)value = py.PyFloat_AsDouble(payload);
        else *(int *)value = (int)py.PyLong_AsLong(payload);
        if (py.PyErr_Occurred()) {
            py.PyErr_Clear();
            call.status = fmi2Error;
        }
    }
    return call_end(&call, r);
}

EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{ return status_call(c, M_get_status, s, value, 0, "fmi2GetStatus"); }
EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{ return status_call(c, M_get_real_status, s, value, 1, "fmi2GetRealStatus"); }
EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s, (void)value;
    GET_INSTANCE(c, 0);
    return fmi2Discard; /* FMI 2.0 defines no Integer status */
}
EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{ return status_call(c, M_get_boolean_status, s, value, 0, "fmi2GetBooleanStatus"); }
EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    GET_INSTANCE(c, 0);
    if (!value) return reject(in, "fmi2GetStringStatus: value is NULL");
    (void)s;
    *value = ""; /* fmi2PendingStatus: never pending */
    return fmi2Discard;
}
