/* rotor_kernel.c: equations of motion of the hub and its hinged elastic blades, and the
 * time steps, in plain C99.  The formulas, their names and the order of the terms follow
 * the numpy reference (rotor_fmu/rotor.py: RotorModel.kinematics, _rotary,
 * _turned_inertia, blade_terms, solve, body_energies, outputs; rotor_fmu/integrators.py:
 * GeneralizedAlpha, RK4, colored_jacobian); see there and docs/model.md for the
 * derivation.  Paper: Liu Yi, "Dynamic Analysis of Rotor Blade System".
 */
#include "rotor_kernel.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#if defined(__GLIBC__) && defined(__x86_64__)
/* glibc 2.29 gave pow a new symbol version; bind the old one so the library (shipped in
 * the FMU) still loads on glibc 2.28 (tests/test_fmu_robustness.py checks with objdump) */
__asm__(".symver pow,pow@GLIBC_2.2.5");
#endif

/* blade_one stays a function of its own: inlined into its callers it ran a few per cent slower */
#if defined(__GNUC__)
#define RK_NOINLINE __attribute__((noinline))
#else
#define RK_NOINLINE
#endif

/* The loops over the Gauss points and the dense factorisations are compiled twice, for the
 * x86-64 baseline (SSE2) and for x86-64-v3 (AVX2, FMA: every x86-64 CPU since about 2015),
 * and the loader picks the version the CPU runs (GCC function multiversioning, an ifunc):
 * one library for every machine, no -march=native.  Measured on the paper scene: 1.45x. */
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__ELF__) && !defined(RK_NO_CLONES)
#define RK_HOT __attribute__((target_clones("arch=x86-64-v3", "default")))
#else
#define RK_HOT
#endif
/* The sums over the Gauss points as fused multiply-adds where the CPU has them (the x86-64-v3 clone:
 * one rounding instead of two, 1.11x fewer instructions on the paper scene).  Contracted in these
 * functions only, which are never inlined, so that the decisions are the function's own and every
 * build of the kernel (the Python extension, the native FMU) computes the same numbers. */
#if defined(__GNUC__) && !defined(__clang__)
#define RK_CONTRACT __attribute__((optimize("fp-contract=fast"), noinline))
#else
#define RK_CONTRACT
#endif

/* ------------------------------------------------------------------ the model */
/* four doubles as one value (GCC vector extension: AVX registers in the x86-64-v3 clone, pairs
 * of SSE2 registers in the baseline one); loads and stores need no alignment */
typedef double v4d __attribute__((vector_size(32)));
typedef double v4du __attribute__((vector_size(32), aligned(8)));
static inline __attribute__((always_inline)) v4d load4(const double *p) { return *(const v4du *)p; }
static inline __attribute__((always_inline)) void store4(double *p, v4d x) { *(v4du *)p = x; }

/* A sum over coordinates j, ox[k] = sum_j x_j A[j stride + k], split into blocks of k (16 entries,
 * then 4, then single ones); per block the coordinates whose slab has a nonzero entry there, in
 * increasing order (all of them for a dense basis: the same sums in the same order).  Skipping a
 * slab that is zero on the block leaves every sum unchanged. */
typedef struct {
    int nblk, n, dense;               /* dense: every block has every coordinate (a modal basis) */
    int32_t *start, *len, *off, *j;   /* block b: entries [start, start + len), coordinates j[off[b] .. off[b + 1]) */
} sparse_plan;

static void plan_free(sparse_plan *pl)
{
    if (!pl) return;
    free(pl->start); free(pl->len); free(pl->off); free(pl->j);
    free(pl);
}

/* nz(ctx, j, k): whether the sum's term j is structurally nonzero at entry k */
static int block_width(size_t k, size_t row, int maxw)
{
    size_t at = k % row;
    /* maxw 16: blocks of 16, 4, 1 (combine2); 8: of 8, 4, 1 (the point sums) */
    return maxw == 16 && at + 16 <= row ? 16 : maxw == 8 && at + 8 <= row ? 8 : maxw >= 4 && at + 4 <= row ? 4 : 1;
}

/* len entries in rows of ``row`` (a block never spans two rows: each row of H eta is one coordinate,
 * and a block inside it lists only the coordinates that row couples to) */
static sparse_plan *plan_new(int n, size_t len, size_t row, int maxw, int (*nz)(const void *, int, size_t),
                             const void *ctx)
{
    sparse_plan *pl = calloc(1, sizeof *pl);
    if (!pl) return NULL;
    size_t nblk = 0;
    for (size_t k = 0; k < len; nblk++) k += block_width(k, row, maxw);
    pl->start = malloc(sizeof(int32_t) * (nblk + 1));
    pl->len = malloc(sizeof(int32_t) * (nblk + 1));
    pl->off = malloc(sizeof(int32_t) * (nblk + 1));
    pl->j = malloc(sizeof(int32_t) * (nblk * (size_t)n + 1));
    if (!pl->start || !pl->len || !pl->off || !pl->j) { plan_free(pl); return NULL; }
    size_t k0 = 0, used = 0;
    int b = 0;
    while (k0 < len) {
        int w = block_width(k0, row, maxw);
        pl->start[b] = (int32_t)k0;
        pl->len[b] = w;
        pl->off[b] = (int32_t)used;
        for (int j = 0; j < n; j++) {
            int any = 0;
            for (int k = 0; k < w && !any; k++) any = nz(ctx, j, k0 + k);
            if (any) pl->j[used++] = j;
        }
        k0 += w;
        b++;
    }
    pl->off[b] = (int32_t)used;
    pl->nblk = b;
    pl->n = n;
    pl->dense = used == (size_t)b * n;
    return pl;
}

struct rk_model {
    rk_spec s;                 /* pointers into own copies */
    int nh, nblade, nc, nq, nh1;
    int lrows[3], hrows[3];    /* rows of vecs (e^_y, e^_z, e_y) and of Z of the hinge-like columns */
    void *blocks[128];
    int nblocks, alloc_failed;   /* alloc_failed: an alloc() returned NULL (rk_new then fails) */
    /* per-blade workspace */
    double *sp, *sd, *L, *F;                        /* (g 3), (g 3), (g 3 nc), (g 3) */
    double *Mall, *Qall, *aero;                     /* (nb nc nc), (nb nc), (nb) */
    double *X0, *X1, *chol;                         /* (nblade), (nblade), (nblade^2) */
    int block_lu;                                   /* chol holds an LU (not a Cholesky) factor */
    double *Dm;                                     /* (n n) damping at the current speed */
    double *kin;                                    /* per blade frame vectors (nb KIN) */
    double *A, *Adot;                               /* (nb 9) turned inertia */
    double *Cyz;                                    /* (n n) sum_g m_g (S_y^T S_y + S_z^T S_z): constant */
    double *Lall, *Fall, *sall;                     /* every blade's L, F, s (outputs) */
    /* the same quantities as structure-of-arrays over the Gauss points, so that every inner
     * loop runs over the g points (long, vectorised) instead of over n = 5-15 coordinates */
    double *ST, *HJ, *RT;                           /* constant: (3 n g) S, (n n g) H, (3 n g) R */
    double *HEs, *HDs, *X;                          /* (n g): H eta, H eta', S_x - H eta */
    double *s3, *sd3, *hdd, *F3, *Lh, *mLh, *mX;    /* (3 g), (3 g), (g), (3 g), (nh1 3 g) x2, (n g) */
    double *th3, *thd3, *wth;                       /* (3 g) section rotations, w theta */
    int want_L;                                     /* fill L (g 3 nc) as well: rk_outputs needs it */
    double *Lhb, *Xb, *acsb;                        /* per-blade slots of Lh, X and a_c (quasi-steady) */
    double *mS1, *mS2, msum;                        /* (n) sum_g m_g S_y, S_z; sum_g m_g (elastic hub) */
    /* the structural zeros of the basis (sparse for finite-element blades, none for modal ones):
     * which coordinates enter each block of the sums, and each coordinate's range of points */
    sparse_plan *plan_H, *plan_R[3], *plan_p[3];    /* H eta (n g), R_a eta (g), the point sums of axis a (g) */
    int32_t *xlo, *xhi;                             /* X_i nonzero on [xlo, xhi) */
    uint8_t *smask, *rmask;                         /* (n) bit a: S_a,i (X_i for a = 0) / R_a,i nonzero somewhere */
    int32_t *xlist, nx;                             /* the nx coordinates whose X_i is nonzero somewhere */
    int full_ranges;                                /* every X_i, S_y,i, S_z,i nonzero on all points or none (modal) */
    /* the turned inertia from the rotation invariants C_ab = sum_g w_g R_a,g^T R_b,g (rotary), restricted
     * to the coordinates rj[a] whose R_a is nonzero somewhere (nrj[a] of them): Crot[3a + b] is
     * (nrj[a], nrj[b]) row-major; uab (9 n) scratch for C_ab eta.  rot_inv: cheaper than the sums over
     * the points (a modal basis; not a finite-element one, whose R is sparse along the span) */
    int rot_inv, nrj[3];
    int32_t *rj[3];
    double *Crot[9], *uab;
    int32_t *ylo, *yhi;                             /* X_i, S_y,i or S_z,i nonzero on [ylo, yhi) */
    int32_t *rlo, *rhi;                             /* R_i (any axis) nonzero on [rlo, rhi) */
    /* quasi-steady aerodynamics and the elastic hub (see the section of that name) */
    int nhub, ncb, npow;       /* hub translations (0, 2); beta + own columns of a block; power entries */
    int pre_kin;               /* blade_one: the kinematics are in the blade's slot already */
    double *Lb, *spb, *sdb;                         /* per-blade slots of L, s, s' (quasi-steady) */
    double *aU, *Fqs, *aero_qs;                     /* strip data (nb g QS_N), point forces (nb g 3), power (nb) */
    double *Kb, *hubX, *vbx;                        /* (n n) pitched stiffness; (nb nblade 4); (nc) */
    double qs_thrust, qs_torque, qs_vi, qs_lambda, qs_ct;
    double hub_acc[3];         /* the hub accelerations (beta'', x'', z'') of the last solve */
    int failed;                /* the momentum inflow did not converge (message) */
    char message[256];
    /* axisymmetric rotor (blades_alike): every blade in the same state, nothing that tells the blades
     * apart, so every blade's terms are blade 0's */
    int symmetry_on;           /* rk_set_blade_symmetry; on by default */
    int alike;                 /* the last all_blades_keep found the blades alike */
    double *ga_r0;             /* (nblade) scratch of ga_block_solve */
    double *qs_tp;             /* (2 g) blade 0's point terms of the strip sums (alike) */
    int64_t n_terms, n_alike;  /* all_blades_keep calls, and those that found the blades alike */
};

/* per-blade kinematic vectors stored in kin[b*KIN + ...]; vecs rows e^_x, e^_y, e^_z, e_y,
 * omega, omega'_c are consecutive */
enum { K_EX = 0, K_EY = 3, K_EZ = 6, K_EY2 = 9, K_OM = 12, K_OMD = 15, K_EYD = 18, K_EZD = 21,
       K_PHI = 24, K_TH = 25, K_PHID = 26, K_THD = 27,
       K_HX = 28, K_HZ = 31, K_HV = 34,   /* elastic hub: inertial x, z axes in the blade frame; hub velocity */
       KIN = 37 };

/* strip data per Gauss point of every blade (qs_loads): air velocity U0 (y, z), e^_y in the
 * section (y, z), pitch, the section's bending rotation (0, -w', v'), the point velocity */
enum { QS_U0Y = 0, QS_U0Z, QS_EYY, QS_EYZ, QS_TH, QS_SL, QS_VEL = QS_SL + 3, QS_N = QS_VEL + 3 };

int rk_version(void) { return RK_VERSION; }

void rk_symmetry_counts(const rk_model *m, int64_t *counts)
{
    counts[0] = m ? m->n_terms : 0;
    counts[1] = m ? m->n_alike : 0;
}

int rk_set_blade_symmetry(rk_model *m, int on)
{
    if (!m) return -1;
    int was = m->symmetry_on;
    m->symmetry_on = on != 0;
    return was;
}
int rk_nq(const rk_model *m) { return m->nq; }
int rk_npow(const rk_model *m) { return m->npow; }
const char *rk_message(const rk_model *m) { return m ? m->message : ""; }

static void *alloc(rk_model *m, size_t n)
{
    void *p = m->nblocks < 128 ? calloc(n ? n : 1, sizeof(double)) : NULL;
    if (p) m->blocks[m->nblocks++] = p;
    else m->alloc_failed = 1;
    return p;
}

static const double *dup(rk_model *m, const double *src, size_t n, int *ok)
{
    double *d = alloc(m, n);
    if (!d) { *ok = 0; return NULL; }
    if (n) {
        if (!src) { *ok = 0; return d; }
        memcpy(d, src, n * sizeof(double));
    }
    return d;
}

void rk_free(rk_model *m)
{
    if (!m) return;
    plan_free(m->plan_H);
    for (int a = 0; a < 3; a++) plan_free(m->plan_p[a]);
    free(m->smask);
    for (int a = 0; a < 3; a++) plan_free(m->plan_R[a]);
    free(m->xlo);
    for (int i = 0; i < m->nblocks; i++) free(m->blocks[i]);
    free(m);
}

/* ------------------------------------------------------------------ the basis' structural zeros */
typedef struct { const rk_model *m; int a; } nz_ctx;

static int nz_H(const void *c, int j, size_t k)
{
    const rk_model *m = ((const nz_ctx *)c)->m;
    return m->HJ[(size_t)j * m->s.n * m->s.g + k] != 0.0;
}

static int nz_R(const void *c, int j, size_t k)
{
    const nz_ctx *x = c;
    return x->m->RT[((size_t)x->a * x->m->s.n + j) * x->m->s.g + k] != 0.0;
}

/* row j of H_g (the foreshortening of coordinate j at point g) has a nonzero entry */
static int h_row(const rk_model *m, int j, size_t gi)
{
    size_t n = m->s.n, g = m->s.g;
    for (size_t i = 0; i < n; i++) if (m->HJ[(i * n + j) * g + gi] != 0.0) return 1;
    return 0;
}

/* coordinate j enters the point sums of axis a at point gi: S_a,j, and for the x axis row j of H_g */
static int nz_pts(const void *c, int j, size_t gi)
{
    const nz_ctx *x = c;
    const rk_model *m = x->m;
    size_t n = m->s.n, g = m->s.g;
    return m->ST[((size_t)x->a * n + j) * g + gi] != 0.0 || (x->a == 0 && h_row(m, j, gi));
}

/* [lo, hi) covering the points where f(j, gi) holds (lo = hi = 0 if none) */
static void point_range(const rk_model *m, int j, int (*f)(const rk_model *, int, size_t), int32_t *lo, int32_t *hi)
{
    int g = m->s.g, first = -1, last = -1;
    for (int gi = 0; gi < g; gi++)
        if (f(m, j, (size_t)gi)) { if (first < 0) first = gi; last = gi; }
    *lo = first < 0 ? 0 : first;
    *hi = first < 0 ? 0 : last + 1;
}

static int nz_X(const rk_model *m, int j, size_t gi)
{
    return m->ST[(size_t)j * m->s.g + gi] != 0.0 || h_row(m, j, gi);
}

static int nz_Y(const rk_model *m, int j, size_t gi)
{
    size_t n = m->s.n, g = m->s.g;
    return nz_X(m, j, gi) || m->ST[(n + j) * g + gi] != 0.0 || m->ST[(2 * n + j) * g + gi] != 0.0;
}

static int nz_Rany(const rk_model *m, int j, size_t gi)
{
    size_t n = m->s.n, g = m->s.g;
    for (int a = 0; a < 3; a++) if (m->RT[((size_t)a * n + j) * g + gi] != 0.0) return 1;
    return 0;
}

/* the plans and point ranges of rk_model (after ST, HJ, RT are filled); 0 if out of memory */
static int sparsity(rk_model *m)
{
    int n = m->s.n, g = m->s.g;
    nz_ctx c = {m, 0};
    m->plan_H = plan_new(n, (size_t)n * g, (size_t)n * g, 16, nz_H, &c);
    for (int a = 0; a < 3; a++) {
        nz_ctx ca = {m, a};
        m->plan_R[a] = plan_new(n, (size_t)g, (size_t)g, 16, nz_R, &ca);
        m->plan_p[a] = plan_new(n, (size_t)g, (size_t)g, 8, nz_pts, &ca);
        if (!m->plan_R[a] || !m->plan_p[a]) return 0;
    }
    m->xlo = malloc(sizeof(int32_t) * (7 * (size_t)n + 1));
    m->smask = malloc(2 * (size_t)n + 1);
    if (!m->plan_H || !m->xlo || !m->smask) return 0;
    m->xhi = m->xlo + n; m->ylo = m->xhi + n; m->yhi = m->ylo + n; m->rlo = m->yhi + n; m->rhi = m->rlo + n;
    m->xlist = m->rhi + n;
    m->rmask = m->smask + n;
    m->nx = 0;
    m->full_ranges = 1;
    for (int j = 0; j < n; j++) {
        point_range(m, j, nz_X, m->xlo + j, m->xhi + j);
        point_range(m, j, nz_Y, m->ylo + j, m->yhi + j);
        point_range(m, j, nz_Rany, m->rlo + j, m->rhi + j);
        uint8_t sm = m->xhi[j] > m->xlo[j], rm = 0;   /* bit 0: X_j nonzero at some point */
        for (int gi = 0; gi < g; gi++) {
            for (int a = 1; a < 3; a++) if (m->ST[((size_t)a * n + j) * g + gi] != 0.0) sm |= (uint8_t)(1 << a);
            for (int a = 0; a < 3; a++) if (m->RT[((size_t)a * n + j) * g + gi] != 0.0) rm |= (uint8_t)(1 << a);
        }
        m->smask[j] = sm;
        m->rmask[j] = rm;
        if (sm & 1) m->xlist[m->nx++] = j;
        int yl = m->yhi[j] - m->ylo[j], xl = m->xhi[j] - m->xlo[j];
        if ((yl != 0 && yl != g) || (xl != 0 && xl != g)) m->full_ranges = 0;
    }
    return 1;
}

/* C_ab = sum_g w_g R_a,g^T R_b,g on the coordinates each axis has (rotary's rot_inv), and whether
 * they are cheaper than the point sums: sum_ab nrj[a] nrj[b] multiply-adds for the nine C_ab eta,
 * against two per nonzero of R (R eta, R eta') and 18 g (the sums of M2 and M2') plus the 3 g of
 * P^T theta and the Q_e sums over the nonzeros; 0 if out of memory */
static int rotation_invariants(rk_model *m)
{
    int n = m->s.n, g = m->s.g, tot = 0;
    size_t gs = (size_t)g, nnz = 0;
    m->rot_inv = 0;
    if (!m->s.turning || n == 0) return 1;
    int32_t *idx = (int32_t *)alloc(m, 3 * (size_t)n);   /* 3 n int32 in 3 n doubles */
    if (!idx) return 0;
    for (int a = 0; a < 3; a++) {
        m->rj[a] = idx + (size_t)a * n;
        m->nrj[a] = 0;
        for (int j = 0; j < n; j++) {
            if (m->rmask[j] & (1 << a)) m->rj[a][m->nrj[a]++] = j;
            for (int gi = 0; gi < g; gi++) nnz += m->RT[((size_t)a * n + j) * gs + gi] != 0.0;
        }
        tot += m->nrj[a];
    }
    size_t inv_cost = (size_t)tot * tot, pts_cost = 3 * nnz + 21 * gs;
    if (inv_cost >= pts_cost) return 1;
    m->uab = alloc(m, 10 * (size_t)n);   /* and Q_e's share (n) after the nine C_ab eta */
    if (!m->uab) return 0;
    for (int a = 0; a < 3; a++)
        for (int b = 0; b < 3; b++) {
            double *C = m->Crot[3 * a + b] = alloc(m, (size_t)m->nrj[a] * m->nrj[b]);
            if (!C) return 0;
            for (int r = 0; r < m->nrj[a]; r++)
                for (int c = 0; c < m->nrj[b]; c++) {
                    const double *Ra = m->RT + ((size_t)a * n + m->rj[a][r]) * gs;
                    const double *Rb = m->RT + ((size_t)b * n + m->rj[b][c]) * gs;
                    double x = 0.0;
                    for (int gi = 0; gi < g; gi++) x += m->s.weight[gi] * Ra[gi] * Rb[gi];
                    C[(size_t)r * m->nrj[b] + c] = x;
                }
        }
    m->rot_inv = 1;
    return 1;
}

