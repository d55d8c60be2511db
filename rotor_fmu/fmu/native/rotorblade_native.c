/* rotorblade_native.c -- RotorBladeNative: the FMI 2.0 co-simulation entry points over the compiled
 * kernel (rotor_fmu/_kernel/rotor_kernel.c), no Python at run time.
 *
 * The model is baked at build time into resources/model.bin (rotor_fmu/fmu/native/bake.py documents
 * the layout): the kernel's rk_spec, the generalized-alpha configuration, the initial state, the body
 * energies at t = 0 and the energy guard's floor and limit.  The variable table (names, value
 * references, constants' values, which kernel output each FMU output is) and the GUID are compiled in
 * from rotorblade_native_config.h, which build_fmu.py --native writes.
 *
 * The integrator's settings rtol, atol, max_step and rho_inf are parameters (variability fixed):
 * settable after fmi2Instantiate and in initialization mode, within the ranges of RotorParameters
 * (compiled in).  apply_settings recomputes from them what the Python integrator and Simulator
 * derive (generalized-alpha coefficients, atol_q, max_step, the energy floor) with the same
 * operations; model.bin holds the baked settings and the data for that, and fmi2Instantiate checks
 * that the recomputation from the baked settings gives the baked configuration bit for bit.
 *
 * fmi2DoStep does what rotor_fmu.simulation.Simulator.do_step does with the compiled backend:
 * inputs held over the step, the work of an input jump on a pitch-stiffened blade, the prescribed hub
 * acceleration of the speed drive, a restart of the integrator's memory when the inputs or that
 * acceleration change, one rk_ga_advance over the step, then the energy guard (rk_energy_residuals,
 * the same limit).  A step the model cannot take is fmi2Discard with the state and the integrator's
 * memory exactly as before; a call the FMU rejects is fmi2Error and changes nothing.
 *
 * Only the fmi2* functions are exported (built with -fvisibility=hidden); no FMI headers needed.
 */
#include <math.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "rotor_kernel.h"

#if defined(__GLIBC__) && defined(__x86_64__)
/* as in rotor_kernel.c: glibc 2.29 gave pow a new symbol version; bind the old one so that the
 * library still needs no glibc symbol newer than 2.14 (the old pow is a wrapper around the same
 * implementation: the same results for the finite arguments of apply_settings) */
__asm__(".symver pow,pow@GLIBC_2.2.5");
#endif

/* ---- FMI 2.0 types ------------------------------------------------------------------ */
#include "../fmi2_types.h"

#define FMI2_EXPORT __attribute__((visibility("default")))

/* ---- the variable table (compiled in by build_fmu.py --native) -------------------------- */
enum { VAR_REAL, VAR_INTEGER, VAR_BOOLEAN, VAR_STRING };
enum { KIND_INPUT, KIND_OUTPUT, KIND_CONSTANT, KIND_PARAMETER };
/* the settable parameters, in the order of model.bin's "settings" section (bake.TUNABLE) */
enum { SET_RTOL, SET_ATOL, SET_MAX_STEP, SET_RHO_INF };
#define N_SETTINGS 4
typedef struct {
    int type, kind;
    double real;          /* Real: start / constant value (a parameter's: the baked value) */
    int integer;          /* Integer, Boolean constant */
    const char *string;   /* String constant */
    const char *name;
    /* KIND_PARAMETER: index in the settings (SET_*), the allowed range of RotorParameters (low,
     * high, open ends) and its text as RotorParameters names it; -1, 0, 0, 0, 0, NULL otherwise */
    int setting;
    double low, high;
    int low_open, high_open;
    const char *allowed;
} rbn_var;

#ifndef ROTOR_NATIVE_CONFIG
#error "build with -DROTOR_NATIVE_CONFIG=\"rotorblade_native_config.h\" (build_fmu.py --native writes it)"
#endif
#include ROTOR_NATIVE_CONFIG
/* it defines RBN_GUID, RBN_N_BLADES, RBN_N_VARS, RBN_N_INPUTS (value references 0..N_INPUTS-1, the
 * order of the kernel's inputs without beta'' and gravity), RBN_VARS[], RBN_N_OUTPUTS,
 * RBN_OUTPUT_VR0 (outputs are value references OUTPUT_VR0..OUTPUT_VR0+N_OUTPUTS-1),
 * RBN_OUTPUT_SOURCE[] (index of each output in the pool: rk_outputs' result, then work_in,
 * work_damped, constraint_violation, constraint_violation_rate), RBN_LOG_CATEGORIES(X),
 * RBN_N_SETTINGS and RBN_SETTING_VR[] (the value reference of each setting, SET_* order) */
#if RBN_N_SETTINGS != N_SETTINGS
#error "the FMU's settable parameters must be rtol, atol, max_step, rho_inf"
#endif

#define N_IN 10
#if RBN_N_INPUTS != N_IN
#error "the FMU's inputs must be the ten kernel inputs"
#endif

#define X_NAME(name, on) name,
#define X_ON(name, on) on,
static const char *const LOG_CATEGORY_NAMES[] = {RBN_LOG_CATEGORIES(X_NAME)};
static const int LOG_CATEGORY_DEFAULT[] = {RBN_LOG_CATEGORIES(X_ON)};
#define N_CATEGORIES ((int)(sizeof LOG_CATEGORY_NAMES / sizeof LOG_CATEGORY_NAMES[0]))
enum { CAT_WARNING, CAT_DISCARD, CAT_ERROR, CAT_FATAL, CAT_INITIALIZATION, CAT_STEP };  /* the order of RBN_LOG_CATEGORIES */

/* ---- model.bin (see bake.py) ----------------------------------------------------------- */
#define MODEL_MAGIC "RBNMODEL"
#define MODEL_FORMAT_VERSION 3u
#define MODEL_MAX_BYTES (256u << 20)
#define MAX_COUNT 100000000ull  /* no section of a model has more elements: bounds the products below */
enum { T_F64, T_I32, T_U8 };

/* a communication step needing more internal steps than this is discarded (as the Python FMU) */
#define MAX_INTERNAL_STEPS 1000000.0
#define INSTANCE_MAGIC 0x52424e49u /* "RBNI" */
#define STATE_MAGIC 0x52424e53u    /* "RBNS" */
#define SERIAL_MAGIC "RBNSTATE"
#define SERIAL_VERSION 3u

enum { MODE_INSTANTIATED, MODE_INITIALIZATION, MODE_STEP_COMPLETE, MODE_TERMINATED };
static const char *const MODE_NAMES[] = {"instantiated", "initialization", "step complete", "terminated"};

/* The simulation state, one block of bytes so that the undo of a failed step and an FMU state are
 * one memcpy.  Doubles first (offsets in doubles), then int64 counters[4], then int32 piv[nq]. */
enum { S_T, S_HAVE_MEMORY, S_BETA_ACC, S_KEY, S_APPLIED = S_KEY + N_IN + 1, S_INPUTS = S_APPLIED + N_IN,
       S_Y = S_INPUTS + N_IN };

typedef struct {
    uint32_t magic;
    char *name;
    fmi2CallbackFunctions cb;
    int log_on[N_CATEGORIES];

    /* the baked model */
    rk_model *model;
    rk_ga_config cfg;
    double *atol_q, *typical_q;
    uint8_t *cyclic;
    int nb, nq, npow, ny, drive, pitch_stiffness;
    double *y0, *energy0;
    double energy_floor, guard_fraction, max_step, gravity, beta_acc0, start_inputs[N_IN];
    /* the settable parameters (SET_* order): the baked values and the current ones, and what the
     * configuration is recomputed from (apply_settings) */
    double baked[N_SETTINGS], settings[N_SETTINGS];
    double *coord_size;   /* (nq) */
    double length_scale, mass_sum, blade_length, rate_scale;

    /* the simulation state (cur) and the copy a failed step restores (saved) */
    size_t n_doubles, state_bytes;
    unsigned char *cur, *saved;
    /* saved's Jacobian (f_q, f_v) equals cur's: a step copies only what comes before it (fmi2DoStep) */
    int jac_saved;
    rk_ga_memory mem;     /* pointers into cur */
    double *pool;         /* outputs: rk_outputs' result + 4 */
    int n_kernel_out, pool_valid;
    double *energies_old, *energies_new, *residuals;

    /* the FMU's own state */
    int mode, stop_defined, discarded;
    double time, start_time, stop_time;
    double inputs[N_IN];  /* the input variables' values (act from the next fmi2DoStep on) */
    char msg[512];
    /* the FMU states this instance handed out and not yet freed (freed with the instance) */
    struct FmuState **states;
    size_t n_states, cap_states;
} Instance;

typedef struct FmuState {
    uint32_t magic;
    size_t state_bytes;
    int mode, stop_defined;
    double time, start_time, stop_time, inputs[N_IN], settings[N_SETTINGS];
    unsigned char *sim;
} FmuState;

static void free_state(FmuState *st);

/* ---- logging ------------------------------------------------------------------------- */
static void log_msg(const Instance *inst, fmi2Status status, int category, const char *fmt, ...)
    __attribute__((format(printf, 4, 5)));
