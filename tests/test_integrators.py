"""Integrators: convergence order, error control, Newton that converges or fails, one interface."""
import math
import numpy as np
import pytest

from rotor_fmu.integrators import GeneralizedAlpha, RK4, ScipyIVP, StepFailure, make_integrator
from rotor_fmu.parameters import RotorParameters
from rotor_fmu.rotor import Inputs, RotorModel


def smooth_model():
    # free flap hinge, locked lag hinge: non-stiff (|lambda| < 250 s^-1), nonlinear
    p = RotorParameters(n_blades=2, fidelity="modal", n_modes=2, phi0=0.05, lag_hinge="locked",
                        static_correction=False, coupling_correction=False)
    m = RotorModel(p)
    m.inputs = Inputs(shaft_torque=6e4, aero_lift=8000.0)
    return m


def final_state(integ, model, t_end, h):
    q, v = model.initial_state()
    y = np.concatenate([q, v, np.zeros(model.n_work)])
    integ.reset(0.0, y)
    for i in range(int(round(t_end / h))):
        y = integ.advance(i * h, y, h)
    return y[:2 * model.n_q]


@pytest.mark.parametrize("name,order,steps", [("rk4", 4, (2e-3, 1e-3, 5e-4)),
                                              ("generalized-alpha", 2, (1e-3, 5e-4, 2.5e-4))])
def test_convergence_order(name, order, steps):
    """Fixed steps (tolerances so loose that the error control never shortens a step)."""
    model = smooth_model()
    t_end = 0.2
    ref = final_state(ScipyIVP(model, "DOP853", rtol=1e-12, atol=1e-12), model, t_end, t_end)
    errs = []
    for h in steps:
        integ = make_integrator(name, model, rtol=1e-1, atol=1.0, max_step=h)
        errs.append(np.max(np.abs(final_state(integ, model, t_end, h) - ref)[1:]))
        assert getattr(integ, "n_rejected", 0) == 0
    rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(rates - order) < 0.35), (errs, rates)


def test_error_control_meets_the_tolerance_where_max_step_would_not():
    """A long max_step on a fast blade: generalized-alpha shortens its steps by itself and lands
    within its tolerance of a tight reference; the same steps without control are far off."""
    model = smooth_model()
    t_end = 0.3
    ref = final_state(ScipyIVP(model, "Radau", rtol=1e-10, atol=1e-10), model, t_end, t_end)
    scale = np.max(np.abs(ref[1:model.n_q]))
    controlled = make_integrator("generalized-alpha", model, rtol=1e-5, atol=1e-6, max_step=0.05)
    y = final_state(controlled, model, t_end, 0.05)
    assert controlled.n_steps > 6 * 3                       # it refined the 0.05 s steps
    assert np.max(np.abs(y - ref)[1:model.n_q]) < 2e-2 * scale
    fixed = make_integrator("generalized-alpha", model, rtol=1.0, atol=1e3, max_step=0.05)
    y_fixed = final_state(fixed, model, t_end, 0.05)
    assert np.max(np.abs(y_fixed - ref)[1:model.n_q]) > 10 * np.max(np.abs(y - ref)[1:model.n_q])


class _Cubic:
    """q'' = -k q^3 - c q': a hardening spring that defeats Newton at long steps."""
    n_q = 1
    coordinate_size = np.array([1.0])
    cyclic = np.array([False])
    rate_scale = 1.0
    length_scale = 1.0

    def __init__(self, k=1e6, c=1.0):
        self.k, self.c = k, c

    def solve(self, t, q, v):
        return np.array([-self.k * q[0] ** 3 - self.c * v[0]]), np.zeros(1)

    def rhs(self, t, y):
        a, p = self.solve(t, y[:1], y[1:2])
        return np.concatenate([y[1:2], a, p])


