"""Integrators: convergence order, failure semantics, one interface."""
import numpy as np
import pytest

from rotor_fmu.integrators import GeneralizedAlpha, RK4, ScipyIVP, StepFailure, make_integrator
from rotor_fmu.parameters import RotorParameters
from rotor_fmu.rotor import Inputs, RotorModel


def smooth_model():
    p = RotorParameters(n_blades=2, fidelity="modal", n_modes=2, phi0=0.05, theta0=0.02,
                        static_correction=False)
    m = RotorModel(p)
    m.inputs = Inputs(shaft_torque=6e4, aero_lift=8000.0)
    return m


def final_state(integ, model, t_end, h):
    q, v = model.initial_state()
    y = np.concatenate([q, v, np.zeros(2)])
    integ.reset(0.0, y)
    for i in range(int(round(t_end / h))):
        y = integ.step(i * h, y, h)
    return y[:2 * model.n_q]


@pytest.mark.parametrize("name,order,steps", [("rk4", 4, (4e-3, 2e-3, 1e-3)),
                                              ("generalized-alpha", 2, (4e-3, 2e-3, 1e-3))])
def test_convergence_order(name, order, steps):
    model = smooth_model()
    t_end = 0.2
    ref = final_state(ScipyIVP(model, "DOP853", rtol=1e-12, atol=1e-12), model, t_end, t_end)
    errs = [np.max(np.abs(final_state(make_integrator(name, model), model, t_end, h) - ref)[1:])
            for h in steps]
    rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(rates - order) < 0.35), (errs, rates)


def test_failed_step_raises_and_leaves_memory():
    model = smooth_model()
    ga = GeneralizedAlpha(model)
    q, v = model.initial_state()
    y = np.concatenate([q, v, np.zeros(2)])
    ga.reset(0.0, y)
    y = ga.step(0.0, y, 1e-3)
    mem = ga.get_memory()
    y_bad = y.copy()
    y_bad[1] = np.nan
    with pytest.raises(StepFailure):
        ga.step(1e-3, y_bad, 1e-3)
    after = ga.get_memory()
    for k in ("a", "ab", "powers"):
        assert np.array_equal(mem[k], after[k])
    with pytest.raises(StepFailure):
        RK4(model).step(0.0, y_bad, 1e-3)


def test_all_integrators_agree_on_a_short_run():
    model = smooth_model()
    ref = final_state(ScipyIVP(model, "Radau", rtol=1e-10, atol=1e-10), model, 0.05, 0.05)
    for name, h in (("rk4", 1e-3), ("generalized-alpha", 5e-4), ("dop853", 0.05)):
        y = final_state(make_integrator(name, model, rtol=1e-10, atol=1e-10), model, 0.05, h)
        assert np.max(np.abs(y - ref)[1:] / (1 + np.abs(ref[1:]))) < 1e-3, name
