"""The compiled kernel against the numpy model (the oracle), to 1e-12 relative.

On random states of a realistic size (blade motions of a few per cent of the blade
length, rates of the order of the rotor speed), for every fidelity, hinge option and
drive: the per-blade mass blocks and forces, M(q), the quadratic-velocity vector, the
aerodynamic powers, the accelerations, the powers, the body energies and every output;
the colored Jacobian and the generalized-alpha iteration matrix; and whole
communication intervals of generalized-alpha and RK4 (same steps, rejections and
evaluations as the numpy integrators, same states).  The quasi-steady aerodynamics (hover,
climb, cyclic pitch, pretwist, the pitch-turned bending axes) and the elastic hub the same
way, with every fidelity and hinge option.
"""
from __future__ import annotations

import zlib
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from rotor_fmu import kernel
from rotor_fmu.integrators import GeneralizedAlpha, RK4, colored_jacobian
from rotor_fmu.parameters import RotorParameters
from rotor_fmu.rotor import Inputs, RotorModel
from rotor_fmu.simulation import Simulator

pytestmark = pytest.mark.skipif(not kernel.available(), reason=f"kernel not built: {kernel.unavailable_reason()}")

TOL = 1e-12

CONFIGS = {
    "rigid": dict(fidelity="rigid"),
    "rigid-locked": dict(fidelity="rigid", flap_hinge="locked", lag_hinge="locked", phi0=0.05, theta0=-0.02),
    "rigid-speed": dict(fidelity="rigid", drive="speed"),
    "modal": dict(fidelity="modal"),
    "modal-flap-locked": dict(fidelity="modal", flap_hinge="locked", phi0=0.03),
    "modal-lag-locked": dict(fidelity="modal", lag_hinge="locked", coupling_correction=False),
    "modal-speed-springs": dict(fidelity="modal", drive="speed", k_lag=5e4, n_modes=2, static_correction=False),
    "modal-no-rotary": dict(fidelity="modal", rotary_inertia_flap=0.0, rotary_inertia_lag=0.0,
                            torsional_inertia=0.0, structural_damping=0.0, n_blades=3),
    "fe": dict(fidelity="fe", n_elements=3),
    "fe-locked-speed": dict(fidelity="fe", n_elements=2, flap_hinge="locked", lag_hinge="locked", drive="speed",
                            hub_radius=0.0, nominal_speed=0.0),
    "fe-linear": dict(fidelity="fe", n_elements=2, stiffening=False, gravity=0.0, n_blades=2),
    # one blade: its Jacobian group writes whole columns, the iteration matrix is factorised dense
    "modal-one-blade": dict(fidelity="modal", n_blades=1, n_modes=2),
    # quasi-steady aerodynamics (inputs: AERO_INPUTS) and the elastic hub
    "rigid-qs-hover": dict(fidelity="rigid", aero_model="quasi-steady"),
    "rigid-qs-climb-hub": dict(fidelity="rigid", aero_model="quasi-steady", hub_support="elastic"),
    "rigid-hub": dict(fidelity="rigid", hub_support="elastic", n_blades=3),
    "rigid-locked-hub-speed": dict(fidelity="rigid", flap_hinge="locked", lag_hinge="locked", phi0=0.05,
                                   hub_support="elastic", drive="speed"),
    "modal-qs-cyclic-twist": dict(fidelity="modal", aero_model="quasi-steady", pretwist=-0.14),
    "modal-qs-hub-lag-locked": dict(fidelity="modal", aero_model="quasi-steady", hub_support="elastic",
                                    lag_hinge="locked", n_blades=3, pretwist=-0.1),
    "modal-hub-speed": dict(fidelity="modal", hub_support="elastic", drive="speed", n_modes=2,
                            static_correction=False),
    "fe-qs-hub-twist": dict(fidelity="fe", n_elements=3, aero_model="quasi-steady", hub_support="elastic",
                            pretwist=-0.14, tip_loss=0.95),
    "fe-locked-qs-speed": dict(fidelity="fe", n_elements=2, flap_hinge="locked", lag_hinge="locked",
                               drive="speed", aero_model="quasi-steady", hub_radius=0.0, nominal_speed=0.0),
}