def test_newton_never_accepts_an_unconverged_iterate():
    """Modified Newton with a Jacobian from the start of the step: on the stiffening spring it
    fails at the long step and the step is halved until it converges; the result agrees with a
    tight reference (an accepted unconverged iterate would not)."""
    sys = _Cubic()
    y0 = np.array([1.0, 0.0, 0.0])
    ga = GeneralizedAlpha(sys, rtol=1e-7, atol=1e-9, max_step=0.02)
    ga.reset(0.0, y0)
    y = ga.advance(0.0, y0, 0.02)
    ref = ScipyIVP(sys, "Radau", rtol=1e-11, atol=1e-12).advance(0.0, y0, 0.02)
    assert ga.n_steps > 10
    assert abs(y[0] - ref[0]) < 2e-4


class _Blowup(_Cubic):
    """Finite-time blow-up: q'' = q^3 (no solution past t ~ 1.2)."""

    def solve(self, t, q, v):
        return np.array([q[0] ** 3]), np.zeros(1)


def test_impossible_step_is_a_step_failure_with_the_reason():
    sys = _Blowup()
    y0 = np.array([1.0, 1.0, 0.0])
    ga = GeneralizedAlpha(sys, rtol=1e-6, atol=1e-8, max_step=0.1)
    ga.reset(0.0, y0)
    mem = ga.get_memory()
    with pytest.raises(StepFailure, match="generalized-alpha: no step at t"):
        ga.advance(0.0, y0, 2.0)
    after = ga.get_memory()
    for k in ("a", "ab", "powers", "h_next"):
        assert np.array_equal(after[k], mem[k])                 # a failed interval leaves the memory


def test_failed_step_raises_and_leaves_memory():
    model = smooth_model()
    ga = GeneralizedAlpha(model, max_step=1e-3)
    q, v = model.initial_state()
    y = np.concatenate([q, v, np.zeros(model.n_work)])
    ga.reset(0.0, y)
    y = ga.advance(0.0, y, 1e-3)
    mem = ga.get_memory()
    y_bad = y.copy()
    y_bad[1] = np.nan
    with pytest.raises(StepFailure):
        ga.advance(1e-3, y_bad, 1e-3)
    after = ga.get_memory()
    for k in ("a", "ab", "powers"):
        assert np.array_equal(mem[k], after[k])
    with pytest.raises(StepFailure):
        RK4(model, max_step=1e-3).advance(0.0, y_bad, 1e-3)


def test_all_integrators_agree_on_a_short_run():
    model = smooth_model()
    ref = final_state(ScipyIVP(model, "Radau", rtol=1e-10, atol=1e-10), model, 0.05, 0.05)
    for name, h in (("rk4", 1e-3), ("generalized-alpha", 5e-4), ("dop853", 0.05)):
        integ = make_integrator(name, model, rtol=1e-8, atol=1e-9, max_step=h)
        y = final_state(integ, model, 0.05, h)
        assert np.max(np.abs(y - ref)[1:] / (1 + np.abs(ref[1:]))) < 1e-3, name


def test_explicit_method_on_a_stiff_blade_stops_at_its_step_budget(monkeypatch):
    # DOP853 on the corrected modal paper blade takes ~400 steps per 10 ms: past the interval's
    # budget the step is a StepFailure that names it, and the Simulator's state is as it was
    from rotor_fmu.simulation import Simulator, paper_inputs
    monkeypatch.setattr(ScipyIVP, "max_steps_per_interval", 50)
    p = RotorParameters(integrator="dop853")
    sim = Simulator(p)
    sim.inputs = paper_inputs(p)
    t0, y0 = sim.t, sim.y.copy()
    with pytest.raises(StepFailure, match=r"DOP853: 50 steps in the interval \[0, 0.01\] s without reaching its end"):
        sim.do_step(0.01)
    assert sim.t == t0 and np.array_equal(sim.y, y0)