rk_model *rk_new(const rk_spec *spec)
{
    if (!spec || spec->nb < 1 || spec->g < 1 || spec->n < 0) return NULL;
    rk_model *m = calloc(1, sizeof(*m));
    if (!m) return NULL;
    m->s = *spec;
    m->symmetry_on = 1;
    int nb = spec->nb, g = spec->g, n = spec->n, ok = 1;
    m->nh = (spec->flap_free ? 1 : 0) + (spec->lag_free ? 1 : 0);
    m->nblade = m->nh + n;
    m->nhub = spec->hub_elastic ? 2 : 0;
    m->ncb = 1 + m->nblade;
    m->nc = m->ncb + m->nhub;
    m->nq = 1 + nb * m->nblade + m->nhub;
    m->npow = 2 + nb * (spec->quasi_steady ? 2 : 1);
    m->nh1 = 1 + m->nh;
    int k = 0;
    m->lrows[k] = 1; m->hrows[k++] = 0;
    if (spec->flap_free) { m->lrows[k] = 2; m->hrows[k++] = 1; }
    if (spec->lag_free) { m->lrows[k] = 3; m->hrows[k++] = 2; }
    size_t nn = (size_t)n * n, g3n = (size_t)g * 3 * n, nc = m->nc;
    m->s.x = dup(m, spec->x, g, &ok);
    m->s.weight = dup(m, spec->weight, g, &ok);
    m->s.mass = dup(m, spec->mass, g, &ok);
    m->s.aero_w = dup(m, spec->aero_w, g, &ok);
    m->s.S = dup(m, spec->S, g3n, &ok);
    m->s.R = dup(m, spec->R, g3n, &ok);
    m->s.H = dup(m, spec->H, (size_t)g * nn, &ok);
    m->s.K = dup(m, spec->K, nn, &ok);
    m->s.D = dup(m, spec->D, nn, &ok);
    m->s.D_rest = spec->has_d_rest ? dup(m, spec->D_rest, nn, &ok) : dup(m, NULL, 0, &ok);
    m->s.tip = dup(m, spec->tip, 3 * (size_t)n, &ok);
    m->s.tip_slopes = dup(m, spec->tip_slopes, 2 * (size_t)n, &ok);
    m->s.J = dup(m, spec->J, 3, &ok);
    m->s.wR = dup(m, spec->wR, 3 * (size_t)n, &ok);
    m->s.RJR = dup(m, spec->RJR, nn, &ok);
    m->s.azimuth_offset = dup(m, spec->azimuth_offset, nb, &ok);
    if (spec->quasi_steady) {
        m->s.w_lift = dup(m, spec->w_lift, g, &ok);
        m->s.w_drag = dup(m, spec->w_drag, g, &ok);
        m->s.twist = dup(m, spec->twist, g, &ok);
        m->Lb = alloc(m, (size_t)nb * g * 3 * nc);
        m->spb = alloc(m, (size_t)nb * g * 3);
        m->sdb = alloc(m, (size_t)nb * g * 3);
        m->Lhb = alloc(m, (size_t)nb * 3 * 3 * g);
        m->Xb = alloc(m, (size_t)nb * n * g + 1);
        m->acsb = alloc(m, (size_t)nb * g * 3);
        m->aU = alloc(m, (size_t)nb * g * QS_N);
        m->Fqs = alloc(m, (size_t)nb * g * 3);
        m->aero_qs = alloc(m, nb);
        m->qs_tp = alloc(m, 2 * (size_t)g);
        if (!m->aero_qs || !m->qs_tp) ok = 0;
    }
    m->s.K_pitch = spec->pitch_stiffness ? dup(m, spec->K_pitch, 3 * nn, &ok) : NULL;
    m->Kb = alloc(m, nn);
    m->hubX = alloc(m, (size_t)nb * m->nblade * 4);
    m->vbx = alloc(m, nc);
    m->sp = alloc(m, (size_t)g * 3);
    m->sd = alloc(m, (size_t)g * 3);
    m->L = alloc(m, (size_t)g * 3 * nc);
    m->F = alloc(m, (size_t)g * 3);
    m->Mall = alloc(m, (size_t)nb * nc * nc);
    m->Qall = alloc(m, (size_t)nb * nc);
    m->aero = alloc(m, nb);
    m->X0 = alloc(m, m->nblade);
    m->X1 = alloc(m, m->nblade);
    m->ga_r0 = alloc(m, m->nblade);
    m->chol = alloc(m, (size_t)m->nblade * m->nblade);
    m->Dm = alloc(m, 2 * nn);                       /* and dK/dpitch as scratch */
    m->kin = alloc(m, (size_t)nb * KIN);
    m->A = alloc(m, (size_t)nb * 9);
    m->Adot = alloc(m, (size_t)nb * 9);
    m->Lall = alloc(m, (size_t)nb * g * 3 * nc);
    m->Fall = alloc(m, (size_t)nb * g * 3);
    m->sall = alloc(m, (size_t)nb * g * 3);
    m->Cyz = alloc(m, nn);
    if (!ok || m->alloc_failed) { rk_free(m); return NULL; }   /* every allocation so far, checked */
    /* the constant part of the elastic mass block: the y and z rows of J = S - e_x (H eta)^T */
    for (int gi = 0; gi < g; gi++) {
        const double *Sg = m->s.S + (size_t)gi * 3 * n;
        double mg = m->s.mass[gi];
        for (int a = 1; a < 3; a++)
            for (int i = 0; i < n; i++)
                for (int j = 0; j < n; j++) m->Cyz[i * n + j] += mg * Sg[a * n + i] * Sg[a * n + j];
    }
    size_t gs = (size_t)g;
    m->ST = alloc(m, 3 * n * gs);
    m->HJ = alloc(m, nn * gs);
    m->RT = alloc(m, 3 * n * gs);
    m->HEs = alloc(m, n * gs);
    m->HDs = alloc(m, n * gs);
    m->X = alloc(m, n * gs);
    m->mX = alloc(m, n * gs);
    m->s3 = alloc(m, 3 * gs);
    m->sd3 = alloc(m, 3 * gs);
    m->hdd = alloc(m, gs);
    m->F3 = alloc(m, 3 * gs);
    m->Lh = alloc(m, 3 * 3 * gs);
    m->mLh = alloc(m, 3 * 3 * gs);
    m->th3 = alloc(m, 3 * gs);
    m->thd3 = alloc(m, 3 * gs);
    m->wth = alloc(m, 3 * gs);
    if (m->alloc_failed) { rk_free(m); return NULL; }
    for (int gi = 0; gi < g; gi++)
        for (int a = 0; a < 3; a++)
            for (int j = 0; j < n; j++) {
                m->ST[((size_t)a * n + j) * gs + gi] = m->s.S[(size_t)gi * 3 * n + a * n + j];
                if (m->s.R) m->RT[((size_t)a * n + j) * gs + gi] = m->s.R[(size_t)gi * 3 * n + a * n + j];
            }
    for (int gi = 0; gi < g; gi++)
        for (int i = 0; i < n; i++)
            for (int j = 0; j < n; j++) m->HJ[((size_t)j * n + i) * gs + gi] = m->s.H[(size_t)gi * nn + i * n + j];
    m->mS1 = alloc(m, n + 1);
    m->mS2 = alloc(m, n + 1);
    if (m->alloc_failed) { rk_free(m); return NULL; }
    m->msum = 0.0;
    for (int gi = 0; gi < g; gi++) m->msum += m->s.mass[gi];
    for (int j = 0; j < n; j++) {
        double y = 0.0, z = 0.0;
        for (int gi = 0; gi < g; gi++) {
            y += m->s.mass[gi] * m->ST[((size_t)1 * n + j) * gs + gi];
            z += m->s.mass[gi] * m->ST[((size_t)2 * n + j) * gs + gi];
        }
        m->mS1[j] = y; m->mS2[j] = z;
    }
    if (!sparsity(m)) { rk_free(m); return NULL; }
    if (!rotation_invariants(m)) { rk_free(m); return NULL; }
    return m;
}

/* ------------------------------------------------------------------ small vector helpers */
static inline void crs(const double *a, const double *b, double *o)
{
    double o0 = a[1] * b[2] - a[2] * b[1], o1 = a[2] * b[0] - a[0] * b[2], o2 = a[0] * b[1] - a[1] * b[0];
    o[0] = o0; o[1] = o1; o[2] = o2;
}
static inline double dot3(const double *a, const double *b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

static inline __attribute__((always_inline)) double hsum4(v4d x) { return (x[0] + x[2]) + (x[1] + x[3]); }

/* the dot products over the g points: two vector sums (two addition chains in flight) and one
 * horizontal sum in registers (the compiler's omp-simd reduction went through the stack) */
static inline __attribute__((always_inline)) double dotn(const double *restrict a, const double *restrict b, int n)
{
    v4d s0 = {0, 0, 0, 0}, s1 = s0;
    int r = 0;
    for (; r + 8 <= n; r += 8) {
        s0 += load4(a + r) * load4(b + r);
        s1 += load4(a + r + 4) * load4(b + r + 4);
    }
    for (; r + 4 <= n; r += 4) s0 += load4(a + r) * load4(b + r);
    double x = hsum4(s0 + s1);
    for (; r < n; r++) x += a[r] * b[r];
    return x;
}

/* a0.b0 + a1.b1 + a2.b2 over n entries */
static inline __attribute__((always_inline)) double dot3n(const double *restrict a0, const double *restrict b0,
                                                          const double *restrict a1, const double *restrict b1,
                                                          const double *restrict a2, const double *restrict b2, int n)
{
    v4d s0 = {0, 0, 0, 0}, s1 = s0, s2 = s0;
    int r = 0;
    for (; r + 4 <= n; r += 4) {
        s0 += load4(a0 + r) * load4(b0 + r);
        s1 += load4(a1 + r) * load4(b1 + r);
        s2 += load4(a2 + r) * load4(b2 + r);
    }
    double x = hsum4(s0 + s1 + s2);
    for (; r < n; r++) x += a0[r] * b0[r] + a1[r] * b1[r] + a2[r] * b2[r];
    return x;
}

/* dot3n over the rows that mask says are nonzero (bit a: a_a); the others would add exact zeros */
static inline __attribute__((always_inline)) double dot3n_m(const double *restrict a0, const double *restrict b0,
                                                            const double *restrict a1, const double *restrict b1,
                                                            const double *restrict a2, const double *restrict b2,
                                                            int n, const int mask)
{
    v4d s0 = {0, 0, 0, 0}, s1 = s0, s2 = s0;
    int r = 0;
    for (; r + 4 <= n; r += 4) {
        if (mask & 1) s0 += load4(a0 + r) * load4(b0 + r);
        if (mask & 2) s1 += load4(a1 + r) * load4(b1 + r);
        if (mask & 4) s2 += load4(a2 + r) * load4(b2 + r);
    }
    double x = hsum4(s0 + s1 + s2);
    for (; r < n; r++)
        x += ((mask & 1) ? a0[r] * b0[r] : 0.0) + ((mask & 2) ? a1[r] * b1[r] : 0.0) + ((mask & 4) ? a2[r] * b2[r] : 0.0);
    return x;
}
static inline __attribute__((always_inline)) double dot3n_rows(const double *a0, const double *b0, const double *a1,
                                                               const double *b1, const double *a2, const double *b2,
                                                               int n, int mask)
{
    switch (mask & 7) {
    case 1: return dot3n_m(a0, b0, a1, b1, a2, b2, n, 1);
    case 2: return dot3n_m(a0, b0, a1, b1, a2, b2, n, 2);
    case 4: return dot3n_m(a0, b0, a1, b1, a2, b2, n, 4);
    case 0: return 0.0;
    default: return dot3n(a0, b0, a1, b1, a2, b2, n);
    }
}

/* skew(c)[i][k] = sum_j c_j eps_ijk : skew(c) s = c x s */
static inline __attribute__((always_inline)) void skew(const double *c, double *X)
{
    X[0] = 0; X[1] = -c[2]; X[2] = c[1];
    X[3] = c[2]; X[4] = 0; X[5] = -c[0];
    X[6] = -c[1]; X[7] = c[0]; X[8] = 0;
}

/* split q, v of blade b into phi, theta, eta, rates */
static void blade_coords(const rk_model *m, int b, const double *q, const double *v,
                         double *phi, double *theta, const double **eta, double *phid, double *thetad,
                         const double **etad)
{
    const double *qb = q + 1 + b * m->nblade, *vb = v + 1 + b * m->nblade;
    int k = 0;
    if (m->s.flap_free) { *phi = qb[0]; *phid = vb[0]; k = 1; } else { *phi = m->s.phi0; *phid = 0.0; }
    if (m->s.lag_free) { *theta = qb[k]; *thetad = vb[k]; k++; } else { *theta = m->s.theta0; *thetad = 0.0; }
    *eta = qb + k;
    *etad = vb + k;
}

/* frame vectors of blade b (RotorModel.kinematics, the vecs rows) */
static void frame(const rk_model *m, double betad, double phi, double theta, double phid, double thetad,
                  double *kn)
{
    double cph = cos(phi), sph = sin(phi), cth = cos(theta), sth = sin(theta);
    double *ex = kn + K_EX, *ey = kn + K_EY, *ez = kn + K_EZ, *e2 = kn + K_EY2, *om = kn + K_OM;
    ex[0] = cth * cph; ex[1] = -sph; ex[2] = sth * cph;
    ey[0] = cth * sph; ey[1] = cph; ey[2] = sth * sph;
    ez[0] = -sth; ez[1] = 0.0; ez[2] = cth;
    e2[0] = 0.0; e2[1] = 1.0; e2[2] = 0.0;
    kn[K_PHI] = phi; kn[K_TH] = theta; kn[K_PHID] = phid; kn[K_THD] = thetad;
    if (m->nh == 0) {
        for (int i = 0; i < 3; i++) { om[i] = betad * ey[i]; kn[K_OMD + i] = kn[K_EYD + i] = kn[K_EZD + i] = 0.0; }
        return;
    }
    double Om[3] = {phid * ez[0], phid * ez[1] + thetad, phid * ez[2]};
    for (int i = 0; i < 3; i++) om[i] = betad * ey[i] + Om[i];
    double t[3];
    crs(Om, ey, t);
    double *eyd = kn + K_EYD, *ezd = kn + K_EZD, *omd = kn + K_OMD;
    for (int i = 0; i < 3; i++) eyd[i] = -t[i];
    ezd[0] = -thetad * ez[2]; ezd[1] = 0.0; ezd[2] = thetad * ez[0];
    for (int i = 0; i < 3; i++) omd[i] = betad * eyd[i] + phid * ezd[i];
}

/* Gauss-point kinematics of one blade (RotorModel.kinematics), structure-of-arrays over the
 * g points: H eta, H eta', s, s', the hinge-like columns of L, a_c; eta, etad given.
 *   s   = x e_x + S eta - (1/2) (eta^T H eta) e_x          (stretch coordinates, docs/model.md)
 *   s'  = S eta' - (eta^T H eta') e_x
 *   L_c = k_c x s  (k_c = e^_y, e^_z, e_y of the hub and hinge columns; hub: - r e^_z)
 *   L_e = S - e_x (H eta)^T                                 (elastic columns, in X and ST)
 *   a_c = omega'_c x s + omega x (omega x s) + 2 omega x s' - e_x eta'^T H eta' - beta'^2 r e^_x
 * The AoS copies sp, sd (g 3) are kept for the aerodynamic power and the outputs; L (g 3 nc)
 * only when want_L is set. */
/* one block of combine2 over the coordinates J(0) .. J(nj - 1) */
#define COMBINE2_BLOCK(J, nj)                                                                        \
    do {                                                                                             \
        if (w == 16) {                                                                               \
            v4d e0 = {0, 0, 0, 0}, e1 = e0, e2 = e0, e3 = e0, d0 = e0, d1 = e0, d2 = e0, d3 = e0;    \
            for (int t = 0; t < (nj); t++) {                                                         \
                int j = (J);                                                                         \
                const double *Aj = A + (size_t)j * stride + k0;                                      \
                v4d h0 = load4(Aj), h1 = load4(Aj + 4), h2 = load4(Aj + 8), h3 = load4(Aj + 12);     \
                double e = x[j], d = y[j];                                                           \
                e0 += e * h0; e1 += e * h1; e2 += e * h2; e3 += e * h3;                              \
                d0 += d * h0; d1 += d * h1; d2 += d * h2; d3 += d * h3;                              \
            }                                                                                        \
            store4(ox + k0, e0); store4(ox + k0 + 4, e1); store4(ox + k0 + 8, e2); store4(ox + k0 + 12, e3); \
            store4(oy + k0, d0); store4(oy + k0 + 4, d1); store4(oy + k0 + 8, d2); store4(oy + k0 + 12, d3); \
        } else if (w == 4) {                                                                         \
            v4d e0 = {0, 0, 0, 0}, d0 = e0;                                                          \
            for (int t = 0; t < (nj); t++) {                                                         \
                int j = (J);                                                                         \
                v4d h0 = load4(A + (size_t)j * stride + k0);                                         \
                e0 += x[j] * h0; d0 += y[j] * h0;                                                    \
            }                                                                                        \
            store4(ox + k0, e0); store4(oy + k0, d0);                                                \
        } else {                                                                                     \
            double se = 0.0, sd = 0.0;                                                               \
            for (int t = 0; t < (nj); t++) {                                                         \
                int j = (J);                                                                         \
                double h = A[(size_t)j * stride + k0];                                               \
                se += x[j] * h; sd += y[j] * h;                                                      \
            }                                                                                        \
            ox[k0] = se; oy[k0] = sd;                                                                \
        }                                                                                            \
    } while (0)

/* ox[k] = sum_j x_j A[j stride + k], oy[k] = sum_j y_j A[j stride + k] over the plan's blocks of k
 * (A: n slabs): per block the sums over its coordinates in vector registers (one load of A per
 * two products, the order of j kept); a dense plan loops over j directly */
static inline __attribute__((always_inline)) void combine2(const double *restrict A, size_t stride,
                                                           const sparse_plan *pl, const double *x, const double *y,
                                                           double *restrict ox, double *restrict oy)
{
    for (int b = 0; b < pl->nblk; b++) {
        size_t k0 = (size_t)pl->start[b];
        int w = pl->len[b];
        if (pl->dense) {
            COMBINE2_BLOCK(t, pl->n);
        } else {
            const int32_t *jl = pl->j + pl->off[b];
            COMBINE2_BLOCK(jl[t], pl->off[b + 1] - pl->off[b]);
        }
    }
}

/* point_kinematics' sums at the points gi0 .. gi0 + w - 1 (w = 8, 4 or 1) over the coordinates
 * J(0) .. J(nj - 1) of the axis plan: PX_BLOCK the x axis (S_x and the foreshortening), PA_BLOCK the
 * y or z axis A.  A coordinate outside an axis' plan adds exact zeros to that axis' sums, so the sums
 * are those over every coordinate, in the same order */
#define PX_BLOCK(J, nj)                                                                              \
    do {                                                                                             \
        if (w == 8) {                                                                                \
            v4d a0 = load4(p->x + gi0), a4 = load4(p->x + gi0 + 4), z = {0, 0, 0, 0};                \
            v4d b0 = z, b4 = z, c = z, c4 = z;                                                       \
            for (int t = 0; t < (nj); t++) {                                                         \
                int j = (J);                                                                         \
                const double *hej = HE + (size_t)j * g + gi0, *hdj = HD + (size_t)j * g + gi0;       \
                const double *sj = m->ST + (size_t)j * g + gi0;                                      \
                double *Xj = X + (size_t)j * g + gi0;                                                \
                double e = eta[j], ed = etad[j];                                                     \
                v4d he = load4(hej), x0 = load4(sj), he4 = load4(hej + 4), x4 = load4(sj + 4);      \
                a0 += e * (x0 - 0.5 * he); a4 += e * (x4 - 0.5 * he4);                               \
                b0 += ed * (x0 - he); b4 += ed * (x4 - he4);                                         \
                c += ed * load4(hdj); c4 += ed * load4(hdj + 4);                                     \
                store4(Xj, x0 - he); store4(Xj + 4, x4 - he4);                                       \
            }                                                                                        \
            store4(s0 + gi0, a0); store4(d0 + gi0, b0); store4(hdd + gi0, c);                        \
            store4(s0 + gi0 + 4, a4); store4(d0 + gi0 + 4, b4); store4(hdd + gi0 + 4, c4);           \
        } else if (w == 4) {                                                                         \
            v4d a0 = load4(p->x + gi0), z = {0, 0, 0, 0}, b0 = z, c = z;                             \
            for (int t = 0; t < (nj); t++) {                                                         \
                int j = (J);                                                                         \
                v4d he = load4(HE + (size_t)j * g + gi0), hd = load4(HD + (size_t)j * g + gi0);      \
                v4d x0 = load4(m->ST + (size_t)j * g + gi0);                                         \
                double e = eta[j], ed = etad[j];                                                     \
                a0 += e * (x0 - 0.5 * he);                                                           \
                b0 += ed * (x0 - he);                                                                \
                c += ed * hd;                                                                        \
                store4(X + (size_t)j * g + gi0, x0 - he);                                            \
            }                                                                                        \
            store4(s0 + gi0, a0); store4(d0 + gi0, b0); store4(hdd + gi0, c);                        \
        } else {                                                                                     \
            int gi = gi0;                                                                            \
            double a0 = p->x[gi], b0 = 0.0, c = 0.0;                                                 \
            for (int t = 0; t < (nj); t++) {                                                         \
                int j = (J);                                                                         \
                double x0 = m->ST[(size_t)j * g + gi], he = HE[(size_t)j * g + gi];                  \
                double e = eta[j], ed = etad[j];                                                     \
                a0 += e * (x0 - 0.5 * he);                                                           \
                b0 += ed * (x0 - he);                                                                \
                c += ed * HD[(size_t)j * g + gi];                                                    \
                X[(size_t)j * g + gi] = x0 - he;                                                     \
            }                                                                                        \
            s0[gi] = a0; d0[gi] = b0; hdd[gi] = c;                                                   \
        }                                                                                            \
    } while (0)

#define PA_BLOCK(J, nj, A, sa, da)                                                                   \
    do {                                                                                             \
        const double *SA = m->ST + (size_t)(A) * gn;                                                 \
        if (w == 8) {                                                                                \
            v4d a1 = {0, 0, 0, 0}, b1 = a1, a5 = a1, b5 = a1;                                        \
            for (int t = 0; t < (nj); t++) {                                                         \
                int j = (J);                                                                         \
                const double *sj = SA + (size_t)j * g + gi0;                                         \
                v4d x1 = load4(sj), x5 = load4(sj + 4);                                              \
                double e = eta[j], ed = etad[j];                                                     \
                a1 += e * x1; a5 += e * x5;                                                          \
                b1 += ed * x1; b5 += ed * x5;                                                        \
            }                                                                                        \
            store4((sa) + gi0, a1); store4((da) + gi0, b1);                                          \
            store4((sa) + gi0 + 4, a5); store4((da) + gi0 + 4, b5);                                  \
        } else if (w == 4) {                                                                         \
            v4d a1 = {0, 0, 0, 0}, b1 = a1;                                                          \
            for (int t = 0; t < (nj); t++) {                                                         \
                int j = (J);                                                                         \
                v4d x1 = load4(SA + (size_t)j * g + gi0);                                            \
                a1 += eta[j] * x1;                                                                   \
                b1 += etad[j] * x1;                                                                  \
            }                                                                                        \
            store4((sa) + gi0, a1); store4((da) + gi0, b1);                                          \
        } else {                                                                                     \
            double a1 = 0.0, b1 = 0.0;                                                               \
            for (int t = 0; t < (nj); t++) {                                                         \
                int j = (J);                                                                         \
                double x1 = SA[(size_t)j * g + gi0];                                                 \
                a1 += eta[j] * x1;                                                                   \
                b1 += etad[j] * x1;                                                                  \
            }                                                                                        \
            (sa)[gi0] = a1; (da)[gi0] = b1;                                                          \
        }                                                                                            \
    } while (0)

RK_HOT RK_CONTRACT static void point_kinematics(rk_model *m, const double *kn, double betad, const double *eta, const double *etad)
{
    const rk_spec *p = &m->s;
    int g = p->g, n = p->n, nc = m->nc, nh1 = m->nh1;
    size_t gn = (size_t)g * n;
    double r = p->hub_radius;
    const double *ex = kn + K_EX, *ez = kn + K_EZ, *om = kn + K_OM, *omd = kn + K_OMD;
    double *restrict HE = m->HEs, *restrict HD = m->HDs;
    combine2(m->HJ, gn, m->plan_H, eta, etad, HE, HD);
    double *restrict s0 = m->s3, *restrict s1 = s0 + g, *restrict s2 = s1 + g;
    double *restrict d0 = m->sd3, *restrict d1 = d0 + g, *restrict d2 = d1 + g, *restrict hdd = m->hdd;
    double *restrict X = m->X;
    /* s = x + S eta - 1/2 eta^T H eta, s' = (S - H eta) eta', eta'^T H eta' and X = S_x - H eta: eight
     * points at a time with the sums over the coordinates in vector registers (the order of j kept),
     * each axis over the coordinates that enter it at those points (plan_p; X is zero elsewhere, as
     * the buffers were allocated, and stays so: a modal basis of pure directions has no x entries
     * for its torsion modes, and a lag mode no flap entries) */
    const sparse_plan *px = m->plan_p[0], *py = m->plan_p[1], *pz = m->plan_p[2];
    for (int blk = 0; blk < px->nblk; blk++) {
        int gi0 = px->start[blk], w = px->len[blk];
        if (px->dense) PX_BLOCK(t, n);
        else PX_BLOCK(px->j[px->off[blk] + t], px->off[blk + 1] - px->off[blk]);
        if (py->dense) PA_BLOCK(t, n, 1, s1, d1);
        else PA_BLOCK(py->j[py->off[blk] + t], py->off[blk + 1] - py->off[blk], 1, s1, d1);
        if (pz->dense) PA_BLOCK(t, n, 2, s2, d2);
        else PA_BLOCK(pz->j[pz->off[blk] + t], pz->off[blk + 1] - pz->off[blk], 2, s2, d2);
    }
    for (int c = 0; c < nh1; c++) {
        const double *k = kn + 3 * m->lrows[c];
        double *restrict L0 = m->Lh + (size_t)c * 3 * g, *restrict L1 = L0 + g, *restrict L2 = L1 + g;
        double o0 = c == 0 ? r * ez[0] : 0.0, o1 = c == 0 ? r * ez[1] : 0.0, o2 = c == 0 ? r * ez[2] : 0.0;
#pragma omp simd
        for (int gi = 0; gi < g; gi++) {
            L0[gi] = (k[1] * s2[gi] - k[2] * s1[gi]) - o0;
            L1[gi] = (k[2] * s0[gi] - k[0] * s2[gi]) - o1;
            L2[gi] = (k[0] * s1[gi] - k[1] * s0[gi]) - o2;
        }
    }
    /* a_c into F3 (blade_one turns it into the point forces) */
    double *restrict A0 = m->F3, *restrict A1 = A0 + g, *restrict A2 = A1 + g;
    double c0 = betad * betad * r * ex[0], c1 = betad * betad * r * ex[1], c2 = betad * betad * r * ex[2];
#pragma omp simd
    for (int gi = 0; gi < g; gi++) {
        double t10 = omd[1] * s2[gi] - omd[2] * s1[gi], t11 = omd[2] * s0[gi] - omd[0] * s2[gi],
               t12 = omd[0] * s1[gi] - omd[1] * s0[gi];
        double u0 = om[1] * s2[gi] - om[2] * s1[gi], u1 = om[2] * s0[gi] - om[0] * s2[gi],
               u2 = om[0] * s1[gi] - om[1] * s0[gi];
        double t30 = om[1] * u2 - om[2] * u1, t31 = om[2] * u0 - om[0] * u2, t32 = om[0] * u1 - om[1] * u0;
        double t20 = om[1] * d2[gi] - om[2] * d1[gi], t21 = om[2] * d0[gi] - om[0] * d2[gi],
               t22 = om[0] * d1[gi] - om[1] * d0[gi];
        A0[gi] = t10 + t30 + 2.0 * t20 - hdd[gi] - c0;
        A1[gi] = t11 + t31 + 2.0 * t21 - c1;
        A2[gi] = t12 + t32 + 2.0 * t22 - c2;
    }
    if (m->want_L || p->quasi_steady)   /* the outputs and the strip loads read s, s' by point */
        for (int gi = 0; gi < g; gi++) {
            double *sp = m->sp + 3 * gi, *sd = m->sd + 3 * gi;
            sp[0] = s0[gi]; sp[1] = s1[gi]; sp[2] = s2[gi];
            sd[0] = d0[gi]; sd[1] = d1[gi]; sd[2] = d2[gi];
        }
    if (m->want_L) {
        for (int gi = 0; gi < g; gi++) {
            double *Lg = m->L + (size_t)gi * 3 * nc;
            for (int a = 0; a < 3; a++) {
                for (int c = 0; c < nh1; c++) Lg[a * nc + c] = m->Lh[((size_t)c * 3 + a) * g + gi];
                for (int j = 0; j < n; j++)
                    Lg[a * nc + nh1 + j] = a == 0 ? X[(size_t)j * g + gi] : m->ST[((size_t)a * n + j) * g + gi];
            }
        }
    }
}

/* turned-inertia helpers (RotorModel._turn_linear / _turn_quadratic) */
static inline __attribute__((always_inline)) void turn_linear(const double *J, const double *m1, double *out)
{
    double X[9];
    skew(m1, X);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) out[3 * i + j] = X[3 * i + j] * J[j] - J[i] * X[3 * i + j];
}
static inline __attribute__((always_inline)) void turn_quadratic(const double *J, const double *M2, double *out)
{
    /* XJX_ij = sum_k J_k eps_kmi eps_knj M2_mn ; with X = [theta x] it is sum_g w (X^T J X).  The
     * nonzero terms of the sum, in its order (k, m, n); 0.0 + as the sum started from zero */
    out[0] = (0.0 + J[1] * M2[8]) + J[2] * M2[4];
    out[1] = 0.0 + -(J[2] * M2[3]);
    out[2] = 0.0 + -(J[1] * M2[6]);
    out[3] = 0.0 + -(J[2] * M2[1]);
    out[4] = (0.0 + J[0] * M2[8]) + J[2] * M2[0];
    out[5] = 0.0 + -(J[0] * M2[7]);
    out[6] = 0.0 + -(J[1] * M2[2]);
    out[7] = 0.0 + -(J[0] * M2[5]);
    out[8] = (0.0 + J[0] * M2[4]) + J[1] * M2[0];
    double tr = M2[0] + M2[4] + M2[8];
    double XXJ[9];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) XXJ[3 * i + j] = ((i == j ? tr : 0.0) - M2[3 * i + j]) * J[j];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) out[3 * i + j] -= 0.5 * (XXJ[3 * i + j] + XXJ[3 * j + i]);
}