#: the pitch and climb inputs of the quasi-steady configurations (hover: collective only; climb;
#: cyclic pitch)
AERO_INPUTS = {
    "rigid-qs-hover": dict(collective=0.12),
    "rigid-qs-climb-hub": dict(collective=0.14, climb_speed=3.0),
    "modal-qs-cyclic-twist": dict(collective=0.1, cyclic_cos=0.03, cyclic_sin=-0.02, climb_speed=1.0),
    "modal-qs-hub-lag-locked": dict(collective=0.1, cyclic_sin=0.02),
    "fe-qs-hub-twist": dict(collective=0.11, cyclic_cos=-0.02, climb_speed=2.0),
    "fe-locked-qs-speed": dict(collective=0.08, cyclic_cos=0.01, cyclic_sin=0.01),
}

_models = {}


def model(name) -> kernel.CompiledRotorModel:
    if name not in _models:
        m = kernel.CompiledRotorModel(RotorParameters(**CONFIGS[name]))
        _models[name] = m
    m = _models[name]
    m.inputs = Inputs(shaft_torque=2000.0, shaft_speed=36.0, aero_lift=8000.0, aero_drag=400.0,
                      aero_lift_cos=600.0, aero_lift_sin=-300.0, **AERO_INPUTS.get(name, {}))
    m.beta_acceleration = 0.7
    return m


def random_state(m: RotorModel, rng, size=0.03):
    """Blade motions of about ``size`` blade lengths, rates of that times the rotor speed."""
    scale = m.length_scale / m.coordinate_size
    q = rng.normal(size=m.n_q) * size * scale
    v = rng.normal(size=m.n_q) * size * scale * m.rate_scale
    q[0] = rng.uniform(-10, 10)
    v[0] = rng.uniform(-40, 40)
    return q, v


def rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300)) if b.size else 0.0


@pytest.mark.parametrize("name", list(CONFIGS))
def test_rhs_matches_numpy(name):
    m = model(name)
    rng = np.random.default_rng(zlib.crc32(name.encode()))   # not hash(): PYTHONHASHSEED varies it
    for _ in range(3):
        q, v = random_state(m, rng)
        M1, Q1, P1 = m.kernel_blade_terms(q, v)
        M0, Q0, _, P0 = RotorModel.blade_terms(m, 0.0, q, v)
        assert rel(M1, M0) < TOL and rel(Q1, Q0) < TOL and rel(P1, P0) < TOL
        # M(q) and the quadratic-velocity vector, assembled from the kernel's blocks
        Mi, Qi, _ = m.kernel_blade_terms(q, v, inertial_only=True)
        n, nb = m.n_blade, m.n_blades
        # (the numpy quadratic-velocity vector has the rotor's coordinates without the hub translations)
        Qv = np.concatenate([[Qi[:, 0].sum()], Qi[:, 1:1 + n].ravel()])
        Qv0 = RotorModel.quadratic_velocity_vector(m, q, v)
        # (zero for a hingeless rigid rotor: judged on the scale of the centrifugal moments)
        assert np.max(np.abs(Qv - Qv0)) <= TOL * max(np.max(np.abs(Qv0)), _load_scale(m, "root_moment"))
        Mfull = _assemble_mass(m, Mi)
        assert rel(Mfull, RotorModel.mass_matrix(m, q)) < TOL
        # accelerations, powers, energies, outputs
        a1, pw1 = m.solve(0.0, q, v)
        a0, pw0 = m.numpy_solve(0.0, q, v)
        # the accelerations solve M a = Q: equal to 1e-12, or (an ill-conditioned blade
        # block: two solvers differ by cond(M) eps) the kernel's a satisfies the numpy
        # model's equations with a residual below 1e-12 of their terms
        res = _residual(m, Mfull, M0, Q0, a1, v, q)
        assert rel(a1, a0) < TOL or res < TOL, (rel(a1, a0), res)
        assert rel(pw1, pw0) < max(TOL, 10 * rel(a1, a0))     # as exact as the accelerations in them
        e1, e0 = m.body_energies(q, v), m.numpy_body_energies(q, v)
        for k in e0:
            assert rel(e1[k], e0[k]) < TOL, k
        o1, o0 = m.outputs(0.0, q, v), m.numpy_outputs(0.0, q, v)
        assert set(o1) == set(o0)
        # the hub torque M_bb b'' + sum M_bk q_k'' - Q_b: judged on the scale of its terms
        hub_terms = max(abs(o0["hub_torque"]), float(np.sum(np.abs(Mfull[0] * a1))))
        assert abs(o1["hub_torque"] - o0["hub_torque"]) < max(TOL, 10 * rel(a1, a0)) * hub_terms
        # the root loads are the external minus the inertial forces, m L q'': given the
        # same accelerations (the kernel's), numpy's outputs are the kernel's to 1e-12
        o0 = _numpy_outputs_at(m, q, v, a1, o1["hub_torque"])
        scale = _force_scale(m, q, v, a1)
        for k in o0:
            err = rel(o1[k], o0[k])
            if k.startswith("root_"):
                # sums of large external and inertial point forces: judged on their scale
                arm = m.p.radius if "moment" in k else 1.0
                err = float(np.max(np.abs(o1[k] - o0[k]) / (arm * scale)))
            elif k.startswith("hub_force"):
                # the blades' forces summed (zero for a balanced rotor): on the blades' scale
                err = float(abs(o1[k] - o0[k]) / np.sum(scale))
            assert err < TOL, (k, err)