static void log_msg(const Instance *inst, fmi2Status status, int category, const char *fmt, ...)
{
    if (!inst || !inst->cb.logger || !inst->log_on[category]) return;
    char text[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    /* the message is the format itself, '%' doubled: loggers of Python importers (fmpy) print the
     * format without applying the arguments, C loggers format it back to the text */
    char escaped[2 * sizeof text];
    size_t k = 0;
    for (const char *p = text; *p && k + 2 < sizeof escaped; p++) {
        if (*p == '%') escaped[k++] = '%';
        escaped[k++] = *p;
    }
    escaped[k] = 0;
    inst->cb.logger(inst->cb.componentEnvironment, inst->name, status, LOG_CATEGORY_NAMES[category], escaped);
}

static fmi2Status error(const Instance *inst, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static fmi2Status error(const Instance *inst, const char *fmt, ...)
{
    char text[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    log_msg(inst, fmi2Error, CAT_ERROR, "%s", text);
    return fmi2Error;
}

/* The live instances: a component pointer is looked up here before it is dereferenced, so a
 * NULL, garbage or freed pointer is fmi2Error, never a crash.  A spin lock (GCC builtins, no
 * libpthread) guards the list: instances may be created and freed from several threads. */
static volatile int registry_lock = 0;
static Instance **live = NULL;
static size_t n_live = 0, cap_live = 0;

static void lock(void)
{
    while (__sync_lock_test_and_set(&registry_lock, 1))
        ;
}
static void unlock(void) { __sync_lock_release(&registry_lock); }

static int register_instance(Instance *inst)
{
    int ok = 1;
    lock();
    if (n_live == cap_live) {
        size_t cap = cap_live ? 2 * cap_live : 16;
        Instance **grown = (Instance **)realloc(live, cap * sizeof *grown);
        if (grown) {
            live = grown;
            cap_live = cap;
        } else {
            ok = 0;
        }
    }
    if (ok) live[n_live++] = inst;
    unlock();
    return ok;
}

/* 1 if inst was live (and is no longer) */
static int unregister_instance(const Instance *inst)
{
    int found = 0;
    lock();
    for (size_t k = 0; k < n_live; k++)
        if (live[k] == inst) {
            live[k] = live[--n_live];
            found = 1;
            break;
        }
    if (n_live == 0) {
        free(live);
        live = NULL;
        cap_live = 0;
    }
    unlock();
    return found;
}

static Instance *as_instance(fmi2Component c)
{
    Instance *found = NULL;
    if (!c) return NULL;
    lock();
    for (size_t k = 0; k < n_live; k++)
        if (live[k] == (Instance *)c) {
            found = live[k];
            break;
        }
    unlock();
    return found;
}

/* ---- the state block ---------------------------------------------------------------- */
static double *sd(const Instance *inst, unsigned char *block) { (void)inst; return (double *)(void *)block; }
/* offsets (doubles) of the generalized-alpha memory after y */
static size_t off_a(const Instance *i) { return S_Y + (size_t)i->ny; }
static size_t off_ab(const Instance *i) { return off_a(i) + (size_t)i->nq; }
static size_t off_pow(const Instance *i) { return off_ab(i) + (size_t)i->nq; }
static size_t off_aprev(const Instance *i) { return off_pow(i) + (size_t)i->npow; }
static size_t off_scal(const Instance *i) { return off_aprev(i) + (size_t)i->nq; }
static size_t off_fq(const Instance *i) { return off_scal(i) + 9; }   /* scal: rotor_kernel.h */
static size_t off_fv(const Instance *i) { return off_fq(i) + (size_t)i->nq * (size_t)i->nq; }
static size_t off_lu(const Instance *i) { return off_fv(i) + (size_t)i->nq * (size_t)i->nq; }
static size_t doubles_of(const Instance *i) { return off_lu(i) + (size_t)i->nq * (size_t)i->nq; }

static void point_memory(Instance *inst)
{
    double *d = sd(inst, inst->cur);
    rk_ga_memory *m = &inst->mem;
    m->a = d + off_a(inst);
    m->ab = d + off_ab(inst);
    m->powers = d + off_pow(inst);
    m->a_prev = d + off_aprev(inst);
    m->scal = d + off_scal(inst);
    m->f_q = d + off_fq(inst);
    m->f_v = d + off_fv(inst);
    m->lu = d + off_lu(inst);
    m->counters = (int64_t *)(void *)(inst->cur + 8 * inst->n_doubles);
    m->piv = (int32_t *)(void *)(inst->cur + 8 * inst->n_doubles + 4 * sizeof(int64_t));
}

/* u[RK_NU] of the kernel from the ten FMU inputs, the prescribed hub acceleration and gravity
 * (CompiledRotorModel.kernel_inputs) */
static void kernel_inputs(const Instance *inst, const double *in, double beta_acc, double *u)
{
    for (int k = 0; k < 6; k++) u[k] = in[k];
    u[6] = beta_acc;
    u[7] = inst->gravity;
    for (int k = 6; k < N_IN; k++) u[k + 2] = in[k];
}

/* The configuration of the settings in inst->settings, as Python derives it from RotorParameters
 * (bake.settings_config is this in Python): integrators.generalized_alpha_coefficients(rho_inf) and
 * GeneralizedAlpha's error constant, Integrator's atol_q = atol * length / size, max_step (the
 * integrator's and the step-count check's), Simulator's energy floor.  Python's x ** 2 is libm's
 * pow(x, 2.0), not always x * x: pow is called at run time (a volatile exponent keeps the compiler
 * from folding it into x * x). */
static void apply_settings(Instance *inst)
{
    static volatile double two = 2.0;
    const double *s = inst->settings;
    double r = s[SET_RHO_INF], atol = s[SET_ATOL];
    rk_ga_config *c = &inst->cfg;
    double am = (2.0 * r - 1.0) / (r + 1.0), af = r / (r + 1.0);
    double gamma = 0.5 + af - am;
    double beta = 0.25 * pow(gamma + 0.5, two);
    c->am = am;
    c->af = af;
    c->gamma = gamma;
    c->beta = beta;
    c->error_constant = beta + 0.5 * (am - af) - 1.0 / 6.0;
    c->rtol = s[SET_RTOL];
    c->max_step = s[SET_MAX_STEP];
    inst->max_step = s[SET_MAX_STEP];
    double scaled = atol * inst->length_scale;
    for (int k = 0; k < inst->nq; k++) inst->atol_q[k] = scaled / inst->coord_size[k];
    double x = atol * inst->blade_length * inst->rate_scale;
    inst->energy_floor = inst->mass_sum * pow(x, two) + 1e-300;
}

/* 1 if value is in the allowed range of parameter v (RotorParameters.validate) */
static int in_range(const rbn_var *v, double value)
{
    if (!isfinite(value)) return 0;
    if (value < v->low || (v->low_open && value == v->low)) return 0;
    if (value > v->high || (v->high_open && value == v->high)) return 0;
    return 1;
}

/* the Simulator just built: t = 0, y0, the start inputs acting, no integrator memory yet */
static void initial_state(Instance *inst)
{
    memset(inst->cur, 0, inst->state_bytes);
    inst->jac_saved = 0;
    double *d = sd(inst, inst->cur);
    d[S_T] = 0.0;
    d[S_HAVE_MEMORY] = 0.0;
    d[S_BETA_ACC] = inst->beta_acc0;
    memcpy(d + S_KEY, inst->start_inputs, sizeof inst->start_inputs);
    d[S_KEY + N_IN] = inst->beta_acc0;
    memcpy(d + S_APPLIED, inst->start_inputs, sizeof inst->start_inputs);
    memcpy(d + S_INPUTS, inst->start_inputs, sizeof inst->start_inputs);
    memcpy(d + S_Y, inst->y0, sizeof(double) * (size_t)inst->ny);
    inst->pool_valid = 0;
}

/* CompiledGeneralizedAlpha.reset: the accelerations at (t, y) with the inputs acting start the
 * memory again (the right-hand side jumped); 0, or 1 with inst->msg */
static int reset_memory(Instance *inst, const double *u)
{
    double *d = sd(inst, inst->cur);
    rk_ga_memory *m = &inst->mem;
    const double *y = d + S_Y;
    int nq = inst->nq;
    m->counters[0] += 1;
    int st = rk_solve(inst->model, d[S_T], u, y, y + nq, m->a, m->powers);
    if (st != RK_OK) {
        const char *why = rk_message(inst->model);
        snprintf(inst->msg, sizeof inst->msg, "the accelerations at the start of the interval failed: %s",
                 why && *why ? why : "kernel error");
        return 1;
    }
    for (int k = 0; k < nq; k++) {
        if (!isfinite(m->a[k])) {
            snprintf(inst->msg, sizeof inst->msg, "non-finite acceleration at the start of the interval");
            return 1;
        }
    }
    double h_next = d[S_HAVE_MEMORY] != 0.0 ? m->scal[1] : inst->cfg.max_step;
    memcpy(m->ab, m->a, sizeof(double) * (size_t)nq);
    memcpy(m->a_prev, m->a, sizeof(double) * (size_t)nq);
    m->scal[0] = 0.0;
    m->scal[1] = h_next;
    m->scal[7] = m->scal[8] = NAN;   /* the first-iterate rule's contraction and error: not known */
    d[S_HAVE_MEMORY] = 1.0;
    return 0;
}

/* the outputs pool at the current state (the values of the output variables come from it) */
static fmi2Status compute_outputs(Instance *inst)
{
    if (inst->pool_valid) return fmi2OK;
    double *d = sd(inst, inst->cur), u[RK_NU];
    /* before fmi2ExitInitializationMode the outputs are those of the initial state with the
     * inputs set so far (the Python FMU's provisional model); later those of the inputs acting */
    const double *in = inst->mode < MODE_STEP_COMPLETE ? inst->inputs : d + S_INPUTS;
    kernel_inputs(inst, in, d[S_BETA_ACC], u);
    const double *y = d + S_Y;
    int st = rk_outputs(inst->model, 0.0, u, y, y + inst->nq, inst->pool);
    if (st != RK_OK) {
        const char *why = rk_message(inst->model);
        return error(inst, "the outputs cannot be computed: %s", why && *why ? why : "kernel error");
    }
    double *extra = inst->pool + inst->n_kernel_out;
    extra[0] = y[2 * inst->nq];       /* work_in */
    extra[1] = y[2 * inst->nq + 1];   /* work_damped */
    extra[2] = 0.0;                   /* constraint_violation: minimal coordinates, no constraints */
    extra[3] = 0.0;
    inst->pool_valid = 1;
    return fmi2OK;
}

/* ---- model.bin ---------------------------------------------------------------------- */
typedef struct {
    const unsigned char *data;
    size_t size, off;
    char err[256];
} Reader;

static int take(Reader *r, void *dst, size_t n)
{
    if (r->size - r->off < n) {
        snprintf(r->err, sizeof r->err, "truncated at byte %zu (%zu more needed)", r->off, n);
        return 0;
    }
    memcpy(dst, r->data + r->off, n);
    r->off += n;
    return 1;
}

/* the next section must be `name` of `type` with `count` elements: copied into dst */
static int section(Reader *r, const char *name, int type, uint64_t count, void *dst)
{
    char got[17] = {0};
    uint32_t typ, pad;
    uint64_t n;
    if (!take(r, got, 16) || !take(r, &typ, 4) || !take(r, &pad, 4) || !take(r, &n, 8)) return 0;
    if (strncmp(got, name, 16) != 0) {
        snprintf(r->err, sizeof r->err, "section '%s' expected, found '%.16s'", name, got);
        return 0;
    }
    if ((int)typ != type || n != count) {
        snprintf(r->err, sizeof r->err, "section '%s' has type %u and %llu elements, this FMU needs type %d and %llu",
                 name, (unsigned)typ, (unsigned long long)n, type, (unsigned long long)count);
        return 0;
    }
    size_t elem = type == T_F64 ? 8 : type == T_I32 ? 4 : 1;
    if (!take(r, dst, (size_t)count * elem)) return 0;
    if (type == T_F64) {
        const double *x = (const double *)dst;
        for (uint64_t k = 0; k < count; k++)
            if (!isfinite(x[k])) {
                snprintf(r->err, sizeof r->err, "section '%s' element %llu is not finite", name, (unsigned long long)k);
                return 0;
            }
    }
    return 1;
}

static unsigned char *read_whole_file(const char *path, size_t *size, char *err, size_t errlen)
{
    FILE *f = fopen(path, "rb");
    if (!f) {
        snprintf(err, errlen, "cannot open %s", path);
        return NULL;
    }
    unsigned char *buf = NULL;
    long n = -1;
    if (fseek(f, 0, SEEK_END) == 0) n = ftell(f);
    if (n < 0 || (unsigned long)n > MODEL_MAX_BYTES || fseek(f, 0, SEEK_SET) != 0) {
        snprintf(err, errlen, "%s: not a readable file of at most %u bytes", path, MODEL_MAX_BYTES);
    } else if (!(buf = (unsigned char *)malloc((size_t)n + 1))) {
        snprintf(err, errlen, "out of memory reading %s", path);
    } else if (fread(buf, 1, (size_t)n, f) != (size_t)n) {
        snprintf(err, errlen, "cannot read %s", path);
        free(buf);
        buf = NULL;
    }
    fclose(f);
    if (buf) *size = (size_t)n;
    return buf;
}

static int hex_value(int c)
{
    return c >= '0' && c <= '9' ? c - '0' : c >= 'a' && c <= 'f' ? c - 'a' + 10 : c >= 'A' && c <= 'F' ? c - 'A' + 10 : -1;
}

/* a file: URI of the resources directory -> a path (percent-decoded if `decode`); 0 if not a
 * local file URI or a bad escape */
static int uri_to_path(const char *uri, int decode, char *path, size_t n)
{
    const char *p;
    if (strncmp(uri, "file:///", 8) == 0) p = uri + 7;
    else if (strncmp(uri, "file://localhost/", 17) == 0) p = uri + 16;
    else if (strncmp(uri, "file:/", 6) == 0) p = uri + 5;
    else return 0;
    size_t k = 0;
    for (; *p; p++) {
        int c = (unsigned char)*p;
        if (c == '%' && decode) {
            int hi = hex_value((unsigned char)p[1]), lo = hi < 0 ? -1 : hex_value((unsigned char)p[2]);
            if (hi < 0 || lo < 0 || (hi == 0 && lo == 0)) return 0;
            c = 16 * hi + lo;
            p += 2;
        }
        if (k + 1 >= n) return 0;
        path[k++] = (char)c;
    }
    while (k > 1 && path[k - 1] == '/') k--;   /* "resources/" and "resources" alike */
    path[k] = 0;
    return 1;
}

enum { SPEC_N_INT = 11, SPEC_N_REAL = 25, SPEC_N_ARRAYS = 20, GUARD_N = 5, TOLERANCE_N = 4 };
#define N_SECTIONS (3 + SPEC_N_ARRAYS + 12)

/* the configuration recomputed from the baked settings must be the baked one, bit for bit (else the
 * run-time settings would not be the Python integrator's); 0 or 1 with err */
static int check_settings(Instance *inst, char *err, size_t errlen)
{
    for (int k = 0; k < N_SETTINGS; k++) {
        const rbn_var *v = &RBN_VARS[RBN_SETTING_VR[k]];
        if (v->kind != KIND_PARAMETER || v->setting != k || v->type != VAR_REAL) {
            snprintf(err, errlen, "the variable table's settable parameters are not in model.bin's order");
            return 1;
        }
        if (v->real != inst->baked[k] || !in_range(v, inst->baked[k])) {
            snprintf(err, errlen, "model.bin setting %s = %.17g is not the start value %.17g of the variable table, "
                     "or outside %s", v->name, inst->baked[k], v->real, v->allowed);
            return 1;
        }
    }
    rk_ga_config baked = inst->cfg;
    double *atol_q = (double *)malloc(sizeof(double) * (size_t)inst->nq);
    if (!atol_q) {
        snprintf(err, errlen, "out of memory");
        return 1;
    }
    memcpy(atol_q, inst->atol_q, sizeof(double) * (size_t)inst->nq);
    double floor_ = inst->energy_floor, max_step = inst->max_step;
    memcpy(inst->settings, inst->baked, sizeof inst->settings);
    apply_settings(inst);
    const rk_ga_config *c = &inst->cfg;
    const char *what = c->am != baked.am ? "am" : c->af != baked.af ? "af" : c->gamma != baked.gamma ? "gamma"
                       : c->beta != baked.beta ? "beta" : c->error_constant != baked.error_constant ? "error_constant"
                       : c->rtol != baked.rtol ? "rtol" : c->max_step != baked.max_step ? "max_step"
                       : inst->max_step != max_step ? "guard max_step"
                       : inst->energy_floor != floor_ ? "energy floor" : NULL;
    for (int k = 0; !what && k < inst->nq; k++)
        if (inst->atol_q[k] != atol_q[k]) what = "atol_q";
    free(atol_q);
    if (what) {
        snprintf(err, errlen, "model.bin: the %s recomputed from the baked settings is not the baked one", what);
        return 1;
    }
    return 0;
}

/* load and check model.bin, build the kernel model; 0 or 1 with `err` */
static int load_model(Instance *inst, const char *resources, char *err, size_t errlen)
{
    char dir[4096], path[4200];
    size_t size = 0;
    unsigned char *data = NULL;
    /* percent-encoded (as the standard has it), else the characters as they are (some importers
     * pass raw paths) */
    for (int decode = 1; decode >= 0 && !data; decode--) {
        if (!uri_to_path(resources, decode, dir, sizeof dir)) {
            if (!err[0]) snprintf(err, errlen, "fmuResourceLocation '%s' is not a local file: URI", resources);
            continue;
        }
        snprintf(path, sizeof path, "%s/model.bin", dir);
        data = read_whole_file(path, &size, err, errlen);
    }
    if (!data) return 1;
    err[0] = 0;
    const uint16_t one = 1;
    Reader r = {data, size, 0, ""};
    int ok = 0;
    double *arrays[SPEC_N_ARRAYS] = {0};
    char magic[8], build_id[41] = {0};
    uint32_t version, kernel_version, n_sections;
    int32_t sizes[6], spec_int[SPEC_N_INT];
    double spec_real[SPEC_N_REAL], ga_real[11], guard[GUARD_N], tolerance[TOLERANCE_N];
    int32_t ga_int[3];
    if (*(const uint8_t *)&one != 1) {
        snprintf(err, errlen, "model.bin is little-endian; this machine is not");
        goto done;
    }
    if (!take(&r, magic, 8) || !take(&r, &version, 4) || !take(&r, &kernel_version, 4) || !take(&r, build_id, 40) ||
        !take(&r, &n_sections, 4))
        goto bad;
    if (memcmp(magic, MODEL_MAGIC, 8) != 0) {
        snprintf(err, errlen, "%s is not a RotorBladeNative model file (magic)", path);
        goto done;
    }
    if (version != MODEL_FORMAT_VERSION || (int)kernel_version != rk_version()) {
        snprintf(err, errlen, "%s has format version %u for kernel version %u; this FMU reads format %u, kernel %d",
                 path, version, kernel_version, MODEL_FORMAT_VERSION, rk_version());
        goto done;
    }
    if (strncmp(build_id, RBN_GUID, 40) != 0) {
        snprintf(err, errlen, "%s belongs to the build %.40s, this library to %s", path, build_id, RBN_GUID);
        goto done;
    }
    if (!section(&r, "sizes", T_I32, 6, sizes)) goto bad;
    int nb = sizes[0], g = sizes[1], n = sizes[2], nq = sizes[3], npow = sizes[4], ny = sizes[5];
    if (nb != RBN_N_BLADES || g < 1 || g > 100000 || n < 0 || n > 2000 || nq < 1 || nq > 20000 || npow < 1 ||
        npow > 1000 || ny != 2 * nq + npow) {
        snprintf(err, errlen, "model.bin sizes (blades %d, Gauss points %d, modes %d, coordinates %d, powers %d, "
                 "state %d) do not fit this FMU (%d blades)", nb, g, n, nq, npow, ny, RBN_N_BLADES);
        goto done;
    }
    if (!section(&r, "spec_int", T_I32, SPEC_N_INT, spec_int) || !section(&r, "spec_real", T_F64, SPEC_N_REAL, spec_real))
        goto bad;
    {
        /* the arrays in rk_spec order, with their sizes */
        static const char *const names[SPEC_N_ARRAYS] = {"x", "weight", "mass", "aero_w", "S", "R", "H", "K", "D",
                                                         "D_rest", "tip", "tip_slopes", "J", "wR", "RJR",
                                                         "azimuth_offset", "w_lift", "w_drag", "twist", "K_pitch"};
        uint64_t G = (uint64_t)g, N = (uint64_t)n;
        const uint64_t counts[SPEC_N_ARRAYS] = {G, G, G, G, G * 3 * N, G * 3 * N, G * N * N, N * N, N * N, N * N,
                                                3 * N, 2 * N, 3, 3 * N, N * N, (uint64_t)nb, G, G, G, 3 * N * N};
        for (int k = 0; k < SPEC_N_ARRAYS; k++) {
            if (counts[k] > MAX_COUNT) {
                snprintf(err, errlen, "model.bin section '%s' would have %llu elements", names[k],
                         (unsigned long long)counts[k]);
                goto done;
            }
            arrays[k] = (double *)malloc(sizeof(double) * (size_t)(counts[k] ? counts[k] : 1));
            if (!arrays[k]) {
                snprintf(err, errlen, "out of memory");
                goto done;
            }
            if (!section(&r, names[k], T_F64, counts[k], arrays[k])) goto bad;
        }
    }
    if (!section(&r, "ga_real", T_F64, 11, ga_real) || !section(&r, "ga_int", T_I32, 3, ga_int)) goto bad;
    inst->atol_q = (double *)malloc(sizeof(double) * (size_t)nq);
    inst->typical_q = (double *)malloc(sizeof(double) * (size_t)nq);
    inst->cyclic = (uint8_t *)malloc((size_t)nq);
    inst->y0 = (double *)malloc(sizeof(double) * (size_t)ny);
    inst->energy0 = (double *)malloc(sizeof(double) * (size_t)(1 + 4 * nb));
    inst->coord_size = (double *)malloc(sizeof(double) * (size_t)nq);
    if (!inst->atol_q || !inst->typical_q || !inst->cyclic || !inst->y0 || !inst->energy0 || !inst->coord_size) {
        snprintf(err, errlen, "out of memory");
        goto done;
    }
    if (!section(&r, "atol_q", T_F64, (uint64_t)nq, inst->atol_q) ||
        !section(&r, "typical_q", T_F64, (uint64_t)nq, inst->typical_q) ||
        !section(&r, "cyclic", T_U8, (uint64_t)nq, inst->cyclic) || !section(&r, "y0", T_F64, (uint64_t)ny, inst->y0) ||
        !section(&r, "energy0", T_F64, (uint64_t)(1 + 4 * nb), inst->energy0) ||
        !section(&r, "guard", T_F64, GUARD_N, guard) ||
        !section(&r, "start_inputs", T_F64, N_IN, inst->start_inputs) ||
        !section(&r, "settings", T_F64, N_SETTINGS, inst->baked) ||
        !section(&r, "coord_size", T_F64, (uint64_t)nq, inst->coord_size) ||
        !section(&r, "tolerance", T_F64, TOLERANCE_N, tolerance))
        goto bad;
    if (r.off != r.size) {
        snprintf(err, errlen, "%s has %zu bytes after its last section", path, r.size - r.off);
        goto done;
    }
    if (n_sections != N_SECTIONS) {
        snprintf(err, errlen, "%s counts %u sections, this FMU reads %d", path, n_sections, N_SECTIONS);
        goto done;
    }
    {
        rk_spec spec;
        memset(&spec, 0, sizeof spec);
        spec.nb = nb;
        spec.g = g;
        spec.n = n;
        int32_t *si[SPEC_N_INT] = {&spec.flap_free, &spec.lag_free, &spec.drive, &spec.has_rotary, &spec.turning,
                                   &spec.has_damping, &spec.has_d_rest, &spec.quasi_steady, &spec.aero_rotation,
                                   &spec.pitch_stiffness, &spec.hub_elastic};
        for (int k = 0; k < SPEC_N_INT; k++) *si[k] = spec_int[k];
        double *sr[SPEC_N_REAL] = {&spec.hub_radius, &spec.hub_inertia, &spec.k_flap, &spec.d_flap, &spec.k_lag,
                                   &spec.d_lag, &spec.d_shaft, &spec.phi0, &spec.theta0, &spec.blade_length,
                                   &spec.damping_speed, &spec.wsum, &spec.air_density, &spec.lift_slope,
                                   &spec.drag_coefficient, &spec.chord, &spec.radius, &spec.disk_area, &spec.tip_loss,
                                   &spec.sigma_a, &spec.support_mass, &spec.support_stiffness_x,
                                   &spec.support_stiffness_z, &spec.support_damping_x, &spec.support_damping_z};
        for (int k = 0; k < SPEC_N_REAL; k++) *sr[k] = spec_real[k];
        const double **sa[SPEC_N_ARRAYS] = {&spec.x, &spec.weight, &spec.mass, &spec.aero_w, &spec.S, &spec.R, &spec.H,
                                            &spec.K, &spec.D, &spec.D_rest, &spec.tip, &spec.tip_slopes, &spec.J,
                                            &spec.wR, &spec.RJR, &spec.azimuth_offset, &spec.w_lift, &spec.w_drag,
                                            &spec.twist, &spec.K_pitch};
        for (int k = 0; k < SPEC_N_ARRAYS; k++) *sa[k] = arrays[k];
        inst->model = rk_new(&spec);   /* copies every array */
        if (!inst->model) {
            snprintf(err, errlen, "rk_new failed (out of memory or sizes the kernel rejects)");
            goto done;
        }
        if (rk_nq(inst->model) != nq || rk_npow(inst->model) != npow) {
            snprintf(err, errlen, "the kernel's state layout (%d coordinates, %d powers) is not model.bin's (%d, %d)",
                     rk_nq(inst->model), rk_npow(inst->model), nq, npow);
            goto done;
        }
        inst->drive = spec.drive;
        inst->pitch_stiffness = spec.pitch_stiffness;
    }
    {
        rk_ga_config *c = &inst->cfg;
        c->am = ga_real[0];
        c->af = ga_real[1];
        c->gamma = ga_real[2];
        c->beta = ga_real[3];
        c->error_constant = ga_real[4];
        c->newton_kappa = ga_real[5];
        c->rtol = ga_real[6];
        c->max_step = ga_real[7];
        c->rate_scale = ga_real[8];
        c->first_share = ga_real[9];
        c->theta_floor = ga_real[10];
        c->max_iter = ga_int[0];
        c->max_halvings = ga_int[1];
        c->max_rejections = ga_int[2];
        c->atol_q = inst->atol_q;
        c->typical_q = inst->typical_q;
        c->cyclic = inst->cyclic;
    }
    inst->energy_floor = guard[0];
    inst->guard_fraction = guard[1];
    inst->max_step = guard[2];
    inst->gravity = guard[3];
    inst->beta_acc0 = guard[4];
    if (!(inst->max_step > 0) || !(inst->cfg.max_step > 0)) {
        snprintf(err, errlen, "model.bin: max_step must be > 0");
        goto done;
    }
    inst->length_scale = tolerance[0];
    inst->mass_sum = tolerance[1];
    inst->blade_length = tolerance[2];
    inst->rate_scale = tolerance[3];
    for (int k = 0; k < nq; k++)
        if (!(inst->coord_size[k] > 0)) {
            snprintf(err, errlen, "model.bin: coord_size[%d] = %g is not > 0", k, inst->coord_size[k]);
            goto done;
        }
    inst->nb = nb;
    inst->nq = nq;
    inst->npow = npow;
    inst->ny = ny;
    if (check_settings(inst, err, errlen)) goto done;
    ok = 1;
    goto done;
bad:
    snprintf(err, errlen, "%s: %s", path, r.err);
done:
    for (int k = 0; k < SPEC_N_ARRAYS; k++) free(arrays[k]);
    free(data);
    return ok ? 0 : 1;
}

static void free_instance(Instance *inst)
{
    if (!inst) return;
    for (size_t k = 0; k < inst->n_states; k++) free_state(inst->states[k]);
    free(inst->states);
    if (inst->model) rk_free(inst->model);
    free(inst->atol_q);
    free(inst->typical_q);
    free(inst->cyclic);
    free(inst->y0);
    free(inst->energy0);
    free(inst->coord_size);
    free(inst->cur);
    free(inst->saved);
    free(inst->pool);
    free(inst->energies_old);
    free(inst->energies_new);
    free(inst->residuals);
    free(inst->name);
    inst->magic = 0;
    free(inst);
}

static void reset_values(Instance *inst)
{
    inst->mode = MODE_INSTANTIATED;
    inst->time = inst->start_time = 0.0;
    inst->stop_time = 0.0;
    inst->stop_defined = 0;
    inst->discarded = 0;
    memcpy(inst->inputs, inst->start_inputs, sizeof inst->inputs);
    memcpy(inst->settings, inst->baked, sizeof inst->settings);   /* the baked settings again */
    apply_settings(inst);
    initial_state(inst);
}

/* ---- FMI: inquire, instantiate, free -------------------------------------------------- */
FMI2_EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
FMI2_EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

FMI2_EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                          fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                                          fmi2Boolean visible, fmi2Boolean loggingOn)
{
    (void)visible;
    static const fmi2CallbackFunctions no_callbacks = {NULL, NULL, NULL, NULL, NULL};
    if (!functions) functions = &no_callbacks;   /* runs, silently */
    Instance *inst = (Instance *)calloc(1, sizeof(Instance));
    if (!inst) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                              "fmi2Instantiate: out of memory");
        return NULL;
    }
    inst->magic = INSTANCE_MAGIC;
    inst->cb = *functions;
    for (int k = 0; k < N_CATEGORIES; k++) inst->log_on[k] = LOG_CATEGORY_DEFAULT[k] || loggingOn;
    const char *name = instanceName ? instanceName : "";
    inst->name = (char *)malloc(strlen(name) + 1);
    if (!inst->name) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, name, fmi2Error, "logStatusError",
                              "fmi2Instantiate: out of memory");
        free(inst);
        return NULL;
    }
    strcpy(inst->name, name);
    char err[1024] = "";
    if (fmuType != fmi2CoSimulation) {
        snprintf(err, sizeof err, "this FMU is co-simulation only (fmuType %d)", (int)fmuType);
    } else if (!fmuGUID || strcmp(fmuGUID, RBN_GUID) != 0) {
        snprintf(err, sizeof err, "GUID %s is not this FMU's %s", fmuGUID ? fmuGUID : "(null)", RBN_GUID);
    } else if (!fmuResourceLocation) {
        snprintf(err, sizeof err, "no fmuResourceLocation: the model is in resources/model.bin");
    } else if (load_model(inst, fmuResourceLocation, err, sizeof err) == 0) {
        inst->n_doubles = doubles_of(inst);
        inst->state_bytes = 8 * inst->n_doubles + 4 * sizeof(int64_t) + sizeof(int32_t) * (size_t)inst->nq;
        inst->n_kernel_out = 11 * inst->nb + 4 + 1 + 4 * inst->nb + 8;
        inst->cur = (unsigned char *)malloc(inst->state_bytes);
        inst->saved = (unsigned char *)malloc(inst->state_bytes);
        inst->pool = (double *)malloc(sizeof(double) * (size_t)(inst->n_kernel_out + 4));
        inst->energies_old = (double *)malloc(sizeof(double) * (size_t)(1 + 4 * inst->nb));
        inst->energies_new = (double *)malloc(sizeof(double) * (size_t)(1 + 4 * inst->nb));
        inst->residuals = (double *)malloc(sizeof(double) * (size_t)(1 + inst->nb));
        if (!inst->cur || !inst->saved || !inst->pool || !inst->energies_old || !inst->energies_new ||
            !inst->residuals)
            snprintf(err, sizeof err, "out of memory");
        else if (RBN_OUTPUT_SOURCE_MAX >= inst->n_kernel_out + 4)
            snprintf(err, sizeof err, "the output table does not fit the kernel's outputs");
    }
    if (err[0]) {
        log_msg(inst, fmi2Error, CAT_ERROR, "fmi2Instantiate: %s", err);
        free_instance(inst);
        return NULL;
    }
    point_memory(inst);
    reset_values(inst);
    if (!register_instance(inst)) {
        log_msg(inst, fmi2Error, CAT_ERROR, "fmi2Instantiate: out of memory");
        free_instance(inst);
        return NULL;
    }
    return inst;
}

