"""RotorBladeNative.fmu (build_fmu.py --native): the compiled kernel behind FMI 2.0 without Python.

Built once per module into a temporary directory; skipped without a C compiler or without the
compiled kernel (the baked model comes from the compiled backend's Simulator)."""
from __future__ import annotations

import math
import shutil
import subprocess

import numpy as np
import pytest

import fmu_support
from fmu_support import FMI_DISCARD, FMI_ERROR, FMI_OK, Instance

fmpy = pytest.importorskip("fmpy")

N_BLADES = 4
#: the integrator's settings the native FMU lets an importer set (bake.TUNABLE), and other values of them
TUNABLE = ("rtol", "atol", "max_step", "rho_inf")
SETTINGS = dict(rtol=1e-3, atol=1e-5, max_step=5e-3, rho_inf=0.6)


@pytest.fixture(scope="module")
def native_fmu(tmp_path_factory):
    import os
    if not (os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")):
        pytest.skip("no C compiler: the native FMU is compiled at build time")
    from rotor_fmu import kernel
    if not kernel.available():
        pytest.skip(f"the compiled kernel is not built ({kernel.unavailable_reason()})")
    import build_fmu
    out = tmp_path_factory.mktemp("native") / "RotorBladeNative.fmu"
    return build_fmu.build_native(blades=N_BLADES, out=out, check=False, quiet=True)


@pytest.fixture(scope="module")
def native_dir(native_fmu, tmp_path_factory):
    return fmu_support.unzip(native_fmu, tmp_path_factory.mktemp("native_unzipped"))


@pytest.fixture(scope="module")
def md(native_dir):
    return fmpy.read_model_description(str(native_dir))


def _reference_outputs(names, n_steps, h, **params):
    """The same outputs from rotor_fmu.simulation.Simulator (default parameters but ``params``,
    compiled backend)."""
    from rotor_fmu.fmu import rotorblade_slave as slave
    from rotor_fmu.parameters import RotorParameters
    from rotor_fmu.simulation import Simulator
    sim = Simulator(RotorParameters(n_blades=N_BLADES, **params))
    assert sim.model.backend == "compiled" and sim.p.integrator == "generalized-alpha"
    table = {v.name: v for v in slave.variable_table(N_BLADES)}
    rows = []

    def record():
        out = sim.outputs()
        rows.append([float(out[table[n].key]) if table[n].index is None else float(out[table[n].key][table[n].index])
                     for n in names])

    record()
    for _ in range(n_steps):
        sim.do_step(h)
        record()
    return np.array(rows)


def _outputs(md):
    return [v.name for v in md.modelVariables if v.causality == "output"]


# ---------------------------------------------------------------------- build, XML
def test_validate_and_exports(native_fmu, native_dir, md):
    """fmpy validate finds nothing; the library exports exactly the fmi2* functions and needs no Python."""
    from fmpy.validation import validate_fmu
    assert validate_fmu(str(native_fmu)) == []
    assert md.coSimulation.modelIdentifier == "RotorBladeNative"
    lib = native_dir / "binaries" / "linux64" / "RotorBladeNative.so"
    if shutil.which("nm"):
        r = subprocess.run(["nm", "-D", "--defined-only", str(lib)], capture_output=True, text=True, check=True)
        names = {line.split()[-1] for line in r.stdout.splitlines() if line.strip()}
        assert names and all(n.startswith("fmi2") for n in names), sorted(n for n in names if not n.startswith("fmi2"))
        assert {"fmi2Instantiate", "fmi2DoStep", "fmi2GetFMUstate", "fmi2DeSerializeFMUstate"} <= names
    if shutil.which("ldd"):
        r = subprocess.run(["ldd", str(lib)], capture_output=True, text=True)
        assert "python" not in r.stdout.lower()
    if shutil.which("objdump"):   # no glibc symbol newer than 2.28 (pow bound to its old version)
        import re
        out = subprocess.run(["objdump", "-T", str(lib)], capture_output=True, text=True, check=True).stdout
        versions = {tuple(int(x) for x in v.split(".")) for v in re.findall(r"GLIBC_(\d+(?:\.\d+)+)", out)}
        assert versions and max(versions) <= (2, 28), sorted(versions)[-3:]


def test_same_variables_as_python_fmu(md):
    """Inputs and outputs keep the Python FMU's names, value references and input start values; the
    integrator's settings stay parameters as in the Python FMU (causality parameter, variability
    fixed, initial exact, the same unit, range and description, the baked value as start); the
    other parameters are constants holding the baked values."""
    from rotor_fmu.fmu import rotorblade_slave as slave
    from rotor_fmu.parameters import RotorParameters
    table = slave.variable_table(N_BLADES)
    p = RotorParameters(n_blades=N_BLADES)
    by_name = {v.name: v for v in md.modelVariables}
    assert sorted(w.name for w in md.modelVariables if w.causality == "parameter") == sorted(TUNABLE)
    for vr, v in enumerate(table):
        w = by_name[v.name]
        assert w.valueReference == vr
        if v.causality in (slave.INPUT, slave.OUTPUT):
            assert w.causality == v.causality
            if v.causality == slave.INPUT:
                assert float(w.start) == v.start
        elif v.name in TUNABLE:
            assert (w.causality, w.variability, w.initial) == ("parameter", "fixed", "exact")
            assert float(w.start) == getattr(p, v.field) == v.start
            assert (float(w.min), float(w.max)) == (v.min, v.max)
            assert (w.unit, w.description) == (v.unit, v.description)
        else:
            assert (w.causality, w.variability) == ("local", "constant")
            if v.causality == slave.PARAMETER:
                want = getattr(p, v.field)
                got = w.start
                if w.type == "Real":
                    assert float(got) == float(want)
                elif w.type == "Boolean":
                    assert str(got).lower() in (str(want).lower(), str(int(want)))
                else:
                    assert str(got) == str(want)
    assert not md.coSimulation.canInterpolateInputs


def test_corrupt_model_bin_fails_instantiate(native_dir, md, tmp_path):
    """A model.bin of another format or build: fmi2Instantiate returns NULL with a message."""
    from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, defaultCallbacks
    for what, patch in (("magic", lambda b: b"XXXXXXXX" + b[8:]), ("version", lambda b: b[:8] + b"\x07" + b[9:]),
                        ("truncated", lambda b: b[:-9]), ("build", lambda b: b[:17] + b"g" + b[18:])):
        d = tmp_path / what
        shutil.copytree(native_dir, d)
        model_bin = d / "resources" / "model.bin"
        model_bin.write_bytes(patch(model_bin.read_bytes()))
        log = []
        cb = fmi2CallbackFunctions()
        logger = fmi2CallbackLoggerTYPE(lambda env, name, status, cat, msg: log.append((status, msg.decode())))
        cb.logger, cb.allocateMemory, cb.freeMemory = logger, defaultCallbacks.allocateMemory, \
            defaultCallbacks.freeMemory
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(d), modelIdentifier="RotorBladeNative", instanceName=what)
        with pytest.raises(Exception, match="instantiate"):
            fmu.instantiate(callbacks=cb)
        assert any(s == FMI_ERROR and "model.bin" in m for s, m in log), (what, log)
        fmu.freeLibrary()