def _assemble_mass(m, M_loc):
    """M(q) (n_q, n_q) from the per-blade blocks (beta, the blade's own, the hub translations)."""
    n, nb, nh = m.n_blade, m.n_blades, m.n_hub_translation
    hub = [0] + list(range(m.n_q - nh, m.n_q))
    loc_hub = [0] + list(range(1 + n, 1 + n + nh))
    M = np.zeros((m.n_q, m.n_q))
    M[0, 0] = m.hub_inertia
    for i in (1, 2)[:nh]:
        M[hub[i], hub[i]] = m.p.support_mass
    for k in range(nb):
        sl = list(range(1 + k * n, 1 + (k + 1) * n))
        M[np.ix_(hub, hub)] += M_loc[k][np.ix_(loc_hub, loc_hub)]
        M[np.ix_(hub, sl)] = M_loc[k][np.ix_(loc_hub, range(1, 1 + n))]
        M[np.ix_(sl, hub)] = M_loc[k][np.ix_(range(1, 1 + n), loc_hub)]
        M[np.ix_(sl, sl)] = M_loc[k][1:1 + n, 1:1 + n]
    return M


def _blade_accelerations(m, a):
    """(nb, nc) accelerations of each blade's block: beta'', its own, the hub translations''."""
    nb, n = m.n_blades, m.n_blade
    parts = [np.full((nb, 1), a[0]), a[1:1 + nb * n].reshape(nb, n)]
    if m.n_hub_translation:
        parts.append(np.broadcast_to(a[-2:], (nb, 2)))
    return np.concatenate(parts, axis=1)


def _force_scale(m, q, v, a):
    """Per blade: sum over the Gauss points of |F_ext - m a_c| + m |L q''|."""
    _, _, k, _ = RotorModel.blade_terms(m, 0.0, q, v)
    qdd = _blade_accelerations(m, a)
    inertial = m.mass[None, :, None] * np.einsum("bgai,bi->bga", k["L"], qdd)
    return np.sum(np.abs(k["F_tot"]), axis=(1, 2)) + np.sum(np.abs(inertial), axis=(1, 2))


def _numpy_outputs_at(m, q, v, a, hub_torque):
    """RotorModel.outputs with its accelerations replaced by ``a``."""
    def solve(t, q, v, full=False):
        _, powers, k = RotorModel.solve(m, t, q, v, full=True)
        k.update(a=a, hub_torque=hub_torque)
        return a, powers, k
    m.solve = solve
    try:
        return RotorModel.outputs(m, 0.0, q, v)
    finally:
        del m.solve


def _residual(m, Mfull, M_loc, Q_loc, a, v, q=None):
    """Backward error of the accelerations ``a`` in the numpy model's equations of motion."""
    n, p = m.n_blade, m.p
    Q = np.concatenate([[Q_loc[:, 0].sum() - p.d_shaft * v[0]], Q_loc[:, 1:1 + n].ravel()])
    if m.n_hub_translation:
        # the support's springs and dampers on the hub translations
        support = np.array([p.support_stiffness_x * q[-2] + p.support_damping_x * v[-2],
                            p.support_stiffness_z * q[-1] + p.support_damping_z * v[-1]])
        Q = np.concatenate([Q, Q_loc[:, 1 + n:].sum(axis=0) - support])
    if m.p.drive == "torque":
        Q[0] += m.inputs.shaft_torque
        r = Mfull @ a - Q
    else:
        r = (Mfull @ a - Q)[1:]
    return float(np.max(np.abs(r)) / (np.max(np.abs(Mfull) @ np.abs(a)) + np.max(np.abs(Q))))


def _load_scale(m, key):
    arm = m.p.blade_length if "moment" in key else 1.0
    return arm * float(np.sum(m.mass)) * m.rate_scale ** 2 * m.p.radius


@pytest.mark.parametrize("name", ["rigid", "modal", "modal-one-blade", "fe-locked-speed", "rigid-qs-climb-hub", "modal-qs-cyclic-twist",
                                  "modal-hub-speed", "fe-qs-hub-twist"])