def test_jacobian_formed_again_as_the_rotor_speeds_up():
    """A torque-driven spin-up (constant input: no memory restarts) of the 12-element blade at
    rho_inf 0.9.  With the run's one Jacobian, formed at rest, Newton's accepted iterates carried
    errors that added up: 2.7 % of the peak tip deflection off a tight run after 12 s, with 1067
    rejected steps and every energy balance within 0.2 % (no guard saw it).  The Jacobian is now
    formed again once the speed has moved by 10 % of max(|its speed|, rate_scale)."""
    from rotor_fmu.rotor import Inputs
    from rotor_fmu.scenarios import kane_parameters
    from rotor_fmu.simulation import Simulator

    keys = ("tip_defl_z", "root_moment_lag", "beta_dot")

    def spin_up(**kw):
        p = kane_parameters("fe", n_elements=12, integrator="generalized-alpha", drive="torque", rho_inf=0.9, **kw)
        sim = Simulator(p)
        sim.inputs = Inputs(shaft_torque=4.0e5)      # 0 to 4.8 rad/s in 12 s
        out = []
        for _ in range(1200):
            sim.do_step(0.01)
            o = sim.outputs()
            out.append([float(np.ravel(o[k])[0]) for k in keys])
        return np.array(out), sim

    ref, _ = spin_up(max_step=1e-3, rtol=1e-7, atol=1e-9)
    run, sim = spin_up(max_step=2.5e-3)
    rel = np.max(np.abs(run - ref), axis=0) / np.max(np.abs(ref), axis=0)
    assert rel[0] < 0.005         # the tip's lag deflection: 0.14 % (it was 2.7 %)
    assert rel[1] < 0.02          # the lag root moment: 0.87 %
    assert rel[2] < 1e-6          # the rotor speed: 4.5e-8
    assert sim.integrator.n_jac > 1 and sim.integrator.n_rejected == 0
    # held at constant speed, the paper's rotor keeps its one Jacobian (speed within 0.5 %)
    paper = Simulator()
    for _ in range(50):
        paper.do_step(0.01)
    assert paper.integrator.n_jac == 1


def test_jacobian_speed_travels_with_the_memory():
    """get_memory / set_memory carry the speed the Jacobian was formed at, on both integrators; a
    memory without it (older callers) never calls its Jacobian stale."""
    from rotor_fmu.simulation import Simulator
    for backend in ("compiled", "numpy"):
        sim = Simulator(RotorParameters(backend=backend))
        sim.do_step(0.01)
        mem = sim.integrator.get_memory()
        assert float(mem["jac_speed"]) == pytest.approx(36.63, rel=0.01)
        other = Simulator(RotorParameters(backend=backend))
        other.integrator.set_memory(mem)
        assert float(other.integrator.get_memory()["jac_speed"]) == float(mem["jac_speed"])
        del mem["jac_speed"]
        other.integrator.set_memory(mem)
        assert math.isnan(float(other.integrator.get_memory()["jac_speed"]))
        assert not other.integrator._jacobian_stale(1e6)


def test_iteration_matrix_kept_for_a_step_equal_but_for_its_last_bits():
    """The equal sub-steps of a communication step, remaining / k, differ in their last bits; the
    iteration matrix is factorised again only for a step more than 1e-9 relative from its own (the
    same rule in the kernel: both backends take the same steps, tests/test_kernel.py)."""
    from rotor_fmu.integrators import GeneralizedAlpha
    from rotor_fmu.simulation import Simulator
    sim = Simulator(RotorParameters(backend="numpy"))
    ga = sim.integrator
    assert isinstance(ga, GeneralizedAlpha)
    for _ in range(60):               # past the start's short steps: at max_step from about 0.5 s
        sim.do_step(0.01)
    h = ga.lu_h
    assert not ga._step_changed(h * (1 + 1e-12)) and not ga._step_changed(h * (1 - 5e-10))
    assert ga._step_changed(h * (1 + 1e-6)) and ga._step_changed(0.5 * h)
    factored = []
    real = ga._factor
    ga._factor = lambda hh: (factored.append(hh), real(hh))
    steps = ga.n_steps
    for _ in range(10):
        sim.do_step(0.01)
    # 0.1 s at max_step 2.5 ms: 40 sub-steps of one length up to round-off, one factorisation at most
    # (it was one per communication step)
    assert ga.n_steps - steps == 40 and len(factored) <= 1, (ga.n_steps - steps, factored)