# ---------------------------------------------------------------------- the paper scene
def test_paper_scene_matches_simulator(native_fmu, md):
    """fmpy.simulate_fmu at the DefaultExperiment = Simulator with the compiled backend: the same kernel
    calls, so every output agrees to 1e-10 of its largest magnitude.  Outputs that are round-off of a
    zero (the in-plane hub forces of a balanced rotor, about 1e-10 N against 1e4 N blade forces) are
    compared to 1e-6 N absolutely."""
    de = md.defaultExperiment
    assert (float(de.startTime), float(de.stopTime)) == (0.0, 2.0)
    h = float(de.stepSize)
    r = fmpy.simulate_fmu(str(native_fmu))
    names = _outputs(md)
    got = np.array([r[n] for n in names]).T
    n_steps = int(round(float(de.stopTime) / h))
    assert got.shape == (n_steps + 1, len(names))
    assert np.allclose(r["time"], np.arange(n_steps + 1) * h, rtol=0, atol=1e-12)
    ref = _reference_outputs(names, n_steps, h)
    scale = np.abs(ref).max(axis=0)
    bad = []
    for j, name in enumerate(names):
        tol = 1e-10 * scale[j] if scale[j] > 1e-6 else 1e-6
        err = np.abs(got[:, j] - ref[:, j]).max()
        if not err <= tol:
            bad.append((name, err, scale[j]))
    assert not bad, bad
    # the scene moved: not a comparison of two constant runs
    assert np.ptp(r["phi"]) > 1e-3 and np.ptp(r["beta"]) > 10


def test_same_steps_bit_identical_to_simulator(native_dir, md):
    """Stepped with exactly the Simulator's step size, the native FMU gives the same bits as
    Simulator.do_step: the same kernel calls with the same arguments, over the whole paper scene."""
    names = _outputs(md)
    ref = _reference_outputs(names, 200, 0.01)
    a = Instance(native_dir, md, "bits")
    try:
        assert np.array_equal(a.get(), ref[0])
        for k in range(1, 201):
            assert a.step(0.01) == FMI_OK, a.log
            got = a.get()
            assert np.array_equal(got, ref[k]), (k, [n for n, x, y in zip(names, got, ref[k]) if x != y])
    finally:
        a.free()


def test_model_bin_holds_the_simulators_data(native_dir):
    """resources/model.bin: the rk_spec of CompiledRotorModel, the integrator's configuration, y0,
    the initial energies and the guard, as the Simulator has them."""
    from rotor_fmu.fmu.native.bake import GA_INT_FIELDS, GA_REAL_FIELDS, read_model_bin
    from rotor_fmu.kernel import SPEC_ARRAY_FIELDS, SPEC_REAL_FIELDS, load, spec_fields
    from rotor_fmu.parameters import RotorParameters
    from rotor_fmu.simulation import ENERGY_GUARD_FRACTION, Simulator
    d = read_model_bin((native_dir / "resources" / "model.bin").read_bytes())
    assert d["kernel_version"] == load().rk_version()
    sim = Simulator(RotorParameters(n_blades=N_BLADES))
    ints, reals, arrays = spec_fields(sim.model)
    assert list(d["sizes"]) == [ints["nb"], ints["g"], ints["n"], sim.n_q, sim.model.n_work, sim.y.size]
    assert list(d["spec_real"]) == [reals[k] for k in SPEC_REAL_FIELDS]
    for k in SPEC_ARRAY_FIELDS:
        assert np.array_equal(d[k], arrays[k].ravel()), k
    cfg = sim.integrator._cfg
    assert list(d["ga_real"]) == [getattr(cfg, k) for k in GA_REAL_FIELDS]
    assert list(d["ga_int"]) == [getattr(cfg, k) for k in GA_INT_FIELDS]
    assert np.array_equal(d["atol_q"], sim.integrator.atol_q) and np.array_equal(d["y0"], sim.y)
    assert np.array_equal(d["energy0"], sim.energy0)
    assert d["guard"][0] == sim._energy_floor and d["guard"][1] == ENERGY_GUARD_FRACTION
    assert list(d["settings"]) == [getattr(sim.p, k) for k in TUNABLE]
    assert np.array_equal(d["coord_size"], sim.model.coordinate_size)
    assert list(d["tolerance"]) == [sim.model.length_scale, np.sum(sim.model.mass), sim.p.blade_length,
                                    sim.model.rate_scale]