FMI2_EXPORT void fmi2FreeInstance(fmi2Component c)
{
    /* unknown, garbage or freed pointers are ignored */
    if (c && unregister_instance((Instance *)c)) free_instance((Instance *)c);
}

FMI2_EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                                           const fmi2String categories[])
{
    Instance *inst = as_instance(c);
    if (!inst) return fmi2Error;
    if (nCategories == 0) {   /* the debug categories (the status ones stay on), as the Python FMU */
        for (int k = 0; k < N_CATEGORIES; k++)
            if (!LOG_CATEGORY_DEFAULT[k]) inst->log_on[k] = loggingOn ? 1 : 0;
        return fmi2OK;
    }
    if (!categories) return error(inst, "fmi2SetDebugLogging: %zu categories but no array", nCategories);
    int index[64];
    if (nCategories > 64) return error(inst, "fmi2SetDebugLogging: %zu categories, this FMU has %d", nCategories,
                                       N_CATEGORIES);
    for (size_t i = 0; i < nCategories; i++) {   /* all or nothing */
        index[i] = -1;
        for (int k = 0; categories[i] && k < N_CATEGORIES; k++)
            if (strcmp(categories[i], LOG_CATEGORY_NAMES[k]) == 0) index[i] = k;
        if (index[i] < 0)
            return error(inst, "fmi2SetDebugLogging: unknown log category '%s'", categories[i] ? categories[i] : "(null)");
    }
    for (size_t i = 0; i < nCategories; i++) inst->log_on[index[i]] = loggingOn ? 1 : 0;
    return fmi2OK;
}