def test_jacobian_and_iteration_matrix_match_numpy(name):
    m = model(name)
    q, v = random_state(m, np.random.default_rng(7))
    if m.aero is not None:
        v[0] = 36.0     # the step below from a reversed rotor pitched up: descent, outside momentum theory
    ga = kernel.CompiledGeneralizedAlpha(m, rtol=1e-4, atol=2e-6, max_step=1e-3)
    a0, _ = m.solve(0.0, q, v)
    f_q0, f_v0 = colored_jacobian(ga, 0.0, q, v, a0)      # numpy loop over kernel evaluations
    f_q1, f_v1 = np.zeros_like(f_q0), np.zeros_like(f_v0)
    counters = np.zeros(4, np.int64)
    u = m.kernel_inputs()
    typical = np.ascontiguousarray(ga.typical_q)
    m._lib.rk_colored_jacobian(m._handle, u.ctypes.data, 0.0, q.ctypes.data, v.ctypes.data, a0.ctypes.data,
                               typical.ctypes.data, ga.rate_scale, f_q1.ctypes.data, f_v1.ctypes.data,
                               counters.ctypes.data)
    assert rel(f_q1, f_q0) < TOL and rel(f_v1, f_v0) < TOL
    assert counters[0] == 2 * len(m.jacobian_groups)
    # the iteration matrix: factorised in the kernel, used in a solve
    h = 1e-3
    ga.set_memory(dict(f_q=f_q0, f_v=f_v0, lu_h=np.array(h)))
    ref = GeneralizedAlpha(m, rtol=1e-4, atol=2e-6, max_step=1e-3)
    ref.jac = (f_q0, f_v0)
    ref._factor(h)
    S = scipy.linalg.lu_solve(ref.lu, np.eye(m.n_q))
    y = np.concatenate([q, v, np.zeros(m.n_work)])
    if m.aero is not None:
        # a step from the random state: Newton's iterates leave momentum theory (a descent through
        # the disk: the inflow fails, in both models alike); the factorisation is checked near rest
        y = _start(m, np.random.default_rng(7), size=1e-4)
    ga.reset(0.0, y)
    ga.advance(0.0, y, 1e-4)                 # factorises S(h) = I - b' h^2 f_q - g' h f_v in the kernel
    n = m.n_q
    hh = ga._scal[2]
    c = (1 - ga.af) / (1 - ga.am)
    f_q, f_v = ga._f_q, ga._f_v
    S_ref = np.eye(n) - ga.beta * hh * hh * c * f_q - ga.gamma * hh * c * f_v
    # several blades: the grouped Jacobian's block lower-triangular pattern, factorised by blocks
    assert ga._scal[5] == (2.0 if m.n_blades > 1 else 1.0)
    X = np.column_stack([ga.solve_iteration_matrix(e) for e in np.eye(n)])
    assert rel(S_ref @ X, np.eye(n)) < TOL
    assert rel(X, np.linalg.inv(S_ref)) < 1e-10
    assert S.shape == (n, n)


def _run_pair(make_ref, make_new, m_ref, m_new, y0, steps, dt, inputs=None):
    ref, new = make_ref(m_ref), make_new(m_new)
    ya, yb = y0.copy(), y0.copy()
    t = 0.0
    ref.reset(t, ya)
    new.reset(t, yb)
    for _ in range(steps):
        ya = ref.advance(t, ya, dt)
        yb = new.advance(t, yb, dt)
        t += dt
    return ref, new, ya, yb


def _start(m, rng, size=1e-3):
    """The start of a run: the paper's initial state with small random blade motions."""
    q, v = m.initial_state()
    dq, dv = random_state(m, rng, size=size)
    q[1:] += dq[1:]
    v[1:] += dv[1:]
    return np.concatenate([q, v, np.zeros(m.n_work)])