@pytest.mark.parametrize("settings", [SETTINGS, dict(rtol=1e-13, atol=1.0000001e-15, max_step=1e-7, rho_inf=0.0),
                                      dict(rtol=0.1, atol=1.0, max_step=1.0, rho_inf=1.0),
                                      dict(rtol=3.3e-5, atol=7.7e-7, max_step=1.23e-3, rho_inf=0.074)])
def test_settings_config_is_the_python_integrators(native_dir, settings):
    """bake.settings_config (apply_settings of rotorblade_native.c in Python: the same operations in
    the same order) gives the configuration and energy floor of the Simulator of those settings bit for
    bit, from what model.bin holds; and generalized-alpha's coefficients for 20000 rho_inf values."""
    from rotor_fmu.fmu.native.bake import read_model_bin, settings_config
    from rotor_fmu.integrators import generalized_alpha_coefficients
    from rotor_fmu.parameters import RotorParameters
    from rotor_fmu.simulation import Simulator
    d = read_model_bin((native_dir / "resources" / "model.bin").read_bytes())
    sim = Simulator(RotorParameters(n_blades=N_BLADES, **settings))
    got = settings_config([settings[k] for k in TUNABLE], d["coord_size"], d["tolerance"])
    cfg = sim.integrator._cfg
    for k in ("am", "af", "gamma", "beta", "error_constant", "rtol", "max_step"):
        assert got[k] == getattr(cfg, k), k
    assert np.array_equal(got["atol_q"], sim.integrator.atol_q) and got["energy_floor"] == sim._energy_floor
    if settings is SETTINGS:
        for rho in np.concatenate([np.random.default_rng(1).random(19000), np.linspace(0, 1, 1001)]):
            c = settings_config([1e-4, 2e-6, 1e-3, rho], d["coord_size"], d["tolerance"])
            am, af, gamma, beta = generalized_alpha_coefficients(rho)
            assert (c["am"], c["af"], c["gamma"], c["beta"]) == (am, af, gamma, beta), rho


# ---------------------------------------------------------------------- the integrator's settings
def _bit_identical_run(a, names, ref):
    assert np.array_equal(a.get(), ref[0])
    for k in range(1, len(ref)):
        assert a.step(0.01) == FMI_OK, a.log
        got = a.get()
        assert np.array_equal(got, ref[k]), (k, [n for n, x, y in zip(names, got, ref[k]) if x != y])


@pytest.mark.parametrize("settings, n_steps, when", [
    (SETTINGS, 200, "initialization"),
    (SETTINGS, 50, "instantiated"),
    # rho_inf = 0.074: Python's (gamma + 1/2) ** 2 is libm's pow, one bit off (gamma + 1/2)^2 rounded
    (dict(rtol=3e-4, atol=5e-6, max_step=2e-3, rho_inf=0.074), 50, "initialization"),
], ids=["settings", "set-before-setup", "pow-not-square"])
def test_integrator_settings_bit_identical_to_simulator(native_dir, md, settings, n_steps, when):
    """rtol, atol, max_step, rho_inf set after fmi2Instantiate (before fmi2SetupExperiment) or in
    initialization mode: stepped at 10 ms the native FMU gives the bits of Simulator(RotorParameters(
    those settings)) stepped the same way, and not the default run's."""
    names = _outputs(md)
    ref = _reference_outputs(names, n_steps, 0.01, **settings)
    default = _reference_outputs(names, n_steps, 0.01)
    a = Instance(native_dir, md, "settings", initialize=False)
    try:
        if when == "instantiated":
            a.set(**settings)
        a.fmu.setupExperiment(startTime=0.0)
        a.fmu.enterInitializationMode()
        if when == "initialization":
            a.set(**settings)
        assert a.fmu.getReal([a.vr(k) for k in TUNABLE]) == [settings[k] for k in TUNABLE]
        a.fmu.exitInitializationMode()
        _bit_identical_run(a, names, ref)
        assert a.fmu.getReal([a.vr(k) for k in TUNABLE]) == [settings[k] for k in TUNABLE]
    finally:
        a.free()
    # the settings changed the run: not the default numbers
    assert not np.allclose(ref[-1], default[-1], rtol=1e-9, atol=0)


def test_integrator_setting_errors(native_dir, md):
    """A value outside the Python FMU's range (rtol = 1, max_step = -1, atol = 0 of the open end, NaN)
    is fmi2Error naming parameter, value and range, and changes nothing (all or nothing with other
    variables in the call); setting after fmi2ExitInitializationMode is fmi2Error; the instance
    runs on as the default one."""
    from ctypes import c_double, c_uint
    names = _outputs(md)
    default = _reference_outputs(names, 5, 0.01)
    a = Instance(native_dir, md, "errors", initialize=False)
    f = a.fmu
    try:
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        for name, value, allowed in (("rtol", 1.0, "[1e-13, 0.1] 1"), ("max_step", -1.0, "[1e-07, 1.0] s"),
                                     ("atol", 0.0, "(1e-15, 1.0] 1"), ("rho_inf", math.nan, "[0.0, 1.0] 1"),
                                     ("rho_inf", 1.5, "[0.0, 1.0] 1")):
            n_before = len(a.messages(FMI_ERROR))
            status = a.call(f.fmi2SetReal, (c_uint * 1)(a.vr(name)), 1, (c_double * 1)(value))
            assert status == FMI_ERROR
            msg = a.messages(FMI_ERROR)[n_before:]
            assert len(msg) == 1 and f"parameter '{name}'" in msg[0] and allowed in msg[0], msg
            assert ("nan" if math.isnan(value) else "%.17g" % value) in msg[0], msg
        # all or nothing: a good rtol with a bad max_step and an input sets none of them
        vrs = (c_uint * 3)(a.vr("rtol"), a.vr("max_step"), a.vr("aero_lift"))
        assert a.call(f.fmi2SetReal, vrs, 3, (c_double * 3)(1e-3, -1.0, 123.0)) == FMI_ERROR
        assert f.getReal([a.vr(k) for k in TUNABLE]) == [1e-4, 2e-6, 2.5e-3, 0.8]
        assert f.getReal([a.vr("aero_lift")]) == [float(a.vars["aero_lift"].start)]
        f.exitInitializationMode()
        assert a.call(f.fmi2SetReal, (c_uint * 1)(a.vr("rtol")), 1, (c_double * 1)(1e-3)) == FMI_ERROR
        assert any("parameter 'rtol' can only be set before fmi2ExitInitializationMode" in m
                   for m in a.messages(FMI_ERROR)), a.log
        assert f.getReal([a.vr("rtol")]) == [1e-4]
        _bit_identical_run(a, names, default)
    finally:
        a.free()


