/* rotor_kernel: the compiled equations of motion of rotor_fmu and its time steps.
 *
 * Plain C99 behind a plain C API: arrays and scalars in, arrays, a status code and a
 * message out.  No Python here; rotor_fmu/kernel.py loads it through ctypes, and a
 * native FMU could call the same functions.  The equations are those of the numpy
 * reference rotor_fmu/rotor.py (RotorModel), under the same names; the test suite holds
 * the two equal to 1e-12 on random states.
 */
#ifndef ROTOR_KERNEL_H
#define ROTOR_KERNEL_H

#include <stdint.h>

#define RK_OK 0
#define RK_FAIL 1      /* a step failure: the message says why */
#define RK_ERROR 2     /* bad arguments / out of memory */

#define RK_VERSION 5

/* The model: sizes, flags, scalars and the blade basis at the Gauss points (row-major,
 * the numpy layouts of rotor_fmu.basis.BladeBasis).  rk_new copies every array. */
typedef struct {
    int32_t nb, g, n;             /* blades, Gauss points, elastic coordinates */
    int32_t flap_free, lag_free;  /* hinge options */
    int32_t drive;                /* 0 torque, 1 speed */
    int32_t has_rotary, turning, has_damping, has_d_rest;
    double hub_radius, hub_inertia, k_flap, d_flap, k_lag, d_lag, d_shaft, phi0, theta0;
    double blade_length, damping_speed, wsum;
    const double *x, *weight, *mass, *aero_w;   /* (g) */
    const double *S, *R;                        /* (g, 3, n) */
    const double *H;                            /* (g, n, n) */
    const double *K, *D, *D_rest;               /* (n, n); D_rest used if has_d_rest */
    const double *tip;                          /* (3, n) */
    const double *tip_slopes;                   /* (2, n) */
    const double *J;                            /* (3) section inertia */
    const double *wR;                           /* (3, n) int R dx */
    const double *RJR;                          /* (n, n) */
    const double *azimuth_offset;               /* (nb) */
    /* quasi-steady aerodynamics (rotor_fmu/aero.py), pitch-turned bending axes and the elastic
     * hub (RotorModel._solve_elastic_hub); all zero/NULL for prescribed loads on a fixed hub */
    int32_t quasi_steady;         /* strip theory with uniform momentum inflow */
    int32_t aero_rotation;        /* the elastic section rotations turn the air velocity */
    int32_t pitch_stiffness;      /* K(pitch) = K - P0 + cos 2pitch Pc + sin 2pitch Ps */
    int32_t hub_elastic;          /* two in-plane hub translations (inertial x, z) */
    double air_density, lift_slope, drag_coefficient, chord, radius, disk_area, tip_loss, sigma_a;
    double support_mass, support_stiffness_x, support_stiffness_z, support_damping_x, support_damping_z;
    const double *w_lift, *w_drag, *twist;      /* (g) lift (tip loss) and drag weights, pretwist [rad] */
    const double *K_pitch;                      /* (3, n, n) P0, Pc, Ps if pitch_stiffness */
} rk_spec;

typedef struct rk_model rk_model;

/* The inputs of one call: [shaft_torque, shaft_speed, aero_lift, aero_drag, aero_lift_cos,
 * aero_lift_sin, beta_acceleration, gravity, climb_speed, collective, cyclic_cos, cyclic_sin] */
#define RK_NU 12

rk_model *rk_new(const rk_spec *spec);
void rk_free(rk_model *m);
int rk_version(void);
/* An axisymmetric rotor in axisymmetric conditions evaluates one blade for all (on by default): when
 * every blade's coordinates and rates are equal bit for bit and no input or hub motion tells the
 * blades apart (cyclic lift or pitch, the elastic hub, the quasi-steady strip loads), blade 0's terms
 * and solves are copied to the others, which would compute the same numbers.  0 evaluates every
 * blade always.  Returns the previous setting (-1 for a NULL model). */
int rk_set_blade_symmetry(rk_model *m, int on);
/* counts[0]: evaluations of every blade's terms since rk_new (rk_solve, rk_outputs, the Jacobian's),
 * counts[1]: those that found the blades alike and evaluated blade 0 only */
void rk_symmetry_counts(const rk_model *m, int64_t *counts);
int rk_nq(const rk_model *m);
/* length of the power vector: 2 + nb, and nb more (the air's power on each blade) when quasi-steady */
int rk_npow(const rk_model *m);
/* why the last call returned RK_FAIL outside a time step (the momentum inflow did not converge) */
const char *rk_message(const rk_model *m);

/* Per-blade mass blocks M_loc (nb, nc, nc), forces Q_loc (nb, nc), aerodynamic power (nb).
 * inertial_only: only the inertial terms (Q = the quadratic-velocity vector). */
int rk_blade_terms(rk_model *m, const double *u, const double *q, const double *v,
                   double *M_loc, double *Q_loc, double *aero_power, int inertial_only);
/* accelerations a (nq) and powers (rk_npow); RK_FAIL if the momentum inflow does not converge */
int rk_solve(rk_model *m, double t, const double *u, const double *q, const double *v,
             double *a, double *powers);