/* ---- life cycle ------------------------------------------------------------------------ */
static fmi2Status require_mode(Instance *inst, const char *call, int mode)
{
    if (inst->mode == mode) return fmi2OK;
    return error(inst, "%s is not allowed now (the instance is in mode '%s'; allowed in: %s)", call,
                 MODE_NAMES[inst->mode], MODE_NAMES[mode]);
}

FMI2_EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                                           fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    Instance *inst = as_instance(c);
    if (!inst) return fmi2Error;
    if (require_mode(inst, "fmi2SetupExperiment", MODE_INSTANTIATED) != fmi2OK) return fmi2Error;
    if (!isfinite(startTime)) return error(inst, "fmi2SetupExperiment: start time %g is not finite", startTime);
    if (stopTimeDefined && !(isfinite(stopTime) && stopTime >= startTime))
        return error(inst, "fmi2SetupExperiment: stop time %.17g is not a finite time >= the start time %.17g",
                     stopTime, startTime);
    if (toleranceDefined && !(isfinite(tolerance) && tolerance > 0))
        return error(inst, "fmi2SetupExperiment: tolerance %g is not finite and > 0", tolerance);
    inst->start_time = inst->time = startTime;
    inst->stop_defined = stopTimeDefined ? 1 : 0;
    inst->stop_time = stopTimeDefined ? stopTime : 0.0;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    Instance *inst = as_instance(c);
    if (!inst) return fmi2Error;
    if (require_mode(inst, "fmi2EnterInitializationMode", MODE_INSTANTIATED) != fmi2OK) return fmi2Error;
    inst->mode = MODE_INITIALIZATION;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    Instance *inst = as_instance(c);
    if (!inst) return fmi2Error;
    if (require_mode(inst, "fmi2ExitInitializationMode", MODE_INITIALIZATION) != fmi2OK) return fmi2Error;
    /* the Simulator's construction: the initial state, the integrator's memory with the start
     * inputs (Simulator.__init__), then the inputs set so far act over the first step */
    initial_state(inst);
    double u[RK_NU], *d = sd(inst, inst->cur);
    kernel_inputs(inst, inst->start_inputs, inst->beta_acc0, u);
    if (reset_memory(inst, u) != 0) {
        initial_state(inst);
        return error(inst, "fmi2ExitInitializationMode: %s", inst->msg);
    }
    memcpy(d + S_INPUTS, inst->inputs, sizeof inst->inputs);
    inst->pool_valid = 0;
    inst->time = inst->start_time;
    inst->mode = MODE_STEP_COMPLETE;
    log_msg(inst, fmi2OK, CAT_INITIALIZATION,
            "initialised at t = %.17g s: %d blades, %d coordinates, the model baked into resources/model.bin, "
            "generalized-alpha with max_step %g s, rtol %g, atol %g, rho_inf %g", inst->time, inst->nb, inst->nq,
            inst->cfg.max_step, inst->cfg.rtol, inst->settings[SET_ATOL], inst->settings[SET_RHO_INF]);
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2Terminate(fmi2Component c)
{
    Instance *inst = as_instance(c);
    if (!inst) return fmi2Error;
    if (require_mode(inst, "fmi2Terminate", MODE_STEP_COMPLETE) != fmi2OK) return fmi2Error;
    inst->mode = MODE_TERMINATED;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2Reset(fmi2Component c)
{
    Instance *inst = as_instance(c);
    if (!inst) return fmi2Error;
    reset_values(inst);
    return fmi2OK;
}

/* ---- getters and setters ------------------------------------------------------------ */
static const char *const TYPE_NAMES[] = {"Real", "Integer", "Boolean", "String"};

static fmi2Status check_vrs(Instance *inst, const char *call, const fmi2ValueReference vr[], size_t nvr,
                            const void *values, int type)
{
    if (nvr == 0) return fmi2OK;
    if (!vr || !values) return error(inst, "%s: NULL value reference or value array (nvr = %zu)", call, nvr);
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= RBN_N_VARS)
            return error(inst, "%s: unknown value reference %u (this FMU has 0..%d)", call, vr[i], RBN_N_VARS - 1);
        if (RBN_VARS[vr[i]].type != type)
            return error(inst, "%s: value reference %u ('%s') is a %s, not a %s", call, vr[i], RBN_VARS[vr[i]].name,
                         TYPE_NAMES[RBN_VARS[vr[i]].type], TYPE_NAMES[type]);
    }
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    Instance *inst = as_instance(c);
    if (!inst) return fmi2Error;
    if (check_vrs(inst, "fmi2GetReal", vr, nvr, value, VAR_REAL) != fmi2OK) return fmi2Error;
    int need_outputs = 0;
    for (size_t i = 0; i < nvr; i++) need_outputs |= RBN_VARS[vr[i]].kind == KIND_OUTPUT;
    if (need_outputs && compute_outputs(inst) != fmi2OK) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        const rbn_var *v = &RBN_VARS[vr[i]];
        if (v->kind == KIND_OUTPUT) value[i] = inst->pool[RBN_OUTPUT_SOURCE[vr[i] - RBN_OUTPUT_VR0]];
        else if (v->kind == KIND_INPUT) value[i] = inst->inputs[vr[i]];
        else if (v->kind == KIND_PARAMETER) value[i] = inst->settings[v->setting];
        else value[i] = v->real;
    }
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    Instance *inst = as_instance(c);
    if (!inst) return fmi2Error;
    if (check_vrs(inst, "fmi2GetInteger", vr, nvr, value, VAR_INTEGER) != fmi2OK) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) value[i] = RBN_VARS[vr[i]].integer;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    Instance *inst = as_instance(c);
    if (!inst) return fmi2Error;
    if (check_vrs(inst, "fmi2GetBoolean", vr, nvr, value, VAR_BOOLEAN) != fmi2OK) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) value[i] = RBN_VARS[vr[i]].integer;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    Instance *inst = as_instance(c);
    if (!inst) return fmi2Error;
    if (check_vrs(inst, "fmi2GetString", vr, nvr, value, VAR_STRING) != fmi2OK) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) value[i] = RBN_VARS[vr[i]].string;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    Instance *inst = as_instance(c);
    if (!inst) return fmi2Error;
    if (check_vrs(inst, "fmi2SetReal", vr, nvr, value, VAR_REAL) != fmi2OK) return fmi2Error;
    int settings = 0;
    for (size_t i = 0; i < nvr; i++) {   /* all or nothing: every reference and value checked first */
        const rbn_var *v = &RBN_VARS[vr[i]];
        if (v->kind == KIND_PARAMETER) {
            /* variability fixed: after fmi2Instantiate and in initialization mode only */
            if (inst->mode > MODE_INITIALIZATION)
                return error(inst, "fmi2SetReal: parameter '%s' can only be set before fmi2ExitInitializationMode "
                             "(the instance is in mode '%s'; fmi2Reset starts again with the baked value)",
                             v->name, MODE_NAMES[inst->mode]);
            if (!in_range(v, value[i]))
                return error(inst, "fmi2SetReal: parameter '%s' = %.17g is invalid; allowed: %s", v->name, value[i],
                             v->allowed);
            settings = 1;
            continue;
        }
        if (v->kind != KIND_INPUT)
            return error(inst, "fmi2SetReal: variable '%s' (%s) cannot be set", v->name,
                         v->kind == KIND_OUTPUT ? "output" : "constant: baked into this FMU at build time");
        if (inst->mode == MODE_TERMINATED)
            return error(inst, "fmi2SetReal: input '%s' cannot be set after fmi2Terminate", v->name);
    }
    for (size_t i = 0; i < nvr; i++) {
        const rbn_var *v = &RBN_VARS[vr[i]];
        if (v->kind == KIND_PARAMETER) inst->settings[v->setting] = value[i];
        else inst->inputs[vr[i]] = value[i];
    }
    if (settings) apply_settings(inst);
    /* before initialisation the outputs follow the inputs set; later they change in fmi2DoStep */
    if (nvr && inst->mode < MODE_STEP_COMPLETE) inst->pool_valid = 0;
    return fmi2OK;
}

