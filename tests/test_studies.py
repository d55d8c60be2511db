"""Long studies (``ROTOR_FMU_SLOW=1``); the default suite runs short versions of them
(test_kane.py, test_equations.py::test_modal_follows_the_fe_blade_on_the_paper_scene)."""
import os

import numpy as np
import pytest

from rotor_fmu.parameters import RotorParameters
from rotor_fmu.scenarios import kane_parameters, run_kane, run_kane_simulator
from rotor_fmu.simulation import Simulator, run

REF = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "benchmarks", "data",
                   "kane_reference.npz")


@pytest.mark.slow
def test_kane_fe_mesh_and_step_convergence():
    """12 elements / 5e-3 s (rho_inf 0.9) against the stored 16 elements / 2.5e-3 s reference: converged
    to 2e-5 m, and the modal blade of the benchmark at 10 ms within 2e-4 m of it; both through the
    Simulator on the compiled kernel, the schedule as the speed drive's input (the FMU's path)."""
    ref = np.load(REF)
    t, tip, _ = run_kane_simulator(kane_parameters("fe", n_elements=12, integrator="generalized-alpha",
                                                   rho_inf=0.9), 5e-3)
    assert np.max(np.abs(tip - np.interp(t, ref["t"], ref["tip"]))) < 2e-5
    t, tip, _ = run_kane_simulator(kane_parameters("modal"), 0.01)
    assert np.max(np.abs(tip - np.interp(t, ref["t"], ref["tip"]))) < 2e-4


@pytest.mark.slow
def test_kane_numpy_analytic_drive_at_rho_0_9():
    """The same run on the numpy model with Kane's acceleration evaluated inside every step (run_kane,
    no memory restarts): with the Jacobian of the run formed once, at rest, it drifted 1.7 cm (failing
    from 2026-12-13 to 2026-12-25); formed again as the rotor speeds up, it converges."""
    ref = np.load(REF)
    t, tip, _ = run_kane(kane_parameters("fe", n_elements=12, integrator="generalized-alpha", rho_inf=0.9), 5e-3)
    assert np.max(np.abs(tip - np.interp(t, ref["t"], ref["tip"]))) < 2e-5


@pytest.mark.slow
def test_paper_scene_default_configuration_within_one_percent_of_fe():
    """The whole 2 s paper scene: default modal configuration against the FE blade at 2.5e-4 s."""
    fe = run(Simulator(RotorParameters(fidelity="fe", max_step=2.5e-4)), 2.0, 0.01, keys=("tip_height",))
    modal = run(Simulator(RotorParameters()), 2.0, 0.01, keys=("tip_height",))
    ref = fe["tip_height"][:, 0]
    assert np.max(np.abs(modal["tip_height"][:, 0] - ref)) <= 0.01 * np.max(np.abs(ref))
