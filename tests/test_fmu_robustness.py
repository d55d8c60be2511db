"""A hostile caller (issue #8): every case of the stress run, through fmpy and C hosts.

Nothing a caller does through the FMI API may crash, hang or kill the importing
process, or leave the instance in a state that silently gives wrong results.  The C
cases run ``tests/c_host/rotorblade_hostile.c`` (one misuse scenario per run, each
check a status) in a child process, so a crash is a failed test, not a dead session.
Also here: finding a Python (issue item 1), clean start-up failures (2), the glibc
baseline (3) and what masters need (4).
"""
from __future__ import annotations

import io
import json
import math
import os
import re
import shutil
import struct
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest

if os.environ.get("CI"):
    import fmpy  # noqa: F401
else:
    pytest.importorskip("fmpy")
from fmpy import read_model_description  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402

import build_fmu  # noqa: E402
from fmu_support import (FMI_DISCARD, FMI_ERROR, FMI_OK, PYTHON, ROOT, Instance,  # noqa: E402
                         built_fmu, compiled, host_env, run, unzip, unzipped_fmu)
from rotor_fmu.fmu import rotorblade_slave as slave  # noqa: E402

RIGID = dict(fidelity="rigid", integrator="rk4")


@pytest.fixture(scope="module")
def fmu_dir():
    return unzipped_fmu()


@pytest.fixture(scope="module")
def md():
    return read_model_description(str(built_fmu()))


@pytest.fixture(scope="module")
def hostile():
    return compiled("rotorblade_hostile.c", "-ldl", "-lpthread")


@pytest.fixture(scope="module")
def host():
    return compiled("rotorblade_host.c", "-ldl", "-lm")


@pytest.fixture(scope="module")
def odd_dir(tmp_path_factory):
    """The FMU unzipped into a directory whose name needs percent-encoding."""
    return unzip(built_fmu(), tmp_path_factory.mktemp("odd") / "x#1 é% a")


def declared_categories(md_path):
    return set(re.findall(r'<Category name="([^"]+)"', zipfile.ZipFile(md_path).read("modelDescription.xml")
                          .decode()))


