"""The RotorBlade FMU (issue #3): modelDescription contract, fmpy validate, equality with a
direct Simulator run, fmi2Discard / fmi2Error behaviour, FMU state round trips, two
instances in one process, the plain C host and the fmpy command line.

The FMU is built once per session (build_fmu.build into a temporary directory).
Simulations are short (<= 0.05 s) and mostly use fidelity 'rigid' to stay fast.
"""
from __future__ import annotations

import math
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

if os.environ.get("CI"):   # CI must have it: fail loudly instead of skipping
    import fmpy  # noqa: F401
else:
    pytest.importorskip("fmpy")
from fmpy import read_model_description  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402

import fmu_support  # noqa: E402
from fmu_support import FMI_DISCARD, FMI_ERROR, FMI_OK, N_BLADES, built_fmu, compiled, unzipped_fmu  # noqa: E402

import build_fmu  # noqa: E402
from rotor_fmu.parameters import RotorParameters  # noqa: E402
from rotor_fmu.simulation import Inputs, Simulator  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

INPUT_NAMES = ["shaft_torque", "shaft_speed", "aero_lift", "aero_drag", "aero_lift_cos", "aero_lift_sin"]
INPUT_UNITS = dict(shaft_torque="N.m", shaft_speed="rad/s", aero_lift="N", aero_drag="N", aero_lift_cos="N",
                   aero_lift_sin="N")
OUTPUT_UNITS = dict(beta="rad", phi="rad", theta="rad", omega="rad/s", tip_defl_y="m", tip_defl_z="m",
                    tip_slope_y="rad", tip_slope_z="rad", hub_torque="N.m", root_force_y="N",
                    root_moment_flap="N.m", root_moment_lag="N.m", energy="J")
BLADE_QUANTITIES = ["phi", "theta", "tip_defl_y", "tip_defl_z", "tip_slope_y", "tip_slope_z"]
PARAMETER_NAMES = ["radius", "hub_radius", "mass_per_length", "EI_flap", "EI_lag", "GJ", "EA", "rotor_inertia",
                   "omega0", "k_flap", "d_flap", "k_lag", "d_lag", "d_shaft", "gravity", "structural_damping",
                   "phi0", "theta0", "flap_hinge", "lag_hinge", "drive", "stiffening", "aero_shape", "fidelity",
                   "n_modes", "n_elements", "integrator", "max_step"]
#: FMU output name -> (Simulator.outputs() key, blade index or None)
OUTPUT_KEYS = dict(beta=("beta", None), omega=("beta_dot", None), hub_torque=("hub_torque", None),
                   energy=("energy", None), phi=("phi", 0), theta=("theta", 0), tip_defl_y=("tip_defl_y", 0),
                   tip_defl_z=("tip_defl_z", 0), tip_slope_y=("tip_slope_y", 0), tip_slope_z=("tip_slope_z", 0),
                   root_force_y=("root_force_y", 0), root_moment_flap=("root_moment_flap", 0),
                   root_moment_lag=("root_moment_lag", 0))
for _k in range(1, N_BLADES + 1):
    for _q in BLADE_QUANTITIES:
        OUTPUT_KEYS[f"blade[{_k}].{_q}"] = (_q, _k - 1)
OUTPUTS = list(OUTPUT_KEYS)
RIGID = dict(fidelity="rigid", integrator="rk4")


# ---------------------------------------------------------------------- fixtures
@pytest.fixture(scope="session")
def fmu_path():
    return built_fmu()


@pytest.fixture(scope="session")
def fmu_dir():
    return unzipped_fmu()


@pytest.fixture(scope="session")
def md(fmu_path):
    return read_model_description(str(fmu_path))


@pytest.fixture(scope="session")
def host_exe():
    return compiled("rotorblade_host.c", "-ldl", "-lm")


class Instance(fmu_support.Instance):
    def get(self, names=OUTPUTS):
        return super().get(names)


def direct_run(params, steps, inputs_of_step=None):
    """A direct Simulator run: outputs (in OUTPUTS order) after each step."""
    sim = Simulator(RotorParameters(n_blades=N_BLADES, **params))
    rows = []
    for i, h in enumerate(steps):
        if inputs_of_step is not None:
            sim.inputs = Inputs(**inputs_of_step(i))
        sim.do_step(h)
        out = sim.outputs()
        rows.append([float(out[k] if j is None else out[k][j]) for k, j in OUTPUT_KEYS.values()])
    return np.array(rows)