static fmi2Status set_constant(fmi2Component c, const char *call, const fmi2ValueReference vr[], size_t nvr,
                               const void *value, int type)
{
    Instance *inst = as_instance(c);
    if (!inst) return fmi2Error;
    if (check_vrs(inst, call, vr, nvr, value, type) != fmi2OK) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    return error(inst, "%s: variable '%s' is a constant (baked into this FMU at build time: build_fmu.py --native)",
                 call, RBN_VARS[vr[0]].name);
}

FMI2_EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                      const fmi2Integer value[])
{
    return set_constant(c, "fmi2SetInteger", vr, nvr, value, VAR_INTEGER);
}

FMI2_EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                      const fmi2Boolean value[])
{
    return set_constant(c, "fmi2SetBoolean", vr, nvr, value, VAR_BOOLEAN);
}

FMI2_EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                     const fmi2String value[])
{
    return set_constant(c, "fmi2SetString", vr, nvr, value, VAR_STRING);
}

FMI2_EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                                   const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr, (void)nvr, (void)order, (void)value;
    Instance *inst = as_instance(c);
    if (!inst) return fmi2Error;
    return error(inst, "fmi2SetRealInputDerivatives: this FMU holds its inputs constant over a step "
                       "(canInterpolateInputs = false)");
}