@pytest.mark.parametrize("name", list(CONFIGS))
def test_generalized_alpha_intervals_match_numpy(name):
    """Whole intervals of the kernel's generalized-alpha against the numpy integrator.

    On the kernel's right-hand side (the integrator alone): the same steps, rejections,
    evaluations and Jacobians, states and memory to 1e-12.  On the numpy model: the same
    decisions, states to 1e-10 (the accelerations of the two models agree to cond(M) eps).
    """
    m = model(name)
    m_np = RotorModel(m.p, basis=m.basis)
    m_np.inputs, m_np.beta_acceleration = m.inputs, m.beta_acceleration
    # (the FE blade in the air from 1e-3 motions: the first step's Newton iterates leave momentum
    # theory, in both models alike; smaller motions)
    y0 = _start(m, np.random.default_rng(3), size=1e-4 if name.startswith("fe") and m.aero is not None else 1e-3)
    opts = dict(rho_inf=0.8, rtol=1e-4, atol=2e-6, max_step=1.5e-3)
    for system, tol in ((m, TOL), (m_np, 1e-10)):
        ref, new, ya, yb = _run_pair(lambda s: GeneralizedAlpha(s, **opts),
                                     lambda s: kernel.CompiledGeneralizedAlpha(s, **opts), system, m, y0, 4, 0.005)
        assert (ref.n_steps, ref.n_rejected, ref.n_eval, ref.n_jac) == \
            (new.n_steps, new.n_rejected, new.n_eval, new.n_jac)
        assert ref.n_steps >= 4
        assert rel(yb, ya) < tol, rel(yb, ya)
        mem_ref, mem_new = ref.get_memory(), new.get_memory()
        assert set(mem_ref) == set(mem_new)
        for k, val in mem_ref.items():
            if k in ("theta", "err") and np.isnan(val):     # not known (the first-iterate rule) in both
                assert np.isnan(mem_new[k]), k
                continue
            if k == "theta":
                # Newton's contraction: the ratio of its second correction, near the round-off of the
                # iterate, to its first (1.5e-10 apart on the modal blade); it only gates the first-iterate
                # rule, whose decisions are the same (asserted above)
                assert rel(mem_new[k], val) < 1e-6, k
                continue
            if k in ("a", "ab"):
                # an accepted first iterate carries what one solve with the iteration matrix leaves, not
                # contracted by a second iteration: its round-off (the kernel's solve by blocks, scipy's
                # dense: 1.4e-12 on the twisted blade with cyclic pitch) and, on the numpy model, the
                # difference of the two models' finite-difference Jacobians (1e-5) times the Newton
                # correction (1.4e-9); the states, which these accelerations moved by h^2 beta, are held
                # to 1e-12 and 1e-10 above
                assert rel(mem_new[k], val) < (1e-11 if system is m else 1e-8), k
                continue
            # the Jacobian by forward differences: round-off times 1e7
            if k in ("f_q", "f_v") and system is m_np:
                # forward differences: round-off times 1e7, judged on the scale rate_scale^2 (1/s)
                floor = m.rate_scale ** (2 if k == "f_q" else 1)
                assert np.max(np.abs(mem_new[k] - val)) <= 1e-5 * max(np.max(np.abs(val)), floor), k
            else:
                assert rel(mem_new[k], val) < (tol if system is m else 1e-9), k


@pytest.mark.parametrize("name", ["rigid", "rigid-locked", "fe-linear", "rigid-qs-hover", "rigid-qs-climb-hub",
                                  "rigid-hub", "rigid-locked-hub-speed"])
def test_rk4_intervals_match_numpy(name):
    m = model(name)
    m_np = RotorModel(m.p, basis=m.basis)
    m_np.inputs, m_np.beta_acceleration = m.inputs, m.beta_acceleration
    y0 = _start(m, np.random.default_rng(5))
    ref, new, ya, yb = _run_pair(lambda s: RK4(s, max_step=1e-4), lambda s: kernel.CompiledRK4(s, max_step=1e-4),
                                 m_np, m, y0, 3, 1e-3)
    assert (ref.n_steps, ref.n_eval) == (new.n_steps, new.n_eval)
    assert rel(yb, ya) < TOL


def test_failure_leaves_state_and_memory_and_says_why():
    """A step the kernel cannot take raises StepFailure with the reason; the memory is the start's."""
    p = RotorParameters(fidelity="rigid", backend="compiled")
    sim = Simulator(p)
    assert isinstance(sim.model, kernel.CompiledRotorModel)
    sim.do_step(0.01)
    y, mem = sim.y.copy(), sim.integrator.get_memory()
    sim.inputs = Inputs(shaft_torque=1e30)
    from rotor_fmu.simulation import StepFailure
    with pytest.raises(StepFailure):
        sim.do_step(0.01)
    assert np.array_equal(sim.y, y)
    after = sim.integrator.get_memory()
    for k in mem:
        assert np.array_equal(after[k], mem[k]), k


_QS_HOVER = dict(aero_model="quasi-steady")


@pytest.mark.parametrize("kw", [dict(), dict(fidelity="rigid", drive="speed"), dict(fidelity="fe", n_elements=3),
                                dict(fidelity="rigid", **_QS_HOVER), dict(fidelity="modal", pretwist=-0.14, **_QS_HOVER),
                                dict(fidelity="rigid", hub_support="elastic", n_blades=3),
                                dict(fidelity="modal", hub_support="elastic", n_modes=2, **_QS_HOVER)])