def fmu_run(inst, steps, inputs_of_step=None):
    rows = []
    for i, h in enumerate(steps):
        if inputs_of_step is not None:
            inst.set(**inputs_of_step(i))
        assert inst.step(h) == FMI_OK, inst.log
        rows.append(inst.get())
    return np.array(rows)


def varying_inputs(i):
    return dict(shaft_torque=58608.0 + 500.0 * i, shaft_speed=36.63, aero_lift=8750.0 + 300.0 * math.sin(i),
                aero_drag=200.0, aero_lift_cos=150.0, aero_lift_sin=-80.0)


# ---------------------------------------------------------------------- modelDescription.xml
def test_model_description_matches_contract(md):
    vars_ = {v.name: v for v in md.modelVariables}
    units = {u.name for u in md.unitDefinitions}
    for name in INPUT_NAMES:
        v = vars_[name]
        assert (v.causality, v.variability, v.type, v.unit) == ("input", "continuous", "Real", INPUT_UNITS[name])
        assert v.start is not None
    expected_outputs = dict(OUTPUT_UNITS)
    for k in range(1, N_BLADES + 1):
        for q in BLADE_QUANTITIES:
            expected_outputs[f"blade[{k}].{q}"] = OUTPUT_UNITS[q]
    assert f"blade[{N_BLADES + 1}].phi" not in vars_
    for name, unit in expected_outputs.items():
        v = vars_[name]
        assert (v.causality, v.variability, v.type, v.unit) == ("output", "continuous", "Real", unit), name
    described = {m["name"]: m for m in RotorParameters.describe()}
    for name in PARAMETER_NAMES:
        v, m = vars_[name], described[name]
        assert v.causality == "parameter" and v.variability == "fixed", name
        assert v.description.startswith(m["description"]), name
        if m["kind"] is float:
            assert v.type == "Real" and v.unit == m["unit"] and float(v.start) == m["default"], name
        elif m["kind"] is int:
            assert v.type == "Integer" and int(v.start) == m["default"], name
        elif m["kind"] is bool:
            assert v.type == "Boolean" and v.start == str(m["default"]).lower(), name
        else:
            assert v.type == "String" and v.start == m["default"], name
            for choice in m["choices"]:
                assert repr(choice) in v.description
        if m["kind"] in (float, int) and m["low"] is not None:
            check_range_matches_validation(name, m, v)
    assert vars_["stiffening"].type == "Boolean"
    assert "n_blades" in vars_ and int(vars_["n_blades"].start) == N_BLADES
    assert vars_["n_blades"].variability == "constant"
    for v in md.modelVariables:                      # a defined unit on every Real
        if v.type == "Real":
            assert v.unit in units, v.name
    outputs = {u.variable.name for u in md.outputs}
    assert outputs == {v.name for v in md.modelVariables if v.causality == "output"}
    assert {u.variable.name for u in md.initialUnknowns} == outputs
    cs = md.coSimulation
    assert cs.modelIdentifier == "RotorBlade" and md.modelName == "RotorBlade"
    assert not cs.needsExecutionTool
    assert cs.canHandleVariableCommunicationStepSize and cs.canGetAndSetFMUstate and cs.canSerializeFMUstate
    de = md.defaultExperiment
    assert float(de.startTime) == 0.0 and float(de.stopTime) == 2.0 and float(de.stepSize) > 0
    # input start values are the Simulator's own initial inputs (the paper's scene)
    u0 = Simulator(RotorParameters(n_blades=N_BLADES, **RIGID)).inputs
    for name in INPUT_NAMES:
        assert float(vars_[name].start) == getattr(u0, name)


def check_range_matches_validation(name, m, v):
    """min and max are accepted by RotorParameters, the next value outside each is rejected."""
    from rotor_fmu.parameters import ParameterError
    cast = float if m["kind"] is float else int
    lo, hi = cast(v.min), cast(v.max)
    base = dict(n_blades=N_BLADES, hub_radius=0.0) if name == "radius" else dict(n_blades=N_BLADES)
    for inside, outside in ((lo, np.nextafter(lo, -np.inf) if cast is float else lo - 1),
                            (hi, np.nextafter(hi, np.inf) if cast is float else hi + 1)):
        if name in ("hub_radius", "rotor_inertia", "radius", "mass_per_length"):
            continue   # cross-checked against other parameters (docs/fmu.md)
        RotorParameters(**base, **{name: cast(inside)})
        with pytest.raises(ParameterError):
            RotorParameters(**base, **{name: cast(outside)})