static inline __attribute__((always_inline)) void matvec3(const double *A, const double *x, double *o)
{
    for (int i = 0; i < 3; i++) o[i] = A[3 * i] * x[0] + A[3 * i + 1] * x[1] + A[3 * i + 2] * x[2];
}

/* The sums of the turned inertia over the section rotations theta_g = R_g eta (rotary):
 * M2 = sum_g w theta theta^T, M2d0 = sum_g w theta' theta^T, and Q_e's share sum_g R_g^T (w_g P^T theta_g).
 * By the points: theta_g, theta'_g at every point (th3, thd3), then sums over the points; by the rotation
 * invariants (rotation_invariants): u_ab = C_ab eta, from which M2_ac = eta . u_ca,
 * M2d0_ac = eta' . u_ac (over the coordinates of the first axis) and Q_e's share sum_ab P_ba u_ab on
 * the coordinates of axis a */
static inline __attribute__((always_inline)) void turn_sums_points(rk_model *m, const double *eta, const double *etad,
                                                                   double *M2, double *M2d0)
{
    int n = m->s.n, g = m->s.g;
    size_t gs = (size_t)g;
    double *restrict th = m->th3, *restrict thd = m->thd3, *restrict wt = m->wth;
    const double *restrict w = m->s.weight;
    for (int a = 0; a < 3; a++)
        combine2(m->RT + (size_t)a * n * gs, gs, m->plan_R[a], eta, etad, th + a * gs, thd + a * gs);
    for (int a = 0; a < 3; a++)
#pragma omp simd
        for (int gi = 0; gi < g; gi++) wt[a * gs + gi] = w[gi] * th[a * gs + gi];
    for (int a = 0; a < 3; a++)
        for (int c = 0; c < 3; c++) {
            M2[3 * a + c] = dotn(wt + c * gs, th + a * gs, g);
            M2d0[3 * a + c] = dotn(wt + c * gs, thd + a * gs, g);
        }
}

static inline __attribute__((always_inline)) void turn_sums_invariants(rk_model *m, const double *eta,
                                                                       const double *etad, double *M2, double *M2d0)
{
    int n = m->s.n;
    for (int a = 0; a < 3; a++)
        for (int c = 0; c < 3; c++) {
            const double *C = m->Crot[3 * a + c];
            const int32_t *jc = m->rj[c];
            int na = m->nrj[a], nk = m->nrj[c];
            double *u = m->uab + (size_t)(3 * a + c) * n;
            for (int r = 0; r < na; r++) {
                double x = 0.0;
                for (int k = 0; k < nk; k++) x += C[(size_t)r * nk + k] * eta[jc[k]];
                u[r] = x;
            }
        }
    for (int a = 0; a < 3; a++)
        for (int c = 0; c < 3; c++) {
            const double *uca = m->uab + (size_t)(3 * c + a) * n, *uac = m->uab + (size_t)(3 * a + c) * n;
            double x = 0.0, y = 0.0;
            for (int r = 0; r < m->nrj[c]; r++) x += eta[m->rj[c][r]] * uca[r];
            for (int r = 0; r < m->nrj[a]; r++) y += etad[m->rj[a][r]] * uac[r];
            M2[3 * a + c] = x;
            M2d0[3 * a + c] = y;
        }
}

/* Qe += Q_e's share; after turn_sums_points (its th3 is overwritten with w_g P^T theta_g) */
static inline __attribute__((always_inline)) void turn_force_points(rk_model *m, const double *P, double *Qe)
{
    int n = m->s.n, g = m->s.g;
    size_t gs = (size_t)g;
    const double *restrict w = m->s.weight;
    double *restrict th = m->th3, *restrict t0 = th, *restrict t1 = th + gs, *restrict t2 = th + 2 * gs;
#pragma omp simd
    for (int gi = 0; gi < g; gi++) {
        double a0 = t0[gi], a1 = t1[gi], a2 = t2[gi];
        t0[gi] = w[gi] * (a0 * P[0] + a1 * P[3] + a2 * P[6]);
        t1[gi] = w[gi] * (a0 * P[1] + a1 * P[4] + a2 * P[7]);
        t2[gi] = w[gi] * (a0 * P[2] + a1 * P[5] + a2 * P[8]);
    }
    for (int j = 0; j < n; j++) {
        const double *R0 = m->RT + (size_t)j * gs, *R1 = R0 + (size_t)n * gs, *R2 = R1 + (size_t)n * gs;
        int lo = m->rlo[j], len = m->rhi[j] - lo;     /* the points where R_j is nonzero */
        Qe[j] += dot3n_rows(R0 + lo, th + lo, R1 + lo, th + gs + lo, R2 + lo, th + 2 * gs + lo, len, m->rmask[j]);
    }
}

/* Qe += Q_e's share; after turn_sums_invariants (its u_ab) */
static inline __attribute__((always_inline)) void turn_force_invariants(rk_model *m, const double *P, double *Qe)
{
    int n = m->s.n;
    double *qe = m->uab + 9 * (size_t)n;
    for (int j = 0; j < n; j++) qe[j] = 0.0;
    for (int a = 0; a < 3; a++)
        for (int r = 0; r < m->nrj[a]; r++) {
            const double *u = m->uab + (size_t)(3 * a) * n + r;
            qe[m->rj[a][r]] += P[a] * u[0] + P[3 + a] * u[n] + P[6 + a] * u[2 * (size_t)n];
        }
    for (int j = 0; j < n; j++) Qe[j] += qe[j];
}

/* rotary inertia of one blade (RotorModel._rotary): adds into M (nc, nc) and Q (nc) */
RK_HOT RK_CONTRACT static void rotary(rk_model *m, int b, const double *kn, double betad, const double *eta, const double *etad,
                   double *M, double *Q)
{
    const rk_spec *p = &m->s;
    int n = p->n, nc = m->nc, nh1 = m->nh1;
    const double *J = p->J, *wR = p->wR;
    double W = p->wsum;
    const double *Gh[3];
    for (int c = 0; c < nh1; c++) Gh[c] = kn + 3 * m->lrows[c];
    const double *om = kn + K_OM, *omd = kn + K_OMD;
    double phid = kn[K_PHID];
    /* M_hh, M_he */
    for (int i = 0; i < nh1; i++) {
        for (int j = 0; j < nh1; j++) {
            double x = 0.0;
            for (int a = 0; a < 3; a++) x += Gh[i][a] * J[a] * Gh[j][a];
            M[i * nc + j] += W * x;
        }
        for (int j = 0; j < n; j++) {
            double x = 0.0;
            for (int a = 0; a < 3; a++) x += Gh[i][a] * J[a] * wR[a * n + j];
            M[i * nc + nh1 + j] += x;
            M[(nh1 + j) * nc + i] += x;
        }
    }
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) M[(nh1 + i) * nc + nh1 + j] += p->RJR[i * n + j];
    double Jw[3], Jwd[3];
    for (int a = 0; a < 3; a++) {
        double x = 0.0;
        for (int j = 0; j < n; j++) x += etad[j] * wR[a * n + j];
        Jw[a] = J[a] * (W * om[a] + x);
        Jwd[a] = J[a] * omd[a];
    }
    double Z[3][3];
    const double *ex = kn + K_EX, *ey = kn + K_EY, *ez = kn + K_EZ, *eyd = kn + K_EYD, *ezd = kn + K_EZD;
    for (int a = 0; a < 3; a++) { Z[0][a] = -eyd[a]; Z[1][a] = betad * ex[a] - ezd[a]; }
    double u[3];
    for (int a = 0; a < 3; a++) u[a] = betad * ey[a] + phid * ez[a];
    Z[2][0] = -u[2]; Z[2][1] = -0.0; Z[2][2] = u[0];
    for (int c = 0; c < nh1; c++)
        Q[c] += dot3(Z[m->hrows[c]], Jw) - W * dot3(Gh[c], Jwd);
    for (int j = 0; j < n; j++) {
        double x = 0.0;
        for (int a = 0; a < 3; a++) x += Jwd[a] * wR[a * n + j];
        Q[nh1 + j] -= x;
    }
    if (!p->turning) return;
    /* _turned_inertia */
    double m1[3], m1d[3], M2[9], M2d0[9], M2d[9];
    for (int a = 0; a < 3; a++) {
        double x = 0.0, y = 0.0;
        for (int j = 0; j < n; j++) { x += eta[j] * wR[a * n + j]; y += etad[j] * wR[a * n + j]; }
        m1[a] = x; m1d[a] = y;
    }
    if (m->rot_inv) turn_sums_invariants(m, eta, etad, M2, M2d0);
    else turn_sums_points(m, eta, etad, M2, M2d0);
    for (int a = 0; a < 3; a++)
        for (int c = 0; c < 3; c++) M2d[3 * a + c] = M2d0[3 * a + c] + M2d0[3 * c + a];
    double *A = m->A + 9 * b, *Ad = m->Adot + 9 * b, tq[9];
    turn_linear(J, m1, A);
    turn_quadratic(J, M2, tq);
    for (int i = 0; i < 9; i++) A[i] += tq[i];
    turn_linear(J, m1d, Ad);
    turn_quadratic(J, M2d, tq);
    for (int i = 0; i < 9; i++) Ad[i] += tq[i];
    double Jo[3] = {J[0] * om[0], J[1] * om[1], J[2] * om[2]}, cc[3], So[9], SJo[9], P[9];
    crs(om, Jo, cc);
    skew(om, So);
    skew(Jo, SJo);
    double cr[9];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            double x = 0.0, y = 0.0;
            for (int k = 0; k < 3; k++) { x += So[3 * k + i] * J[k] * So[3 * k + j]; y += So[3 * k + i] * SJo[3 * k + j]; }
            P[3 * i + j] = x; cr[3 * i + j] = y;
        }
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) P[3 * i + j] -= 0.5 * (cr[3 * i + j] + cr[3 * j + i]);
    for (int j = 0; j < n; j++) {
        double x = 0.0;
        for (int a = 0; a < 3; a++) x += cc[a] * wR[a * n + j];
        Q[nh1 + j] -= x;
    }
    /* Q_e += sum_g R_g^T (w_g P^T theta_g) */
    if (m->rot_inv) turn_force_invariants(m, P, Q + nh1);
    else turn_force_points(m, P, Q + nh1);
    double GA[3][3];
    for (int c = 0; c < nh1; c++) matvec3(A, Gh[c], GA[c]);   /* A symmetric? use A^T G: (G A G^T)_ij = G_i . A G_j */
    for (int i = 0; i < nh1; i++)
        for (int j = 0; j < nh1; j++) M[i * nc + j] += dot3(Gh[i], GA[j]);
    double Ao[3], rt[3], t1[3], t2[3];
    matvec3(A, om, Ao);
    matvec3(A, omd, t1);
    matvec3(Ad, om, t2);
    for (int a = 0; a < 3; a++) rt[a] = t1[a] + t2[a];
    for (int c = 0; c < nh1; c++) Q[c] += dot3(Z[m->hrows[c]], Ao) - dot3(Gh[c], rt);
}

/* damping matrix at the rotor speed (BladeBasis.damping_at) */
static void damping_at(rk_model *m, double omega)
{
    const rk_spec *p = &m->s;
    size_t nn = (size_t)p->n * p->n;
    if (!p->has_d_rest || p->damping_speed <= 0) { memcpy(m->Dm, p->D, nn * sizeof(double)); return; }
    double s = sqrt(omega * omega) / p->damping_speed;
    for (size_t i = 0; i < nn; i++) m->Dm[i] = p->D_rest[i] + s * (p->D[i] - p->D_rest[i]);
}

/* ------------------------------------------------------------------ quasi-steady aerodynamics, elastic hub
 * rotor_fmu/aero.py (QuasiSteadyAero.loads, _inflow) and RotorModel.blade_terms /
 * _solve_elastic_hub / body_energies of rotor_fmu/rotor.py: the same formulas and decisions.
 * Kept apart from the inertial terms above: blade_one calls in here through a few hooks. */

/* the workspace of blade b: its own slot when the strip loads need every blade's kinematics
 * at once (quasi-steady), else the shared single-blade buffers */
static void use_slot(rk_model *m, int b)
{
    if (!m->Lb) return;
    const rk_spec *p = &m->s;
    size_t g3 = (size_t)p->g * 3;
    m->L = m->Lb + (size_t)b * g3 * m->nc;
    m->sp = m->spb + b * g3;
    m->sd = m->sdb + b * g3;
    m->Lh = m->Lhb + (size_t)b * 3 * g3;
    m->X = m->Xb + (size_t)b * p->n * p->g;
    m->F3 = m->acsb + b * g3;
}

/* elastic hub: the inertial x and z axes in blade b's hinged frame,
 * e_x^B = cos psi e^_x + sin psi e^_z, e_z^B = -sin psi e^_x + cos psi e^_z, as the hub columns
 * of L at every Gauss point, and the hub's velocity in the blade frame */
static void hub_columns(rk_model *m, int b, const double *q, const double *v, double *kn)
{
    const rk_spec *p = &m->s;
    int nc = m->nc, ncb = m->ncb, nq = m->nq;
    double psi = q[0] + p->azimuth_offset[b], cps = cos(psi), sps = sin(psi);
    double *Ex = kn + K_HX, *Ez = kn + K_HZ, *hv = kn + K_HV;
    const double *ex = kn + K_EX, *ez = kn + K_EZ;
    for (int a = 0; a < 3; a++) {
        Ex[a] = cps * ex[a] + sps * ez[a];
        Ez[a] = -sps * ex[a] + cps * ez[a];
        hv[a] = Ex[a] * v[nq - 2] + Ez[a] * v[nq - 1];
    }
    for (int gi = 0; gi < p->g; gi++) {
        double *Lg = m->L + (size_t)gi * 3 * nc;
        for (int a = 0; a < 3; a++) { Lg[a * nc + ncb] = Ex[a]; Lg[a * nc + ncb + 1] = Ez[a]; }
    }
}

/* the kinematics of blade b into the current workspace (RotorModel.kinematics) */
static void blade_kin(rk_model *m, int b, const double *q, const double *v)
{
    double phi, theta, phid, thetad;
    const double *eta, *etad;
    blade_coords(m, b, q, v, &phi, &theta, &eta, &phid, &thetad, &etad);
    double *kn = m->kin + b * KIN;
    frame(m, v[0], phi, theta, phid, thetad, kn);
    point_kinematics(m, kn, v[0], eta, etad);
    if (m->nhub) hub_columns(m, b, q, v, kn);
}

/* pitch theta_k = collective + cyclic_cos cos psi_k + cyclic_sin sin psi_k [rad] (RotorModel.blade_pitch) */
static double blade_pitch(const double *u, double psi)
{
    return u[9] + u[10] * cos(psi) + u[11] * sin(psi);
}

/* stiffness of blade b pitched by its theta_k (BladeBasis.stiffness_at) into m->Kb; with dK/dpitch
 * (stiffness_rate) into dK if given */
static void pitched_stiffness(rk_model *m, double pitch, double *dK)
{
    const rk_spec *p = &m->s;
    size_t nn = (size_t)p->n * p->n;
    const double *P0 = p->K_pitch, *Pc = P0 + nn, *Ps = Pc + nn;
    double c2 = cos(2 * pitch), s2 = sin(2 * pitch);
    for (size_t i = 0; i < nn; i++) m->Kb[i] = (p->K[i] - P0[i]) + c2 * Pc[i] + s2 * Ps[i];
    if (dK)
        for (size_t i = 0; i < nn; i++) dK[i] = 2.0 * (c2 * Ps[i] - s2 * Pc[i]);
}

/* the section forces of every strip at the induced velocity vi (QuasiSteadyAero.loads: strip);
 * thrust and d thrust / d vi; with F the point forces (nb, g, 3) in the blade frames */