def test_simulator_backends_agree(kw):
    """The Simulator on both backends: same internal steps, same outputs to 1e-12 (the quasi-steady
    runs with collective and cyclic pitch and a climb speed instead of the prescribed lift)."""
    runs = {}
    for backend in ("compiled", "numpy"):
        sim = Simulator(RotorParameters(backend=backend, **kw))
        if "aero_model" in kw:
            sim.inputs = Inputs(shaft_torque=sim.inputs.shaft_torque, shaft_speed=sim.inputs.shaft_speed,
                                collective=0.1, cyclic_cos=0.01, climb_speed=0.5)
        out = []
        hub = []
        for _ in range(5):
            sim.do_step(0.01)
            o = dict(sim.outputs())
            # the blades' in-plane forces summed cancel on a balanced rotor: judged below on one
            # blade's centrifugal force, not on their round-off sized sum
            hub.append([o.pop("hub_force_x"), o.pop("hub_force_z"), o.pop("hub_x"), o.pop("hub_z")])
            out.append(np.concatenate([np.atleast_1d(o[k]) for k in sorted(o)]))
        runs[backend] = (np.array(out), sim.integrator.n_steps, sim.integrator.n_rejected, type(sim.model),
                         np.array(hub))
    assert runs["compiled"][3] is kernel.CompiledRotorModel and runs["numpy"][3] is RotorModel
    assert runs["compiled"][1:3] == runs["numpy"][1:3]
    a, b = runs["compiled"][0], runs["numpy"][0]
    assert np.max(np.abs(a - b) / (np.max(np.abs(b), axis=0) + 1e-300)) < 1e-10
    p = RotorParameters(**kw)
    centrifugal = p.mass_per_length * p.radius ** 2 * p.omega0 ** 2
    hub_c, hub_n = runs["compiled"][4], runs["numpy"][4]
    assert np.max(np.abs(hub_c[:, :2] - hub_n[:, :2])) < 1e-10 * centrifugal
    # the hub's translation (zero on a fixed hub, round-off sized on a balanced rotor): in metres
    assert np.max(np.abs(hub_c[:, 2:] - hub_n[:, 2:])) < 1e-10 * p.radius


def test_missing_kernel_falls_back_to_numpy_and_logs_once(monkeypatch, caplog):
    monkeypatch.setattr(kernel, "_lib", None)
    monkeypatch.setattr(kernel, "_load_error", "no compiled kernel (test)")
    monkeypatch.setattr(kernel, "_warned", False)
    p = RotorParameters(fidelity="rigid")
    with caplog.at_level("WARNING", logger="rotor_fmu"):
        m1 = kernel.make_model(p)
        m2 = kernel.make_model(p)
    assert type(m1) is RotorModel and type(m2) is RotorModel
    assert sum("numpy backend" in r.getMessage() for r in caplog.records) == 1


# ---------------------------------------------------------------------- Radau IIA
def _radau_run(h, t_end=0.1, **kw):
    p = RotorParameters(**dict(dict(fidelity="rigid", integrator="radau-iia", max_step=h), **kw))
    sim = Simulator(p)
    for _ in range(int(round(t_end / 0.01))):
        sim.do_step(0.01)
    return sim


def test_radau_iia_converges_to_the_reference():
    """Rigid paper rotor, 0.1 s, against scipy's Radau at rtol 1e-12: within 1e-6 rad at 10 and
    5 ms steps; with a tight Newton tolerance the error falls at least like h^2.5 from 10
    to 5 ms; the stiff corrected modal blade runs at 5 ms steps."""
    ref = _radau_run(0.01, integrator="radau", rtol=1e-12, atol=1e-13)
    n = ref.n_q
    for h in (1e-2, 5e-3):
        sim = _radau_run(h)
        assert np.max(np.abs(sim.y[:n] - ref.y[:n])) < 1e-6
        assert np.max(np.abs(sim.y[n:2 * n] - ref.y[n:2 * n])) < 1e-4
    errs = []
    for h in (1e-2, 5e-3):
        p = RotorParameters(fidelity="rigid", integrator="radau-iia", max_step=h)
        sim = Simulator(p)
        sim.integrator = kernel.CompiledRadauIIA(sim.model, max_step=h, rtol=p.rtol, atol=p.atol, newton_tol=1e-5,
                                                 max_iter=20)
        for _ in range(10):
            sim.do_step(0.01)
        errs.append(np.max(np.abs(sim.y[:n] - ref.y[:n])))
    assert errs[1] < errs[0] / 2 ** 2.5, errs
    sim = _radau_run(5e-3, t_end=0.05, fidelity="modal")
    assert sim.integrator.n_steps == 10 and np.all(np.isfinite(sim.y))