def test_fmpy_validate(fmu_path):
    from fmpy.validation import validate_fmu
    assert validate_fmu(str(fmu_path)) == []


def test_fmu_layout(fmu_path):
    with zipfile.ZipFile(fmu_path) as z:
        names = set(z.namelist())
    assert {"binaries/linux64/RotorBlade.so", "resources/rotor_fmu/fmu/rotorblade_slave.py",
            "resources/rotor_fmu/fmu/rotorblade_boot.py", "resources/rotor_fmu/simulation.py",
            "resources/rotorblade_config.json", "documentation/index.html", "modelDescription.xml"} <= names
    assert not [n for n in names if n.startswith("binaries/") and n != "binaries/linux64/RotorBlade.so"]


def test_bundled_kernel_without_debug_sections(fmu_path, tmp_path):
    """build_fmu.py bundles the compiled kernel stripped of its debug sections (Python's CFLAGS carry
    -g): the same code, a third of the bytes to unzip at every fmpy.simulate_fmu."""
    import shutil
    from rotor_fmu import kernel
    if not kernel.available() or shutil.which("strip") is None:
        pytest.skip("no compiled kernel or no strip")
    with zipfile.ZipFile(fmu_path) as z:
        name = next(n for n in z.namelist() if n.startswith("resources/rotor_fmu/_rotor_kernel"))
        bundled = z.read(name)
    built = Path(kernel.__file__).parent / Path(name).name
    assert b".debug_info" not in bundled
    assert len(bundled) <= built.stat().st_size
    lib = tmp_path / Path(name).name
    lib.write_bytes(bundled)
    assert kernel.open_library(lib).rk_version() == kernel._lib.rk_version()


# ---------------------------------------------------------------------- results
@pytest.mark.parametrize("params, steps", [
    (RIGID, [2e-3] * 10 + [7e-3] * 2 + [1.2e-2]),                              # variable, some > max_step
    (dict(fidelity="modal", integrator="generalized-alpha", n_modes=2, n_elements=4), [5e-3] * 4 + [1e-2]),
])
def test_fmu_equals_direct_simulator(fmu_dir, md, params, steps):
    inst = Instance(fmu_dir, md, params=params)
    try:
        got = fmu_run(inst, steps, varying_inputs)
    finally:
        inst.free()
    want = direct_run(params, steps, varying_inputs)
    assert np.all(np.isfinite(want))
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


def test_outputs_available_after_initialisation(fmu_dir, md):
    inst = Instance(fmu_dir, md, params=RIGID)
    try:
        y0 = inst.get(["omega", "beta", "phi"])
    finally:
        inst.free()
    assert y0[0] == pytest.approx(RotorParameters().omega0) and y0[1] == 0.0 and y0[2] == 0.0


# ---------------------------------------------------------------------- failure handling
def test_nan_input_gives_discard_state_unchanged_and_retry_succeeds(fmu_dir, md):
    h = 5e-3
    a = Instance(fmu_dir, md, "a", params=RIGID)
    b = Instance(fmu_dir, md, "b", params=RIGID)
    try:
        for _ in range(3):
            assert a.step(h) == FMI_OK and b.step(h) == FMI_OK
        before = a.get()
        state_before = a.fmu.serializeFMUstate(a.fmu.getFMUstate())
        a.set(aero_lift=float("nan"))
        assert a.step(h) == FMI_DISCARD
        assert any(s == FMI_DISCARD and "aero_lift" in m for s, _, m in a.log), a.log
        np.testing.assert_array_equal(a.get(), before)
        a.set(aero_lift=8750.0)            # back to the value the state was saved with
        assert a.fmu.serializeFMUstate(a.fmu.getFMUstate()) == state_before
        for _ in range(2):                 # retry with a smaller step
            assert a.step(h / 2) == FMI_OK and b.step(h / 2) == FMI_OK
        np.testing.assert_array_equal(a.get(), b.get())
    finally:
        a.free()
        b.free()