def test_first_iterate_rule_saves_evaluations_not_accuracy(monkeypatch):
    """Newton's first iterate, accepted when the last contraction predicts it within 2 % of the last
    step's local error, costs one evaluation instead of two.  On the paper scene's first second it
    saves 17 % of the evaluations (1489 against 1796), and the outputs move by a tenth of their
    distance to the converged FE reference or less (tip 4.3e-4 against 4.1e-3, lag root moment 9.0e-4
    against 3.7e-2 of their peaks).  Both backends take the same decisions (test_kernel)."""
    from rotor_fmu import bench
    from rotor_fmu.simulation import Simulator, paper_inputs, run

    keys = ("tip_height", "root_moment_lag", "root_moment_flap", "tip_defl_z")
    runs = {}
    assert GeneralizedAlpha.FIRST_ITERATE_SHARE == 0.02
    for share in (0.02, 0.0):
        monkeypatch.setattr(GeneralizedAlpha, "FIRST_ITERATE_SHARE", share)
        sim = Simulator()
        sim.inputs = paper_inputs(sim.p)
        runs[share] = (run(sim, 1.0, 0.01, keys=keys), sim.integrator.n_eval)
    (with_rule, n_rule), (without, n_without) = runs[0.02], runs[0.0]
    assert n_rule < 0.85 * n_without, (n_rule, n_without)
    ref = bench._load_reference("paper")
    n = len(without["time"])
    for k in keys:
        r = np.asarray(ref[k])[:n, 0]
        moved = np.max(np.abs(with_rule[k][:, 0] - without[k][:, 0]))
        off = np.max(np.abs(without[k][:, 0] - r))
        assert moved < 0.2 * off, (k, moved / np.max(np.abs(r)), off / np.max(np.abs(r)))


def test_first_iterate_rule_not_trusted_as_the_rotor_speeds_up(monkeypatch):
    """As the rotor speeds up away from the speed its Jacobian was formed at, Newton's contraction grows
    from step to step and the last step's no longer predicts this one's: in the torque-driven spin-up of
    the 12-element blade the first iterates the rule accepted carried Newton errors up to 0.6 of the
    step's local error (it promises 0.02), and the tip ended 0.31 % off a tight run instead of 0.14 %.
    The rule now holds only within 1 % of the Jacobian's speed: the spin-up with it is the spin-up
    without it to 5.4e-6 of each output's peak (the lag root moment; 1.7e-3 on the tip before)."""
    from rotor_fmu.rotor import Inputs
    from rotor_fmu.scenarios import kane_parameters
    from rotor_fmu.simulation import Simulator

    keys = ("tip_defl_z", "root_moment_lag", "beta_dot")
    runs = {}
    for share in (0.02, 0.0):
        monkeypatch.setattr(GeneralizedAlpha, "FIRST_ITERATE_SHARE", share)
        sim = Simulator(kane_parameters("fe", n_elements=12, integrator="generalized-alpha", drive="torque",
                                        rho_inf=0.9, max_step=2.5e-3))
        sim.inputs = Inputs(shaft_torque=4.0e5)
        out = []
        for _ in range(1200):
            sim.do_step(0.01)
            o = sim.outputs()
            out.append([float(np.ravel(o[k])[0]) for k in keys])
        runs[share] = np.array(out)
    moved = np.max(np.abs(runs[0.02] - runs[0.0]), axis=0) / np.max(np.abs(runs[0.0]), axis=0)
    assert np.all(moved < 5e-5), moved
