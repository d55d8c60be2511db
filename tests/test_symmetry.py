"""The kernel's axisymmetric shortcut (rk_set_blade_symmetry).

When every blade's coordinates and rates are equal bit for bit and nothing tells the blades apart,
the kernel evaluates blade 0 and copies its terms, block solves and iteration-matrix factors to the
other blades.  It must change nothing but the time: runs with it on and off give the same states
and outputs, bit for bit; it must actually be used where it applies (else these tests prove
nothing: also under the quasi-steady strip loads, whose inflow sums every blade's thrust), and never
where the blades differ (a cyclic input, one blade disturbed, the elastic hub).  The symmetric runs also agree with the numpy model
(tests/test_kernel.py: test_simulator_backends_agree on the paper scene).
"""
from __future__ import annotations

import numpy as np
import pytest

from rotor_fmu import kernel
from rotor_fmu.parameters import RotorParameters
from rotor_fmu.rotor import Inputs
from rotor_fmu.simulation import Simulator

pytestmark = pytest.mark.skipif(not kernel.available(), reason=f"kernel not built: {kernel.unavailable_reason()}")

def _air(collective=0.1, climb_speed=0.5, **cyclic):
    """Quasi-steady inputs: the paper's shaft torque, pitch and climb instead of the prescribed lift."""
    return lambda u: Inputs(shaft_torque=u.shaft_torque, shaft_speed=u.shaft_speed, collective=collective,
                            climb_speed=climb_speed, **cyclic)


#: axisymmetric configurations: (parameters, inputs replacing the paper's or None)
ALIKE = {
    "paper-modal": (dict(), None),
    "modal-speed": (dict(drive="speed"), None),
    "rigid-3": (dict(fidelity="rigid", n_blades=3), None),
    "fe": (dict(fidelity="fe", n_elements=3), None),
    "modal-flap-locked-gravity": (dict(flap_hinge="locked", phi0=0.03, gravity=9.81), None),
    # the strip loads' uniform inflow sums every blade's thrust (blade 0's, nb times, in the same order)
    "rigid-qs-hover": (dict(fidelity="rigid", aero_model="quasi-steady"), _air(climb_speed=0.0)),
    "modal-qs-climb-twist": (dict(aero_model="quasi-steady", pretwist=-0.14), _air()),
}


def _run(params, symmetry, steps=30, dt=0.01, inputs=None, disturb=None):
    sim = Simulator(RotorParameters(**params))
    sim.model.blade_symmetry = symmetry
    if inputs is not None:
        sim.inputs = inputs(sim.inputs)
    if disturb is not None:
        disturb(sim)
    outs, lu_alike = [], 0
    start = sim.model.symmetry_counts()      # the set-up's evaluations ran with the default (on)
    for _ in range(steps):
        sim.do_step(dt)
        lu_alike += sim.integrator._scal[5] == 3.0 if hasattr(sim.integrator, "_scal") else 0
        o = sim.outputs()
        outs.append(np.concatenate([np.ravel(np.asarray(o[k], dtype=float)) for k in sorted(o)]))
    end = sim.model.symmetry_counts()
    sim.counts = (end[0] - start[0], end[1] - start[1])
    return sim, np.array(outs), lu_alike


def _bitwise_equal(a, b):
    return a.shape == b.shape and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("name", list(ALIKE))
def test_shortcut_changes_nothing_but_is_used(name):
    params, inputs = ALIKE[name]
    on, out_on, lu_on = _run(params, True, inputs=inputs)
    off, out_off, lu_off = _run(params, False, inputs=inputs)
    assert _bitwise_equal(on.y, off.y)
    assert _bitwise_equal(out_on, out_off)
    assert (on.integrator.n_eval, on.integrator.n_steps) == (off.integrator.n_eval, off.integrator.n_steps)
    terms, alike = on.counts
    assert alike == terms > 0          # every evaluation of an axisymmetric run, the Jacobian's too
    assert off.counts[1] == 0
    if on.integrator.name == "generalized-alpha":
        assert lu_on > 0 and lu_off == 0   # the iteration matrix's blade blocks factorised once
    # the blades' own outputs are the same on every blade
    o = on.outputs()
    assert np.all(np.asarray(o["tip_height"]) == np.asarray(o["tip_height"])[0])


def test_cyclic_lift_or_a_disturbed_blade_evaluates_every_blade():
    def cyclic(u):
        return Inputs(shaft_torque=u.shaft_torque, aero_lift=u.aero_lift, aero_lift_cos=300.0)

    def nudge(sim):
        n = sim.n_q
        sim.y[n + 1 + sim.model.n_blade] += 1e-9    # blade 1's first rate

    for kw in (dict(inputs=cyclic), dict(disturb=nudge)):
        on, out_on, lu_on = _run({}, True, steps=10, **kw)
        off, out_off, _ = _run({}, False, steps=10, **kw)
        assert on.counts[1] == 0 and lu_on == 0
        assert _bitwise_equal(on.y, off.y) and _bitwise_equal(out_on, out_off)


@pytest.mark.parametrize("params, inputs", [(dict(fidelity="rigid", hub_support="elastic", n_blades=3), None),
                                            (dict(fidelity="rigid", aero_model="quasi-steady"), _air(cyclic_cos=0.02)),
                                            (dict(aero_model="quasi-steady"), _air(cyclic_sin=-0.01))])
def test_elastic_hub_and_cyclic_pitch_evaluate_every_blade(params, inputs):
    on, out_on, _ = _run(params, True, steps=10, inputs=inputs)
    off, out_off, _ = _run(params, False, steps=10, inputs=inputs)
    assert on.counts[1] == 0
    assert _bitwise_equal(on.y, off.y) and _bitwise_equal(out_on, out_off)


def test_alike_factors_solve_unlike_right_hand_sides():
    """Factors copied from blade 0 must still solve a right-hand side whose blades differ."""
    sim, _, lu_alike = _run({}, True, steps=3)
    ga = sim.integrator
    assert ga._scal[5] == 3.0
    n = sim.n_q
    h = ga._scal[2]
    c = (1 - ga.af) / (1 - ga.am)
    S = np.eye(n) - ga.beta * h * h * c * ga._f_q - ga.gamma * h * c * ga._f_v
    rng = np.random.default_rng(3)
    for r in (rng.normal(size=n), np.r_[rng.normal(), np.tile(rng.normal(size=(n - 1) // 4), 4)]):
        x = ga.solve_iteration_matrix(r.copy())
        assert np.max(np.abs(S @ x - r)) < 1e-12 * max(1.0, np.max(np.abs(r)))


def test_symmetry_switch_reads_back():
    m = kernel.CompiledRotorModel(RotorParameters(fidelity="rigid"))
    assert m.blade_symmetry is True
    m.blade_symmetry = False
    assert m.blade_symmetry is False