def test_max_step_setting_bounds_the_internal_steps(native_dir, md):
    """The internal-step-count check uses the max_step set: with max_step = 1e-7 a 0.2 s step needs
    2e6 internal steps, more than 10^6: fmi2Discard at once, the state unchanged (at the baked 2.5 ms
    that step is 80 internal steps, no discard)."""
    a = Instance(native_dir, md, "tiny", params=dict(max_step=1e-7))
    try:
        before = _state_probe(a)
        assert a.step(0.2) == FMI_DISCARD
        assert any("internal steps of at most max_step = 1e-07 s" in m for m in a.messages(FMI_DISCARD)), a.log
        assert np.array_equal(before[0], _state_probe(a)[0])
    finally:
        a.free()


def test_reset_restores_the_baked_settings(native_dir, md):
    """fmi2Reset after a run with other settings: the parameters read the baked values again and a
    rerun without setting them is the default run bit for bit."""
    names = _outputs(md)
    ref = _reference_outputs(names, 5, 0.01, **SETTINGS)
    default = _reference_outputs(names, 5, 0.01)
    a = Instance(native_dir, md, "reset", params=SETTINGS)
    try:
        _bit_identical_run(a, names, ref)
        assert a.call(a.fmu.fmi2Reset) == FMI_OK
        assert a.fmu.getReal([a.vr(k) for k in TUNABLE]) == [1e-4, 2e-6, 2.5e-3, 0.8]
        a.t = 0.0
        a.fmu.setupExperiment(startTime=0.0)
        a.fmu.enterInitializationMode()
        a.fmu.exitInitializationMode()
        _bit_identical_run(a, names, default)
    finally:
        a.free()


def test_fmu_state_carries_the_settings(native_dir, md):
    """An FMU state holds the integrator's settings: set (also serialized, on another instance run with
    the defaults) it continues with the settings it was taken with; a serialized state whose settings
    are out of range is refused."""
    from fmpy.fmi1 import FMICallException
    names = _outputs(md)
    ref = _reference_outputs(names, 8, 0.01, **SETTINGS)
    a = Instance(native_dir, md, "a", params=SETTINGS)
    b = Instance(native_dir, md, "b")
    try:
        _bit_identical_run(a, names, ref[:4])
        state = a.fmu.getFMUstate()
        blob = a.fmu.serializeFMUstate(state)
        _run(b, 2)
        restored = b.fmu.deSerializeFMUstate(blob)
        b.fmu.setFMUstate(restored)
        b.t = a.t
        assert b.fmu.getReal([b.vr(k) for k in TUNABLE]) == [SETTINGS[k] for k in TUNABLE]
        for k in range(3, 8):
            assert np.array_equal(b.get(), ref[k]), k
            assert b.step(0.01) == FMI_OK, b.log
        assert np.array_equal(b.get(), ref[8])
        import struct
        at = 8 + 4 + 4 + 40 + 4 + 4 + 8 * 13          # the settings in the serialized header
        assert struct.unpack_from("<4d", blob, at) == tuple(SETTINGS[k] for k in TUNABLE)
        bad = bytearray(blob)
        struct.pack_into("<d", bad, at, 1.0)           # rtol = 1
        with pytest.raises(FMICallException):
            b.fmu.deSerializeFMUstate(bytes(bad))
        assert any("parameter 'rtol'" in m for m in b.messages(FMI_ERROR)), b.log
        b.fmu.freeFMUstate(restored)
        a.fmu.freeFMUstate(state)
    finally:
        a.free()
        b.free()


def test_constants_read_back(native_dir, md):
    a = Instance(native_dir, md, "constants")
    try:
        f = a.fmu
        assert f.getString([a.vr("fidelity")]) == [b"modal"]
        assert f.getInteger([a.vr("n_blades")]) == [N_BLADES]
        assert f.getReal([a.vr("rtol")]) == [1e-4]
        assert [bool(x) for x in f.getBoolean([a.vr("stiffening")])] == [True]
    finally:
        a.free()


# ---------------------------------------------------------------------- failures and errors
def _run(inst, n, h=0.01):
    for _ in range(n):
        assert inst.step(h) == FMI_OK, inst.log
    return inst.get()


def _state_probe(inst):
    """Outputs, last successful time."""
    from ctypes import byref, c_double
    t = c_double()
    inst.fmu.fmi2GetRealStatus(inst.fmu.component, 2, byref(t))
    return inst.get(), t.value


def test_nan_input_discards_with_state_unchanged(native_dir, md):
    """A NaN input: fmi2Discard with a message, the outputs and time unchanged; the next good step gives
    bit for bit what a run without the failed step gives."""
    a = Instance(native_dir, md, "a")
    b = Instance(native_dir, md, "b")
    try:
        _run(a, 5)
        _run(b, 5)
        before = _state_probe(a)
        a.set(shaft_torque=math.nan)
        assert a.step(0.01) == FMI_DISCARD
        assert any("non-finite input shaft_torque" in m for m in a.messages(FMI_DISCARD)), a.log
        after = _state_probe(a)
        assert np.array_equal(before[0], after[0]) and before[1] == after[1]
        a.set(shaft_torque=float(a.vars["shaft_torque"].start))
        assert np.array_equal(_run(a, 3), _run(b, 3))
    finally:
        a.free()
        b.free()