static void qs_strip(rk_model *m, double vi, double *T, double *dT, double *F)
{
    const rk_spec *p = &m->s;
    int g = p->g, ng = m->alike ? g : p->nb * g;     /* alike: blade 0's points only */
    double half = 0.5 * p->air_density * p->chord, a = p->lift_slope, cd0 = p->drag_coefficient;
    double thrust = 0.0, dthrust = 0.0, *tp = m->qs_tp, *dtp = tp + g;
    for (int k = 0; k < ng; k++) {
        const double *w = m->aU + (size_t)k * QS_N;
        double wl = p->w_lift[k % g], wd = p->w_drag[k % g];
        double eyy = w[QS_EYY], eyz = w[QS_EYZ];
        double Uy = w[QS_U0Y] - vi * eyy, Uz = w[QS_U0Z] - vi * eyz;
        double U2 = Uy * Uy + Uz * Uz + 1e-30, Um = sqrt(U2);
        double alpha = w[QS_TH] - atan2(-Uy, Uz);
        double lift = half * a * wl * alpha * Um, drag = half * cd0 * wd * Um;
        double Fy = lift * Uz + drag * Uy, Fz = -lift * Uy + drag * Uz;
        double tk = Fy * eyy + Fz * eyz;
        if (m->alike) tp[k] = tk; else thrust += tk;
        double dUy = -eyy, dUz = -eyz;
        double dUm = (Uy * dUy + Uz * dUz) / Um, dal = (Uz * dUy - Uy * dUz) / (Um * Um);
        double dli = half * a * wl * (dal * Um + alpha * dUm), ddr = half * cd0 * wd * dUm;
        double dFy = dli * Uz + lift * dUz + ddr * Uy + drag * dUy;
        double dFz = -dli * Uy - lift * dUy + ddr * Uz + drag * dUz;
        double dtk = dFy * eyy + dFz * eyz;
        if (m->alike) dtp[k] = dtk; else dthrust += dtk;
        if (F) {
            double *f = F + 3 * (size_t)k;
            f[0] = 0.0; f[1] = Fy; f[2] = Fz;
            if (p->aero_rotation) {
                double c[3];
                crs(w + QS_SL, f, c);       /* back to the blade frame: F + th x F */
                for (int x = 0; x < 3; x++) f[x] += c[x];
            }
        }
    }
    for (int b = 0; m->alike && b < p->nb; b++)    /* the full sum's order, every blade's terms blade 0's */
        for (int k = 0; k < g; k++) { thrust += tp[k]; dthrust += dtp[k]; }
    *T = thrust;
    *dT = dthrust;
}

/* quasi-steady strip theory with uniform momentum inflow (QuasiSteadyAero.loads and _inflow), after
 * the kinematics of every blade are in their slots: the point forces Fqs, the air's power on each
 * blade, the thrust, torque and inflow; m->failed when the inflow does not converge */
static void qs_loads(rk_model *m, const double *u, const double *q, const double *v)
{
    const rk_spec *p = &m->s;
    int nb = p->nb, g = p->g, n = p->n;
    double betad = v[0], r = p->hub_radius, V = u[8];
    /* the air velocity relative to each section: U0 = -V_c e^_y - v_p, turned into the section */
    int ne = m->alike ? 1 : nb;   /* blades evaluated (blades_alike: blade 0 for all) */
    for (int b = 0; b < ne; b++) {
        use_slot(m, b);
        const double *kn = m->kin + b * KIN, *ey = kn + K_EY, *ez = kn + K_EZ, *om = kn + K_OM;
        double phi, theta, phid, thetad;
        const double *eta, *etad;
        blade_coords(m, b, q, v, &phi, &theta, &eta, &phid, &thetad, &etad);
        double pitch = blade_pitch(u, q[0] + p->azimuth_offset[b]);
        for (int gi = 0; gi < g; gi++) {
            double *w = m->aU + ((size_t)b * g + gi) * QS_N, *vel = w + QS_VEL, *sl = w + QS_SL;
            const double *s = m->sp + 3 * gi, *sd = m->sd + 3 * gi;
            double t[3], U0[3], eys[3];
            crs(om, s, t);
            for (int a = 0; a < 3; a++) {
                vel[a] = t[a] + sd[a] - betad * r * ez[a];
                if (m->nhub) vel[a] += kn[K_HV + a];
                U0[a] = -V * ey[a] - vel[a];
                eys[a] = ey[a];
            }
            double th = pitch + p->twist[gi];
            sl[0] = sl[1] = sl[2] = 0.0;
            if (p->aero_rotation) {
                const double *Rg = p->R + (size_t)gi * 3 * n;
                double rot[3];
                for (int a = 0; a < 3; a++) rot[a] = dotn(Rg + a * n, eta, n);   /* (torsion, -w', v') */
                th += rot[0];
                sl[1] = rot[1]; sl[2] = rot[2];
                double c[3], ce[3];
                crs(sl, U0, c);
                crs(sl, ey, ce);
                for (int a = 0; a < 3; a++) { U0[a] -= c[a]; eys[a] = ey[a] - ce[a]; }
            }
            w[QS_U0Y] = U0[1]; w[QS_U0Z] = U0[2]; w[QS_EYY] = eys[1]; w[QS_EYZ] = eys[2]; w[QS_TH] = th;
        }
    }
    /* the uniform induced velocity: Newton on T(v) - 2 rho A v |V + v| from the closed-form start */
    double rA2 = 2.0 * p->air_density * p->disk_area, vi = 0.0, T = 0.0, dT = 0.0;
    /* every evaluation leaves its point forces in Fqs: the last one, at the converged v, is the answer */
    if (rA2 == 0.0) {
        qs_strip(m, 0.0, &T, &dT, m->Fqs);
    } else {
        double tip = fabs(betad) * p->radius;
        double scale = fmax(fmax(tip, fabs(V)), 1.0);
        double B = p->tip_loss, coll = u[9];
        double k1 = p->sigma_a / 2 * coll * pow(B, 3.0) / 3, k2 = p->sigma_a / 2 * pow(B, 2.0) / 2;
        double lam_c = tip > 0 ? V / tip : 0.0;
        double bb = k2 - 2 * lam_c;
        double disc = bb * bb + 8 * fmax(k1, 0.0);
        vi = tip > 0 ? ((-bb + sqrt(disc)) / 4 - lam_c) * tip : 0.0;
        for (int it = 0;; it++) {
            if (it == 50) {
                m->failed = 1;
                snprintf(m->message, sizeof m->message,
                         "momentum inflow did not converge (climb_speed = %g m/s, rotor speed %g rad/s, last induced "
                         "velocity %g m/s): momentum theory holds in hover and climb", V, betad, vi);
                for (size_t k = 0; k < (size_t)nb * g * 3; k++) m->Fqs[k] = NAN;
                for (int b = 0; b < nb; b++) m->aero_qs[b] = NAN;
                m->qs_thrust = m->qs_torque = m->qs_vi = m->qs_lambda = m->qs_ct = NAN;
                return;
            }
            qs_strip(m, vi, &T, &dT, m->Fqs);
            double f = T - rA2 * vi * sqrt((V + vi) * (V + vi));
            if (fabs(f) <= 1e-12 * fmax(fabs(T), rA2 * scale * scale * 1e-6)) break;
            double slope = dT - rA2 * (fabs(V + vi) + vi * copysign(1.0, V + vi));
            if (slope >= -1e-12 * rA2 * scale) slope = -rA2 * scale;   /* downhill: T falls as v grows */
            double step = -f / slope, lim = 0.5 * scale;
            if (fabs(step) > lim) step = step * (lim / fabs(step));
            vi = vi + step;
        }
    }
    /* torque about the shaft and the air's power on each blade */
    double torque = 0.0, *tq = m->qs_tp;
    for (int b = 0; b < ne; b++) {
        use_slot(m, b);
        const double *kn = m->kin + b * KIN, *ex = kn + K_EX, *ey = kn + K_EY;
        double power = 0.0;
        for (int gi = 0; gi < g; gi++) {
            const double *F = m->Fqs + ((size_t)b * g + gi) * 3, *s = m->sp + 3 * gi;
            const double *vel = m->aU + ((size_t)b * g + gi) * QS_N + QS_VEL;
            double rp[3] = {s[0] + r * ex[0], s[1] + r * ex[1], s[2] + r * ex[2]}, c[3];
            crs(rp, F, c);
            double t = dot3(c, ey);
            if (m->alike) tq[gi] = t; else torque -= t;
            power += dot3(F, vel);
        }
        m->aero_qs[b] = power;
    }
    for (int b = 0; m->alike && b < nb; b++) {
        for (int gi = 0; gi < g; gi++) torque -= tq[gi];
        m->aero_qs[b] = m->aero_qs[0];
    }
    double tip_speed = sqrt(betad * p->radius * betad * p->radius);
    int nondim = tip_speed > 1e-9;
    m->qs_thrust = T;
    m->qs_torque = torque;
    m->qs_vi = vi;
    m->qs_lambda = nondim ? (V + vi) / tip_speed : 0.0;
    m->qs_ct = nondim && p->air_density > 0 ? T / (p->air_density * p->disk_area * (tip_speed * tip_speed)) : 0.0;
}

/* power of the hinge dampers and the structural damping of blade b (RotorModel._blade_damping_power) */
static double blade_damping_power(const rk_model *m, int b, const double *v)
{
    const rk_spec *p = &m->s;
    double phi, theta, phid, thetad;
    const double *eta, *etad;
    blade_coords(m, b, v, v, &phi, &theta, &eta, &phid, &thetad, &etad);
    double bd = 0.0;
    if (p->flap_free) bd += p->d_flap * phid * phid;
    if (p->lag_free) bd += p->d_lag * thetad * thetad;
    if (p->has_damping) {
        int n = p->n;
        double x = 0.0;
        for (int j = 0; j < n; j++) {
            double y = 0.0;
            for (int i = 0; i < n; i++) y += etad[i] * m->Dm[i * n + j];
            x += y * etad[j];
        }
        bd += x;
    }
    return bd;
}

/* A x = r for a small (k <= 3) system, partial pivoting (A, r overwritten) */
static void small_solve(double *A, double *r, int k)
{
    for (int c = 0; c < k; c++) {
        int piv = c;
        for (int i = c + 1; i < k; i++) if (fabs(A[i * 3 + c]) > fabs(A[piv * 3 + c])) piv = i;
        if (piv != c) {
            for (int j = 0; j < k; j++) { double t = A[c * 3 + j]; A[c * 3 + j] = A[piv * 3 + j]; A[piv * 3 + j] = t; }
            double t = r[c]; r[c] = r[piv]; r[piv] = t;
        }
        for (int i = c + 1; i < k; i++) {
            double l = A[i * 3 + c] / A[c * 3 + c];
            for (int j = c; j < k; j++) A[i * 3 + j] -= l * A[c * 3 + j];
            r[i] -= l * r[c];
        }
    }
    for (int i = k - 1; i >= 0; i--) {
        double x = r[i];
        for (int j = i + 1; j < k; j++) x -= A[i * 3 + j] * r[j];
        r[i] = x / A[i * 3 + i];
    }
}

RK_HOT static int block_factor(rk_model *m, const double *Mb);
RK_HOT static void block_solve(rk_model *m, double *x);
RK_HOT static void block_solve2(rk_model *m, double *restrict x, double *restrict y);

/* RotorModel._solve_elastic_hub after all_blades(): the hub coordinates h = (beta, x, z) couple to
 * every blade (columns 0, ncb, ncb + 1 of its block); the blades' blocks solved one by one and h by
 * the Schur complement of the 3x3 (torque drive) or 2x2 (speed drive) hub block */
static void solve_elastic_hub(rk_model *m, const double *u, const double *q, const double *v, double *a,
                              double *powers, double *hub_torque)
{
    const rk_spec *p = &m->s;
    int nb = p->nb, nc = m->nc, nbl = m->nblade, ncb = m->ncb, nq = m->nq;
    int hub[3] = {0, ncb, ncb + 1};
    double hq[3] = {q[0], q[nq - 2], q[nq - 1]}, hd[3] = {v[0], v[nq - 2], v[nq - 1]};
    double H[9] = {0}, Qh[3] = {0, 0, 0};
    for (int b = 0; b < nb; b++) {
        const double *Mb = m->Mall + (size_t)b * nc * nc, *Qb = m->Qall + (size_t)b * nc;
        for (int i = 0; i < 3; i++) {
            Qh[i] += Qb[hub[i]];
            for (int j = 0; j < 3; j++) H[3 * i + j] += Mb[hub[i] * nc + hub[j]];
        }
    }
    H[0] += p->hub_inertia;
    H[4] += p->support_mass;
    H[8] += p->support_mass;
    double kx = p->support_stiffness_x, kz = p->support_stiffness_z, cx = p->support_damping_x,
           cz = p->support_damping_z;
    Qh[0] -= p->d_shaft * hd[0];
    Qh[1] -= kx * hq[1] + cx * hd[1];
    Qh[2] -= kz * hq[2] + cz * hd[2];
    int speed = p->drive != 0;
    double torque = 0.0, fixed = 0.0;
    if (!speed) { torque = u[0]; Qh[0] = Qh[0] + torque; } else fixed = u[6];
    int f0 = speed ? 1 : 0, nf = 3 - f0;       /* free hub coordinates f0..2 */
    double S[9], rh[3];
    for (int i = 0; i < nf; i++) {
        rh[i] = Qh[f0 + i] - (speed ? H[3 * (f0 + i)] * fixed : 0.0);
        for (int j = 0; j < nf; j++) S[3 * i + j] = H[3 * (f0 + i) + f0 + j];
    }
    double nan = NAN;
    for (int b = 0; b < nb; b++) {
        const double *Mb = m->Mall + (size_t)b * nc * nc, *Qb = m->Qall + (size_t)b * nc;
        double *X = m->hubX + (size_t)b * nbl * 4;      /* columns: rhs, then the free hub columns of G */
        if (!nbl) continue;
        for (int i = 0; i < nbl; i++) {
            const double *row = Mb + (size_t)(1 + i) * nc;
            X[i] = Qb[1 + i] - (speed ? row[0] * fixed : 0.0);
            for (int c = 0; c < nf; c++) X[(1 + c) * nbl + i] = row[hub[f0 + c]];
        }
        if (block_factor(m, Mb)) for (int c = 0; c <= nf; c++) block_solve(m, X + c * nbl);
        else for (int i = 0; i < nbl * (nf + 1); i++) X[i] = nan;
        for (int fi = 0; fi < nf; fi++) {
            double x0 = 0.0;
            for (int i = 0; i < nbl; i++) x0 += Mb[(size_t)(1 + i) * nc + hub[f0 + fi]] * X[i];
            rh[fi] -= x0;
            for (int gj = 0; gj < nf; gj++) {
                double x = 0.0;
                for (int i = 0; i < nbl; i++) x += Mb[(size_t)(1 + i) * nc + hub[f0 + fi]] * X[(1 + gj) * nbl + i];
                S[3 * fi + gj] -= x;
            }
        }
    }
    small_solve(S, rh, nf);
    double hdd[3];
    hdd[0] = fixed;
    for (int i = 0; i < nf; i++) hdd[f0 + i] = rh[i];
    for (int b = 0; b < nb; b++) {
        const double *X = m->hubX + (size_t)b * nbl * 4;
        double *ak = a + 1 + b * nbl;
        for (int i = 0; i < nbl; i++) {
            double x = X[i];
            for (int c = 0; c < nf; c++) x -= X[(1 + c) * nbl + i] * rh[c];
            ak[i] = x;
        }
    }
    if (speed) {
        /* the drive's torque: the hub rotation row with the accelerations known */
        double s = H[0] * hdd[0] + H[1] * hdd[1] + H[2] * hdd[2];
        for (int b = 0; b < nb; b++) {
            const double *Mb = m->Mall + (size_t)b * nc * nc, *ak = a + 1 + b * nbl;
            for (int i = 0; i < nbl; i++) s += Mb[(size_t)(1 + i) * nc] * ak[i];
        }
        torque = s - Qh[0];
    }
    a[0] = hdd[0];
    a[nq - 2] = hdd[1];
    a[nq - 1] = hdd[2];
    for (int i = 0; i < 3; i++) m->hub_acc[i] = hdd[i];
    *hub_torque = torque;
    if (!powers) return;
    double aero_sum = 0.0, damp_sum = 0.0;
    for (int b = 0; b < nb; b++) aero_sum += m->aero[b];
    for (int b = 0; b < nb; b++) {
        const double *Mb = m->Mall + (size_t)b * nc * nc, *Qb = m->Qall + (size_t)b * nc, *ak = a + 1 + b * nbl;
        double bd = blade_damping_power(m, b, v), joint = 0.0;
        for (int h = 0; h < 3; h++) {
            double f = 0.0;
            for (int j = 0; j < 3; j++) f += Mb[hub[h] * nc + hub[j]] * hdd[j];
            for (int i = 0; i < nbl; i++) f += Mb[(size_t)(1 + i) * nc + hub[h]] * ak[i];
            joint += (f - Qb[hub[h]]) * hd[h];
        }
        powers[2 + b] = joint + m->aero[b] - bd;
        if (p->quasi_steady) powers[2 + nb + b] = m->aero[b];
        damp_sum += bd;
    }
    powers[0] = torque * hd[0] + aero_sum;
    powers[1] = p->d_shaft * hd[0] * hd[0] + (cx * hd[1] * hd[1] + cz * hd[2] * hd[2]) + damp_sum;
}

/* For one elastic coordinate j, over its points lo .. lo + len - 1: out[c] = sum_g mL_c . (X_j, S_y,j, S_z,j)
 * for the hub columns c < nh1 (M_he), out[3] = sum_g F . (X_j, S_y,j, S_z,j) (Q_e); one pass, the
 * coordinate's rows loaded once for the four sums.  mask (a constant: the switch of row_sums
 * compiles one version per mask): the rows that are nonzero somewhere (bit 0 X_j, 1 S_y,j, 2 S_z,j);
 * the others would add exact zeros */
static inline __attribute__((always_inline)) void elastic_row_sums(const double *mLh, size_t gs, int nh1,
                                                                   const double *F0, const double *F1,
                                                                   const double *F2, const double *x0,
                                                                   const double *x1, const double *x2, int lo,
                                                                   int len, const int mask, double *out)
{
    const double *L[3][3];
    for (int c = 0; c < 3; c++)
        for (int a = 0; a < 3; a++) L[c][a] = mLh + ((size_t)(c < nh1 ? c : 0) * 3 + a) * gs + lo;
    F0 += lo; F1 += lo; F2 += lo;
    const int r0 = mask & 1, r1 = mask & 2, r2 = mask & 4;
    v4d z = {0, 0, 0, 0}, s0 = z, s1 = z, s2 = z, sq = z;
    int r = 0;
    for (; r + 4 <= len; r += 4) {
        v4d y0 = z, y1 = z, y2 = z;
        if (r0) y0 = load4(x0 + r);
        if (r1) y1 = load4(x1 + r);
        if (r2) y2 = load4(x2 + r);
        if (r0) sq += y0 * load4(F0 + r);
        if (r1) sq += y1 * load4(F1 + r);
        if (r2) sq += y2 * load4(F2 + r);
        if (r0) s0 += y0 * load4(L[0][0] + r);
        if (r1) s0 += y1 * load4(L[0][1] + r);
        if (r2) s0 += y2 * load4(L[0][2] + r);
        if (r0) s1 += y0 * load4(L[1][0] + r);
        if (r1) s1 += y1 * load4(L[1][1] + r);
        if (r2) s1 += y2 * load4(L[1][2] + r);
        if (r0) s2 += y0 * load4(L[2][0] + r);
        if (r1) s2 += y1 * load4(L[2][1] + r);
        if (r2) s2 += y2 * load4(L[2][2] + r);
    }
    double t0 = hsum4(s0), t1 = hsum4(s1), t2 = hsum4(s2), tq = hsum4(sq);
    for (; r < len; r++) {
        double a0 = r0 ? x0[r] : 0.0, a1 = r1 ? x1[r] : 0.0, a2 = r2 ? x2[r] : 0.0;
        tq += (r0 ? a0 * F0[r] : 0.0) + (r1 ? a1 * F1[r] : 0.0) + (r2 ? a2 * F2[r] : 0.0);
        t0 += (r0 ? a0 * L[0][0][r] : 0.0) + (r1 ? a1 * L[0][1][r] : 0.0) + (r2 ? a2 * L[0][2][r] : 0.0);
        t1 += (r0 ? a0 * L[1][0][r] : 0.0) + (r1 ? a1 * L[1][1][r] : 0.0) + (r2 ? a2 * L[1][2][r] : 0.0);
        t2 += (r0 ? a0 * L[2][0][r] : 0.0) + (r1 ? a1 * L[2][1][r] : 0.0) + (r2 ? a2 * L[2][2][r] : 0.0);
    }
    out[0] = t0; out[1] = t1; out[2] = t2; out[3] = tq;
}

/* elastic_row_sums with its mask as a constant, one version per case */
static inline __attribute__((always_inline)) void row_sums(const double *mLh, size_t gs, int nh1, const double *F0,
                                                           const double *F1, const double *F2, const double *x0,
                                                           const double *x1, const double *x2, int lo, int len,
                                                           int mask, double *out)
{
#define ROW_SUMS_CASE(k) case k: elastic_row_sums(mLh, gs, nh1, F0, F1, F2, x0, x1, x2, lo, len, k, out); break
    switch (mask & 7) {
        ROW_SUMS_CASE(1); ROW_SUMS_CASE(2); ROW_SUMS_CASE(3); ROW_SUMS_CASE(4);
        ROW_SUMS_CASE(5); ROW_SUMS_CASE(6); ROW_SUMS_CASE(7);
        default: out[0] = out[1] = out[2] = out[3] = 0.0;
    }
#undef ROW_SUMS_CASE
}

/* out[k] = a . b_k over n entries for four rows b_k anywhere: one pass over a, a vector sum per row */
static inline __attribute__((always_inline)) void dotn4g(const double *restrict a, const double *b0,
                                                         const double *b1, const double *b2, const double *b3,
                                                         int n, double *out)
{
    v4d z = {0, 0, 0, 0}, s0 = z, s1 = z, s2 = z, s3 = z;
    int r = 0;
    for (; r + 4 <= n; r += 4) {
        v4d x = load4(a + r);
        s0 += x * load4(b0 + r); s1 += x * load4(b1 + r); s2 += x * load4(b2 + r); s3 += x * load4(b3 + r);
    }
    double t0 = hsum4(s0), t1 = hsum4(s1), t2 = hsum4(s2), t3 = hsum4(s3);
    for (; r < n; r++) { t0 += a[r] * b0[r]; t1 += a[r] * b1[r]; t2 += a[r] * b2[r]; t3 += a[r] * b3[r]; }
    out[0] = t0; out[1] = t1; out[2] = t2; out[3] = t3;
}

/* M = sum_g m_g L^T L (upper triangle), Q = sum_g L^T F of blade_one; sparse: the elastic
 * columns' sums run over the points where those columns are nonzero (a finite-element basis).
 * Called with a constant sparse, so the dense (modal) version keeps its fixed-length loops. */