# ---------------------------------------------------------------------- instantiation
@pytest.mark.parametrize("name", ["x#1", "é", "100%", "a b", "%41"])
def test_c_host_runs_in_directories_that_need_escaping(tmp_path, host, name):
    d = unzip(built_fmu(), tmp_path / name)
    r = run([host, "-s", d, "0.01", "0.005", "fidelity=rigid", "integrator=rk4"], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "# state round trip: identical" in r.stdout


def test_hostile_resource_locations_guid_and_types(hostile, odd_dir):
    """Percent-encoded and raw paths, file:/p, file://localhost/p, trailing slash work; '',
    NULL, missing directories, other schemes or hosts, bad escapes, a wrong or NULL GUID and
    model exchange give NULL with a logged reason; NULL instance name and callbacks work."""
    r = run([hostile, "uris", odd_dir])
    assert r.returncode == 0, r.stdout + r.stderr
    assert "ok uris" in r.stdout


def test_fmpy_instantiate_bad_arguments(fmu_dir, md):
    import ctypes
    from fmpy.fmi2 import FMU2Slave
    inst = Instance(fmu_dir, md, initialize=False)
    f = inst.fmu
    try:
        uri = Path(fmu_dir, "resources").as_uri().encode()
        cb = ctypes.byref(inst._callbacks)
        for args in [(b"a", 1, md.guid.encode(), None), (b"a", 1, md.guid.encode(), b""),
                     (b"a", 1, b"{nope}", uri), (b"a", 1, None, uri), (b"a", 0, md.guid.encode(), uri),
                     (b"a", 1, md.guid.encode(), b"file:///nonexistent/resources")]:
            n = len(inst.log)
            assert f.fmi2Instantiate(*args, cb, 0, 0) is None, args
            assert inst.log[n:] and all(c == "logStatusError" for _, c, _ in inst.log[n:]), inst.log[n:]
        c = f.fmi2Instantiate(None, 1, md.guid.encode(), uri, cb, 0, 0)   # NULL instance name: fine
        assert c
        f.fmi2FreeInstance(c)
    finally:
        inst.free()
    with pytest.raises(Exception):
        FMU2Slave(guid="{wrong}", unzipDirectory=str(fmu_dir), modelIdentifier="RotorBlade").instantiate()


# ---------------------------------------------------------------------- C-level misuse
@pytest.mark.parametrize("case", ["pointers", "states", "vr", "cycles", "logging"])
def test_hostile_c_host(hostile, fmu_dir, case):
    """pointers: NULL/garbage/freed component, NULL arrays and strings, foreign state
    pointers, unsupported functions -> fmi2Error, the instance still works.  states:
    3000 in-place fmi2GetFMUstate with flat memory, fmi2FreeFMUstate sets NULL, double free
    and use after free -> fmi2Error.  vr: value references >= 2^31 do not alias.  cycles:
    200 instantiate/free cycles with flat memory.  logging: categories declared, honoured."""
    r = run([hostile, case, fmu_dir])
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"ok {case}" in r.stdout and "BAD CATEGORY" not in r.stderr
    print(r.stdout)


def test_two_copies_started_at_once_from_two_threads(hostile, tmp_path):
    """Two unzipped copies (two libraries) instantiated at the same moment from two threads
    of a C host: one interpreter starts (a process-wide lock shared by all copies)."""
    a, b = unzip(built_fmu(), tmp_path / "a"), unzip(built_fmu(), tmp_path / "b")
    for _ in range(3):
        r = run([hostile, "threads", a, b])
        assert r.returncode == 0, r.stdout + r.stderr


@pytest.mark.slow
def test_two_copies_started_at_once_ten_times(hostile, tmp_path):
    """The stress run's count: 10 runs (crashed in 9 of 10 with pythonfmu's library)."""
    a, b = unzip(built_fmu(), tmp_path / "a"), unzip(built_fmu(), tmp_path / "b")
    for _ in range(10):
        r = run([hostile, "threads", a, b])
        assert r.returncode == 0, r.stdout + r.stderr


def test_fmpy_instance_in_worker_thread_not_freed(fmu_dir, md, tmp_path):
    code = textwrap.dedent(f"""
        import threading
        from fmpy.fmi2 import FMU2Slave
        def work():
            f = FMU2Slave(guid={md.guid!r}, unzipDirectory={str(fmu_dir)!r}, modelIdentifier="RotorBlade")
            f.instantiate()
            f.setupExperiment(startTime=0.0)
            f.enterInitializationMode()
            f.exitInitializationMode()
            f.doStep(0.0, 1e-3)
        t = threading.Thread(target=work)
        t.start()
        t.join()
        print("exiting")
    """)
    r = run([PYTHON, "-c", code], env=dict(os.environ), cwd=tmp_path, timeout=300)
    assert r.returncode == 0 and "exiting" in r.stdout, r.stdout + r.stderr


def test_python_host_cycles_leave_no_trace(fmu_dir, md):
    """instantiate/free in a Python host: no sys.path entry, no module re-run, flat memory."""
    import resource
    path0 = list(sys.path)
    for _ in range(5):
        Instance(fmu_dir, md, initialize=False).free()
    mods = set(sys.modules)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    for _ in range(100):
        Instance(fmu_dir, md, initialize=False).free()
    assert sys.path == path0
    assert set(sys.modules) == mods
    grown = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss0
    assert grown < 20_000, f"max RSS grew by {grown} kB over 100 cycles"


# ---------------------------------------------------------------------- status after a discard
def test_terminated_only_until_retry_or_reset(fmu_dir, md):
    from fmpy.fmi2 import fmi2LastSuccessfulTime, fmi2Terminated
    inst = Instance(fmu_dir, md, params=RIGID)
    try:
        assert inst.step(2e-3) == FMI_OK
        assert inst.fmu.getBooleanStatus(fmi2Terminated) is False
        inst.set(aero_lift=math.nan)
        assert inst.step(2e-3) == FMI_DISCARD
        assert inst.fmu.getBooleanStatus(fmi2Terminated) is True
        assert inst.fmu.getRealStatus(fmi2LastSuccessfulTime) == pytest.approx(2e-3)
        inst.set(aero_lift=8750.0)
        assert inst.step(1e-3) == FMI_OK                      # a retry with a smaller step
        assert inst.fmu.getBooleanStatus(fmi2Terminated) is False
        inst.set(aero_lift=math.nan)
        assert inst.step(1e-3) == FMI_DISCARD
        inst.fmu.reset()
        assert inst.fmu.getBooleanStatus(fmi2Terminated) is False
    finally:
        inst.free()


def test_fmpy_simulate_reports_the_discard():
    """fmpy stops at a discarded step (it does not retry); the logged message says why."""
    from fmpy import simulate_fmu
    log = []
    res = simulate_fmu(str(built_fmu()), stop_time=0.01,
                       start_values=dict(fidelity="rigid", integrator="rk4", aero_drag=math.nan),
                       logger=lambda *a: log.append(a))
    text = " ".join(str(a) for a in log)
    assert res["time"][-1] == 0.0 and "aero_drag" in text and "logStatusDiscard" in text, log


def test_huge_step_is_discarded_at_once(fmu_dir, md):
    inst = Instance(fmu_dir, md, params=RIGID)
    try:
        assert inst.step(1e300) == FMI_DISCARD
        assert any("internal steps" in m for m in inst.messages(FMI_DISCARD))
        assert inst.step(1e-3) == FMI_OK
    finally:
        inst.free()


# ---------------------------------------------------------------------- value references, protocol
def test_large_value_references_do_not_alias(fmu_dir, md):
    inst = Instance(fmu_dir, md, params=RIGID, initialize=False)
    try:
        rtol = inst.fmu.getReal([inst.vr("rtol")])
        for vr in (4294967294, 2 ** 31, 2 ** 31 - 1, len(md.modelVariables)):
            with pytest.raises(FMICallException) as e:
                inst.fmu.getReal([vr])
            assert e.value.status == FMI_ERROR
            with pytest.raises(FMICallException):
                inst.fmu.setReal([vr], [0.5])
        with pytest.raises(FMICallException):       # all or nothing
            inst.fmu.setReal([inst.vr("rtol"), 4294967294], [0.5, 0.5])
        assert inst.fmu.getReal([inst.vr("rtol")]) == rtol
        assert any("unknown value reference 4294967294" in m for m in inst.messages(FMI_ERROR))
    finally:
        inst.free()


def test_protocol_checks(fmu_dir, md):
    inst = Instance(fmu_dir, md, params=RIGID, start_time=1.7e9)
    try:
        assert inst.step(1e-3, t=1.7e9 + 0.5) == FMI_ERROR       # 0.5 s off at t = 1.7e9
        for _ in range(3):
            assert inst.step(1e-3) == FMI_OK                      # master time t += h
        assert inst.step(math.nan) == FMI_ERROR
        assert inst.step(0.0) == FMI_ERROR and inst.step(-1e-3) == FMI_ERROR
        assert inst.step(1e-3, t=math.nan) == FMI_ERROR
        assert inst.call(inst.fmu.fmi2Terminate) == FMI_OK
        assert inst.step(1e-3) == FMI_ERROR                       # after terminate
        assert any("after fmi2Terminate" in m for m in inst.messages(FMI_ERROR))
        assert inst.fmu.getReal([inst.vr("omega")])               # outputs still readable
        inst.fmu.reset()
        assert inst.call(inst.fmu.fmi2SetupExperiment, 0, 0.0, math.nan, 0, 0.0) == FMI_ERROR
        assert inst.call(inst.fmu.fmi2SetupExperiment, 0, 0.0, 0.0, 1, 0.01) == FMI_OK
        assert inst.call(inst.fmu.fmi2ExitInitializationMode) == FMI_ERROR      # out of sequence
        inst.fmu.enterInitializationMode()
        inst.set(**RIGID)
        inst.fmu.exitInitializationMode()
        inst.t = 0.0
        assert inst.step(0.02) == FMI_ERROR                       # beyond the stop time
        assert inst.step(0.01) == FMI_OK
    finally:
        inst.free()


# ---------------------------------------------------------------------- crafted FMU states
MAGIC = b"RotorBlade FMU state v2\n"


def unpack(data):
    nh, nb = struct.unpack_from("<II", data, len(MAGIC))
    off = len(MAGIC) + 8
    return json.loads(data[off:off + nh]), data[off + nh:]


def pack(head, blob):
    h = json.dumps(head).encode()
    return MAGIC + struct.pack("<II", len(h), len(blob)) + h + blob


def edit_blob(blob, **changes):
    with np.load(io.BytesIO(blob), allow_pickle=False) as d:
        arrays = {k: d[k] for k in d.files}
    for k, v in changes.items():
        if v is None:
            arrays.pop(k)
        else:
            arrays[k] = v(arrays.get(k)) if callable(v) else v
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def recompress(blob, bomb=False):
    """y.npy deflated (the same array); with bomb, y.npy replaced by 64 MiB of zeros (64 kB deflated)."""
    out = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(blob)) as src, zipfile.ZipFile(out, "w") as z:
        for info in src.infolist():
            data = src.read(info)
            if info.filename == "y.npy":
                z.writestr(info.filename, data[:128] + b"\0" * (64 << 20) if bomb else data, zipfile.ZIP_DEFLATED)
            else:
                z.writestr(info.filename, data, zipfile.ZIP_STORED)
    return out.getvalue()