def test_radau_iia_memory_round_trip_and_numpy_backend_refused():
    from rotor_fmu.parameters import ParameterError
    sim = _radau_run(5e-3, t_end=0.02)
    blob = sim.get_state()
    sim.do_step(0.01)
    y1 = sim.y.copy()
    sim.set_state(blob)
    sim.do_step(0.01)
    assert np.array_equal(sim.y, y1)
    with pytest.raises(ParameterError, match="integrator"):
        Simulator(RotorParameters(fidelity="rigid", integrator="radau-iia", backend="numpy"))


@pytest.mark.parametrize("kw", [dict(), dict(fidelity="rigid", n_blades=3),
                                dict(fidelity="modal", aero_model="quasi-steady", hub_support="elastic", n_modes=2)])
def test_energy_residuals_match_the_simulator_formula(kw):
    """The kernel's energy balance equals the Simulator's numpy formula (random work integrals)."""
    sim = Simulator(RotorParameters(**kw))
    sim.do_step(0.01)
    rng = np.random.default_rng(11)
    n = sim.n_q
    for _ in range(3):
        sim.y[2 * n:] += rng.normal(size=sim.model.n_work) * 100.0
        fast = sim.energy_residuals()
        saved = sim.model.energy_residuals
        sim.model.energy_residuals = lambda *a: None          # the numpy formula
        try:
            ref = sim.energy_residuals()
        finally:
            sim.model.energy_residuals = saved
        assert fast.shape == ref.shape and np.max(np.abs(fast - ref)) <= 1e-12 * max(1.0, np.max(np.abs(ref)))


def test_momentum_inflow_failure_is_the_numpy_models():
    """A step whose Newton iterates leave momentum theory (a state far from equilibrium: the
    induced velocity runs away) fails in the kernel as in the numpy model, with its message:
    FloatingPointError from an evaluation, StepFailure from the kernel's whole interval; the
    state is left alone."""
    m = model("modal-qs-cyclic-twist")
    q, v = random_state(m, np.random.default_rng(7))
    v[0] = 36.0
    y = np.concatenate([q, v, np.zeros(m.n_work)])
    m_np = RotorModel(m.p, basis=m.basis)
    m_np.inputs, m_np.beta_acceleration = m.inputs, m.beta_acceleration
    ref = GeneralizedAlpha(m_np, rtol=1e-4, atol=2e-6, max_step=1e-3)
    ref.reset(0.0, y)
    with pytest.raises(FloatingPointError, match="momentum inflow did not converge") as want:
        ref.advance(0.0, y, 1e-4)
    new = kernel.CompiledGeneralizedAlpha(m, rtol=1e-4, atol=2e-6, max_step=1e-3)
    new.reset(0.0, y)
    y1 = y.copy()
    from rotor_fmu.integrators import StepFailure
    with pytest.raises(StepFailure) as got:
        new.advance(0.0, y1, 1e-4)
    assert str(got.value) == str(want.value)
    assert np.array_equal(y1, y)