static inline __attribute__((always_inline)) void mass_sums(rk_model *m, const double *kn, double *M, double *Q,
                                                            const int sparse)
{
    const rk_spec *p = &m->s;
    int g = p->g, n = p->n, nc = m->nc, nh1 = m->nh1;
    size_t gs = (size_t)g, gn = gs * n;
    const double *F0 = m->F3, *F1 = F0 + g, *F2 = F1 + g, *mass = p->mass;
    int ncb = m->ncb, nhub = m->nhub;
    const double *Eh[2] = {kn + K_HX, kn + K_HZ};
    for (int c = 0; c < nh1; c++)
        for (int a = 0; a < 3; a++) {
            const double *restrict l = m->Lh + ((size_t)c * 3 + a) * gs;
            double *restrict ml = m->mLh + ((size_t)c * 3 + a) * gs;
#pragma omp simd
            for (int gi = 0; gi < g; gi++) ml[gi] = mass[gi] * l[gi];
        }
    for (int t = 0; t < m->nx; t++) {   /* the others' m X_j stay zero, as allocated */
        int j = m->xlist[t];
        const double *restrict x = m->X + j * gs;
        double *restrict mx = m->mX + j * gs;
#pragma omp simd
        for (int gi = 0; gi < g; gi++) mx[gi] = mass[gi] * x[gi];
    }
    const int32_t *ylo = m->ylo, *yhi = m->yhi, *xlo = m->xlo, *xhi = m->xhi;
    double Fsum[3] = {0, 0, 0};
    if (nhub)
        for (int gi = 0; gi < g; gi++) { Fsum[0] += F0[gi]; Fsum[1] += F1[gi]; Fsum[2] += F2[gi]; }
    for (int c = 0; c < nh1; c++) {
        const double *L0 = m->Lh + (size_t)c * 3 * gs, *mL0 = m->mLh + (size_t)c * 3 * gs;
        Q[c] = dot3n(L0, F0, L0 + gs, F1, L0 + 2 * gs, F2, g);
        for (int d = c; d < nh1; d++) {
            const double *Ld = m->Lh + (size_t)d * 3 * gs;
            M[c * nc + d] = dot3n(mL0, Ld, mL0 + gs, Ld + gs, mL0 + 2 * gs, Ld + 2 * gs, g);
        }
        if (nhub) {
            double ms[3];
            for (int a = 0; a < 3; a++) {
                double x = 0.0;
                for (int gi = 0; gi < g; gi++) x += mL0[a * gs + gi];
                ms[a] = x;
            }
            for (int h = 0; h < nhub; h++) M[c * nc + ncb + h] = dot3(ms, Eh[h]);
        }
    }
    for (int i = 0; i < n; i++) {
        /* M_he and Q_e over the points where X_i, S_y,i or S_z,i is nonzero */
        const double *S1 = m->ST + gn + i * gs, *S2 = S1 + gn, *xi = m->X + i * gs;
        int lo = sparse ? ylo[i] : 0, len = sparse ? yhi[i] - lo : g;
        double rs[4];
        row_sums(m->mLh, gs, nh1, F0, F1, F2, xi + lo, S1 + lo, S2 + lo, lo, len, m->smask[i], rs);
        for (int c = 0; c < nh1; c++) M[c * nc + nh1 + i] = rs[c];
        Q[nh1 + i] = rs[3];
        const double *mxi = m->mX + i * gs;
        if (sparse)
            for (int j = i; j < n; j++) {      /* over the points where X_i and X_j are nonzero */
                int l0 = xlo[i] > xlo[j] ? xlo[i] : xlo[j];
                int l1 = xhi[i] < xhi[j] ? xhi[i] : xhi[j];
                M[(nh1 + i) * nc + nh1 + j] = (l1 > l0 ? dotn(mxi + l0, m->X + j * gs + l0, l1 - l0) : 0.0)
                                              + m->Cyz[i * n + j];
            }
        else                                   /* the products of m X_i and X_j follow below */
            for (int j = i; j < n; j++) M[(nh1 + i) * nc + nh1 + j] = m->Cyz[i * n + j];
        if (nhub) {
            double mx = 0.0;
            for (int gi = 0; gi < g; gi++) mx += mxi[gi];
            for (int h = 0; h < nhub; h++)
                M[(nh1 + i) * nc + ncb + h] = mx * Eh[h][0] + m->mS1[i] * Eh[h][1] + m->mS2[i] * Eh[h][2];
        }
    }
    if (!sparse) {
        /* every point: sum_g m X_i X_j for the coordinates whose X is nonzero (xlist, increasing),
         * four columns per pass over m X_i; the other entries are Cyz alone */
        const int32_t *xl = m->xlist;
        int nx = m->nx;
        for (int a = 0; a < nx; a++) {
            int i = xl[a];
            const double *mxi = m->mX + i * gs;
            double *Mi = M + (size_t)(nh1 + i) * nc + nh1;
            int b = a;
            for (; b + 4 <= nx; b += 4) {
                double d4[4];
                dotn4g(mxi, m->X + xl[b] * gs, m->X + xl[b + 1] * gs, m->X + xl[b + 2] * gs, m->X + xl[b + 3] * gs,
                       g, d4);
                for (int k = 0; k < 4; k++) Mi[xl[b + k]] += d4[k];
            }
            for (; b < nx; b++) Mi[xl[b]] += dotn(mxi, m->X + xl[b] * gs, g);
        }
    }
    for (int h = 0; h < nhub; h++) {
        Q[ncb + h] = dot3(Eh[h], Fsum);
        for (int k = h; k < nhub; k++) M[(ncb + h) * nc + ncb + k] = m->msum * dot3(Eh[h], Eh[k]);
    }
}

/* one blade: M (nc nc), Q (nc), aero power; kinematics left in the workspace */
RK_HOT RK_NOINLINE RK_CONTRACT static void blade_one(rk_model *m, int b, const double *u, const double *q, const double *v,
                      double *M, double *Q, double *aero_power, int inertial_only)
{
    const rk_spec *p = &m->s;
    int g = p->g, n = p->n, nc = m->nc, nh1 = m->nh1;
    double phi, theta, phid, thetad;
    const double *eta, *etad;
    double betad = v[0];
    blade_coords(m, b, q, v, &phi, &theta, &eta, &phid, &thetad, &etad);
    double *kn = m->kin + b * KIN;
    if (!m->pre_kin) {
        frame(m, betad, phi, theta, phid, thetad, kn);
        point_kinematics(m, kn, betad, eta, etad);
        if (m->nhub) hub_columns(m, b, q, v, kn);
    }
    const double *ey = kn + K_EY, *ez = kn + K_EZ;
    double lift = u[2], drag = u[3];
    int loaded = !inertial_only && (u[2] != 0.0 || u[3] != 0.0 || u[4] != 0.0 || u[5] != 0.0);
    if (u[4] != 0.0 || u[5] != 0.0) {
        double psi = q[0] + p->azimuth_offset[b];
        lift = u[2] + u[4] * cos(psi) + u[5] * sin(psi);
    }
    double grav = inertial_only ? 0.0 : u[7];
    double Fdir[3] = {lift * ey[0] + drag * ez[0], lift * ey[1] + drag * ez[1], lift * ey[2] + drag * ez[2]};
    /* point forces F = -m a_c + aero + gravity (+ the quasi-steady strip loads); F3 holds a_c
     * on entry */
    {
        double *restrict F0 = m->F3, *restrict F1 = F0 + g, *restrict F2 = F1 + g;
        const double *restrict mass = p->mass, *restrict aw = p->aero_w;
        double fa0 = loaded ? Fdir[0] : 0.0, fa1 = loaded ? Fdir[1] : 0.0, fa2 = loaded ? Fdir[2] : 0.0;
        double gr0 = grav * ey[0], gr1 = grav * ey[1], gr2 = grav * ey[2];
#pragma omp simd
        for (int gi = 0; gi < g; gi++) {
            F0[gi] = -mass[gi] * F0[gi] + aw[gi] * fa0 - gr0 * mass[gi];
            F1[gi] = -mass[gi] * F1[gi] + aw[gi] * fa1 - gr1 * mass[gi];
            F2[gi] = -mass[gi] * F2[gi] + aw[gi] * fa2 - gr2 * mass[gi];
        }
        if (m->pre_kin) {   /* the quasi-steady strip loads (qs_loads) */
            const double *Fq = m->Fqs + (size_t)b * g * 3;
            for (int gi = 0; gi < g; gi++) { F0[gi] += Fq[3 * gi]; F1[gi] += Fq[3 * gi + 1]; F2[gi] += Fq[3 * gi + 2]; }
        }
        if (m->want_L)                  /* kept for the outputs */
            for (int gi = 0; gi < g; gi++) {
                double *F = m->F + 3 * gi;
                F[0] = F0[gi]; F[1] = F1[gi]; F[2] = F2[gi];
            }
    }
    /* M = sum_g m_g L^T L (upper triangle, mirrored), Q = sum_g L^T F (blade_terms): dot
     * products over the g points; the y, z rows of the elastic columns are the constant S,
     * whose elastic-elastic block is Cyz.  The elastic hub's columns are the inertial x, z
     * axes, the same at every point: their entries are sums over the points. */
    if (m->full_ranges) mass_sums(m, kn, M, Q, 0);
    else mass_sums(m, kn, M, Q, 1);
    for (int i = 0; i < nc; i++)
        for (int j = i + 1; j < nc; j++) M[j * nc + i] = M[i * nc + j];
    if (p->has_rotary) rotary(m, b, kn, betad, eta, etad, M, Q);
    if (!inertial_only) {
        const double *Ks = p->K;
        if (p->pitch_stiffness) {
            /* pitched sections: K(theta_k), and -dV/dbeta = -1/2 eta^T dK/dtheta eta dtheta/dpsi */
            double psi = q[0] + p->azimuth_offset[b], pitch = blade_pitch(u, psi);
            int cyc = u[10] != 0.0 || u[11] != 0.0;
            double *dK = m->Dm + (size_t)n * n;   /* scratch after the damping matrix */
            pitched_stiffness(m, pitch, cyc ? dK : NULL);
            Ks = m->Kb;
            if (cyc) {
                double dth = -u[10] * sin(psi) + u[11] * cos(psi), x = 0.0;
                for (int i = 0; i < n; i++) x += eta[i] * dotn(dK + (size_t)i * n, eta, n);
                Q[0] -= 0.5 * dth * x;
            }
        }
        for (int i = 0; i < n; i++) {
            double x = 0.0;
            for (int j = 0; j < n; j++) x += Ks[i * n + j] * eta[j];
            Q[nh1 + i] -= x;
        }
        if (p->has_damping) {
            for (int i = 0; i < n; i++) {
                double x = 0.0;
                for (int j = 0; j < n; j++) x += m->Dm[i * n + j] * etad[j];
                Q[nh1 + i] -= x;
            }
        }
        int j = 1;
        if (p->flap_free) { Q[j] -= p->k_flap * phi + p->d_flap * phid; j++; }
        if (p->lag_free) Q[j] -= p->k_lag * theta + p->d_lag * thetad;
    }
    if (loaded) {
        /* v = omega x s + s' - beta' r e^_z, weighted by aero_w */
        double vel[3] = {0, 0, 0};
        const double *om = kn + K_OM;
        if (m->pre_kin) {               /* the strip loads' kinematics, in the blade's slot */
            for (int gi = 0; gi < g; gi++) {
                double t[3];
                crs(om, m->sp + 3 * gi, t);
                double w = p->aero_w[gi];
                for (int a = 0; a < 3; a++) vel[a] += w * (t[a] + m->sd[3 * gi + a] - betad * p->hub_radius * ez[a]);
            }
        } else {                        /* omega x sum w s + sum w s' - beta' r (sum w) e^_z */
            const double *aw = p->aero_w;
            double ws = 0.0, S[3], D[3], t[3];
            for (int gi = 0; gi < g; gi++) ws += aw[gi];
            for (int a = 0; a < 3; a++) { S[a] = dotn(aw, m->s3 + a * g, g); D[a] = dotn(aw, m->sd3 + a * g, g); }
            crs(om, S, t);
            for (int a = 0; a < 3; a++) vel[a] = (t[a] + D[a]) - betad * p->hub_radius * ws * ez[a];
        }
        if (m->nhub) {
            double ws = 0.0;
            for (int gi = 0; gi < g; gi++) ws += p->aero_w[gi];
            for (int a = 0; a < 3; a++) vel[a] += ws * kn[K_HV + a];
        }
        *aero_power = dot3(Fdir, vel);
    } else {
        *aero_power = 0.0;
    }
    if (m->pre_kin) *aero_power += m->aero_qs[b];
}

/* Are the blades' equations the same?  Each blade's terms are a function of its own coordinates
 * and rates, the hub's rate, the inputs and the data every blade shares; the blade's azimuth
 * enters only through the cyclic inputs (lift and, for pitched sections or strip loads, pitch) and
 * the elastic hub's axes.  Without those, blades whose coordinates
 * and rates are equal bit for bit have equal terms bit for bit (the same operations on the same
 * numbers), so blade 0's are copied: an axisymmetric rotor in axisymmetric conditions, as
 * the paper's scene, evaluates one blade instead of nb.  The strip loads' uniform inflow sums every
 * blade's thrust: blade 0's point contributions are summed nb times in the order of the full sum.
 * Any difference, however small (one blade disturbed, a cyclic input), evaluates every blade; the
 * grouped Jacobian perturbs a coordinate on every blade at once and stays alike. */
static int blades_alike(const rk_model *m, const double *u, const double *q, const double *v)
{
    const rk_spec *p = &m->s;
    if (!m->symmetry_on || p->nb < 2 || m->nhub) return 0;
    if (u[4] != 0.0 || u[5] != 0.0) return 0;
    if ((p->pitch_stiffness || p->quasi_steady) && (u[10] != 0.0 || u[11] != 0.0)) return 0;
    size_t nbl = (size_t)m->nblade, bytes = sizeof(double) * nbl;
    for (int b = 1; b < p->nb; b++)
        if (memcmp(q + 1, q + 1 + b * nbl, bytes) || memcmp(v + 1, v + 1 + b * nbl, bytes)) return 0;
    return 1;
}

/* blade b's terms and per-blade results as blade 0's (blades_alike); its mass block only if
 * mass (solve_after_terms reads blade 0's) */
static void copy_blade0(rk_model *m, int b, int mass)
{
    size_t nc = (size_t)m->nc;
    if (mass) memcpy(m->Mall + b * nc * nc, m->Mall, sizeof(double) * nc * nc);
    memcpy(m->Qall + b * nc, m->Qall, sizeof(double) * nc);
    m->aero[b] = m->aero[0];
    memcpy(m->kin + (size_t)b * KIN, m->kin, sizeof(double) * KIN);
    memcpy(m->A + 9 * (size_t)b, m->A, sizeof(double) * 9);
    memcpy(m->Adot + 9 * (size_t)b, m->Adot, sizeof(double) * 9);
}

/* every blade's terms; keep: their L, F and s in Lall, Fall, sall (outputs; only blade 0's when the
 * blades are alike, as its mass block: the readers take blade 0's).  Quasi-steady: the
 * kinematics of every blade first (each in its slot), the strip loads with the inflow of the
 * whole rotor, then the blades' terms with those loads */
static int all_blades_keep(rk_model *m, const double *u, const double *q, const double *v, int inertial_only,
                           int keep)
{
    int nc = m->nc;
    const rk_spec *p = &m->s;
    size_t Ls = (size_t)p->g * 3 * nc, Fs = (size_t)p->g * 3;
    if (m->s.has_damping && !inertial_only) damping_at(m, v[0]);
    m->alike = blades_alike(m, u, q, v);
    m->n_terms++;
    m->n_alike += m->alike;
    if (p->quasi_steady && !inertial_only) {
        for (int b = 0; b < (m->alike ? 1 : p->nb); b++) { use_slot(m, b); blade_kin(m, b, q, v); }
        qs_loads(m, u, q, v);
        m->pre_kin = 1;
    }
    for (int b = 0; b < m->s.nb; b++) {
        if (m->alike && b > 0) {
            copy_blade0(m, b, 0);                        /* blade 0's slot holds every blade's */
            continue;                                    /* its L, F, s too (rk_outputs reads blade 0's) */
        }
        use_slot(m, b);
        blade_one(m, b, u, q, v, m->Mall + (size_t)b * nc * nc, m->Qall + (size_t)b * nc, m->aero + b,
                  inertial_only);
        if (keep) {
            memcpy(m->Lall + b * Ls, m->L, sizeof(double) * Ls);
            memcpy(m->Fall + b * Fs, m->F, sizeof(double) * Fs);
            memcpy(m->sall + b * Fs, m->sp, sizeof(double) * Fs);
        }
    }
    m->pre_kin = 0;
    return m->failed ? RK_FAIL : RK_OK;
}

static int all_blades(rk_model *m, const double *u, const double *q, const double *v, int inertial_only)
{
    return all_blades_keep(m, u, q, v, inertial_only, 0);
}

int rk_blade_terms(rk_model *m, const double *u, const double *q, const double *v,
                   double *M_loc, double *Q_loc, double *aero_power, int inertial_only)
{
    if (!m) return RK_ERROR;
    m->failed = 0;
    int st = all_blades(m, u, q, v, inertial_only);
    int nb = m->s.nb, nc = m->nc;
    for (int b = 1; m->alike && b < nb; b++) copy_blade0(m, b, 1);   /* the mass blocks too */
    memcpy(M_loc, m->Mall, sizeof(double) * nb * nc * nc);
    memcpy(Q_loc, m->Qall, sizeof(double) * nb * nc);
    memcpy(aero_power, m->aero, sizeof(double) * nb);
    return st;
}

/* the blade block's pivots, for its LU (below) */
static int32_t *blade_piv(rk_model *m) { return (int32_t *)(m->X0); }
RK_HOT static int lu_factor_ld(double *A, int lda, int32_t *piv, int n);
RK_HOT static void lu_solve_ld(const double *A, int lda, const int32_t *piv, int n, double *x);

/* The blade's own block of M (its hinge and elastic coordinates) is symmetric positive definite (a
 * kinetic energy): Cholesky, half the operations of LU; LU with partial pivoting (as
 * np.linalg.solve) only if a pivot is not positive (a degenerate basis) */
RK_HOT static int block_factor(rk_model *m, const double *Mb)
{
    int n = m->nblade, nc = m->nc;
    double *C = m->chol;
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) C[i * n + j] = Mb[(1 + i) * nc + 1 + j];
    m->block_lu = 0;
    for (int k = 0; k < n; k++) {            /* C = L L^T, L in the lower triangle, 1/L_kk on the diagonal */
        double d = C[k * n + k];
        for (int j = 0; j < k; j++) d -= C[k * n + j] * C[k * n + j];
        if (!(d > 0.0)) { m->block_lu = 1; break; }
        double lkk = sqrt(d), inv = 1.0 / lkk;
        C[k * n + k] = inv;
        for (int i = k + 1; i < n; i++) {
            double x = C[i * n + k];
            for (int j = 0; j < k; j++) x -= C[i * n + j] * C[k * n + j];
            C[i * n + k] = x * inv;
        }
    }
    if (!m->block_lu) return 1;
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) C[i * n + j] = Mb[(1 + i) * nc + 1 + j];
    lu_factor_ld(C, n, blade_piv(m), n);
    for (int k = 0; k < n; k++)
        if (C[k * n + k] == 0.0) return 0;   /* singular: the caller's accelerations are NaN */
    return 1;
}
/* x <- M_b^-1 x and, if y, y <- M_b^-1 y with block_factor's factors (two right-hand sides in one
 * pass: the same operations on each as two passes) */
RK_HOT static void block_solve2(rk_model *m, double *restrict x, double *restrict y)
{
    int n = m->nblade;
    const double *C = m->chol;
    if (m->block_lu) {
        lu_solve_ld(C, n, blade_piv(m), n, x);
        if (y) lu_solve_ld(C, n, blade_piv(m), n, y);
        return;
    }
    if (!y) {                                /* L z = x, then L^T x = z */
        for (int i = 0; i < n; i++) {
            double s = x[i];
            for (int k = 0; k < i; k++) s -= C[i * n + k] * x[k];
            x[i] = s * C[i * n + i];
        }
        for (int i = n - 1; i >= 0; i--) {
            double s = x[i];
            for (int k = i + 1; k < n; k++) s -= C[k * n + i] * x[k];
            x[i] = s * C[i * n + i];
        }
        return;
    }
    for (int i = 0; i < n; i++) {
        double s = x[i], t = y[i];
        for (int k = 0; k < i; k++) { s -= C[i * n + k] * x[k]; t -= C[i * n + k] * y[k]; }
        x[i] = s * C[i * n + i];
        y[i] = t * C[i * n + i];
    }
    for (int i = n - 1; i >= 0; i--) {
        double s = x[i], t = y[i];
        for (int k = i + 1; k < n; k++) { s -= C[k * n + i] * x[k]; t -= C[k * n + i] * y[k]; }
        x[i] = s * C[i * n + i];
        y[i] = t * C[i * n + i];
    }
}
RK_HOT static void block_solve(rk_model *m, double *x) { block_solve2(m, x, NULL); }

/* RotorModel.solve after all_blades(): a (nq), powers (2 + nb), hub torque */
static void solve_after_terms_q(rk_model *m, const double *u, const double *q, const double *v, double *a,
                                double *powers, double *hub_torque);