FMI2_EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                                    const fmi2Integer order[], fmi2Real value[])
{
    (void)vr, (void)nvr, (void)order, (void)value;
    Instance *inst = as_instance(c);
    if (!inst) return fmi2Error;
    return error(inst, "fmi2GetRealOutputDerivatives: not provided (maxOutputDerivativeOrder = 0)");
}

FMI2_EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                                    size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                                    size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    (void)vUnknown_ref, (void)nUnknown, (void)vKnown_ref, (void)nKnown, (void)dvKnown, (void)dvUnknown;
    Instance *inst = as_instance(c);
    if (!inst) return fmi2Error;
    return error(inst, "fmi2GetDirectionalDerivative: not provided (providesDirectionalDerivative = false)");
}

/* ---- the step -------------------------------------------------------------------------- */
static double time_tolerance(double t, double h)
{
    double a = fabs(t) > 1e-300 ? fabs(t) : 1e-300;
    double ulp = nextafter(a, INFINITY) - a;
    double tol = 8 * ulp, rel = 1e-9 * fabs(h);
    return tol > rel ? tol : rel;
}

static const char *const INPUT_NAMES[N_IN] = {"shaft_torque", "shaft_speed", "aero_lift", "aero_drag",
                                              "aero_lift_cos", "aero_lift_sin", "climb_speed", "collective",
                                              "cyclic_cos", "cyclic_sin"};

/* Simulator._input_jump_work: a jump of the inputs that changes a blade's energy at a frozen state
 * (the pitch turns the bending axes of a bent blade) is work done by the input; 0 or 1 + msg */
static int input_jump_work(Instance *inst, const double *old_in, const double *new_in)
{
    if (!inst->pitch_stiffness || memcmp(old_in, new_in, sizeof(double) * N_IN) == 0) return 0;
    int same = 1;
    for (int k = 0; k < N_IN; k++) same &= old_in[k] == new_in[k];
    if (same) return 0;
    double *d = sd(inst, inst->cur), u[RK_NU], *y = d + S_Y;
    int nq = inst->nq, nb = inst->nb;
    kernel_inputs(inst, old_in, d[S_BETA_ACC], u);
    int st = rk_body_energies(inst->model, u, y, y + nq, inst->energies_old);
    kernel_inputs(inst, new_in, d[S_BETA_ACC], u);
    if (st == RK_OK) st = rk_body_energies(inst->model, u, y, y + nq, inst->energies_new);
    if (st != RK_OK) {
        snprintf(inst->msg, sizeof inst->msg, "the body energies at the input jump failed");
        return 1;
    }
    for (int k = 0; k < nb; k++) {
        double dE = inst->energies_new[1 + k] - inst->energies_old[1 + k];
        y[2 * nq] += dE;
        y[2 * nq + 2 + k] += dE;
    }
    return 0;
}

/* Simulator._check_energy over the energies in the outputs pool (just computed); 0 or 1 + msg */
static int energy_guard(Instance *inst)
{
    double *d = sd(inst, inst->cur), *y = d + S_Y;
    const double *now = inst->pool + 11 * inst->nb + 4;   /* the body energies inside rk_outputs' result */
    int st = rk_energy_residuals(inst->model, now, inst->energy0, y + 2 * inst->nq, inst->energy_floor,
                                 inst->residuals);
    if (st != RK_OK) {
        snprintf(inst->msg, sizeof inst->msg, "the energy residuals failed");
        return 1;
    }
    int worst = -1;
    for (int k = 0; k <= inst->nb; k++) {
        double r = inst->residuals[k];
        if (!isfinite(r)) {
            worst = k;
            break;
        }
        if (fabs(r) > inst->guard_fraction && (worst < 0 || fabs(r) > fabs(inst->residuals[worst]))) worst = k;
    }
    if (worst < 0) return 0;
    char body[32];
    if (worst == 0) snprintf(body, sizeof body, "the hub");
    else snprintf(body, sizeof body, "blade %d", worst);
    snprintf(inst->msg, sizeof inst->msg,
             "energy balance of %s violated at t = %.6g s: residual %.3g of its energy scale (limit %g); the "
             "integrator lost or made energy on its own (numerical blow-up or too loose a tolerance)",
             body, d[S_T], inst->residuals[worst], inst->guard_fraction);
    return 1;
}