def test_step_failure_discards_and_restores(native_dir, md):
    """A step the kernel cannot take (an absurd load: Newton or the error control fails, or the energy
    guard trips) is fmi2Discard; state and integrator memory are as before, so the same good steps
    afterwards equal those of an instance that never failed."""
    a = Instance(native_dir, md, "a")
    b = Instance(native_dir, md, "b")
    try:
        _run(a, 3)
        _run(b, 3)
        before = _state_probe(a)
        lift = float(a.vars["aero_lift"].start)
        a.set(aero_lift=1e30)
        assert a.step(0.01) == FMI_DISCARD, a.log
        assert a.messages(FMI_DISCARD), a.log
        assert np.array_equal(before[0], _state_probe(a)[0])
        a.set(aero_lift=lift)
        # the state after the undo serialises and comes back (the failed step's iteration-matrix
        # factors, which the undo does not restore, are refactorised, not part of the state)
        state = a.fmu.getFMUstate()
        restored = a.fmu.deSerializeFMUstate(a.fmu.serializeFMUstate(state))
        a.fmu.setFMUstate(restored)
        a.fmu.freeFMUstate(restored)
        a.fmu.freeFMUstate(state)
        assert np.array_equal(_run(a, 4), _run(b, 4))
    finally:
        a.free()
        b.free()


def test_python_simulator_fails_the_same_step():
    """The absurd load of the test above fails the Python Simulator too (the same kernel decisions)."""
    from rotor_fmu.parameters import RotorParameters
    from rotor_fmu.simulation import Simulator, StepFailure
    sim = Simulator(RotorParameters(n_blades=N_BLADES))
    for _ in range(3):
        sim.do_step(0.01)
    import dataclasses
    sim.inputs = dataclasses.replace(sim.inputs, aero_lift=1e30)
    with pytest.raises(StepFailure, match="Newton"):
        sim.do_step(0.01)


def test_energy_guard_discards(native_dir, md, tmp_path):
    """The energy guard: with its limit patched to 1e-300 in model.bin every step violates it: fmi2Discard
    naming the body, the outputs and time as before."""
    import struct
    d = tmp_path / "strict"
    shutil.copytree(native_dir, d)
    path = d / "resources" / "model.bin"
    data = bytearray(path.read_bytes())
    at = data.find(b"guard".ljust(16, b"\0"))
    assert at > 0
    values = at + 32                      # name, type, padding, count
    struct.pack_into("<d", data, values + 8, 1e-300)      # [energy_floor, guard_fraction, ...]
    path.write_bytes(bytes(data))
    a = Instance(d, md, "strict")
    try:
        before = _state_probe(a)
        assert a.step(0.01) == FMI_DISCARD
        assert any("energy balance of" in m and "violated" in m for m in a.messages(FMI_DISCARD)), a.log
        after = _state_probe(a)
        assert np.array_equal(before[0], after[0]) and before[1] == after[1] == 0.0
    finally:
        a.free()


def test_wrong_calls_are_errors_and_the_instance_stays_usable(native_dir, md):
    a = Instance(native_dir, md, "a")
    b = Instance(native_dir, md, "b")
    fmu = a.fmu
    try:
        _run(a, 2)
        _run(b, 2)
        n_vars = len(md.modelVariables)
        from ctypes import POINTER, c_double, c_int, c_uint
        vr = (c_uint * 1)(n_vars + 5)
        x = (c_double * 1)(0.0)
        assert a.call(fmu.fmi2GetReal, vr, 1, x) == FMI_ERROR
        assert a.call(fmu.fmi2SetReal, vr, 1, x) == FMI_ERROR
        out_vr = (c_uint * 1)(a.vr("omega"))
        assert a.call(fmu.fmi2SetReal, out_vr, 1, x) == FMI_ERROR                     # an output
        const_vr = (c_uint * 1)(a.vr("n_blades"))
        assert a.call(fmu.fmi2SetInteger, const_vr, 1, (c_int * 1)(3)) == FMI_ERROR   # a constant
        assert a.call(fmu.fmi2GetReal, const_vr, 1, x) == FMI_ERROR                    # wrong type
        assert a.call(fmu.fmi2GetReal, out_vr, 1, POINTER(c_double)()) == FMI_ERROR    # NULL values
        assert a.call(fmu.fmi2DoStep, a.t, -0.01, 1) == FMI_ERROR                      # negative step
        assert a.call(fmu.fmi2DoStep, a.t, math.nan, 1) == FMI_ERROR
        assert a.call(fmu.fmi2DoStep, a.t + 1.0, 0.01, 1) == FMI_ERROR                 # wrong time
        assert a.call(fmu.fmi2EnterInitializationMode) == FMI_ERROR                    # out of sequence
        assert a.call(fmu.fmi2SetRealInputDerivatives, out_vr, 1, (c_int * 1)(1), x) == FMI_ERROR
        before = _state_probe(a)
        assert a.step(1e300) == FMI_DISCARD                                            # > 1e6 internal steps
        assert any("internal steps" in m for m in a.messages(FMI_DISCARD))
        assert np.array_equal(before[0], _state_probe(a)[0])
        errors = a.messages(FMI_ERROR)
        assert any("unknown value reference" in m for m in errors) and any("not allowed now" in m for m in errors)
        assert np.array_equal(a.get(), b.get())
        assert np.array_equal(_run(a, 3), _run(b, 3))
    finally:
        a.free()
        b.free()