/* [E_hub, E_1..nb, V_1..nb, relative_1..nb, rotation_1..nb] */
int rk_body_energies(rk_model *m, const double *u, const double *q, const double *v, double *out);
/* outputs: per blade (nb each) tip_height, tip_lead, phi, theta, tip_defl_y, tip_defl_z,
 * tip_slope_y, tip_slope_z, root_force_y, root_moment_flap, root_moment_lag; then beta,
 * beta_dot, hub_torque, energy  (11 nb + 4); then the body energies of rk_body_energies (1 + 4 nb);
 * then thrust, rotor_torque_aero, hub_force_x, hub_force_z (4); then inflow_ratio,
 * thrust_coefficient, hub_x, hub_z (4) */
int rk_outputs(rk_model *m, double t, const double *u, const double *q, const double *v, double *out);

/* the energy balance of every body (rotor_fmu.simulation.Simulator.energy_residuals):
 * now, e0 from rk_body_energies, W the work integrals (rk_npow); out (1 + nb) */
int rk_energy_residuals(const rk_model *m, const double *now, const double *e0, const double *W, double floor_,
                        double *out);

/* Generalized-alpha (rotor_fmu.integrators.GeneralizedAlpha, the same decisions). */
typedef struct {
    double am, af, gamma, beta, error_constant, newton_kappa, rtol, max_step, rate_scale;
    double first_share, theta_floor;    /* GeneralizedAlpha.FIRST_ITERATE_SHARE, THETA_FLOOR */
    int32_t max_iter, max_halvings, max_rejections;
    const double *atol_q, *typical_q;   /* (nq) */
    const uint8_t *cyclic;              /* (nq) */
} rk_ga_config;

/* memory, owned by the caller (numpy arrays):
 * vec: a, ab, powers(np), a_prev  -> nq + nq + np + nq
 * scal: [h_prev, h_next, lu_h, jac_valid, jac_fresh, lu_valid, jac_speed, theta, err] (jac_speed: the rotor
 *   speed the Jacobian was formed at, NaN if not known; jac_valid: 0 none, 1 fresh, 2-4 its pattern;
 *   theta: Newton's contraction with the iteration matrix factorised now, seen on an earlier step, and err
 *   the local error of the last step, NaN if not known: the first-iterate rule)
 * f_q, f_v, lu: (nq, nq); piv: (nq) int32
 * counters: [n_eval, n_steps, n_rejected, n_jac] */
typedef struct {
    double *a, *ab, *powers, *a_prev, *scal, *f_q, *f_v, *lu;
    int32_t *piv;
    int64_t *counters;
} rk_ga_memory;

int rk_ga_advance(rk_model *m, const rk_ga_config *c, const double *u, double t, double *y, double h,
                  rk_ga_memory *mem, char *msg, int msglen);
/* x <- S^-1 x with the iteration matrix S = I - b' h^2 f_q - g' h f_v factorised in mem (by the
 * last rk_ga_advance; dense, or by blocks when S has the grouped Jacobian's block lower-triangular
 * pattern: scal[5] = 1 or 2; 3 when the blade blocks are alike and factorised once, as
 * rk_set_blade_symmetry says); RK_ERROR if no factorisation is held (scal[5] = 0) */
int rk_ga_lu_solve(const rk_model *m, const rk_ga_memory *mem, double *x);

/* one explicit RK4 communication interval (rotor_fmu.integrators.RK4) */
int rk_rk4_advance(rk_model *m, const double *u, double t, double *y, double h, double max_step,
                   int64_t *counters, char *msg, int msglen);

/* colored forward-difference Jacobian (rotor_fmu.integrators.colored_jacobian) */
int rk_colored_jacobian(rk_model *m, const double *u, double t, const double *q, const double *v,
                        const double *a0, const double *typical_q, double rate_scale,
                        double *f_q, double *f_v, int64_t *counters);

/* 3-stage Radau IIA (order 5), fixed steps of at most max_step (halved on a Newton
 * failure), simplified Newton with the colored Jacobian; the factorisations are kept while
 * the step is the same, the stages start from the last step's collocation polynomial.
 * memory: */
/* scal: [lu_h, jac_valid, jac_fresh, z_valid, z_h]; lu: real S (nq^2); zlu: complex S (2 nq^2 doubles);
 * piv: 2 nq; Z: (3, 2nq) the last step's stage increments */
typedef struct {
    double *scal, *f_q, *f_v, *lu, *zlu, *Z;
    int32_t *piv;
    int64_t *counters;
} rk_radau_memory;

typedef struct {
    double max_step, rtol, newton_tol, rate_scale;
    int32_t max_iter, max_halvings;
    const double *atol_q, *typical_q;
    const uint8_t *cyclic;
} rk_radau_config;

int rk_radau_advance(rk_model *m, const rk_radau_config *c, const double *u, double t, double *y, double h,
                     rk_radau_memory *mem, char *msg, int msglen);

#endif