/* the step proper, on inst->cur; 0, or 1 with inst->msg (the caller restores the state) */
static int advance(Instance *inst, double h)
{
    double *d = sd(inst, inst->cur), u[RK_NU], acting[N_IN];
    memcpy(acting, inst->inputs, sizeof acting);   /* held over the step (no input derivatives) */
    if (input_jump_work(inst, d + S_APPLIED, acting)) return 1;
    memcpy(d + S_APPLIED, acting, sizeof acting);
    memcpy(d + S_INPUTS, acting, sizeof acting);
    /* Simulator._prepare_drive: the speed drive's constant hub acceleration reaching the commanded speed */
    d[S_BETA_ACC] = inst->drive == 1 ? (acting[1] - d[S_Y + inst->nq]) / h : 0.0;
    kernel_inputs(inst, acting, d[S_BETA_ACC], u);
    /* the memory belongs to the inputs it was computed with: a change of them is a jump of the
     * right-hand side, so restart there */
    int same_key = d[S_KEY + N_IN] == d[S_BETA_ACC];
    for (int k = 0; k < N_IN; k++) same_key &= d[S_KEY + k] == acting[k];
    if (!same_key || d[S_HAVE_MEMORY] == 0.0) {
        if (reset_memory(inst, u)) return 1;
        memcpy(d + S_KEY, acting, sizeof acting);
        d[S_KEY + N_IN] = d[S_BETA_ACC];
    }
    inst->msg[0] = 0;
    int st = rk_ga_advance(inst->model, &inst->cfg, u, d[S_T], d + S_Y, h, &inst->mem, inst->msg,
                           (int)sizeof inst->msg);
    if (st != RK_OK) {
        if (!inst->msg[0]) snprintf(inst->msg, sizeof inst->msg, "generalized-alpha failed");
        return 1;
    }
    d[S_T] = d[S_T] + h;
    inst->pool_valid = 0;
    if (compute_outputs(inst) != fmi2OK) {
        snprintf(inst->msg, sizeof inst->msg, "the outputs at the step's end cannot be computed");
        return 1;
    }
    return energy_guard(inst);
}

/* The undo of a failed step, without copying the 67 KB of Jacobian and iteration matrix at every step
 * (14 M of the 213 M instructions of the paper scene in the C host, under callgrind): the doubles
 * before f_q and the counters are saved; f_q and f_v are saved only after a step formed a new
 * Jacobian (kernel counter 3), and put back only if the failed step formed one; the LU factors
 * and their pivots are not saved: factorised again from f_q, f_v at lu_h by the next advance
 * (the same operations on the same numbers as the factors that were there).  Returns the advance's
 * status; on failure the state is as before it. */
static int advance_or_undo(Instance *inst, double h)
{
    size_t head = 8 * off_fq(inst), jac = 16 * (size_t)inst->nq * (size_t)inst->nq;
    size_t cnt = 8 * inst->n_doubles, cnt_bytes = 4 * sizeof(int64_t);
    if (!inst->jac_saved) {
        memcpy(inst->saved + head, inst->cur + head, jac);
        inst->jac_saved = 1;
    }
    memcpy(inst->saved, inst->cur, head);
    memcpy(inst->saved + cnt, inst->cur + cnt, cnt_bytes);
    int64_t jacobians = inst->mem.counters[3];
    if (advance(inst, h) == 0) {
        if (inst->mem.counters[3] != jacobians) inst->jac_saved = 0;
        return 0;
    }
    int formed = inst->mem.counters[3] != jacobians;
    memcpy(inst->cur, inst->saved, head);
    if (formed) memcpy(inst->cur + head, inst->saved + head, jac);
    memcpy(inst->cur + cnt, inst->saved + cnt, cnt_bytes);
    inst->mem.scal[5] = 0.0;   /* lu_valid: factorised again at the next advance */
    inst->pool_valid = 0;      /* recomputed from the restored state: the same values */
    return 1;
}

FMI2_EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                                  fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    Instance *inst = as_instance(c);
    if (!inst) return fmi2Error;
    double t = currentCommunicationPoint, h = communicationStepSize;
    if (inst->mode == MODE_TERMINATED) return error(inst, "fmi2DoStep after fmi2Terminate (use fmi2Reset to start again)");
    if (require_mode(inst, "fmi2DoStep", MODE_STEP_COMPLETE) != fmi2OK) return fmi2Error;
    if (!isfinite(t)) return error(inst, "fmi2DoStep: communication point %g is not finite", t);
    if (!(isfinite(h) && h > 0)) return error(inst, "fmi2DoStep: communication step size %g is not finite and > 0", h);
    double tol = time_tolerance(inst->time, h);
    if (fabs(t - inst->time) > tol)
        return error(inst, "fmi2DoStep at communication point %.17g but the FMU is at t = %.17g s", t, inst->time);
    double end = t + h;
    if (inst->stop_defined && end > inst->stop_time + tol)
        return error(inst, "fmi2DoStep to t = %.17g s goes beyond the stop time %.17g s of fmi2SetupExperiment", end,
                     inst->stop_time);
    double n_internal = ceil(h / inst->max_step - 1e-9);
    if (n_internal > MAX_INTERNAL_STEPS) {
        inst->discarded = 1;
        log_msg(inst, fmi2Discard, CAT_DISCARD,
                "doStep from t = %.17g s with h = %.17g s needs %.0f internal steps of at most max_step = %g s, "
                "more than %.0f; the state is unchanged (use smaller steps)", t, h, n_internal, inst->max_step,
                MAX_INTERNAL_STEPS);
        return fmi2Discard;
    }
    for (int k = 0; k < N_IN; k++) {
        if (!isfinite(inst->inputs[k])) {
            inst->discarded = 1;
            log_msg(inst, fmi2Discard, CAT_DISCARD,
                    "doStep from t = %.17g s with h = %.17g s failed: non-finite input %s = %g; the state is "
                    "unchanged (retry with other inputs)", t, h, INPUT_NAMES[k], inst->inputs[k]);
            return fmi2Discard;
        }
    }
    if (advance_or_undo(inst, h)) {
        inst->discarded = 1;
        log_msg(inst, fmi2Discard, CAT_DISCARD,
                "doStep from t = %.17g s with h = %.17g s failed: %s; the state is unchanged (retry with a "
                "smaller step or other inputs)", t, h, inst->msg);
        return fmi2Discard;
    }
    inst->time = end;
    inst->discarded = 0;
    if (inst->log_on[CAT_STEP]) {
        const int64_t *n = inst->mem.counters;
        log_msg(inst, fmi2OK, CAT_STEP, "step t = %.17g -> %.17g s (h = %g s); totals: %lld evaluations, %lld "
                "internal steps, %lld rejected, %lld Jacobians", t, end, h, (long long)n[0], (long long)n[1],
                (long long)n[2], (long long)n[3]);
    }
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2CancelStep(fmi2Component c)
{
    Instance *inst = as_instance(c);
    if (!inst) return fmi2Error;
    return error(inst, "fmi2CancelStep: this FMU has no asynchronous steps (fmi2DoStep never returns fmi2Pending)");
}

/* ---- status --------------------------------------------------------------------------- */
FMI2_EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    Instance *inst = as_instance(c);
    if (!inst) return fmi2Error;
    if (!value || s < fmi2DoStepStatus || s > fmi2Terminated) return error(inst, "fmi2GetStatus: bad arguments");
    *value = fmi2OK;
    return fmi2Discard;    /* fmi2DoStepStatus: no asynchronous steps */
}

FMI2_EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    Instance *inst = as_instance(c);
    if (!inst) return fmi2Error;
    if (!value || s < fmi2DoStepStatus || s > fmi2Terminated) return error(inst, "fmi2GetRealStatus: bad arguments");
    if (s == fmi2LastSuccessfulTime) {
        *value = inst->time;
        return fmi2OK;
    }
    *value = 0.0;
    return fmi2Discard;
}

FMI2_EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    Instance *inst = as_instance(c);
    if (!inst) return fmi2Error;
    if (!value || s < fmi2DoStepStatus || s > fmi2Terminated) return error(inst, "fmi2GetIntegerStatus: bad arguments");
    *value = 0;
    return fmi2Discard;
}

FMI2_EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    Instance *inst = as_instance(c);
    if (!inst) return fmi2Error;
    if (!value || s < fmi2DoStepStatus || s > fmi2Terminated) return error(inst, "fmi2GetBooleanStatus: bad arguments");
    if (s == fmi2Terminated) {   /* the last step was discarded and not yet retried */
        *value = inst->discarded;
        return fmi2OK;
    }
    *value = 0;
    return fmi2Discard;
}

FMI2_EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    Instance *inst = as_instance(c);
    if (!inst) return fmi2Error;
    if (!value || s < fmi2DoStepStatus || s > fmi2Terminated) return error(inst, "fmi2GetStringStatus: bad arguments");
    *value = "";
    return fmi2Discard;
}

/* ---- FMU state -------------------------------------------------------------------------- */
/* The instance whose list holds state s (this one first: a state may also be set on another
 * instance of this library, as with the Python FMU); call with the registry lock held. */
static Instance *owner_of(Instance *inst, const FmuState *s)
{
    for (size_t k = 0; k < inst->n_states; k++)
        if (inst->states[k] == s) return inst;
    for (size_t j = 0; j < n_live; j++)
        for (size_t k = 0; k < live[j]->n_states; k++)
            if (live[j]->states[k] == s) return live[j];
    return NULL;
}

/* a live state of this library's instances (never dereferenced before it is found) */
static FmuState *as_state(Instance *inst, fmi2FMUstate s)
{
    if (!s) return NULL;
    lock();
    FmuState *st = owner_of(inst, (const FmuState *)s) ? (FmuState *)s : NULL;
    unlock();
    return (st && st->state_bytes == inst->state_bytes) ? st : NULL;
}

static FmuState *new_state(Instance *inst)
{
    FmuState *st = (FmuState *)calloc(1, sizeof(FmuState));
    unsigned char *sim = (unsigned char *)malloc(inst->state_bytes);
    int listed = 0;
    if (st && sim) {
        lock();
        if (inst->n_states == inst->cap_states) {
            size_t cap = inst->cap_states ? 2 * inst->cap_states : 8;
            FmuState **grown = (FmuState **)realloc(inst->states, cap * sizeof *grown);
            if (grown) {
                inst->states = grown;
                inst->cap_states = cap;
            }
        }
        if (inst->n_states < inst->cap_states) {
            inst->states[inst->n_states++] = st;
            listed = 1;
        }
        unlock();
    }
    if (!listed) {
        free(st);
        free(sim);
        return NULL;
    }
    st->magic = STATE_MAGIC;
    st->state_bytes = inst->state_bytes;
    st->sim = sim;
    return st;
}