def test_stop_time_and_sequence(native_dir, md):
    """A step past the stop time of fmi2SetupExperiment, a step before initialisation or after
    fmi2Terminate: fmi2Error; outputs stay readable after fmi2Terminate."""
    a = Instance(native_dir, md, "stop", initialize=False)
    try:
        f = a.fmu
        assert a.call(f.fmi2DoStep, 0.0, 0.01, 1) == FMI_ERROR          # not initialised
        f.setupExperiment(startTime=0.0, stopTime=0.02)
        f.enterInitializationMode()
        f.exitInitializationMode()
        assert a.step(0.01) == FMI_OK and a.step(0.01) == FMI_OK
        assert a.call(f.fmi2DoStep, a.t, 0.01, 1) == FMI_ERROR          # beyond the stop time
        assert any("beyond the stop time" in m for m in a.messages(FMI_ERROR))
        f.terminate()
        assert np.all(np.isfinite(a.get()))
        assert a.call(f.fmi2DoStep, a.t, 0.01, 1) == FMI_ERROR
    finally:
        a.free()


def test_two_instances_are_independent(native_dir, md):
    """Stepping one instance with other inputs, interleaved, changes nothing in the other."""
    alone = Instance(native_dir, md, "alone")
    ref = [_run(alone, 1) for _ in range(6)]
    alone.free()
    a = Instance(native_dir, md, "a")
    other = Instance(native_dir, md, "other")
    try:
        other.set(shaft_torque=2.0 * float(a.vars["shaft_torque"].start), aero_lift=0.0)
        for k in range(6):
            _run(other, 1)
            assert np.array_equal(_run(a, 1), ref[k])
        assert not np.array_equal(other.get(), a.get())
    finally:
        a.free()
        other.free()


def test_reset_then_rerun_is_identical(native_dir, md):
    a = Instance(native_dir, md, "a", params=dict(aero_lift=5000.0))
    try:
        first = [_run(a, 1) for _ in range(5)]
        assert a.call(a.fmu.fmi2Reset) == FMI_OK
        a.t = 0.0
        a.fmu.setupExperiment(startTime=0.0)
        a.fmu.enterInitializationMode()
        a.set(aero_lift=5000.0)
        a.fmu.exitInitializationMode()
        second = [_run(a, 1) for _ in range(5)]
        assert all(np.array_equal(x, y) for x, y in zip(first, second))
    finally:
        a.free()


def test_fmu_state_round_trip(native_dir, md):
    """fmi2GetFMUstate / serialize / deserialize / set: the rerun after the restore is bit identical;
    a corrupted serialized state is rejected with fmi2Error."""
    a = Instance(native_dir, md, "a")
    try:
        _run(a, 3)
        state = a.fmu.getFMUstate()
        blob = a.fmu.serializeFMUstate(state)
        t0 = a.t
        first = [_run(a, 1) for _ in range(4)]
        restored = a.fmu.deSerializeFMUstate(blob)
        a.fmu.setFMUstate(restored)
        a.t = t0
        assert all(np.array_equal(x, _run(a, 1)) for x in first)
        a.fmu.setFMUstate(state)
        a.t = t0
        assert np.array_equal(first[0], _run(a, 1))
        from fmpy.fmi1 import FMICallException
        bad = bytearray(blob)
        bad[0] ^= 0xFF
        with pytest.raises(FMICallException):
            a.fmu.deSerializeFMUstate(bytes(bad))
        with pytest.raises(FMICallException):
            a.fmu.deSerializeFMUstate(bytes(blob[:-8]))
        # the iteration matrix's LU factors (the last doubles of the block, before the counters and
        # the pivots) are not state: refactorised, so whatever they hold (after the undo of a failed
        # step: that step's) the state is accepted and continues bit for bit
        import struct
        from rotor_fmu.parameters import RotorParameters
        from rotor_fmu.simulation import Simulator
        nq = Simulator(RotorParameters(n_blades=N_BLADES)).integrator.n_q
        stale = bytearray(blob)
        struct.pack_into("<d", stale, len(blob) - 4 * nq - 4 * 8 - 8, float("nan"))
        again = a.fmu.deSerializeFMUstate(bytes(stale))
        a.fmu.setFMUstate(again)
        a.t = t0
        assert all(np.array_equal(x, _run(a, 1)) for x in first)
        a.fmu.freeFMUstate(again)
        # the generalized-alpha memory's scal (9 doubles before f_q, f_v and the LU factors): NaN is
        # "not known" for the first-iterate rule's contraction and error (scal[7], scal[8]: after a
        # memory restart), accepted, and the run goes on; NaN in a flag (scal[4]) is corruption
        end = len(blob) - 4 * nq - 4 * 8
        at = lambda k: end - 8 * (3 * nq * nq + 9 - k)
        unknown = bytearray(blob)
        struct.pack_into("<dd", unknown, at(7), float("nan"), float("nan"))
        again = a.fmu.deSerializeFMUstate(bytes(unknown))
        a.fmu.setFMUstate(again)
        a.t = t0
        assert all(np.all(np.isfinite(_run(a, 1))) for _ in range(3))
        a.fmu.freeFMUstate(again)
        flag = bytearray(blob)
        struct.pack_into("<d", flag, at(4), float("nan"))
        with pytest.raises(FMICallException):
            a.fmu.deSerializeFMUstate(bytes(flag))
        a.fmu.freeFMUstate(state)
        a.fmu.freeFMUstate(restored)
    finally:
        a.free()