def object_array(blob):
    buf = io.BytesIO()
    with np.load(io.BytesIO(blob), allow_pickle=False) as d:
        arrays = {k: d[k] for k in d.files}
    arrays["mem_a"] = np.array([{"__reduce__": 1}] * len(arrays["mem_a"]), dtype=object)
    np.savez(buf, **arrays)
    return buf.getvalue()


def with_head(**changes):
    def f(head, blob):
        for k, v in changes.items():
            target = head
            *path, last = k.split("__")
            for p in path:
                target = target[p]
            target[last] = v
        return pack(head, blob)
    return f


CRAFTED = {
    "string parameter is an integer": with_head(parameters__fidelity=12),
    "real parameter is a string": with_head(parameters__rtol="x"),
    "integer parameter is a float": with_head(parameters__n_modes=2.5),
    "boolean parameter is an integer": with_head(parameters__stiffening=1),
    "unknown parameter": lambda h, b: pack(dict(h, parameters=dict(h["parameters"], bogus=1.0)), b),
    "missing parameter": lambda h, b: pack(dict(h, parameters={k: v for k, v in h["parameters"].items()
                                                               if k != "radius"}), b),
    "invalid parameter value": with_head(parameters__radius=-1.0),
    "time NaN": with_head(time=math.nan),
    "time -1e300": with_head(time=-1e300),
    "time off the model time": with_head(time=5.0),
    "input is a string": with_head(inputs__aero_lift="x"),
    "other blade count": with_head(n_blades=3),
    "unknown mode": with_head(mode="running"),
    "initialised without a model state": lambda h, b: pack(h, b""),
    "model time NaN": lambda h, b: pack(h, edit_blob(b, t=np.array(math.nan))),
    "model time negative": lambda h, b: pack(h, edit_blob(b, t=np.array(-1.0))),
    "NaN energy": lambda h, b: pack(h, edit_blob(b, energy0=np.array(math.nan))),
    "NaN coordinates": lambda h, b: pack(h, edit_blob(b, y=lambda y: y * np.nan)),
    "wrong-shaped coordinates": lambda h, b: pack(h, edit_blob(b, y=lambda y: np.append(y, 0.0))),
    "wrong-shaped integrator memory": lambda h, b: pack(h, edit_blob(b, mem_a=lambda a: np.append(a, 0.0))),
    "integrator memory of another type": lambda h, b: pack(h, edit_blob(b, mem_a=lambda a: a.astype(np.float32))),
    "unknown memory entry": lambda h, b: pack(h, edit_blob(b, mem_evil=np.zeros(3))),
    "model state entry missing": lambda h, b: pack(h, edit_blob(b, energy0=None)),
    "object array (pickle)": lambda h, b: pack(h, object_array(b)),
    "compressed entry": lambda h, b: pack(h, recompress(b)),
    "zip bomb": lambda h, b: pack(h, recompress(b, bomb=True)),
    "other state version": lambda h, b: pack(h, edit_blob(b, version=np.array(99))),
    "truncated": lambda h, b: pack(h, b)[:-10],
    "sizes do not add up": lambda h, b: pack(h, b) + b"x",
    "random bytes": lambda h, b: os.urandom(700),
    "empty": lambda h, b: b"",
    "header not JSON": lambda h, b: MAGIC + struct.pack("<II", 3, 0) + b"{x}",
}