static void solve_after_terms(rk_model *m, const double *u, const double *v, double *a, double *powers,
                              double *hub_torque)
{
    const rk_spec *p = &m->s;
    int nb = p->nb, nc = m->nc, nbl = m->nblade;
    double betad = v[0];
    double m_bb = p->hub_inertia, Q_beta = 0.0;
    size_t ms = m->alike ? 0 : (size_t)nc * nc;    /* alike: every blade's mass block is blade 0's */
    for (int b = 0; b < nb; b++) { m_bb += m->Mall[b * ms]; Q_beta += m->Qall[(size_t)b * nc]; }
    Q_beta -= p->d_shaft * betad;
    double betadd, torque;
    double nan = NAN;
    if (p->drive == 0) {
        torque = u[0];
        if (nbl) {
            double s0 = 0.0, s1 = 0.0;
            for (int b = 0; b < nb; b++) {
                const double *Mb = m->Mall + b * ms, *Qb = m->Qall + (size_t)b * nc;
                double *X0 = a + 1 + b * nbl, *X1 = m->X1;
                if (m->alike && b > 0) {   /* blade 0's solves (its X1 stashed in its Q row) */
                    memcpy(X0, a + 1, sizeof(double) * nbl);
                    memcpy(X1, m->Qall + 1, sizeof(double) * nbl);
                } else {
                    int ok = block_factor(m, Mb);
                    for (int i = 0; i < nbl; i++) { X0[i] = Qb[1 + i]; X1[i] = Mb[(1 + i) * nc]; }
                    if (ok) block_solve2(m, X0, X1);
                    else for (int i = 0; i < nbl; i++) X0[i] = X1[i] = nan;
                }
                for (int i = 0; i < nbl; i++) { s0 += Mb[(1 + i) * nc] * X0[i]; s1 += Mb[(1 + i) * nc] * X1[i]; }
                /* stash X1 in the blade's Q row (Q_k no longer needed) */
                double *Qw = m->Qall + (size_t)b * nc + 1;
                for (int i = 0; i < nbl; i++) Qw[i] = X1[i];
            }
            double schur = m_bb - s1;
            betadd = (Q_beta + torque - s0) / schur;
            for (int b = 0; b < nb; b++) {
                double *ak = a + 1 + b * nbl;
                const double *X1 = m->Qall + (size_t)b * nc + 1;
                for (int i = 0; i < nbl; i++) ak[i] = ak[i] - X1[i] * betadd;
            }
        } else {
            betadd = (Q_beta + torque) / m_bb;
        }
    } else {
        betadd = u[6];
        double s = 0.0;
        for (int b = 0; b < nb; b++) {
            const double *Mb = m->Mall + b * ms, *Qb = m->Qall + (size_t)b * nc;
            double *ak = a + 1 + b * nbl;
            if (m->alike && b > 0) {   /* blade 0's solve */
                memcpy(ak, a + 1, sizeof(double) * nbl);
            } else {
                for (int i = 0; i < nbl; i++) ak[i] = Qb[1 + i] - Mb[(1 + i) * nc] * betadd;
                if (nbl && block_factor(m, Mb)) block_solve(m, ak);
                else for (int i = 0; i < nbl; i++) ak[i] = nan;
            }
            for (int i = 0; i < nbl; i++) s += Mb[(1 + i) * nc] * ak[i];
        }
        torque = m_bb * betadd + s - Q_beta;
    }
    a[0] = betadd;
    *hub_torque = torque;
    if (!powers) return;
    /* powers; note Q_loc[:, 0] is intact (only Q rows 1.. were used as scratch) */
    double aero_sum = 0.0, damp_sum = 0.0;
    for (int b = 0; b < nb; b++) aero_sum += m->aero[b];
    double bd = 0.0;
    for (int b = 0; b < nb; b++) {
        if (!(m->alike && b > 0)) bd = blade_damping_power(m, b, v);   /* alike: blade 0's */
        const double *Mb = m->Mall + b * ms;
        const double *ak = a + 1 + b * nbl;
        double mk = 0.0;
        for (int i = 0; i < nbl; i++) mk += Mb[(1 + i) * nc] * ak[i];
        double joint = betad * (Mb[0] * betadd + mk - m->Qall[(size_t)b * nc]);
        powers[2 + b] = joint + m->aero[b] - bd;
        damp_sum += bd;
    }
    powers[0] = torque * betad + aero_sum;
    powers[1] = p->d_shaft * betad * betad + damp_sum;
    if (p->quasi_steady)
        for (int b = 0; b < nb; b++) powers[2 + nb + b] = m->aero[b];
}

/* the accelerations after all_blades(): the fixed hub's arrow, or the elastic hub's */
static void solve_after_terms_q(rk_model *m, const double *u, const double *q, const double *v, double *a,
                                double *powers, double *hub_torque)
{
    if (m->nhub) solve_elastic_hub(m, u, q, v, a, powers, hub_torque);
    else solve_after_terms(m, u, v, a, powers, hub_torque);
}

int rk_solve(rk_model *m, double t, const double *u, const double *q, const double *v,
             double *a, double *powers)
{
    (void)t;
    if (!m) return RK_ERROR;
    double tq;
    m->failed = 0;
    int st = all_blades(m, u, q, v, 0);
    solve_after_terms_q(m, u, q, v, a, powers, &tq);
    return st;
}

/* body energies from the mass blocks in Mall and the kinematics of each blade */
static void energies_after_terms(rk_model *m, const double *u, const double *q, const double *v, double *out,
                                 const double *sall)
{
    const rk_spec *p = &m->s;
    int nb = p->nb, nc = m->nc, nbl = m->nblade, n = p->n, g = p->g;
    double betad = v[0];
    out[0] = 0.5 * p->hub_inertia * betad * betad;
    int nv = nc - 1;       /* the block's rates after beta: the blade's own, then the hub translations */
    if (m->nhub) {
        int nq = m->nq;
        double x = q[nq - 2], z = q[nq - 1], xd = v[nq - 2], zd = v[nq - 1];
        out[0] = 0.5 * p->hub_inertia * betad * betad
                 + 0.5 * (p->support_mass * (xd * xd + zd * zd) + p->support_stiffness_x * x * x
                          + p->support_stiffness_z * z * z);
    }
    for (int b = 0; b < nb; b++) {
        if (m->alike && b > 0) {    /* blade 0's numbers (the same operations on the same numbers) */
            for (int k = 0; k < 4; k++) out[1 + k * nb + b] = out[1 + k * nb];
            continue;
        }
        const double *Mb = m->Mall + (size_t)b * nc * nc, *vb = v + 1 + b * nbl;
        if (m->nhub) {
            for (int i = 0; i < nbl; i++) m->vbx[i] = vb[i];
            m->vbx[nbl] = v[m->nq - 2];
            m->vbx[nbl + 1] = v[m->nq - 1];
            vb = m->vbx;
        }
        double coupling = 0.0, own = 0.0;
        for (int i = 0; i < nv; i++) {
            coupling += Mb[(1 + i) * nc] * vb[i];
            double x = 0.0;
            for (int j = 0; j < nv; j++) x += Mb[(1 + i) * nc + 1 + j] * vb[j];
            own += vb[i] * x;
        }
        coupling *= betad;
        own *= 0.5;
        double rotation = 0.5 * Mb[0] * betad * betad;
        double phi, theta, phid, thetad;
        const double *eta, *etad;
        blade_coords(m, b, q, v, &phi, &theta, &eta, &phid, &thetad, &etad);
        double V = 0.0;
        const double *Ks = p->K;
        if (p->pitch_stiffness) {
            pitched_stiffness(m, blade_pitch(u, q[0] + p->azimuth_offset[b]), NULL);
            Ks = m->Kb;
        }
        for (int i = 0; i < n; i++) {
            double x = 0.0;
            for (int j = 0; j < n; j++) x += Ks[i * n + j] * eta[j];
            V += eta[i] * x;
        }
        V *= 0.5;
        if (p->flap_free) V += 0.5 * p->k_flap * phi * phi;
        if (p->lag_free) V += 0.5 * p->k_lag * theta * theta;
        /* height of every Gauss point: s . e^_y + r e^_x . e^_y; needs s of this blade */
        const double *kn = m->kin + b * KIN;
        double grav = u[7], hgt = 0.0;
        if (grav != 0.0) {
            double rxy = p->hub_radius * dot3(kn + K_EX, kn + K_EY);
            for (int gi = 0; gi < g; gi++) {
                if (sall) {
                    hgt += (dot3(sall + ((size_t)b * g + gi) * 3, kn + K_EY) + rxy) * p->mass[gi];
                    continue;
                }
                const double *Sg = p->S + (size_t)gi * 3 * n, *Hg = p->H + (size_t)gi * n * n;
                double s[3];
                for (int a = 0; a < 3; a++) {
                    double x = 0.0;
                    for (int j = 0; j < n; j++) x += Sg[a * n + j] * eta[j];
                    s[a] = x;
                }
                double hee = 0.0;
                for (int i = 0; i < n; i++) {
                    double x = 0.0;
                    for (int j = 0; j < n; j++) x += Hg[i * n + j] * eta[j];
                    hee += x * eta[i];
                }
                s[0] += p->x[gi] - 0.5 * hee;
                hgt += (dot3(s, kn + K_EY) + rxy) * p->mass[gi];
            }
        }
        V += grav * hgt;
        out[1 + b] = rotation + coupling + own + V;
        out[1 + nb + b] = V;
        out[1 + 2 * nb + b] = fabs(coupling) + own;
        out[1 + 3 * nb + b] = rotation;
    }
}

int rk_body_energies(rk_model *m, const double *u, const double *q, const double *v, double *out)
{
    if (!m) return RK_ERROR;
    /* the mass blocks only: inertial terms (the forces are not needed); alike blades take blade 0's
     * energies in energies_after_terms */
    all_blades_keep(m, u, q, v, 1, 0);
    energies_after_terms(m, u, q, v, out, NULL);
    return RK_OK;
}

int rk_outputs(rk_model *m, double t, const double *u, const double *q, const double *v, double *out)
{
    (void)t;
    if (!m) return RK_ERROR;
    const rk_spec *p = &m->s;
    int nb = p->nb, nc = m->nc, nbl = m->nblade, n = p->n, g = p->g, nh1 = m->nh1;
    double *a = malloc(sizeof(double) * (m->nq + m->npow) + sizeof(double) * (1 + 4 * nb));
    if (!a) return RK_ERROR;
    double *powers = a + m->nq, *en = powers + m->npow;
    double torque;
    size_t Ls = (size_t)g * 3 * nc, Fs = (size_t)g * 3;
    m->failed = 0;
    m->want_L = 1;
    int status = all_blades_keep(m, u, q, v, 0, 1);
    m->want_L = 0;
    solve_after_terms_q(m, u, q, v, a, powers, &torque);
    energies_after_terms(m, u, q, v, en, m->sall);
    double energy = en[0];
    for (int b = 0; b < nb; b++) energy += en[1 + b];
    double *qdd = malloc(sizeof(double) * nc);
    if (!qdd) { free(a); return RK_ERROR; }
    /* RotorModel._aero_outputs and _hub_outputs of the prescribed-load, fixed-hub model */
    double thrust = 0.0, torque_aero = 0.0, hub_fx = 0.0, hub_fz = 0.0;
    double force[3];
    for (int b = 0; b < nb; b++) {
        /* alike blades (all_blades_keep kept blade 0's L, F, s; their accelerations are blade 0's):
         * blade 0's outputs; only the hub's in-plane axes turn with the azimuth */
        int copy = m->alike && b > 0;
        const double *Lb = m->Lall + (copy ? 0 : b * Ls), *Fb = m->Fall + (copy ? 0 : b * Fs),
                     *sb = m->sall + (copy ? 0 : b * Fs);
        const double *kn = m->kin + b * KIN;
        if (copy) {
            for (int k = 0; k < 11; k++) out[k * nb + b] = out[k * nb];
        } else {
            qdd[0] = a[0];
            for (int i = 0; i < nbl; i++) qdd[1 + i] = a[1 + b * nbl + i];
            if (m->nhub) { qdd[m->ncb] = a[m->nq - 2]; qdd[m->ncb + 1] = a[m->nq - 1]; }
            double moment[3] = {0, 0, 0};
            force[0] = force[1] = force[2] = 0.0;
            for (int gi = 0; gi < g; gi++) {
                const double *Lg = Lb + (size_t)gi * 3 * nc;
                double Fn[3];
                for (int c = 0; c < 3; c++) {
                    double x = 0.0;
                    for (int i = 0; i < nc; i++) x += Lg[c * nc + i] * qdd[i];
                    Fn[c] = Fb[3 * gi + c] - p->mass[gi] * x;
                    force[c] += Fn[c];
                }
                double t3[3];
                crs(sb + 3 * gi, Fn, t3);
                for (int c = 0; c < 3; c++) moment[c] += t3[c];
            }
            double phi, theta, phid, thetad;
            const double *eta, *etad;
            blade_coords(m, b, q, v, &phi, &theta, &eta, &phid, &thetad, &etad);
            if (p->has_rotary) {
                const double *om = kn + K_OM, *omd = kn + K_OMD, *J = p->J, *wR = p->wR;
                double Gq[3] = {0, 0, 0};
                for (int c = 0; c < nh1; c++) {
                    const double *G = kn + 3 * m->lrows[c];
                    for (int x = 0; x < 3; x++) Gq[x] += G[x] * qdd[c];
                }
                double wdot[3], Jw[3], t3[3];
                for (int x = 0; x < 3; x++) {
                    double e = 0.0, ed = 0.0;
                    for (int j = 0; j < n; j++) { e += qdd[nh1 + j] * wR[x * n + j]; ed += etad[j] * wR[x * n + j]; }
                    wdot[x] = p->wsum * (Gq[x] + omd[x]) + e;
                    Jw[x] = J[x] * (p->wsum * om[x] + ed);
                }
                crs(om, Jw, t3);
                for (int x = 0; x < 3; x++) moment[x] = moment[x] - J[x] * wdot[x] - t3[x];
                if (p->turning) {
                    const double *A = m->A + 9 * b, *Ad = m->Adot + 9 * b;
                    double od[3], t1[3], t2[3], Ao[3], t4[3];
                    for (int x = 0; x < 3; x++) od[x] = Gq[x] + omd[x];
                    matvec3(A, od, t1);
                    matvec3(Ad, om, t2);
                    matvec3(A, om, Ao);
                    crs(om, Ao, t4);
                    for (int x = 0; x < 3; x++) moment[x] = moment[x] - (t1[x] + t2[x]) - t4[x];
                }
            }
            double tip[3], sl[2];
            for (int c = 0; c < 3; c++) {
                double x = 0.0;
                for (int j = 0; j < n; j++) x += eta[j] * p->tip[c * n + j];
                tip[c] = x;
            }
            for (int c = 0; c < 2; c++) {
                double x = 0.0;
                for (int j = 0; j < n; j++) x += eta[j] * p->tip_slopes[c * n + j];
                sl[c] = x;
            }
            double rho[3];
            for (int c = 0; c < 3; c++) rho[c] = p->hub_radius * kn[K_EX + c] + tip[c] + (c == 0 ? p->blade_length : 0.0);
            out[0 * nb + b] = dot3(rho, kn + K_EY);
            out[1 * nb + b] = -dot3(rho, kn + K_EZ);
            out[2 * nb + b] = phi;
            out[3 * nb + b] = theta;
            out[4 * nb + b] = tip[1];
            out[5 * nb + b] = -tip[2];
            out[6 * nb + b] = sl[0];
            out[7 * nb + b] = -sl[1];
            out[8 * nb + b] = force[1];
            out[9 * nb + b] = moment[2];
            out[10 * nb + b] = moment[1];
        }
        {
            /* the blade's force on the hub in the hub's inertial in-plane axes, the prescribed
             * lift along the shaft (thrust) and the drag's torque about it */
            const double *ex = kn + K_EX, *ey = kn + K_EY, *ez = kn + K_EZ;
            double psi = q[0] + p->azimuth_offset[b], cps = cos(psi), sps = sin(psi);
            double Ex[3], Ez[3];
            for (int c = 0; c < 3; c++) {
                Ex[c] = cps * ex[c] + sps * ez[c];
                Ez[c] = -sps * ex[c] + cps * ez[c];
            }
            hub_fx += dot3(force, Ex);
            hub_fz += dot3(force, Ez);
            thrust += u[2] + u[4] * cps + u[5] * sps;
            if (u[3] != 0.0)
                for (int gi = 0; gi < g; gi++) {
                    double rp[3], d[3], t3[3];
                    for (int c = 0; c < 3; c++) {
                        rp[c] = sb[3 * gi + c] + p->hub_radius * ex[c];
                        d[c] = u[3] * p->aero_w[gi] * ez[c];
                    }
                    crs(rp, d, t3);
                    torque_aero -= dot3(t3, ey);
                }
        }
    }
    out[11 * nb] = q[0];
    out[11 * nb + 1] = v[0];
    out[11 * nb + 2] = torque;
    out[11 * nb + 3] = energy;
    memcpy(out + 11 * nb + 4, en, sizeof(double) * (1 + 4 * nb));
    double *loads = out + 11 * nb + 4 + 1 + 4 * nb;
    if (p->quasi_steady) {     /* RotorModel._aero_outputs: the strip loads' first, the prescribed added */
        thrust = m->qs_thrust + thrust;
        torque_aero = m->qs_torque + torque_aero;
    }
    loads[0] = thrust;
    loads[1] = torque_aero;
    loads[2] = hub_fx;
    loads[3] = hub_fz;
    loads[4] = p->quasi_steady ? m->qs_lambda : 0.0;
    loads[5] = p->quasi_steady ? m->qs_ct : 0.0;
    loads[6] = m->nhub ? q[m->nq - 2] : 0.0;
    loads[7] = m->nhub ? q[m->nq - 1] : 0.0;
    free(qdd);
    free(a);
    return status;
}

/* ------------------------------------------------------------------ dense LU (partial pivoting) */
/* A is k x k with row stride lda (a block of a larger matrix when lda > k); piv local */
RK_HOT static int lu_factor_ld(double *A, int lda, int32_t *piv, int n)
{
    for (int k = 0; k < n; k++) {
        int p = k;
        double best = fabs(A[(size_t)k * lda + k]);
        for (int i = k + 1; i < n; i++) {
            double x = fabs(A[(size_t)i * lda + k]);
            if (x > best) { best = x; p = i; }
        }
        piv[k] = p;
        if (p != k)
            for (int j = 0; j < n; j++) {
                double t = A[(size_t)k * lda + j];
                A[(size_t)k * lda + j] = A[(size_t)p * lda + j];
                A[(size_t)p * lda + j] = t;
            }
        double d = A[(size_t)k * lda + k];
        if (d == 0.0) continue;        /* singular: the solve gives inf/nan, caught as a failure */
        double inv = 1.0 / d;
        for (int i = k + 1; i < n; i++) {
            double *Ai = A + (size_t)i * lda;
            double l = Ai[k] * inv;
            Ai[k] = l;
            if (l == 0.0) continue;
            const double *Ak = A + (size_t)k * lda;
            for (int j = k + 1; j < n; j++) Ai[j] -= l * Ak[j];
        }
    }
    return RK_OK;
}

RK_HOT static void lu_solve_ld(const double *A, int lda, const int32_t *piv, int n, double *x)
{
    for (int k = 0; k < n; k++)
        if (piv[k] != k) { double t = x[k]; x[k] = x[piv[k]]; x[piv[k]] = t; }
    for (int i = 0; i < n; i++) {
        const double *Ai = A + (size_t)i * lda;
        double s = x[i];
        for (int k = 0; k < i; k++) s -= Ai[k] * x[k];
        x[i] = s;
    }
    for (int i = n - 1; i >= 0; i--) {
        const double *Ai = A + (size_t)i * lda;
        double s = x[i];
        for (int k = i + 1; k < n; k++) s -= Ai[k] * x[k];
        x[i] = s / Ai[i];
    }
}

static int lu_factor(double *A, int32_t *piv, int n) { return lu_factor_ld(A, n, piv, n); }
static void lu_solve(const double *A, const int32_t *piv, int n, double *x) { lu_solve_ld(A, n, piv, n, x); }

static void fail(char *msg, int msglen, const char *fmt, ...)
{
    if (!msg || msglen <= 0) return;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, (size_t)msglen, fmt, ap);
    va_end(ap);
}

static inline int finite_all(const double *x, int n)
{
    int bad = 0;
    for (int i = 0; i < n; i++) bad |= !isfinite(x[i]);
    return !bad;
}

static double solve_count(rk_model *m, double t, const double *u, const double *q, const double *v,
                          double *a, double *powers, int64_t *counters)
{
    counters[0]++;
    double tq;
    (void)t;
    all_blades(m, u, q, v, 0);
    solve_after_terms_q(m, u, q, v, a, powers, &tq);
    return tq;
}

/* ------------------------------------------------------------------ colored Jacobian */
int rk_colored_jacobian(rk_model *m, const double *u, double t, const double *q, const double *v,
                        const double *a0, const double *typical_q, double rate_scale,
                        double *f_q, double *f_v, int64_t *counters)
{
    int nq = m->nq, nb = m->s.nb, nbl = m->nblade;
    int np = m->npow;
    double *buf = malloc(sizeof(double) * (3 * nq + np + nb + 1));
    if (!buf) return RK_ERROR;
    double *pert = buf, *f = buf + nq, *P = f + nq, *d = P + np;
    memset(f_q, 0, sizeof(double) * nq * nq);
    memset(f_v, 0, sizeof(double) * nq * nq);
    /* RotorModel.jacobian_groups: beta alone, the j-th coordinate of every blade together, then
     * each hub translation alone; a group of one column gives the whole column */
    int ngroups = 1 + nbl + m->nhub;
    for (int gidx = 0; gidx < ngroups; gidx++) {
        int hubg = gidx > nbl;                 /* a hub translation */
        for (int wrt = 0; wrt < 2; wrt++) {
            const double *base = wrt == 0 ? q : v;
            double *out = wrt == 0 ? f_q : f_v;
            memcpy(pert, base, sizeof(double) * nq);
            int ncols = gidx == 0 || hubg ? 1 : nb;
            for (int k = 0; k < ncols; k++) {
                int c = gidx == 0 ? 0 : hubg ? nq - m->nhub + (gidx - 1 - nbl) : 1 + (gidx - 1) + nbl * k;
                double ref = wrt == 0 ? typical_q[c] : typical_q[c] * rate_scale;
                double dd = 1e-7 * fmax(fabs(base[c]), ref);
                pert[c] = base[c] + dd;
                d[k] = pert[c] - base[c];
            }
            if (wrt == 0) solve_count(m, t, u, pert, v, f, P, counters);
            else solve_count(m, t, u, q, pert, f, P, counters);
            if (ncols == 1) {
                int c = gidx == 0 ? 0 : hubg ? nq - m->nhub + (gidx - 1 - nbl) : 1 + (gidx - 1);
                for (int r = 0; r < nq; r++) out[(size_t)r * nq + c] = (f[r] - a0[r]) / d[0];
            } else {
                for (int k = 0; k < nb; k++) {
                    int c = 1 + (gidx - 1) + nbl * k;
                    for (int i = 0; i < nbl; i++) {
                        int r = 1 + k * nbl + i;
                        out[(size_t)r * nq + c] = (f[r] - a0[r]) / d[k];
                    }
                }
            }
        }
    }
    free(buf);
    return RK_OK;
}

/* ------------------------------------------------------------------ generalized-alpha */
typedef struct {
    rk_model *m;
    const rk_ga_config *c;
    const double *u;
    rk_ga_memory *mem;
    int nq, np;
    double *w;                 /* workspace */
    char reason[256];
} ga_ctx;

enum { S_HPREV = 0, S_HNEXT, S_LUH, S_JAC, S_FRESH, S_LUOK, S_JSPEED, S_THETA, S_ERRP };

/* The iteration matrix of the grouped Jacobian (rk_colored_jacobian, RotorModel.jacobian_owner):
 * a blade's perturbation is credited to its own blade's rows only, so with the hub coordinates
 * H (beta and the hub translations) and the blades B_1..B_nb
 *     S = [[S_HH, 0], [S_BH, diag(S_11 .. S_nbnb)]]      (block lower triangular),
 * factorised as S_HH and the nb blade blocks (each with its own partial pivoting), in place;
 * the solve is x_H = S_HH^-1 r_H, then x_k = S_kk^-1 (r_k - S_kH x_H).  About 4 (13^3) instead
 * of 53^3 operations on the paper rotor.  The same solution as the dense LU to round-off:
 * det S = det S_HH prod det S_kk, so S is singular exactly when a block is. */