def test_baseline_build_matches_the_dispatched_one(tmp_path):
    """The hot loops are compiled for x86-64-v3 and for the baseline, and the loader picks one
    (target_clones): a machine without AVX2 runs the baseline code.  Built here without the
    clones (RK_NO_CLONES), it gives the same accelerations, powers and outputs as the library
    the package loads, to 1e-12 (modal blades with prescribed loads; FE blades with the
    quasi-steady air on the elastic hub)."""
    import shutil
    import subprocess
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler")
    src = Path(kernel.__file__).parent / "_kernel" / "rotor_kernel.c"
    lib_path = tmp_path / "baseline_kernel.so"
    subprocess.run([cc, "-O3", "-std=c99", "-fno-math-errno", "-fopenmp-simd", "-DRK_NO_CLONES", "-fPIC", "-shared",
                    str(src), "-o", str(lib_path), "-lm"], check=True)
    baseline = kernel.open_library(lib_path)
    for name in ("modal", "fe-qs-hub-twist"):
        p = RotorParameters(**CONFIGS[name])
        saved = kernel._lib
        kernel._lib = baseline
        try:
            m_base = kernel.CompiledRotorModel(p)
        finally:
            kernel._lib = saved
        m_disp = kernel.CompiledRotorModel(p)
        for m in (m_base, m_disp):
            m.inputs = model(name).inputs
            m.beta_acceleration = 0.7
        rng = np.random.default_rng(7)
        q, v = random_state(m_disp, rng)
        a0, p0 = m_disp.solve(0.0, q, v)
        a1, p1 = m_base.solve(0.0, q, v)
        # equal to 1e-12, or (an ill-conditioned blade block: cond(M) eps) the baseline's
        # accelerations satisfy the numpy model's equations to 1e-12 of their terms
        M0, Q0, _, _ = RotorModel.blade_terms(m_disp, 0.0, q, v)
        Mi, _, _ = m_disp.kernel_blade_terms(q, v, inertial_only=True)
        res = _residual(m_disp, _assemble_mass(m_disp, Mi), M0, Q0, a1, v, q)
        assert rel(a1, a0) < TOL or res < TOL, (name, rel(a1, a0), res)
        tol = max(1e-11, 10 * rel(a1, a0))
        assert rel(p1, p0) < tol
        o0, o1 = m_disp.outputs(0.0, q, v), m_base.outputs(0.0, q, v)
        scale = _force_scale(m_disp, q, v, a0)
        for key in o0:
            err = rel(o1[key], o0[key])
            if key.startswith("root_"):   # sums of large point forces: on their scale (test_rhs_matches_numpy)
                err = float(np.max(np.abs(o1[key] - o0[key])) / ((m_disp.p.radius if "moment" in key else 1.0)
                                                                 * np.max(scale)))
            elif key.startswith("hub_force"):
                err = float(abs(o1[key] - o0[key]) / np.sum(scale))
            assert err < tol, (name, key, err)


def test_radau_iia_with_the_air_and_the_elastic_hub():
    """The kernel's Radau IIA on quasi-steady air and the elastic hub (the work vector with the
    air's work): against scipy's Radau at rtol 1e-10 on the same right-hand side, 0.1 s."""
    states = {}
    for integ, kw in (("radau-iia", dict(max_step=2e-3)), ("radau", dict(rtol=1e-10, atol=1e-10))):
        p = RotorParameters(fidelity="rigid", aero_model="quasi-steady", hub_support="elastic", integrator=integ,
                            **kw)
        sim = Simulator(p)
        sim.inputs = Inputs(shaft_torque=73238.0, shaft_speed=36.63, collective=0.18, cyclic_cos=0.02)
        for _ in range(10):
            sim.do_step(0.01)
        assert isinstance(sim.model, kernel.CompiledRotorModel)
        assert np.max(np.abs(sim.energy_residuals())) < 1e-4
        states[integ] = sim.y[:sim.n_q]
    assert abs(states["radau"][-2]) > 1e-4          # the hub moves (cyclic pitch)
    assert np.max(np.abs(states["radau-iia"] - states["radau"])) < 1e-6


@pytest.mark.parametrize("compiled", [True, False], ids=["kernel", "numpy"])
def test_failed_interval_leaves_the_step_memory(compiled):
    """An interval that fails after some accepted sub-steps (here: a rejection with max_rejections 0,
    on the paper scene's impulsive start) leaves the step memory as it was, the first-iterate rule's
    contraction and error included (the kernel kept its last sub-step's before)."""
    from rotor_fmu.simulation import StepFailure, paper_inputs
    p = RotorParameters()
    sim = Simulator(p)
    sim.inputs = paper_inputs(p)
    cls = kernel.CompiledGeneralizedAlpha if compiled else GeneralizedAlpha
    ga = cls(sim.model, rho_inf=p.rho_inf, rtol=p.rtol, atol=p.atol, max_step=p.max_step)

    def rejections(k):
        ga.max_rejections = k
        if compiled:
            ga._cfg.max_rejections = k

    y, t = sim.y.copy(), 0.0
    ga.reset(t, y)
    for _ in range(50):
        before, steps = ga.get_memory(), ga.n_steps
        rejections(0)
        try:
            y = ga.advance(t, y, 0.01)
        except StepFailure:
            if ga.n_steps > steps:            # sub-steps were accepted before the failure
                after = ga.get_memory()
                # the step memory (GeneralizedAlpha.memory); the Jacobian and its factorisation stay
                # whatever the failed steps made them, in both integrators
                for k in ("a", "ab", "powers", "a_prev", "h_prev", "h_next", "theta", "err"):
                    assert np.array_equal(after[k], before[k], equal_nan=True), k
                return
            ga.set_memory(before)
            rejections(20)
            y = ga.advance(t, y, 0.01)
        t += 0.01
    pytest.fail("no interval failed after accepted sub-steps")