@pytest.fixture(scope="module")
def saved_state(fmu_dir, md):
    inst = Instance(fmu_dir, md, name="src", params=dict(fidelity="modal", n_modes=2, n_elements=4))
    try:
        for _ in range(3):
            assert inst.step(2e-3) == FMI_OK
        return inst.fmu.serializeFMUstate(inst.fmu.getFMUstate())
    finally:
        inst.free()


@pytest.fixture(scope="module")
def target(fmu_dir, md):
    inst = Instance(fmu_dir, md, name="target", params=RIGID)
    yield inst
    inst.free()


@pytest.mark.parametrize("case", list(CRAFTED))
def test_crafted_state_is_rejected(saved_state, target, case):
    head, blob = unpack(saved_state)
    data = CRAFTED[case](head, blob)
    before = target.fmu.serializeFMUstate(target.fmu.getFMUstate())
    with pytest.raises(FMICallException) as e:
        target.fmu.deSerializeFMUstate(data)
    assert e.value.status == FMI_ERROR
    assert target.messages(FMI_ERROR)[-1].startswith("fmi2DeSerializeFMUstate:")
    assert target.fmu.serializeFMUstate(target.fmu.getFMUstate()) == before   # nothing changed
    assert target.fmu.getString([target.vr("fidelity")]) == [b"rigid"]