@pytest.mark.parametrize("name, value, allowed", [
    ("radius", -1.0, "(0.0, 100.0]"),
    ("fidelity", "bogus", "'rigid', 'modal', 'fe'"),
    ("n_modes", 0, "[1, 60]"),
    ("hub_radius", 6.0, "radius"),
    ("integrator", "euler", "'generalized-alpha'"),
])
def test_bad_parameter_gives_error_not_fatal(fmu_dir, md, name, value, allowed):
    inst = Instance(fmu_dir, md, initialize=False)
    try:
        inst.fmu.setupExperiment(startTime=0.0)
        inst.fmu.enterInitializationMode()
        inst.set(**{name: value})
        with pytest.raises(FMICallException) as e:
            inst.fmu.exitInitializationMode()
        assert e.value.status == FMI_ERROR
        msgs = [m for s, _, m in inst.log if s == FMI_ERROR]
        assert msgs and name in msgs[-1] and repr(value) in msgs[-1] and allowed in msgs[-1], inst.log
        assert inst.step(1e-3) == FMI_ERROR       # still alive: an error, not a crash or fatal
    finally:
        inst.free()


def test_misuse_gives_error(fmu_dir, md):
    inst = Instance(fmu_dir, md, params=RIGID)
    try:
        with pytest.raises(FMICallException) as e:
            inst.set(radius=4.0)                  # fixed parameter after initialisation
        assert e.value.status == FMI_ERROR
        with pytest.raises(FMICallException) as e:
            inst.fmu.setReal([inst.vars["fidelity"].valueReference], [1.0])   # wrong type
        assert e.value.status == FMI_ERROR
        with pytest.raises(FMICallException) as e:
            inst.fmu.getReal([100000])                                      # unknown value reference
        assert e.value.status == FMI_ERROR
        assert inst.fmu.getString([inst.vars["fidelity"].valueReference]) == [b"rigid"]
        assert inst.step(5e-3) == FMI_OK
    finally:
        inst.free()


# ---------------------------------------------------------------------- FMU state
def test_fmu_state_round_trips(fmu_dir, md):
    h, n = 5e-3, 4
    params = dict(RIGID, k_flap=25000.0)
    a = Instance(fmu_dir, md, "a", params=params)
    fresh = Instance(fmu_dir, md, "fresh", params=RIGID)               # initialised, other parameters
    bare = Instance(fmu_dir, md, "bare", initialize=False)             # only instantiated
    try:
        fmu_run(a, [h] * n, varying_inputs)
        t_saved = a.t
        state = a.fmu.getFMUstate()
        blob = a.fmu.serializeFMUstate(state)
        first = fmu_run(a, [h] * n, varying_inputs)
        a.fmu.setFMUstate(state)
        a.t = t_saved
        again = fmu_run(a, [h] * n, varying_inputs)
        np.testing.assert_array_equal(again, first)
        for other in (fresh, bare):
            other.fmu.setFMUstate(other.fmu.deSerializeFMUstate(blob))
            other.t = t_saved
            np.testing.assert_array_equal(fmu_run(other, [h] * n, varying_inputs), first)
        a.fmu.freeFMUstate(state)
        with pytest.raises(FMICallException) as e:
            fresh.fmu.setFMUstate(fresh.fmu.deSerializeFMUstate(b"not a state"))
        assert e.value.status == FMI_ERROR
    finally:
        for i in (a, fresh, bare):
            i.free()


def test_step_at_wrong_communication_point_is_an_error(fmu_dir, md):
    inst = Instance(fmu_dir, md, params=RIGID)
    try:
        inst.t = 1.0
        assert inst.step(1e-3) == FMI_ERROR
    finally:
        inst.free()


# ---------------------------------------------------------------------- two instances
def test_two_instances_interleaved_equal_separate_runs(fmu_dir, md):
    pa = dict(RIGID, k_flap=18000.0)
    pb = dict(RIGID, k_flap=40000.0, omega0=30.0, mass_per_length=6.0)
    steps = [4e-3] * 8

    def inputs_b(i):
        return dict(varying_inputs(i), aero_lift=5000.0)

    a = Instance(fmu_dir, md, "a", params=pa)
    b = Instance(fmu_dir, md, "b", params=pb)
    try:
        ya, yb = [], []
        for i, h in enumerate(steps):
            a.set(**varying_inputs(i))
            b.set(**inputs_b(i))
            assert a.step(h) == FMI_OK and b.step(h) == FMI_OK
            ya.append(a.get())
            yb.append(b.get())
    finally:
        a.free()
        b.free()
    sep_a = Instance(fmu_dir, md, "sa", params=pa)
    try:
        ra = fmu_run(sep_a, steps, varying_inputs)
    finally:
        sep_a.free()
    sep_b = Instance(fmu_dir, md, "sb", params=pb)
    try:
        rb = fmu_run(sep_b, steps, inputs_b)
    finally:
        sep_b.free()
    np.testing.assert_array_equal(np.array(ya), ra)
    np.testing.assert_array_equal(np.array(yb), rb)
    assert not np.allclose(ra, rb)