static void hub_index(const rk_model *m, int *idx)
{
    idx[0] = 0;
    for (int i = 0; i < m->nhub; i++) idx[1 + i] = m->nq - m->nhub + i;
}

/* The Jacobian's pattern, which the iteration matrix S = I - cq f_q - cv f_v shares: 2 dense; 3 block
 * lower-triangular (the grouped Jacobian of several blades: no blade's coordinates in the hub's rows,
 * none in another blade's rows), factorised by blocks; 4 the same with every blade's rows (its block
 * and its hub columns) equal to blade 0's bit for bit (an axisymmetric rotor at a symmetric state,
 * rk_set_blade_symmetry), so that blade 0's factors serve every blade.  Found once per Jacobian and
 * kept in scal[S_JAC] (1: a Jacobian whose pattern is not known yet). */
enum { JAC_NONE = 0, JAC_UNKNOWN = 1, JAC_DENSE = 2, JAC_BLOCKS = 3, JAC_BLOCKS_ALIKE = 4 };

static int zero_in(const double *fq, const double *fv, size_t k) { return fq[k] == 0.0 && fv[k] == 0.0; }

static int ga_jacobian_pattern(const rk_model *m, const double *fq, const double *fv)
{
    int nq = m->nq, nb = m->s.nb, nbl = m->nblade, nh = 1 + m->nhub, hidx[3];
    if (nb < 2 || m->nhub > 2) return JAC_DENSE;    /* one blade: its group writes whole columns */
    hub_index(m, hidx);
    for (int k = 0; k < nb; k++) {
        int o = 1 + k * nbl;
        for (int i = 0; i < nh; i++)             /* hub rows, blade k's columns */
            for (int j = 0; j < nbl; j++)
                if (!zero_in(fq, fv, (size_t)hidx[i] * nq + o + j)) return JAC_DENSE;
        for (int l = 0; l < nb; l++) {           /* blade k's rows, blade l's columns */
            if (l == k) continue;
            int ol = 1 + l * nbl;
            for (int i = 0; i < nbl; i++)
                for (int j = 0; j < nbl; j++)
                    if (!zero_in(fq, fv, (size_t)(o + i) * nq + ol + j)) return JAC_DENSE;
        }
    }
    for (int k = 1; k < nb; k++) {
        int o = 1 + k * nbl;
        for (int i = 0; i < nbl; i++) {
            size_t ri = (size_t)(o + i) * nq, r0 = (size_t)(1 + i) * nq, w = sizeof(double) * nbl;
            if (memcmp(fq + ri + o, fq + r0 + 1, w) || memcmp(fv + ri + o, fv + r0 + 1, w)) return JAC_BLOCKS;
            for (int j = 0; j < nh; j++)
                if (memcmp(fq + ri + hidx[j], fq + r0 + hidx[j], sizeof(double)) ||
                    memcmp(fv + ri + hidx[j], fv + r0 + hidx[j], sizeof(double)))
                    return JAC_BLOCKS;
        }
    }
    return JAC_BLOCKS_ALIKE;
}

/* the hub block S_HH (at most 3 x 3) gathered, factorised and stored back at its places; the blade
 * blocks factorised in place (alike: blade 0's factors copied to the others) */
static void ga_block_factor(const rk_model *m, double *S, int32_t *piv, int alike)
{
    int nq = m->nq, nb = m->s.nb, nbl = m->nblade, nh = 1 + m->nhub, hidx[3];
    double Hh[9] = {0};
    int32_t hp[3] = {0};
    hub_index(m, hidx);
    for (int i = 0; i < nh; i++)
        for (int j = 0; j < nh; j++) Hh[i * nh + j] = S[(size_t)hidx[i] * nq + hidx[j]];
    lu_factor_ld(Hh, nh, hp, nh);
    for (int i = 0; i < nh; i++) {
        piv[hidx[i]] = hp[i];
        for (int j = 0; j < nh; j++) S[(size_t)hidx[i] * nq + hidx[j]] = Hh[i * nh + j];
    }
    for (int k = 0; k < nb; k++) {
        int o = 1 + k * nbl;
        if (alike && k > 0) {    /* blade 0's factors and pivots */
            for (int i = 0; i < nbl; i++) {
                memcpy(S + (size_t)(o + i) * nq + o, S + (size_t)(1 + i) * nq + 1, sizeof(double) * nbl);
                piv[o + i] = piv[1 + i];
            }
        } else {
            lu_factor_ld(S + (size_t)o * nq + o, nq, piv + o, nbl);
        }
    }
}

/* alike: the blade blocks are copies of blade 0's (ga_block_factor with alike), so a blade whose
 * right-hand side equals blade 0's has blade 0's solution */
static void ga_block_solve(const rk_model *m, const double *S, const int32_t *piv, double *x, int alike)
{
    int nq = m->nq, nb = m->s.nb, nbl = m->nblade, nh = 1 + m->nhub, hidx[3];
    double Hh[9] = {0}, xh[3] = {0};
    int32_t hp[3] = {0};
    hub_index(m, hidx);
    for (int i = 0; i < nh; i++) {
        hp[i] = piv[hidx[i]];
        xh[i] = x[hidx[i]];
        for (int j = 0; j < nh; j++) Hh[i * nh + j] = S[(size_t)hidx[i] * nq + hidx[j]];
    }
    lu_solve_ld(Hh, nh, hp, nh, xh);
    for (int i = 0; i < nh; i++) x[hidx[i]] = xh[i];
    double *r0 = m->ga_r0;   /* blade 0's right-hand side before its solve */
    for (int k = 0; k < nb; k++) {
        int o = 1 + k * nbl;
        for (int i = 0; i < nbl; i++) {
            const double *Si = S + (size_t)(o + i) * nq;
            double s = x[o + i];
            for (int j = 0; j < nh; j++) s -= Si[hidx[j]] * xh[j];
            x[o + i] = s;
        }
        if (alike && k == 0) memcpy(r0, x + 1, sizeof(double) * nbl);
        if (alike && k > 0 && !memcmp(x + o, r0, sizeof(double) * nbl))
            memcpy(x + o, x + 1, sizeof(double) * nbl);
        else
            lu_solve_ld(S + (size_t)o * nq + o, nq, piv + o, nbl, x + o);
    }
}

/* S = I - cq f_q - cv f_v (np.eye(n) - cq f_q - cv f_v: the diagonal as (1 - cq fq) - cv fv),
 * factorised; by blocks, only the entries the block factors and solves read are formed */
static inline double ga_entry(const double *fq, const double *fv, double cq, double cv, int n, int i, int j)
{
    size_t k = (size_t)i * n + j;
    return i == j ? (1.0 - cq * fq[k]) - cv * fv[k] : -cq * fq[k] - cv * fv[k];
}

static void ga_factor(ga_ctx *x, double h)
{
    const rk_ga_config *c = x->c;
    const rk_model *m = x->m;
    int n = x->nq;
    double cc = (1 - c->af) / (1 - c->am);
    double cq = c->beta * h * h * cc, cv = c->gamma * h * cc;
    double *S = x->mem->lu, *scal = x->mem->scal;
    const double *fq = x->mem->f_q, *fv = x->mem->f_v;
    if (scal[S_JAC] == JAC_UNKNOWN) scal[S_JAC] = ga_jacobian_pattern(m, fq, fv);
    int pat = (int)scal[S_JAC];
    if (pat != JAC_BLOCKS && pat != JAC_BLOCKS_ALIKE) {
        for (size_t i = 0; i < (size_t)n * n; i++) S[i] = -cq * fq[i] - cv * fv[i];
        for (int i = 0; i < n; i++) S[(size_t)i * n + i] = (1.0 - cq * fq[(size_t)i * n + i]) - cv * fv[(size_t)i * n + i];
        lu_factor(S, x->mem->piv, n);
        scal[S_LUOK] = 1.0;
    } else {
        int alike = pat == JAC_BLOCKS_ALIKE && m->symmetry_on;
        int nb = m->s.nb, nbl = m->nblade, nh = 1 + m->nhub, hidx[3];
        hub_index(m, hidx);
        for (int i = 0; i < nh; i++)
            for (int j = 0; j < nh; j++) S[(size_t)hidx[i] * n + hidx[j]] = ga_entry(fq, fv, cq, cv, n, hidx[i], hidx[j]);
        for (int k = 0; k < nb; k++) {
            int o = 1 + k * nbl;
            for (int i = o; i < o + nbl; i++) {
                for (int j = 0; j < nh; j++) S[(size_t)i * n + hidx[j]] = ga_entry(fq, fv, cq, cv, n, i, hidx[j]);
                if (alike && k > 0) continue;    /* blade 0's factors are copied */
                for (int j = o; j < o + nbl; j++) S[(size_t)i * n + j] = ga_entry(fq, fv, cq, cv, n, i, j);
            }
        }
        ga_block_factor(m, S, x->mem->piv, alike);
        scal[S_LUOK] = alike ? 3.0 : 2.0;
    }
    scal[S_LUH] = h;
}

/* x <- S^-1 x with the factors ga_factor left (dense, or the blocks of ga_block_factor) */
static void ga_lu_solve(const rk_model *m, const rk_ga_memory *mem, double *x)
{
    if (mem->scal[S_LUOK] >= 2.0) ga_block_solve(m, mem->lu, mem->piv, x, mem->scal[S_LUOK] == 3.0);
    else lu_solve(mem->lu, mem->piv, m->nq, x);
}

int rk_ga_lu_solve(const rk_model *m, const rk_ga_memory *mem, double *x)
{
    if (mem->scal[S_LUOK] == 0.0) return RK_ERROR;
    ga_lu_solve(m, mem, x);
    return RK_OK;
}

/* Integrator.error_scale: atol_i + rtol max(|q_old|, |q_new|) (np.maximum: NaN if either is) */
static inline void error_scale(const rk_ga_config *c, const double *restrict qo, const double *restrict qn, int n,
                               double *restrict out)
{
    const double *restrict atol = c->atol_q;
    const uint8_t *restrict cyclic = c->cyclic;
    double rtol = c->rtol;
    for (int i = 0; i < n; i++) {
        double a = fabs(qo[i]), b = fabs(qn[i]);
        double mag = (a > b || a != a) ? a : b;
        out[i] = atol[i] + rtol * (cyclic[i] ? 0.0 : mag);
    }
}

/* max_i |k x_i| / sc_i, NaN if any term is (the Newton correction's and the local error's size) */
static inline double scaled_max(double k, const double *restrict x, const double *restrict sc, int n)
{
    double mx = 0.0;
    int nan = 0;
    for (int i = 0; i < n; i++) {
        double e = fabs(k * x[i]) / sc[i];
        nan |= e != e;
        mx = e > mx ? e : mx;
    }
    return nan ? NAN : mx;
}

/* returns 1 converged, 0 failed (reason set) */
RK_HOT static int ga_newton(ga_ctx *x, double t1, const double *q_n, const double *q_pred, const double *v_pred,
                     const double *a_n, const double *ab_n, double h, const double *a_guess,
                     double *a1, double *ab1, double *q1, double *v1, double *P1, int *slow,
                     double theta_p, double err_p, double *theta_seen)
{
    const rk_ga_config *c = x->c;
    int n = x->nq;
    double am = c->am, af = c->af, g = c->gamma, b = c->beta;
    double cq = h * h * b * (1 - af) / (1 - am);
    double *f = x->w, *res = f + n, *sc = res + n;
    memcpy(a1, a_guess, sizeof(double) * n);
    double previous = 0.0, theta = 0.5;
    int have_prev = 0;
    /* GeneralizedAlpha's first-iterate rule: the first iterate's predicted distance may be at most
     * first_limit (-1: no rule) */
    double tp = theta_p > c->theta_floor ? theta_p : c->theta_floor;
    double first_limit = isfinite(theta_p) && isfinite(err_p) && tp < 0.5 && c->first_share > 0
                             ? c->first_share * (err_p < 1.0 ? err_p : 1.0) * (1.0 - tp) / tp : -1.0;
    *theta_seen = NAN;
    for (int it = 0; it < c->max_iter; it++) {
        for (int i = 0; i < n; i++) {
            ab1[i] = ((1 - af) * a1[i] + af * a_n[i] - am * ab_n[i]) / (1 - am);
            q1[i] = q_pred[i] + h * h * b * ab1[i];
            v1[i] = v_pred[i] + h * g * ab1[i];
        }
        solve_count(x->m, t1, x->u, q1, v1, f, P1, x->mem->counters);
        for (int i = 0; i < n; i++) res[i] = a1[i] - f[i];
        if (!finite_all(res, n)) {
            snprintf(x->reason, sizeof x->reason, "non-finite residual at t = %.6g s", t1);
            return 0;
        }
        ga_lu_solve(x->m, x->mem, res);
        error_scale(c, q_n, q1, n, sc);
        for (int i = 0; i < n; i++) a1[i] -= res[i];
        double size = scaled_max(cq, res, sc, n);
        if (have_prev) {
            theta = previous > 0 ? size / previous : 0.0;
            if (theta >= 1.0) {
                snprintf(x->reason, sizeof x->reason, "diverging at t = %.6g s (contraction %.2g)", t1, theta);
                return 0;
            }
            if (it == 1) *theta_seen = theta;   /* the first iteration's contraction (the first-iterate rule) */
        }
        if (size == 0.0 || (theta < 1.0 && theta / (1.0 - theta) * size <= c->newton_kappa
                            && (have_prev || size <= 0.1 * c->newton_kappa))
            || (!have_prev && size <= first_limit)) {
            for (int i = 0; i < n; i++) {
                ab1[i] = ((1 - af) * a1[i] + af * a_n[i] - am * ab_n[i]) / (1 - am);
                q1[i] = q_pred[i] + h * h * b * ab1[i];
                v1[i] = v_pred[i] + h * g * ab1[i];
            }
            *slow = it >= 4 || theta > 0.5;
            return 1;
        }
        previous = size;
        have_prev = 1;
    }
    snprintf(x->reason, sizeof x->reason, "not converged in %d iterations at t = %.6g s", c->max_iter, t1);
    return 0;
}

enum { ST_OK = 0, ST_NEWTON, ST_ERROR, ST_FAIL };

/* GeneralizedAlpha._jacobian_stale: the Jacobian was formed at a rotor speed more than 10 % of
 * max(|that speed|, rate_scale) away from this one (the iteration matrix of a blade formed at rest
 * contracts poorly on the spun-up blade, and the iterates Newton accepts then carry errors that add
 * up); a speed not known (NaN) is never stale */
static int ga_speed_moved(const rk_ga_config *c, double jac_speed, double speed, double share)
{
    return fabs(speed - jac_speed) > share * fmax(fabs(jac_speed), c->rate_scale);
}
static int ga_jacobian_stale(const rk_ga_config *c, double jac_speed, double speed)
{
    return ga_speed_moved(c, jac_speed, speed, 0.1);
}

/* GeneralizedAlpha._step_changed: the iteration matrix is factorised again only for a step that
 * differs from the one it was formed with by more than 1e-9 relative; the equal sub-steps of a
 * communication step, remaining / k, differ in their last bits (4 of 5 factorisations of the paper
 * scene were for such a step) */
static int ga_step_changed(double lu_h, double h)
{
    return !(fabs(h - lu_h) <= 1e-9 * h);
}

/* one step; y is updated and the memory replaced on ST_OK */
RK_HOT static int ga_step(ga_ctx *x, double t, double *y, double h, double *err_out, char *msg, int msglen)
{
    const rk_ga_config *c = x->c;
    rk_ga_memory *mem = x->mem;
    int n = x->nq, np = x->np;
    double *q = y, *v = y + n, *W = y + 2 * n;
    double *w = x->w + 3 * n;   /* after the Newton scratch */
    double *q_pred = w, *v_pred = q_pred + n, *a_guess = v_pred + n, *a1 = a_guess + n, *ab1 = a1 + n,
           *q1 = ab1 + n, *v1 = q1 + n, *P1 = v1 + n, *est = P1 + np, *sc = est + n;
    const double *a_n = mem->a, *ab_n = mem->ab, *P_n = mem->powers;
    double b = c->beta, g = c->gamma;
    for (int i = 0; i < n; i++) {
        q_pred[i] = q[i] + h * v[i] + h * h * (0.5 - b) * ab_n[i];
        v_pred[i] = v[i] + h * (1 - g) * ab_n[i];
    }
    double t1 = t + h, h_prev = mem->scal[S_HPREV];
    for (int i = 0; i < n; i++)
        a_guess[i] = h_prev > 0 ? a_n[i] + (h / h_prev) * (a_n[i] - mem->a_prev[i]) : a_n[i];
    int ok = 0, slow = 0;
    /* the contraction of the iteration matrix on an earlier step and that step's local error */
    double theta_p = mem->scal[S_THETA], err_p = mem->scal[S_ERRP], theta_seen = NAN;
    if (mem->scal[S_JAC] != JAC_NONE && ga_jacobian_stale(c, mem->scal[S_JSPEED], v[0])) mem->scal[S_JAC] = JAC_NONE;
    /* the first-iterate rule only near the Jacobian's speed (GeneralizedAlpha.FIRST_ITERATE_SPEED_BAND) */
    if (ga_speed_moved(c, mem->scal[S_JSPEED], v[0], 0.01)) theta_p = NAN;
    for (int attempt = 0; attempt < 2; attempt++) {
        if (mem->scal[S_JAC] == JAC_NONE || (attempt == 1 && mem->scal[S_FRESH] == 0.0)) {
            /* _jacobian */
            double *a0 = est, *P0 = P1;
            solve_count(x->m, t, x->u, q, v, a0, P0, mem->counters);
            if (!finite_all(a0, n)) {
                fail(msg, msglen, "non-finite acceleration at t = %.6g s while forming the Jacobian", t);
                return ST_FAIL;
            }
            if (rk_colored_jacobian(x->m, x->u, t, q, v, a0, c->typical_q, c->rate_scale, mem->f_q, mem->f_v,
                                    mem->counters) != RK_OK) {
                fail(msg, msglen, "out of memory");
                return ST_FAIL;
            }
            mem->counters[3]++;
            mem->scal[S_JAC] = JAC_UNKNOWN;   /* its pattern is found at the next factorisation */
            mem->scal[S_FRESH] = 1.0;
            mem->scal[S_JSPEED] = v[0];
            ga_factor(x, h);
            theta_p = NAN;
        } else if (attempt == 1) {
            break;
        } else if (mem->scal[S_LUOK] == 0.0 || ga_step_changed(mem->scal[S_LUH], h)) {
            /* factorised again after a restore (the same matrix, as the numpy integrator keeps it), or
             * for another step: then its contraction is not known */
            if (ga_step_changed(mem->scal[S_LUH], h)) theta_p = NAN;
            ga_factor(x, h);
        }
        ok = ga_newton(x, t1, q, q_pred, v_pred, a_n, ab_n, h, attempt == 0 ? a_guess : a_n,
                       a1, ab1, q1, v1, P1, &slow, theta_p, err_p, &theta_seen);
        if (ok) break;
        char tmp[256];
        snprintf(tmp, sizeof tmp, "Newton %.240s", x->reason);
        memcpy(x->reason, tmp, sizeof tmp);
    }
    mem->scal[S_FRESH] = 0.0;
    if (!ok) return ST_NEWTON;
    double ch = c->error_constant * h * h;
    for (int i = 0; i < n; i++) est[i] = ab1[i] - ab_n[i];
    ga_lu_solve(x->m, mem, est);
    error_scale(c, q, q1, n, sc);
    double err = scaled_max(ch, est, sc, n);
    if (!isfinite(err)) {
        snprintf(x->reason, sizeof x->reason, "non-finite error estimate");
        return ST_NEWTON;
    }
    *err_out = err;
    if (err > 1.0) return ST_ERROR;
    /* W1 = W + 0.5 h (P_n + P1) */
    double *Wn = sc;   /* reuse */
    for (int i = 0; i < np; i++) Wn[i] = W[i] + 0.5 * h * (P_n[i] + P1[i]);
    if (!finite_all(q1, n) || !finite_all(v1, n) || !finite_all(Wn, np)) {
        snprintf(x->reason, sizeof x->reason, "non-finite state");
        return ST_NEWTON;
    }
    memcpy(q, q1, sizeof(double) * n);
    memcpy(v, v1, sizeof(double) * n);
    memcpy(W, Wn, sizeof(double) * np);
    if (slow) mem->scal[S_JAC] = JAC_NONE;
    memcpy(mem->a_prev, a_n, sizeof(double) * n);
    memcpy(mem->a, a1, sizeof(double) * n);
    memcpy(mem->ab, ab1, sizeof(double) * n);
    memcpy(mem->powers, P1, sizeof(double) * np);
    mem->scal[S_HPREV] = h;
    mem->scal[S_THETA] = isfinite(theta_seen) ? theta_seen : theta_p;
    mem->scal[S_ERRP] = err;
    return ST_OK;
}

static void intervals(double span, double h, int *n, double *hs)
{
    double k = ceil(span / h - 1e-9);
    if (!(k >= 1)) k = 1;
    *n = (int)fmin(k, 2e9);
    *hs = span / k;
}