def test_valid_state_still_accepted(saved_state, fmu_dir, md):
    inst = Instance(fmu_dir, md, name="other", params=RIGID)
    try:
        inst.fmu.setFMUstate(inst.fmu.deSerializeFMUstate(saved_state))
        assert inst.fmu.getString([inst.vr("fidelity")]) == [b"modal"]
        inst.t = 6e-3
        assert inst.step(2e-3) == FMI_OK
    finally:
        inst.free()


# ---------------------------------------------------------------------- logging
def test_debug_logging_reports_start_up_and_steps(fmu_dir, md):
    inst = Instance(fmu_dir, md, params=RIGID, logging_on=True)
    try:
        assert inst.step(2e-3) == FMI_OK
        inst.fmu.terminate()
    finally:
        inst.free()
    declared = declared_categories(built_fmu())
    cats = [c for _, c, _ in inst.log]
    assert cats and None not in cats and set(cats) <= declared, inst.log
    assert "logInitialization" in cats and cats.count("logStep") == 2   # one step + the totals
    assert any("initialised at t = 0.0 s" in m for m in inst.messages())


def test_set_debug_logging_honours_categories(fmu_dir, md):
    inst = Instance(fmu_dir, md, params=RIGID)
    try:
        inst.fmu.setDebugLogging(False, ["logStatusDiscard"])
        inst.set(aero_lift=math.nan)
        assert inst.step(1e-3) == FMI_DISCARD
        assert not inst.messages(FMI_DISCARD)
        inst.fmu.setDebugLogging(True, ["logStatusDiscard", "logStep"])
        assert inst.step(1e-3) == FMI_DISCARD and inst.messages(FMI_DISCARD)
        with pytest.raises(FMICallException):
            inst.fmu.setDebugLogging(True, ["cppfmu"])
        assert "unknown log category 'cppfmu'" in inst.messages(FMI_ERROR)[-1]
    finally:
        inst.free()


def test_unsupported_functions_use_declared_categories(fmu_dir, md):
    inst = Instance(fmu_dir, md, params=RIGID)
    try:
        f = inst.fmu
        assert inst.call(f.fmi2CancelStep) == FMI_ERROR
        import ctypes
        vr = (ctypes.c_uint * 1)(0)
        x = (ctypes.c_double * 1)(0.0)
        assert inst.call(f.fmi2GetDirectionalDerivative, vr, 1, vr, 1, x, x) == FMI_ERROR
        assert {c for _, c, _ in inst.log} == {"logStatusError"}
    finally:
        inst.free()