# ---------------------------------------------------------------------- C host
_host_env = fmu_support.host_env


def test_c_host_runs_fmu_without_ld_preload(fmu_dir, md, host_exe, tmp_path):
    names = ["omega", "phi", "blade[2].phi", "tip_defl_y", "hub_torque", "energy"]
    r = subprocess.run([str(host_exe), "-s", str(fmu_dir), "0.04", "0.005", "fidelity=rigid", "integrator=rk4",
                        "k_flap=20000", "aero_lift=9000", "--", *names],
                       capture_output=True, text=True, env=_host_env(), cwd=tmp_path, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "# state round trip: identical" in r.stdout
    lines = [l for l in r.stdout.splitlines() if l and not l.startswith("#")]
    assert lines[0] == "time," + ",".join(names)
    got = np.array([[float(x) for x in l.split(",")] for l in lines[1:]])
    assert got.shape == (9, 1 + len(names))
    params = dict(RIGID, k_flap=20000.0)
    sim = Simulator(RotorParameters(n_blades=N_BLADES, **params))
    sim.inputs = Inputs(**dict(vars(sim.inputs), aero_lift=9000.0))
    want = []
    for k in range(9):
        if k:
            sim.do_step(0.005)
        out = sim.outputs()
        want.append([sim.t] + [float(out[OUTPUT_KEYS[n][0]] if OUTPUT_KEYS[n][1] is None
                                     else out[OUTPUT_KEYS[n][0]][OUTPUT_KEYS[n][1]]) for n in names])
    np.testing.assert_allclose(got, np.array(want), rtol=1e-12, atol=1e-12)


def test_c_host_reports_errors(fmu_dir, host_exe, tmp_path):
    r = subprocess.run([str(host_exe), str(fmu_dir), "0.01", "0.005", "radius=-1"], capture_output=True,
                       text=True, env=_host_env(), cwd=tmp_path, timeout=300)
    assert r.returncode == 4 and "returned fmi2Error" in r.stderr and "'radius' = -1.0" in r.stderr, r.stderr
    # an explicit choice that does not work: a warning naming it, then the next candidate runs
    env = dict(_host_env(), ROTOR_FMU_PYTHON=sys.executable, ROTOR_FMU_LIBPYTHON="/nonexistent/libpython3.so")
    r = subprocess.run([str(host_exe), str(fmu_dir), "0.01", "0.005", "fidelity=rigid"], capture_output=True,
                       text=True, env=env, cwd=tmp_path, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "[Warning]" in r.stderr and "(logStatusWarning)" in r.stderr and "/nonexistent" in r.stderr, r.stderr


# ---------------------------------------------------------------------- fmpy command line
def test_fmpy_simulate_command_line(fmu_path, tmp_path):
    inp = tmp_path / "inputs.csv"
    inp.write_text("time,shaft_torque,aero_lift\n0,58608,6000\n1,58608,6000\n")
    out = tmp_path / "out.csv"
    cmd = [sys.executable, "-m", "fmpy.cli", "simulate", str(fmu_path), "--stop-time", "0.03",
           "--start-values", "fidelity", "rigid", "integrator", "rk4", "k_flap", "20000", "stiffening", "false",
           "--input-file", str(inp), "--output-file", str(out), "--output-variables", "omega", "phi"]
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, env=_host_env(), timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    from fmpy.util import read_csv
    res = read_csv(str(out))
    sim = Simulator(RotorParameters(n_blades=N_BLADES, fidelity="rigid", integrator="rk4", k_flap=20000.0,
                                    stiffening=False))
    sim.inputs = Inputs(**dict(vars(sim.inputs), shaft_torque=58608.0, aero_lift=6000.0))
    h = float(read_model_description(str(fmu_path)).defaultExperiment.stepSize)
    phi = [float(sim.outputs()["phi"][0])]
    while sim.t < 0.03 - 1e-12:
        sim.do_step(h)
        phi.append(float(sim.outputs()["phi"][0]))
    np.testing.assert_allclose(res["phi"], phi, rtol=1e-9, atol=1e-12)


def test_docs_variable_table_is_current():
    """docs/fmu.md carries the table that build_fmu.py --print-variables prints."""
    assert build_fmu.variables_markdown(N_BLADES) in (ROOT / "docs" / "fmu.md").read_text(encoding="utf-8")


# ---------------------------------------------------------------------- input derivatives
def test_input_derivatives_follow_a_speed_ramp_like_the_simulator(fmu_dir, md):
    """canInterpolateInputs: first derivatives set before each step reach the Simulator's
    input rates (the speed drive ends each step on the ramp); setting a value clears its
    derivative; bad calls are fmi2Error, higher orders a warning."""
    import ctypes
    assert md.coSimulation.canInterpolateInputs
    params = dict(RIGID, drive="speed", omega0=0.0)
    inst = Instance(fmu_dir, md, params=params)
    h, rate = 0.01, 3.0
    sim = Simulator(RotorParameters(n_blades=N_BLADES, **params))
    vr = inst.vr("shaft_speed")
    try:
        for n in range(10):
            inst.set(shaft_speed=rate * n * h)
            inst.fmu.setRealInputDerivatives([vr], [1], [rate])
            assert inst.step(h) == FMI_OK, inst.log
            sim.inputs = Inputs(**dict(sim.inputs.__dict__, shaft_speed=rate * n * h))
            sim.input_rates = Inputs(shaft_speed=rate)
            sim.do_step(h)
            assert inst.get(["omega"])[0] == pytest.approx(sim.outputs()["beta_dot"], rel=1e-12, abs=1e-12)
        assert inst.get(["omega"])[0] == pytest.approx(rate * 10 * h, abs=1e-12)
        # a value set after the derivative starts a new segment: held again
        inst.fmu.setRealInputDerivatives([vr], [1], [rate])
        inst.set(shaft_speed=0.5)
        assert inst.step(h) == FMI_OK
        assert inst.get(["omega"])[0] == pytest.approx(0.5, abs=1e-12)

        def raw(vrs, orders, values):
            n = len(vrs)
            return inst.call(inst.fmu.fmi2SetRealInputDerivatives, (ctypes.c_uint * n)(*vrs), n,
                             (ctypes.c_int * n)(*orders), (ctypes.c_double * n)(*values))
        assert raw([inst.vr("omega")], [1], [1.0]) == FMI_ERROR
        assert raw([vr], [0], [1.0]) == FMI_ERROR
        assert raw([vr], [1], [float("nan")]) == FMI_ERROR
        assert raw([vr], [2], [1.0]) in (FMI_OK, 1)     # fmpy passes fmi2Warning as no error
        assert any("only first derivatives" in m for m in inst.messages(1))
        assert inst.call(inst.fmu.fmi2SetRealInputDerivatives, None, 1, None, None) == FMI_ERROR
    finally:
        inst.free()


def test_a_few_outputs_read_directly_equal_the_full_output_list():
    """fmi2GetReal of a few outputs reads them from Simulator.outputs() one by one (the
    masters' usual call); they equal the same outputs taken from the list of all outputs,
    in initialisation (provisional model), after steps and after terminate."""
    from array import array

    from rotor_fmu.fmu import rotorblade_slave as slave
    inst = slave.RotorBladeInstance("direct", "", slave.DEFAULT_LOG_MASK, 2)
    table = slave.variable_table(2)
    vr = {v.name: i for i, v in enumerate(table)}
    few = ["omega", "phi", "blade[2].tip_defl_y", "hub_torque", "blade[1].root_moment_lag"]
    all_outputs = [v.name for v in table if v.causality == "output"]

    def get(names):
        code, data = inst.get_real(array("I", [vr[n] for n in names]).tobytes())
        assert code & 7 == 0, inst.take_log()
        return dict(zip(names, np.frombuffer(data)))
    assert inst.setup_experiment(0, 0.0, 0.0, 0, 0.0) & 7 == 0
    assert inst.enter_initialization_mode() & 7 == 0
    for name, value in (("fidelity", "rigid"), ("integrator", "rk4")):
        assert inst.set_string(array("I", [vr[name]]).tobytes(), (value.encode(),)) & 7 == 0
    direct, full = get(few), get(all_outputs)
    assert all(direct[n] == full[n] for n in few)
    assert inst.exit_initialization_mode() & 7 == 0
    t = 0.0
    for _ in range(3):
        assert inst.set_real(array("I", [vr["shaft_torque"]]).tobytes(), array("d", [6e4]).tobytes()) & 7 == 0
        assert inst.do_step(t, 1e-3, 1) & 7 == 0
        t += 1e-3
        direct = get(few)                  # first read after the step: the direct path
        full = get(all_outputs)
        assert all(direct[n] == full[n] for n in few) and direct == get(few)
    assert inst.terminate() & 7 == 0
    assert get(few) == {n: full[n] for n in few}
