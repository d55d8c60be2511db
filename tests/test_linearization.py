"""rotor_fmu.linearization.rotor_modes: frequencies, decay rates and labels of the whole rotor's
modes in multi-blade coordinates (the ingredients of a Campbell diagram with damping)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from rotor_fmu.rotor import Inputs
from rotor_fmu.linearization import rotor_modes
from test_aero import _lock, rigid_rotor
from test_ground_resonance import coleman_roots, params


def _by_label(modes, label):
    return [m for m in modes if m["label"] == label]


def test_ground_resonance_modes_are_coleman_roots_with_their_names():
    p = params(30.0)
    modes = rotor_modes(p, 30.0, equilibrium=False)
    roots = np.abs(coleman_roots(p, 30.0).imag)
    (hub,) = _by_label(modes, "hub")
    (prog,) = _by_label(modes, "cyclic-1 lag progressive")
    reg = _by_label(modes, "cyclic-1 lag regressing")
    assert len(reg) == 2
    for m in [hub, prog] + reg:
        assert np.min(np.abs(roots - m["frequency"])) < 1e-6 * m["frequency"]
        assert abs(m["decay_rate"]) < 1e-8
    assert prog["frequency"] > 30.0 > max(r["frequency"] for r in reg)
    # inside the instability range the regressing lag mode grows
    modes = rotor_modes(p, 20.5, equilibrium=False)
    growing = [m for m in modes if m["decay_rate"] < -1.0]
    assert len(growing) == 1 and growing[0]["label"] == "cyclic-1 lag regressing"


def test_rigid_flap_modes_in_the_fixed_frame():
    """Three rigid blades hinged on the axis in hover: the cyclic flap modes appear at
    Omega (1 -+ sqrt(1 - zeta^2)) in the fixed frame with the rotating decay rate gamma Omega/16;
    the collective flap mode keeps its rotating frequency."""
    p = rigid_rotor(n_blades=3)
    omega = 36.63
    modes = rotor_modes(p, omega, Inputs(shaft_speed=omega, collective=0.1))
    gamma, _ = _lock(p)
    zeta = gamma / 16
    wd = math.sqrt(1 - zeta ** 2)
    (reg,) = _by_label(modes, "cyclic-1 flap regressing")
    (prog,) = _by_label(modes, "cyclic-1 flap progressive")
    (coll,) = _by_label(modes, "collective flap")
    assert reg["decay_rate"] == pytest.approx(zeta * omega, rel=0.01)
    assert prog["decay_rate"] == pytest.approx(zeta * omega, rel=0.01)
    assert prog["frequency"] == pytest.approx(omega * (1 + wd), rel=0.01)
    assert reg["frequency"] == pytest.approx(omega * (1 - wd), rel=0.02)
    assert 0.9 * omega < coll["frequency"] < omega and coll["decay_rate"] < reg["decay_rate"]


def test_whirl_labels_only_where_the_whirl_is_defined():
    """At rest the two whirls of a cyclic pair share one frequency and a real rotating-frame root
    (an overdamped hinge mode at low speed) is seen at exactly Omega: eig's eigenvectors there are
    round-off, so no progressive/regressing label (they were given by chance, twice the same)."""
    from rotor_fmu.parameters import RotorParameters
    at_rest = rotor_modes(RotorParameters(fidelity="rigid", hub_support="elastic", d_lag=0.0), 0.0)
    cyclic = [m["label"] for m in at_rest if m["label"].startswith("cyclic")]
    assert cyclic and set(cyclic) == {"cyclic-1 lag"}
    slow = rotor_modes(RotorParameters(fidelity="rigid"), 5.0)
    at_speed = [m for m in slow if m["label"].startswith("cyclic")]
    assert all(abs(m["frequency"] - 5.0) < 1e-6 for m in at_speed)          # every rotating root is real
    assert sorted(m["label"] for m in at_speed) == ["cyclic-1 flap aperiodic"] * 2 + ["cyclic-1 lag aperiodic"] * 2
    # where the rotating frame oscillates, the whirls keep their names
    fast = {m["label"] for m in rotor_modes(RotorParameters(fidelity="rigid"), 36.63)}
    assert {"cyclic-1 flap regressing", "cyclic-1 flap progressive", "cyclic-1 lag regressing",
            "cyclic-1 lag progressive"} <= fast