# ---------------------------------------------------------------------- finding a Python (item 1)
def test_minimal_environment_elsewhere_without_the_builder(tmp_path, host):
    """A copy of the FMU in another directory whose library knows no builder's Python, a
    minimal environment (PATH=/usr/bin:/bin, no venv): a running FMU or a message listing
    every candidate tried and what it lacked -- never a crash.  With the venv's bin on
    PATH the FMU runs."""
    d = unzip(built_fmu(), tmp_path / "elsewhere")
    relink(d, build_python="/nonexistent/venv/bin/python")
    env = {"PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}
    r = run([host, d, "0.01", "0.005", "fidelity=rigid"], env=env, cwd=tmp_path)
    if r.returncode == 0:
        assert r.stdout.count("\n") == 4
    else:
        assert r.returncode == 3, r.stderr
        assert "no usable Python interpreter" in r.stderr and "(logStatusError)" in r.stderr
        assert "/usr/bin/python3 (PATH)" in r.stderr and "missing:" in r.stderr, r.stderr
        assert "ROTOR_FMU_PYTHON" in r.stderr
    r = run([host, d, "0.01", "0.005", "fidelity=rigid"], env=dict(env, PATH=f"{Path(PYTHON).parent}:/usr/bin"),
            cwd=tmp_path)
    assert r.returncode == 0, r.stderr


def relink(fmu_dir, build_python):
    """Recompile the unzipped FMU's library with another builder interpreter compiled in."""
    md = read_model_description(str(fmu_dir))
    cfg = json.loads((Path(fmu_dir) / "resources" / slave.CONFIG_FILE).read_text())
    build_fmu.compile_shim(Path(fmu_dir) / "binaries" / "linux64" / "RotorBlade.so", md.guid, build_python,
                           cfg["build_hash"])


@pytest.mark.parametrize("owner_or_mode", ["world-writable", "other owner"])
def test_untrusted_builder_path_is_not_run(tmp_path, host, owner_or_mode):
    """If the compiled-in interpreter's directory can be written or was created by another
    user, it is not run (its code would run in every C host)."""
    evil = tmp_path / "share" / "venv" / "bin"
    evil.mkdir(parents=True)
    marker = tmp_path / "ran"
    exe = evil / "python"
    exe.write_text(f"#!/bin/sh\ntouch {marker}\nexec {PYTHON} \"$@\"\n")
    exe.chmod(0o755)
    if owner_or_mode == "world-writable":
        (tmp_path / "share").chmod(0o777)
    else:
        if os.geteuid() != 0:
            pytest.skip("needs root to chown")
        os.chown(tmp_path / "share", 65534, 65534)
    d = unzip(built_fmu(), tmp_path / "fmu")
    relink(d, build_python=str(exe))
    r = run([host, d, "0.01", "0.005", "fidelity=rigid"], env={"PATH": "/usr/bin:/bin"}, cwd=tmp_path)
    assert not marker.exists()
    assert r.returncode == 3 and f"not trusted: {tmp_path / 'share'} is" in r.stderr, r.stderr


def test_python_environment_of_the_importer_is_not_inherited(tmp_path, host, fmu_dir):
    """A bad PYTHONHOME or a PYTHONPATH with a broken numpy is ignored; with
    ROTOR_FMU_PYTHON_ENV=inherit they apply, and fail cleanly (no process exit)."""
    poison = tmp_path / "poison" / "numpy"
    poison.mkdir(parents=True)
    (poison / "__init__.py").write_text("raise ImportError('poisoned numpy from PYTHONPATH')\n")
    cmd = [host, fmu_dir, "0.01", "0.005", "fidelity=rigid"]
    bad = dict(PYTHONHOME="/nonexistent/home", PYTHONPATH=str(poison.parent))
    r = run(cmd, env=host_env(**bad), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    r = run(cmd, env=host_env(ROTOR_FMU_PYTHON_ENV="inherit"), cwd=tmp_path)   # the standard configuration
    assert r.returncode == 0, r.stderr
    r = run(cmd, env=host_env(ROTOR_FMU_PYTHON_ENV="inherit", PYTHONPATH=str(poison.parent)), cwd=tmp_path)
    assert r.returncode == 3 and "poisoned numpy" in r.stderr, r.stderr
    r = run(cmd, env=host_env(ROTOR_FMU_PYTHON_ENV="inherit", PYTHONHOME="/nonexistent/home"), cwd=tmp_path)
    assert r.returncode == 3 and "fmi2Instantiate failed" in r.stderr, r.stderr


def test_explicit_python_and_one_blas_thread(tmp_path, hostile, fmu_dir):
    """ROTOR_FMU_PYTHON is used; the interpreter the shim starts runs one BLAS thread
    unless the user chose; loggingOn reports the interpreter (logPython)."""
    r = run([hostile, "logging", fmu_dir], env=host_env(ROTOR_FMU_PYTHON=PYTHON, HOSTILE_VERBOSE="1"))
    assert r.returncode == 0, r.stderr
    assert "ROTOR_FMU_PYTHON" in r.stderr and "OPENBLAS_NUM_THREADS=1" in r.stderr, r.stderr
    env = host_env(ROTOR_FMU_PYTHON=PYTHON, HOSTILE_VERBOSE="1", OPENBLAS_NUM_THREADS="2")
    r = run([hostile, "logging", fmu_dir], env=env)
    assert "OPENBLAS_NUM_THREADS=2" in r.stderr, r.stderr


# ---------------------------------------------------------------------- portability (item 3)
def glibc_versions(so):
    out = subprocess.run(["objdump", "-T", str(so)], capture_output=True, text=True, check=True).stdout
    return out, {tuple(int(x) for x in v.split(".")) for v in re.findall(r"GLIBC_(\d+(?:\.\d+)+)", out)}


@pytest.mark.skipif(not shutil.which("objdump"), reason="needs objdump (binutils)")
@pytest.mark.parametrize("which", ["python", "native"], ids=["RotorBlade", "RotorBladeNative"])
def test_native_libraries_need_glibc_2_28_and_no_cxx_runtime(tmp_path, which):
    if which == "native":      # the kernel and the FMI functions in one plain C library
        if not (os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")):
            pytest.skip("no C compiler")
        import build_fmu
        fmu = build_fmu.build_native(out=tmp_path / "RotorBladeNative.fmu", check=False, quiet=True)
    else:
        fmu = built_fmu()
    d = unzip(fmu, tmp_path / "fmu")
    libs = [p for p in d.rglob("*.so*") if p.is_file()]
    assert libs
    for so in libs:
        out, versions = glibc_versions(so)
        assert max(versions) <= (2, 28), (so, sorted(versions)[-3:])
        assert "GLIBCXX" not in out and "CXXABI" not in out, so
        needed = set(re.findall(r"NEEDED\s+(\S+)", subprocess.run(["objdump", "-p", str(so)],
                                                                  capture_output=True, text=True).stdout))
        assert needed <= {"libc.so.6", "libdl.so.2", "libpthread.so.0", "libm.so.6"}, needed


# ---------------------------------------------------------------------- what masters need (item 4)
def test_no_output_depends_directly_on_an_input(fmu_dir, md):
    """ModelStructure/Outputs declares dependencies="" for every output; changing any input
    at a communication point without a step changes no output."""
    outputs = [u for u in md.outputs]
    assert outputs and all(u.dependencies == [] for u in outputs)
    inst = Instance(fmu_dir, md, params=dict(fidelity="modal", n_modes=2, n_elements=4))
    try:
        assert inst.step(2e-3) == FMI_OK
        y0 = inst.get()
        for v in md.modelVariables:
            if v.causality == "input":
                inst.set(**{v.name: float(v.start) * 1.5 + 321.0})
                np.testing.assert_array_equal(inst.get(), y0, err_msg=v.name)
    finally:
        inst.free()


def test_initial_dependencies_are_those_of_the_model(fmu_dir, md):
    """InitialUnknowns: each output depends on the inputs that change it at initialisation,
    measured through the FMU in every configuration of DEPENDENCY_CONFIGS, and on the
    parameters."""
    inputs = [v for v in md.modelVariables if v.causality == "input"]
    params = {v.name for v in md.modelVariables if v.causality == "parameter"}
    declared = {u.variable.name: {d.name for d in u.dependencies} for u in md.initialUnknowns}
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    assert set(declared) == set(outputs)
    found = {n: set() for n in outputs}
    for config in slave.DEPENDENCY_CONFIGS:
        def initial(**inputs_changed):
            inst = Instance(fmu_dir, md, initialize=False)
            try:
                inst.fmu.setupExperiment(startTime=0.0)
                inst.fmu.enterInitializationMode()
                inst.set(**config, **inputs_changed)
                inst.fmu.exitInitializationMode()
                return inst.get(outputs)
            finally:
                inst.free()
        base = initial()
        for v in inputs:
            y = initial(**{v.name: float(v.start) * 1.05 + 100.0})
            for name, a, b in zip(outputs, base, y):
                if a != b:
                    found[name].add(v.name)
    for name in outputs:
        assert declared[name] == found[name] | params, name
    assert any(found.values())   # the loads do depend on the aerodynamic inputs


def test_default_experiment_divides_the_stop_time(md):
    de = md.defaultExperiment
    stop, h = float(de.stopTime), float(de.stepSize)
    n = round((stop - float(de.startTime)) / h)
    assert n * h == stop and round(stop * 1e9) % round(h * 1e9) == 0
    # the step is the output interval, not the integrator's: a step of h is subdivided
    # into internal steps of at most max_step
    assert h == slave.OUTPUT_INTERVAL == 0.01
    p = slave.RotorParameters(fidelity="rigid", integrator="rk4")
    sim = slave.Simulator(p)
    sim.do_step(h)
    assert sim.integrator.n_steps == math.ceil(h / p.max_step - 1e-9) > 1


def test_display_units_and_documentation(md):
    units = {u.name: {d.name: d.factor for d in u.displayUnits} for u in md.unitDefinitions}
    assert units["rad"]["deg"] == pytest.approx(180 / math.pi)
    assert units["rad/s"]["rpm"] == pytest.approx(30 / math.pi)
    v = {x.name: x for x in md.modelVariables}
    assert v["phi"].displayUnit == "deg" and v["omega"].displayUnit == "rpm"
    with zipfile.ZipFile(built_fmu()) as z:
        doc = z.read("documentation/index.html").decode()
    for text in ("ROTOR_FMU_PYTHON", "numpy &gt;= 1.24", "scipy &gt;= 1.10", "CPython &gt;= 3.10", "PATH",
                 "ROTOR_FMU_PYTHON_ENV=inherit", "LD_PRELOAD", "glibc 2.28"):
        assert text in doc, text
    assert "numpy" in md.description and "documentation/index.html" in md.description


def test_requirements_match_pyproject():
    text = (ROOT / "pyproject.toml").read_text()
    for name, version in slave.REQUIRES:
        assert f'"{name}>={version}"' in text, name
    assert f'requires-python = ">={".".join(map(str, slave.REQUIRES_PYTHON))}"' in text


def test_log_categories_declared(md):
    assert [c for c, _, _ in slave.LOG_CATEGORIES] == sorted(declared_categories(built_fmu()),
                                                             key=[c for c, _, _ in slave.LOG_CATEGORIES].index)


def test_python_host_without_scipy_gets_a_clear_message(fmu_dir, md, tmp_path):
    """Inside a Python importer the FMU must use that interpreter: if it lacks a package,
    fmi2Instantiate returns NULL with a message naming the interpreter and what is missing."""
    code = textwrap.dedent(f"""
        import sys
        sys.modules["scipy"] = None          # this interpreter 'has no scipy'
        from fmpy.fmi2 import FMU2Slave, defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
        log = []
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(lambda env, name, status, cat, msg: log.append((status, cat, msg)))
        cb.allocateMemory, cb.freeMemory = defaultCallbacks.allocateMemory, defaultCallbacks.freeMemory
        f = FMU2Slave(guid={md.guid!r}, unzipDirectory={str(fmu_dir)!r}, modelIdentifier="RotorBlade")
        try:
            f.instantiate(callbacks=cb)
            print("instantiated")
        except Exception as e:
            print("failed:", e)
        print(log)
    """)
    r = run([PYTHON, "-c", code], env=dict(os.environ), cwd=tmp_path)
    assert r.returncode == 0 and "failed:" in r.stdout, r.stdout + r.stderr
    assert "scipy" in r.stdout and PYTHON in r.stdout and "logStatusError" in r.stdout, r.stdout