static void free_state(FmuState *st)
{
    st->magic = 0;
    free(st->sim);
    free(st);
}

static void forget_state(Instance *inst, FmuState *st)
{
    lock();
    Instance *owner = owner_of(inst, st);
    for (size_t k = 0; owner && k < owner->n_states; k++)
        if (owner->states[k] == st) {
            owner->states[k] = owner->states[--owner->n_states];
            break;
        }
    unlock();
    free_state(st);
}

FMI2_EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    Instance *inst = as_instance(c);
    if (!inst) return fmi2Error;
    if (!FMUstate) return error(inst, "fmi2GetFMUstate: NULL FMUstate pointer");
    FmuState *st = *FMUstate ? as_state(inst, *FMUstate) : NULL;
    if (*FMUstate && !st) return error(inst, "fmi2GetFMUstate: *FMUstate is not a state of this FMU (nor NULL)");
    if (!st && !(st = new_state(inst))) return error(inst, "fmi2GetFMUstate: out of memory");
    st->mode = inst->mode;
    st->stop_defined = inst->stop_defined;
    st->time = inst->time;
    st->start_time = inst->start_time;
    st->stop_time = inst->stop_time;
    memcpy(st->inputs, inst->inputs, sizeof st->inputs);
    memcpy(st->settings, inst->settings, sizeof st->settings);
    memcpy(st->sim, inst->cur, inst->state_bytes);
    *FMUstate = st;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    Instance *inst = as_instance(c);
    if (!inst) return fmi2Error;
    FmuState *st = as_state(inst, FMUstate);
    if (!st) return error(inst, "fmi2SetFMUstate: not an FMU state of this FMU");
    inst->mode = st->mode;
    inst->stop_defined = st->stop_defined;
    inst->time = st->time;
    inst->start_time = st->start_time;
    inst->stop_time = st->stop_time;
    memcpy(inst->inputs, st->inputs, sizeof inst->inputs);
    memcpy(inst->settings, st->settings, sizeof inst->settings);   /* the state's integrator settings */
    apply_settings(inst);
    memcpy(inst->cur, st->sim, inst->state_bytes);
    inst->jac_saved = 0;
    inst->pool_valid = 0;
    inst->discarded = 0;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    Instance *inst = as_instance(c);
    if (!inst) return fmi2Error;
    if (!FMUstate) return error(inst, "fmi2FreeFMUstate: NULL FMUstate pointer");
    if (!*FMUstate) return fmi2OK;
    FmuState *st = as_state(inst, *FMUstate);
    if (!st) return error(inst, "fmi2FreeFMUstate: not a live FMU state of this instance (freed already?)");
    forget_state(inst, st);
    *FMUstate = NULL;
    return fmi2OK;
}

/* serialized: magic[8], uint32 version, uint32 state bytes, GUID[40], int32 mode, int32 stop_defined,
 * double time, start_time, stop_time, inputs[10], settings[4] (rtol, atol, max_step, rho_inf), then
 * the state block */
#define SERIAL_HEAD (8 + 4 + 4 + 40 + 4 + 4 + 8 * (3 + N_IN + N_SETTINGS))

FMI2_EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    Instance *inst = as_instance(c);
    if (!inst) return fmi2Error;
    if (!size) return error(inst, "fmi2SerializedFMUstateSize: NULL size pointer");
    if (!as_state(inst, FMUstate)) return error(inst, "fmi2SerializedFMUstateSize: not an FMU state of this FMU");
    *size = SERIAL_HEAD + inst->state_bytes;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                             size_t size)
{
    Instance *inst = as_instance(c);
    if (!inst) return fmi2Error;
    FmuState *st = as_state(inst, FMUstate);
    if (!st) return error(inst, "fmi2SerializeFMUstate: not an FMU state of this FMU");
    if (!serializedState || size != SERIAL_HEAD + inst->state_bytes)
        return error(inst, "fmi2SerializeFMUstate: the buffer must have fmi2SerializedFMUstateSize = %zu bytes (got %zu)",
                     (size_t)SERIAL_HEAD + inst->state_bytes, size);
    unsigned char *p = (unsigned char *)serializedState;
    uint32_t version = SERIAL_VERSION, bytes = (uint32_t)inst->state_bytes;
    int32_t mode = st->mode, stop_defined = st->stop_defined;
    char guid[40] = {0};
    strncpy(guid, RBN_GUID, sizeof guid);
    double times[3] = {st->time, st->start_time, st->stop_time};
    memcpy(p, SERIAL_MAGIC, 8), p += 8;
    memcpy(p, &version, 4), p += 4;
    memcpy(p, &bytes, 4), p += 4;
    memcpy(p, guid, 40), p += 40;
    memcpy(p, &mode, 4), p += 4;
    memcpy(p, &stop_defined, 4), p += 4;
    memcpy(p, times, sizeof times), p += sizeof times;
    memcpy(p, st->inputs, sizeof st->inputs), p += sizeof st->inputs;
    memcpy(p, st->settings, sizeof st->settings), p += sizeof st->settings;
    memcpy(p, st->sim, inst->state_bytes);
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                               fmi2FMUstate *FMUstate)
{
    Instance *inst = as_instance(c);
    if (!inst) return fmi2Error;
    if (!serializedState || !FMUstate) return error(inst, "fmi2DeSerializeFMUstate: NULL argument");
    if (size != SERIAL_HEAD + inst->state_bytes)
        return error(inst, "fmi2DeSerializeFMUstate: %zu bytes, a state of this FMU has %zu", size,
                     (size_t)SERIAL_HEAD + inst->state_bytes);
    const unsigned char *p = (const unsigned char *)serializedState;
    uint32_t version, bytes;
    int32_t mode, stop_defined;
    char guid[41] = {0};
    double times[3], inputs[N_IN], settings[N_SETTINGS];
    if (memcmp(p, SERIAL_MAGIC, 8) != 0) return error(inst, "fmi2DeSerializeFMUstate: not a RotorBladeNative state");
    p += 8;
    memcpy(&version, p, 4), p += 4;
    memcpy(&bytes, p, 4), p += 4;
    memcpy(guid, p, 40), p += 40;
    memcpy(&mode, p, 4), p += 4;
    memcpy(&stop_defined, p, 4), p += 4;
    memcpy(times, p, sizeof times), p += sizeof times;
    memcpy(inputs, p, sizeof inputs), p += sizeof inputs;
    memcpy(settings, p, sizeof settings), p += sizeof settings;
    if (version != SERIAL_VERSION || bytes != inst->state_bytes || strncmp(guid, RBN_GUID, 40) != 0)
        return error(inst, "fmi2DeSerializeFMUstate: the state is of another build or version of this FMU");
    if (mode < MODE_INSTANTIATED || mode > MODE_TERMINATED || (stop_defined != 0 && stop_defined != 1) ||
        !isfinite(times[0]) || !isfinite(times[1]) || !isfinite(times[2]))
        return error(inst, "fmi2DeSerializeFMUstate: corrupt state (mode %d, times %g %g %g)", (int)mode, times[0],
                     times[1], times[2]);
    for (int k = 0; k < N_SETTINGS; k++) {
        const rbn_var *v = &RBN_VARS[RBN_SETTING_VR[k]];
        if (!in_range(v, settings[k]))
            return error(inst, "fmi2DeSerializeFMUstate: corrupt state (parameter '%s' = %.17g outside %s)", v->name,
                         settings[k], v->allowed);
    }
    /* every double of the simulation state finite, the flags 0/1: nothing the kernel would trip on; NaN
     * only where it means "not known" (the Jacobian's speed, the first-iterate rule's contraction and
     * error: scal[6..8]).  The LU factors after them are not state (refactorised below; after the undo
     * of a failed step they are that step's, which may be anything) */
    const unsigned char *block = p;
    size_t unknown0 = off_scal(inst) + 6, unknown1 = off_scal(inst) + 8;
    for (size_t k = 0; k < off_lu(inst); k++) {
        double x;
        memcpy(&x, block + 8 * k, 8);
        if (!isfinite(x) && !(isnan(x) && k >= unknown0 && k <= unknown1))
            return error(inst, "fmi2DeSerializeFMUstate: corrupt state (non-finite value %zu)", k);
    }
    double have;
    memcpy(&have, block + 8 * S_HAVE_MEMORY, 8);
    if (have != 0.0 && have != 1.0) return error(inst, "fmi2DeSerializeFMUstate: corrupt state (memory flag)");
    double model_t;
    memcpy(&model_t, block + 8 * S_T, 8);
    if (!(model_t >= 0) || fabs(times[1] + model_t - times[0]) > 1e-6 * (1.0 + fabs(times[0])))
        return error(inst, "fmi2DeSerializeFMUstate: time %.17g s does not match start time %.17g s + model time "
                     "%.17g s", times[0], times[1], model_t);
    FmuState *st = new_state(inst);
    if (!st) return error(inst, "fmi2DeSerializeFMUstate: out of memory");
    unsigned char *sim = st->sim;
    memcpy(sim, block, inst->state_bytes);
    /* the LU factors and pivots of a state from outside are not trusted: factorised again from the
     * Jacobian at the next step (as CompiledGeneralizedAlpha.set_memory does) */
    double *scal = (double *)(void *)sim + off_scal(inst);
    scal[5] = 0.0;
    st->mode = mode;
    st->stop_defined = stop_defined;
    st->time = times[0];
    st->start_time = times[1];
    st->stop_time = times[2];
    memcpy(st->inputs, inputs, sizeof inputs);
    memcpy(st->settings, settings, sizeof settings);
    *FMUstate = st;
    return fmi2OK;
}