int rk_ga_advance(rk_model *m, const rk_ga_config *c, const double *u, double t, double *y, double h,
                  rk_ga_memory *mem, char *msg, int msglen)
{
    if (!m || !c || !mem) return RK_ERROR;
    int n = m->nq, np = m->npow;
    ga_ctx x = {m, c, u, mem, n, np, NULL, "no step taken"};
    size_t wsize = 3 * (size_t)n + 9 * (size_t)n + 2 * (size_t)np + 4 * (size_t)n + 2 * (size_t)n + np + 8;
    double *wsp = malloc(sizeof(double) * wsize);
    if (!wsp) { fail(msg, msglen, "out of memory"); return RK_ERROR; }
    x.w = wsp;
    /* the memory at the start, restored on failure (GeneralizedAlpha.advance) */
    double *save = wsp + 3 * (size_t)n + 9 * (size_t)n + 2 * (size_t)np;
    double *ysave = save + 3 * (size_t)n + np;
    memcpy(save, mem->a, sizeof(double) * n);
    memcpy(save + n, mem->ab, sizeof(double) * n);
    memcpy(save + 2 * n, mem->a_prev, sizeof(double) * n);
    memcpy(save + 3 * n, mem->powers, sizeof(double) * np);
    double sv_hprev = mem->scal[S_HPREV], sv_hnext = mem->scal[S_HNEXT];
    double sv_theta = mem->scal[S_THETA], sv_errp = mem->scal[S_ERRP];
    (void)ysave;
    if (mem->scal[S_JAC] != JAC_NONE && mem->scal[S_LUOK] == 0.0) ga_factor(&x, mem->scal[S_LUH]);
    double t_end = t + h;
    int halvings = 0, rejections = 0, status = RK_OK;
    double h_try = fmin(mem->scal[S_HNEXT], c->max_step);
    double *ywork = malloc(sizeof(double) * (2 * (size_t)n + np));
    if (!ywork) { free(wsp); fail(msg, msglen, "out of memory"); return RK_ERROR; }
    memcpy(ywork, y, sizeof(double) * (2 * n + np));
    m->failed = 0;
    for (;;) {
        double remaining = t_end - t;
        if (remaining <= 1e-12 * fmax(1.0, fabs(t_end))) break;
        int k;
        double hs;
        intervals(remaining, h_try, &k, &hs);
        if (m->failed) {       /* the right-hand side itself failed (momentum inflow): no retry */
            fail(msg, msglen, "%s", m->message);
            status = RK_FAIL;
            break;
        }
        if (halvings > c->max_halvings || rejections > c->max_rejections || hs < 1e-14 * fmax(1.0, fabs(t))) {
            fail(msg, msglen, "generalized-alpha: no step at t = %.6g s down to h = %.3g s (%s); the solution "
                 "changes faster than the tolerances allow (rtol, atol) or the equations are singular",
                 t, hs, x.reason);
            status = RK_FAIL;
            break;
        }
        double err = 0.0;
        int r = ga_step(&x, t, ywork, hs, &err, msg, msglen);
        if (r != ST_OK && m->failed) {
            fail(msg, msglen, "%s", m->message);
            status = RK_FAIL;
            break;
        }
        if (r == ST_FAIL) { status = RK_FAIL; break; }
        if (r == ST_NEWTON) { halvings++; h_try = 0.5 * hs; continue; }
        if (r == ST_ERROR) {
            mem->counters[2]++;
            rejections++;
            h_try = hs * fmax(0.1, 0.9 * pow(err, -1.0 / 3.0));
            snprintf(x.reason, sizeof x.reason, "local error %.3g times the tolerance", err);
            continue;
        }
        mem->counters[1]++;
        halvings = rejections = 0;
        t = t + hs;
        double grow = 0.9 * pow(fmax(err, 1e-10), -1.0 / 3.0);
        h_try = fmin(grow > 1.3 ? hs * fmin(3.0, grow) : hs, c->max_step);
        mem->scal[S_HNEXT] = h_try;
    }
    if (status == RK_OK) {
        memcpy(y, ywork, sizeof(double) * (2 * n + np));
    } else {
        memcpy(mem->a, save, sizeof(double) * n);
        memcpy(mem->ab, save + n, sizeof(double) * n);
        memcpy(mem->a_prev, save + 2 * n, sizeof(double) * n);
        memcpy(mem->powers, save + 3 * n, sizeof(double) * np);
        mem->scal[S_HPREV] = sv_hprev;
        mem->scal[S_HNEXT] = sv_hnext;
        mem->scal[S_THETA] = sv_theta;
        mem->scal[S_ERRP] = sv_errp;
    }
    free(ywork);
    free(wsp);
    return status;
}

/* ------------------------------------------------------------------ RK4 */
int rk_rk4_advance(rk_model *m, const double *u, double t, double *y, double h, double max_step,
                   int64_t *counters, char *msg, int msglen)
{
    if (!m) return RK_ERROR;
    int n = m->nq, np = m->npow, N = 2 * n;
    double *w = malloc(sizeof(double) * (6 * (size_t)N + 4 * (size_t)np));
    if (!w) { fail(msg, msglen, "out of memory"); return RK_ERROR; }
    double *x = w, *k1 = x + N, *k2 = k1 + N, *k3 = k2 + N, *k4 = k3 + N, *xs = k4 + N, *Wv = xs + N,
           *P0 = Wv + np, *P1 = P0 + np, *Pd = P1 + np;
    int steps;
    double hs;
    intervals(h, max_step, &steps, &hs);
    memcpy(x, y, sizeof(double) * N);
    memcpy(Wv, y + N, sizeof(double) * np);
#define RATES(tt, X, K, P) do { memcpy((K), (X) + n, sizeof(double) * n); \
        solve_count(m, (tt), u, (X), (X) + n, (K) + n, (P), counters); } while (0)
    m->failed = 0;
    RATES(t, x, k1, P0);
    int status = RK_OK;
    for (int i = 0; i < steps; i++) {
        double ti = t + i * hs;
        for (int j = 0; j < N; j++) xs[j] = x[j] + hs / 2 * k1[j];
        RATES(ti + hs / 2, xs, k2, Pd);
        for (int j = 0; j < N; j++) xs[j] = x[j] + hs / 2 * k2[j];
        RATES(ti + hs / 2, xs, k3, Pd);
        for (int j = 0; j < N; j++) xs[j] = x[j] + hs * k3[j];
        RATES(ti + hs, xs, k4, Pd);
        for (int j = 0; j < N; j++) x[j] = x[j] + hs / 6 * (k1[j] + 2 * k2[j] + 2 * k3[j] + k4[j]);
        counters[1]++;
        if (m->failed) {       /* the momentum inflow did not converge */
            fail(msg, msglen, "%s", m->message);
            status = RK_FAIL;
            break;
        }
        if (!finite_all(x, N)) {
            fail(msg, msglen, "non-finite state after the RK4 step at t = %.6g s (h = %.3g s beyond the explicit "
                 "stability limit? reduce max_step or use generalized-alpha; a modal blade with static "
                 "corrections is stiff)", ti + hs, hs);
            status = RK_FAIL;
            break;
        }
        RATES(ti + hs, x, k1, P1);
        for (int j = 0; j < np; j++) Wv[j] = Wv[j] + 0.5 * hs * (P0[j] + P1[j]);
        memcpy(P0, P1, sizeof(double) * np);
    }
#undef RATES
    if (status == RK_OK) {
        memcpy(y, x, sizeof(double) * N);
        memcpy(y + N, Wv, sizeof(double) * np);
    }
    free(w);
    return status;
}

/* ------------------------------------------------------------------ Radau IIA (3 stages, order 5) */
#include <complex.h>

static int zlu_factor(double complex *A, int32_t *piv, int n)
{
    for (int k = 0; k < n; k++) {
        int p = k;
        double best = cabs(A[(size_t)k * n + k]);
        for (int i = k + 1; i < n; i++) {
            double x = cabs(A[(size_t)i * n + k]);
            if (x > best) { best = x; p = i; }
        }
        piv[k] = p;
        if (p != k)
            for (int j = 0; j < n; j++) {
                double complex t = A[(size_t)k * n + j];
                A[(size_t)k * n + j] = A[(size_t)p * n + j];
                A[(size_t)p * n + j] = t;
            }
        double complex d = A[(size_t)k * n + k];
        if (d == 0.0) continue;
        double complex inv = 1.0 / d;
        for (int i = k + 1; i < n; i++) {
            double complex *Ai = A + (size_t)i * n;
            double complex l = Ai[k] * inv;
            Ai[k] = l;
            if (l == 0.0) continue;
            const double complex *Ak = A + (size_t)k * n;
            for (int j = k + 1; j < n; j++) Ai[j] -= l * Ak[j];
        }
    }
    return RK_OK;
}

static void zlu_solve(const double complex *A, const int32_t *piv, int n, double complex *x)
{
    for (int k = 0; k < n; k++)
        if (piv[k] != k) { double complex t = x[k]; x[k] = x[piv[k]]; x[piv[k]] = t; }
    for (int i = 0; i < n; i++) {
        const double complex *Ai = A + (size_t)i * n;
        double complex s = x[i];
        for (int k = 0; k < i; k++) s -= Ai[k] * x[k];
        x[i] = s;
    }
    for (int i = n - 1; i >= 0; i--) {
        const double complex *Ai = A + (size_t)i * n;
        double complex s = x[i];
        for (int k = i + 1; k < n; k++) s -= Ai[k] * x[k];
        x[i] = s / Ai[i];
    }
}

/* Hairer & Wanner's transformation of the Radau IIA matrix (as scipy.integrate.Radau) */
#define RS6 2.449489742783178098197284
static const double RC[3] = {(4.0 - RS6) / 10.0, (4.0 + RS6) / 10.0, 1.0};
static const double RB[3] = {(16.0 - RS6) / 36.0, (16.0 + RS6) / 36.0, 1.0 / 9.0};
static const double RT[3][3] = {{0.09443876248897524, -0.14125529502095421, 0.03002919410514742},
                                {0.25021312296533332, 0.20412935229379994, -0.38294211275726192},
                                {1.0, 1.0, 0.0}};
static const double RTI[3][3] = {{4.17871859155190428, 0.32768282076106237, 0.52337644549944951},
                                 {-4.17871859155190428, -0.32768282076106237, 0.47662355450055044},
                                 {0.50287263494578682, -2.57192694985560522, 0.59603920482822492}};
/* collocation polynomial of a step: y(t_old + x h) = y_old + Z^T P (x, x^2, x^3) */
static const double RP[3][3] = {{13.0 / 3.0 + 7.0 * RS6 / 3.0, -23.0 / 3.0 - 22.0 * RS6 / 3.0, 10.0 / 3.0 + 5.0 * RS6},
                                {13.0 / 3.0 - 7.0 * RS6 / 3.0, -23.0 / 3.0 + 22.0 * RS6 / 3.0, 10.0 / 3.0 - 5.0 * RS6},
                                {1.0 / 3.0, -8.0 / 3.0, 10.0 / 3.0}};

static double mu_real(void) { return 3.0 + cbrt(9.0) - cbrt(3.0); }
static double complex mu_complex(void)
{
    return 3.0 + 0.5 * (cbrt(3.0) - cbrt(9.0)) - 0.5 * I * (pow(3.0, 5.0 / 6.0) + pow(3.0, 7.0 / 6.0));
}

enum { R_LUH = 0, R_JAC, R_FRESH, R_ZOK, R_ZH };

static void radau_factor(rk_model *m, rk_radau_memory *mem, double h)
{
    int n = m->nq;
    double mr = mu_real() / h;
    double complex mc = mu_complex() / h;
    double complex *Z = (double complex *)mem->zlu;
    const double *fq = mem->f_q, *fv = mem->f_v;
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) {
            size_t k = (size_t)i * n + j;
            double d = i == j ? 1.0 : 0.0;
            mem->lu[k] = mr * mr * d - mr * fv[k] - fq[k];
            Z[k] = mc * mc * d - mc * fv[k] - fq[k];
        }
    lu_factor(mem->lu, mem->piv, n);
    zlu_factor(Z, mem->piv + n, n);
    mem->scal[R_LUH] = h;
}

/* solve (mu/h I - J) x = r, J = [[0, I], [f_q, f_v]], through the nq-size Schur system */
static void radau_solve_real(const rk_model *m, const rk_radau_memory *mem, double mr, const double *r, double *x,
                             double *tmp)
{
    int n = m->nq;
    const double *rq = r, *rv = r + n;
    for (int i = 0; i < n; i++) {
        const double *fv = mem->f_v + (size_t)i * n;
        double s = 0.0;
        for (int j = 0; j < n; j++) s += fv[j] * rq[j];
        tmp[i] = rv[i] + mr * rq[i] - s;
    }
    lu_solve(mem->lu, mem->piv, n, tmp);
    for (int i = 0; i < n; i++) { x[i] = tmp[i]; x[n + i] = mr * tmp[i] - rq[i]; }
}

static void radau_solve_complex(const rk_model *m, const rk_radau_memory *mem, double complex mc,
                                const double complex *r, double complex *x, double complex *tmp)
{
    int n = m->nq;
    const double complex *rq = r, *rv = r + n;
    for (int i = 0; i < n; i++) {
        const double *fv = mem->f_v + (size_t)i * n;
        double complex s = 0.0;
        for (int j = 0; j < n; j++) s += fv[j] * rq[j];
        tmp[i] = rv[i] + mc * rq[i] - s;
    }
    zlu_solve((const double complex *)mem->zlu, mem->piv + n, n, tmp);
    for (int i = 0; i < n; i++) { x[i] = tmp[i]; x[n + i] = mc * tmp[i] - rq[i]; }
}

/* one step of size h from (t, x); returns 1 and the new x/W on convergence */
static int radau_step(rk_model *m, const rk_radau_config *c, const double *u, double t, double *x, double *Wk,
                      double h, rk_radau_memory *mem, double *w, char *reason, int rlen)
{
    int n = m->nq, N = 2 * n, np = m->npow;
    double *Zs = w, *Wt = Zs + 3 * N, *F = Wt + 3 * N, *P = F + 3 * N, *xs = P + 3 * np, *sc = xs + N,
           *dWr = sc + N, *tmpr = dWr + N;
    double complex *fc = (double complex *)(tmpr + N), *dWc = fc + N, *tmpc = dWc + N;
    double mr = mu_real() / h;
    double complex mc = mu_complex() / h;
    /* initial stage increments: the last step's collocation polynomial extrapolated */
    if (mem->scal[R_ZOK] != 0.0 && mem->scal[R_ZH] == h) {
        const double *Zp = mem->Z;
        for (int i = 0; i < 3; i++) {
            double xx = 1.0 + RC[i], p1 = xx, p2 = xx * xx, p3 = xx * xx * xx;
            for (int k = 0; k < N; k++) {
                double Qk[3];
                for (int j = 0; j < 3; j++) Qk[j] = Zp[0 * N + k] * RP[0][j] + Zp[1 * N + k] * RP[1][j] + Zp[2 * N + k] * RP[2][j];
                /* y_old + Q p(1 + c) - y_n, y_n = y_old + Z_prev[2] */
                Zs[i * N + k] = Qk[0] * p1 + Qk[1] * p2 + Qk[2] * p3 - Zp[2 * N + k];
            }
        }
    } else {
        memset(Zs, 0, sizeof(double) * 3 * N);
    }
    for (int i = 0; i < 3; i++)
        for (int k = 0; k < N; k++) Wt[i * N + k] = RTI[i][0] * Zs[k] + RTI[i][1] * Zs[N + k] + RTI[i][2] * Zs[2 * N + k];
    for (int k = 0; k < n; k++) {
        /* Newton's error is held below newton_tol of the absolute tolerance: fixed steps
         * have no error control that would absorb it */
        sc[k] = c->atol_q[k];
        sc[n + k] = c->atol_q[k] * c->rate_scale;
    }
    double norm_old = -1.0, rate = -1.0;
    for (int it = 0; it < c->max_iter; it++) {
        for (int i = 0; i < 3; i++) {
            for (int k = 0; k < N; k++) xs[k] = x[k] + Zs[i * N + k];
            double *Fi = F + i * N;
            memcpy(Fi, xs + n, sizeof(double) * n);
            solve_count(m, t + RC[i] * h, u, xs, xs + n, Fi + n, P + i * np, mem->counters);
        }
        if (!finite_all(F, 3 * N)) { snprintf(reason, rlen, "non-finite stage derivative at t = %.6g s", t); return 0; }
        for (int k = 0; k < N; k++) {
            double fr = RTI[0][0] * F[k] + RTI[0][1] * F[N + k] + RTI[0][2] * F[2 * N + k];
            double complex fz = (RTI[1][0] + I * RTI[2][0]) * F[k] + (RTI[1][1] + I * RTI[2][1]) * F[N + k]
                                + (RTI[1][2] + I * RTI[2][2]) * F[2 * N + k];
            xs[k] = fr - mr * Wt[k];
            fc[k] = fz - mc * (Wt[N + k] + I * Wt[2 * N + k]);
        }
        radau_solve_real(m, mem, mr, xs, dWr, tmpr);
        radau_solve_complex(m, mem, mc, fc, dWc, tmpc);
        double norm = 0.0;
        for (int k = 0; k < N; k++) {
            double e0 = fabs(dWr[k]) / sc[k], e1 = fabs(creal(dWc[k])) / sc[k], e2 = fabs(cimag(dWc[k])) / sc[k];
            double e = fmax(e0, fmax(e1, e2));
            if (!(e <= norm)) norm = isnan(e) ? INFINITY : e;
        }
        if (!isfinite(norm)) { snprintf(reason, rlen, "non-finite Newton increment at t = %.6g s", t); return 0; }
        if (norm_old >= 0.0) rate = norm_old > 0 ? norm / norm_old : 0.0;
        if (rate >= 0.0 && (rate >= 1.0 || pow(rate, c->max_iter - it) / (1.0 - rate) * norm > c->newton_tol)) {
            snprintf(reason, rlen, "Newton %s at t = %.6g s (contraction %.2g)", rate >= 1.0 ? "diverging" : "too slow",
                     t, rate);
            return 0;
        }
        for (int k = 0; k < N; k++) {
            Wt[k] += dWr[k];
            Wt[N + k] += creal(dWc[k]);
            Wt[2 * N + k] += cimag(dWc[k]);
        }
        for (int i = 0; i < 3; i++)
            for (int k = 0; k < N; k++) Zs[i * N + k] = RT[i][0] * Wt[k] + RT[i][1] * Wt[N + k] + RT[i][2] * Wt[2 * N + k];
        if (norm == 0.0 || (rate >= 0.0 && rate / (1.0 - rate) * norm < c->newton_tol)) {
            if (it >= 4 || rate > 0.5) mem->scal[R_JAC] = 0.0;   /* slow: a new Jacobian next step */
            for (int k = 0; k < N; k++) x[k] += Zs[2 * N + k];
            for (int j = 0; j < np; j++) Wk[j] += h * (RB[0] * P[j] + RB[1] * P[np + j] + RB[2] * P[2 * np + j]);
            memcpy(mem->Z, Zs, sizeof(double) * 3 * N);
            mem->scal[R_ZOK] = 1.0;
            mem->scal[R_ZH] = h;
            return 1;
        }
        norm_old = norm;
    }
    snprintf(reason, rlen, "Newton not converged in %d iterations at t = %.6g s", c->max_iter, t);
    return 0;
}

int rk_radau_advance(rk_model *m, const rk_radau_config *c, const double *u, double t, double *y, double h,
                     rk_radau_memory *mem, char *msg, int msglen)
{
    if (!m || !c || !mem) return RK_ERROR;
    int n = m->nq, N = 2 * n, np = m->npow;
    size_t off = 19 * (size_t)N + 3 * (size_t)np + 8;   /* radau_step's workspace */
    double *w = malloc(sizeof(double) * (off + N + np + 8));
    if (!w) { fail(msg, msglen, "out of memory"); return RK_ERROR; }
    double *x = w + off, *Wk = x + N;
    memcpy(x, y, sizeof(double) * N);
    memcpy(Wk, y + N, sizeof(double) * np);
    double zsave_ok = mem->scal[R_ZOK];
    m->failed = 0;
    double t_end = t + h, h_try = c->max_step;
    int halvings = 0, status = RK_OK;
    char reason[256] = "no step taken";
    for (;;) {
        double remaining = t_end - t;
        if (remaining <= 1e-12 * fmax(1.0, fabs(t_end))) break;
        int k;
        double hs;
        intervals(remaining, h_try, &k, &hs);
        if (halvings > c->max_halvings || hs < 1e-14 * fmax(1.0, fabs(t))) {
            fail(msg, msglen, "radau-iia: no step at t = %.6g s down to h = %.3g s (%s)", t, hs, reason);
            status = RK_FAIL;
            break;
        }
        int ok = 0;
        for (int attempt = 0; attempt < 2 && !ok; attempt++) {
            if (mem->scal[R_JAC] == 0.0 || (attempt == 1 && mem->scal[R_FRESH] == 0.0)) {
                double *a0 = w, *P0 = w + n;
                solve_count(m, t, u, x, x + n, a0, P0, mem->counters);
                if (!finite_all(a0, n)) {
                    fail(msg, msglen, "non-finite acceleration at t = %.6g s while forming the Jacobian", t);
                    free(w);
                    return RK_FAIL;
                }
                rk_colored_jacobian(m, u, t, x, x + n, a0, c->typical_q, c->rate_scale, mem->f_q, mem->f_v,
                                    mem->counters);
                mem->counters[3]++;
                mem->scal[R_JAC] = 1.0;
                mem->scal[R_FRESH] = 1.0;
                radau_factor(m, mem, hs);
            } else if (attempt == 1) {
                break;
            } else if (mem->scal[R_LUH] != hs) {
                radau_factor(m, mem, hs);
            }
            ok = radau_step(m, c, u, t, x, Wk, hs, mem, w, reason, sizeof reason);
            if (!ok) mem->scal[R_ZOK] = 0.0;
        }
        mem->scal[R_FRESH] = 0.0;
        if (m->failed) {
            fail(msg, msglen, "%s", m->message);
            status = RK_FAIL;
            break;
        }
        if (!ok) { halvings++; h_try = 0.5 * hs; continue; }
        mem->counters[1]++;
        t += hs;
        if (!finite_all(x, N)) {
            fail(msg, msglen, "non-finite state after the radau-iia step at t = %.6g s", t);
            status = RK_FAIL;
            break;
        }
    }
    if (status == RK_OK) {
        memcpy(y, x, sizeof(double) * N);
        memcpy(y + N, Wk, sizeof(double) * np);
    } else {
        mem->scal[R_ZOK] = zsave_ok;
    }
    free(w);
    return status;
}

/* ------------------------------------------------------------------ energy guard */
int rk_energy_residuals(const rk_model *m, const double *now, const double *e0, const double *W, double floor_,
                        double *out)
{
    if (!m) return RK_ERROR;
    int nb = m->s.nb;
    const double *Wb = W + 2;
    double sumW = 0.0, sumAbsW = 0.0;
    for (int b = 0; b < nb; b++) { sumW += Wb[b]; sumAbsW += fabs(Wb[b]); }
    double W_hub = W[0] - W[1] - sumW;
    double res_hub = now[0] - e0[0] - W_hub;
    double scale_hub = fabs(now[0]) + fabs(e0[0]) + fabs(W[0]) + fabs(W[1]) + sumAbsW + 1e-300;
    out[0] = res_hub / scale_hub;
    for (int b = 0; b < nb; b++) {
        double E = now[1 + b], E0 = e0[1 + b], V = now[1 + nb + b], V0 = e0[1 + nb + b];
        double rel = now[1 + 2 * nb + b], rel0 = e0[1 + 2 * nb + b];
        double rot = now[1 + 3 * nb + b], rot0 = e0[1 + 3 * nb + b];
        double res = E - E0 - Wb[b];
        /* quasi-steady: the magnitude of the air's work on the blade (W[2 + nb + b]) */
        double W_air = m->npow > 2 + nb ? fabs(W[2 + nb + b]) : 0.0;
        double scale = rel + rel0 + fabs(V) + fabs(V0) + fabs(rot - rot0) + fabs(Wb[b]) + W_air + 1e-6 * rot + floor_;
        out[1 + b] = res / scale;
    }
    return RK_OK;
}