def test_fmu_state_of_one_instance_set_on_another(native_dir, md):
    """A state taken from instance a continues identically on a fresh instance b (as the Python FMU
    allows); freed through b it is gone for a as well; freeing a releases its remaining states."""
    from fmpy.fmi1 import FMICallException
    a = Instance(native_dir, md, "a")
    b = Instance(native_dir, md, "b")
    try:
        _run(a, 3)
        state = a.fmu.getFMUstate()
        t0 = a.t
        after_a = _run(a, 2)
        b.fmu.setFMUstate(state)
        b.t = t0
        assert np.array_equal(_run(b, 2), after_a)
        b.fmu.freeFMUstate(state)
        with pytest.raises(FMICallException):
            a.fmu.setFMUstate(state)
        a.fmu.getFMUstate()         # left to fmi2FreeInstance
    finally:
        a.free()
        b.free()


# ---------------------------------------------------------------------- the C host
def test_c_host_runs_native_fmu(native_fmu, native_dir, md, tmp_path):
    """tests/c_host/rotorblade_host.c (no Python in the process): runs the native FMU with the FMU-state
    round trip (-s), and prints what fmpy gets (to round-off: fmpy's step sizes are differences of
    n h, the host's are h)."""
    host = fmu_support.compiled("rotorblade_host.c", "-ldl", "-lm")
    r = fmu_support.run([host, "-s", native_dir, "0.2", "0.01"], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "# state round trip: identical" in r.stdout
    lines = [line for line in r.stdout.splitlines() if line and not line.startswith("#")]
    header = lines[0].split(",")
    rows = np.array([[float(x) for x in line.split(",")] for line in lines[1:]])
    res = fmpy.simulate_fmu(str(native_fmu), stop_time=0.2, output_interval=0.01, output=header[1:])
    assert rows.shape == (21, len(header))
    for j, name in enumerate(header[1:], start=1):
        scale = np.abs(res[name]).max()
        assert np.abs(rows[:, j] - res[name]).max() <= 1e-10 * scale, name


# ---------------------------------------------------------------------- other baked configurations
@pytest.mark.parametrize("params, change", [
    (dict(drive="speed"), dict(shaft_speed=38.0)),
    # the quasi-steady air turns the bending axes with the pitch: a collective jump does work
    # (Simulator._input_jump_work) and restarts the integrator's memory
    (dict(aero_model="quasi-steady"), dict(collective=0.12, climb_speed=1.0)),
], ids=["speed-drive", "quasi-steady-collective-jump"])
def test_other_configurations_match_simulator(params, change, tmp_path):
    """Other parameters baked in: the speed drive's prescribed hub acceleration, the work of an input
    jump; inputs changed mid-run as the Python FMU passes them (Simulator.inputs before do_step)."""
    import dataclasses

    import build_fmu
    from rotor_fmu.fmu import rotorblade_slave as slave
    from rotor_fmu.parameters import RotorParameters
    from rotor_fmu.simulation import Simulator
    if not (shutil.which("cc") or shutil.which("gcc")):
        pytest.skip("no C compiler")
    p = RotorParameters(n_blades=N_BLADES, **params)
    fmu = build_fmu.build_native(out=tmp_path / "config.fmu", check=False, quiet=True, params=p)
    d = fmu_support.unzip(fmu, tmp_path / "config")
    md = fmpy.read_model_description(str(d))
    names = _outputs(md)
    table = {v.name: v for v in slave.variable_table(N_BLADES)}
    const = {v.name: v.start for v in md.modelVariables if v.causality == "local"}
    for k, x in params.items():
        assert const[k] == x
    sim = Simulator(RotorParameters(n_blades=N_BLADES, **params))
    inst = Instance(d, md, "config")

    def sim_outputs():
        out = sim.outputs()
        return np.array([float(out[table[n].key]) if table[n].index is None else float(out[table[n].key][table[n].index])
                         for n in names])

    try:
        got, ref = [inst.get()], [sim_outputs()]
        for k in range(10):
            if k == 4:
                inst.set(**change)
                sim.inputs = dataclasses.replace(sim.inputs, **change)
            assert inst.step(0.01) == FMI_OK, inst.log
            sim.do_step(0.01)
            got.append(inst.get())
            ref.append(sim_outputs())
        got, ref = np.array(got), np.array(ref)
        scale = np.abs(ref).max(axis=0)
        tol = np.where(scale > 1e-6, 1e-10 * scale, 1e-6)
        bad = [(n, e) for n, e, t in zip(names, np.abs(got - ref).max(axis=0), tol) if not e <= t]
        assert not bad, bad
        # the change did something: a run without it ends elsewhere
        unchanged = Simulator(RotorParameters(n_blades=N_BLADES, **params))
        for _ in range(10):
            unchanged.do_step(0.01)
        sim = unchanged
        assert not np.allclose(sim_outputs(), ref[-1], rtol=1e-6)
    finally:
        inst.free()


# ---------------------------------------------------------------------- misuse from C
@pytest.fixture(scope="module")
def hostile():
    return fmu_support.compiled("rotorblade_hostile.c", "-ldl", "-lpthread")


@pytest.mark.parametrize("case", ["uris", "pointers", "states", "vr", "cycles", "logging", "threads"])
def test_hostile_c_host(hostile, native_fmu, native_dir, case, tmp_path):
    """tests/c_host/rotorblade_hostile.c, the misuse cases of the Python FMU (test_fmu_robustness.py):
    resource URIs (percent-encoded and raw, in a directory that needs escaping), NULL/garbage/freed
    components and states, double frees, value references >= 2^31, 200 instantiate/free cycles
    with flat memory, log categories, two copies instantiated at once from two threads."""
    if case == "uris":
        dirs = [fmu_support.unzip(native_fmu, tmp_path / "x#1 é% a")]
    elif case == "threads":
        dirs = [native_dir, fmu_support.unzip(native_fmu, tmp_path / "copy")]
    else:
        dirs = [native_dir]
    r = fmu_support.run([hostile, case, *dirs], cwd=tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"ok {case}" in r.stdout and "BAD CATEGORY" not in r.stderr


def test_cli_bakes_other_parameters(tmp_path):
    """python build_fmu.py --native --blades 3 --set fidelity=rigid --set k_flap=25000 (no elastic
    coordinates: empty basis arrays in model.bin): the constants say so, and steps equal the
    Simulator of those parameters bit for bit; an input in --set is refused."""
    import sys

    from rotor_fmu.fmu import rotorblade_slave as slave
    from rotor_fmu.parameters import RotorParameters
    from rotor_fmu.simulation import Simulator
    if not (shutil.which("cc") or shutil.which("gcc")):
        pytest.skip("no C compiler")
    root = fmu_support.ROOT
    out = tmp_path / "rigid.fmu"
    cmd = [sys.executable, str(root / "build_fmu.py"), "--native", "--no-check", "--blades", "3", "--set",
           "fidelity=rigid", "--set", "k_flap=25000", "--out", str(out)]
    env = dict(fmu_support.host_env(), PYTHONPATH=str(root), PATH=__import__("os").environ["PATH"])
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr
    bad = subprocess.run(cmd[:-2] + ["--set", "shaft_torque=1", "--out", str(tmp_path / "bad.fmu")],
                         capture_output=True, text=True, env=env, timeout=300)
    assert bad.returncode == 1 and "inputs are set at run time" in bad.stderr
    d = fmu_support.unzip(out, tmp_path / "rigid")
    md = fmpy.read_model_description(str(d))
    const = {v.name: v.start for v in md.modelVariables if v.causality == "local"}
    assert const["fidelity"] == "rigid" and float(const["k_flap"]) == 25000.0 and int(const["n_blades"]) == 3
    names = _outputs(md)
    assert "blade[3].phi" in names and "blade[4].phi" not in names
    sim = Simulator(RotorParameters(n_blades=3, fidelity="rigid", k_flap=25000.0))
    table = {v.name: v for v in slave.variable_table(3)}
    inst = Instance(d, md, "rigid")
    try:
        for _ in range(20):
            assert inst.step(0.01) == FMI_OK, inst.log
            sim.do_step(0.01)
            out = sim.outputs()
            ref = [float(out[table[n].key]) if table[n].index is None else float(out[table[n].key][table[n].index])
                   for n in names]
            assert np.array_equal(inst.get(), ref)
    finally:
        inst.free()


# ---------------------------------------------------------------------- another importer
def test_libcosim_runs_native_fmu(native_fmu, md):
    """libcosim (libcosimpy, C++) runs the paper scene (its steps are nanosecond counts converted to
    seconds: h to rounding): the Simulator's numbers to 1e-12 of each output's magnitude."""
    pytest.importorskip("libcosimpy")
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave
    log_output_level(CosimLogLevel.ERROR)
    names = ["omega", "phi", "tip_defl_y", "hub_torque", "energy"]
    vr = {v.name: v.valueReference for v in md.modelVariables}
    h, stop = float(md.defaultExperiment.stepSize), float(md.defaultExperiment.stopTime)
    ex = CosimExecution.from_step_size(round(h * 1e9))
    rotor = ex.add_local_slave(CosimLocalSlave(str(native_fmu), "rotor"))
    obs = CosimObserver.create_time_series()
    ex.add_observer(obs)
    for name in names:
        obs.start_time_series(rotor, vr[name], CosimVariableType.REAL)
    assert ex.simulate_until(round(stop * 1e9))
    n = round(stop / h) + 1
    got = np.array([obs.time_series_real_samples(rotor, vr[name], 0, n)[2] for name in names]).T
    ref = _reference_outputs(names, n - 1, h)
    m = len(got)
    assert m >= n - 1
    rel = np.max(np.abs(got - ref[:m]) / np.abs(ref).max(axis=0))
    assert rel < 1e-12, rel


@pytest.mark.parametrize("proxy", [False, True], ids=["in-process", "proxyfmu"])
def test_ecos_runs_native_fmu(native_fmu, md, tmp_path, proxy):
    """Ecos (ecospy, C++), in its own process as well (proxyfmu), runs the paper scene to 1 s: the
    outputs at the end equal the Simulator's to 1e-12 of their magnitude."""
    import os
    import stat
    from pathlib import Path
    try:
        import ecospy
    except (ImportError, OSError) as e:   # not installed, or its libtbb is missing
        pytest.skip(f"ecospy not usable: {e}")
    if proxy:   # the wheel installs proxyfmu without its execute bit: an executable copy on PATH
        src = Path(ecospy.__file__).parent / "binaries" / "proxyfmu"
        shutil.copy2(src, tmp_path / "proxyfmu")
        (tmp_path / "proxyfmu").chmod(stat.S_IRWXU)
        os.environ["PATH"] = f"{tmp_path}{os.pathsep}{os.environ.get('PATH', '')}"
    names = ["omega", "phi", "tip_defl_y", "hub_torque", "energy"]
    h, steps = float(md.defaultExperiment.stepSize), 100
    uri = f"proxyfmu://localhost?file={native_fmu}" if proxy else str(native_fmu)
    with ecospy.EcosSimulationStructure() as ss:
        ss.add_model("rotor", uri)
        with ecospy.EcosSimulation(structure=ss, step_size=h) as sim:
            sim.init()
            sim.step(steps)
            got = np.array([sim.get_real(f"rotor::{name}") for name in names])
            sim.terminate()
    ref = _reference_outputs(names, steps, h)
    rel = np.max(np.abs(got - ref[-1]) / np.abs(ref).max(axis=0))
    print(f"Ecos ({'proxyfmu' if proxy else 'in-process'}), native FMU at t = {steps * h:g} s: {dict(zip(names, got))}; "
          f"largest difference to the Simulator {rel:.2g} of the magnitude")
    assert rel < 1e-12, rel
