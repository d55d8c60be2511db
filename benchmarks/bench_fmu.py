#!/usr/bin/env python3
"""Benchmark of the RotorBlade FMU (issue #3, item 8).  A script, not a timed test.

    python benchmarks/bench_fmu.py [--fmu dist/RotorBlade.fmu] [--repeats 7] [--steps 2000]
                                   [--skip-scene]

1. Interface overhead per communication step: fmpy's setReal (the 6 inputs) +
   fmi2DoStep + getReal (6 outputs, and all outputs) through the FMU, against
   the bare model call ``sim.inputs = Inputs(...); sim.do_step(h); sim.outputs()``.
   Both run a *trivial* step (a Simulator whose do_step only advances time,
   swapped in for the FMU's in this process), so the difference is the cost of
   fmpy + the FMU's C entry points + the adapter, not of the physics.  Median over
   repeats, CPU time of this process (``time.process_time``); target <= 30 us.  The
   same comparison with the real rigid model is printed for reference.
2. The paper's scene (2 s, DefaultExperiment) through ``fmpy.simulate_fmu`` at
   default settings: CPU time and real-time factor (target >= 25x) and the tip-height
   error against benchmarks/data/paper_fe_reference.npz (target <= 1 %), next to a
   bare Simulator run of the same scene and communication steps on both backends.
   (fmpy's communication step is the DefaultExperiment's stepSize, doubled while the
   run would have more than 1000 steps.)
0. Start-up: instantiate + initialise (target <= 0.2 s).
3. The same scene in the plain C host of the tests, a separate process (target >= 100x).

Items 0, 2 and 3 run the native FMU too (``build_fmu.py --native``: the same kernel without
Python at run time), its runs interleaved with the Python FMU's (side by side in this process).
Without --fmu the FMUs are built into a temporary directory first (the native one needs a C
compiler; without one, or with --fmu, it is left out unless --native-fmu names one).
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
from fmpy import read_model_description, simulate_fmu  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402

from rotor_fmu.parameters import RotorParameters  # noqa: E402
from rotor_fmu.simulation import Inputs, Simulator  # noqa: E402

INPUTS = ["shaft_torque", "shaft_speed", "aero_lift", "aero_drag", "aero_lift_cos", "aero_lift_sin"]
FEW_OUTPUTS = ["omega", "hub_torque", "phi", "root_force_y", "root_moment_flap", "root_moment_lag"]


class TrivialSimulator(Simulator):
    """The real Simulator with a do_step that only advances time (outputs stay cached)."""

    def do_step(self, h):
        self.t += h


def median_us(fn, steps, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.process_time()
        fn(steps)
        times.append((time.process_time() - t0) / steps * 1e6)
    return statistics.median(times)


def bare_loop(params, cls):
    sim = cls(RotorParameters(**params))
    u = [58608.0, 36.63, 8750.0, 0.0, 0.0, 0.0]
    h = 1e-3

    def run(n):
        for _ in range(n):
            sim.inputs = Inputs(*u)
            sim.do_step(h)
            sim.outputs()
    return run


def fmu_loop(fmu_dir, md, params, outputs):
    vars_ = {v.name: v for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(fmu_dir), modelIdentifier="RotorBlade",
                    instanceName="bench")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    for k, v in params.items():
        fmu.setString([vars_[k].valueReference], [v])
    fmu.exitInitializationMode()
    vin = [vars_[n].valueReference for n in INPUTS]
    vout = [vars_[n].valueReference for n in outputs]
    u = [58608.0, 36.63, 8750.0, 0.0, 0.0, 0.0]
    h = 1e-3
    state = dict(t=0.0)

    def run(n):
        t = state["t"]
        for _ in range(n):
            fmu.setReal(vin, u)
            fmu.doStep(t, h)
            fmu.getReal(vout)
            t += h
        state["t"] = t
    return fmu, run


def overhead(fmu_dir, md, repeats, steps):
    import importlib
    params = dict(fidelity="rigid", integrator="rk4")
    # one instance imports the FMU's slave module into this interpreter, then swap the Simulator
    fmu, _ = fmu_loop(fmu_dir, md, params, FEW_OUTPUTS)
    fmu.terminate()
    fmu.freeInstance()
    # the FMU loads its bundled package under a private name (rotorblade_boot.py)
    slave = importlib.import_module(next(n for n in sys.modules if n.startswith("_rotorblade_fmu_")
                                         and n.endswith(".fmu.rotorblade_slave")))
    all_outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    real_cls = slave.Simulator
    print(f"1. overhead per communication step, median of {repeats} x {steps} steps")
    try:
        slave.Simulator = TrivialSimulator
        bare = median_us(bare_loop(params, TrivialSimulator), steps, repeats)
        rows = []
        for label, outs in ((f"{len(FEW_OUTPUTS)} outputs", FEW_OUTPUTS), (f"all {len(all_outputs)} outputs",
                                                                              all_outputs)):
            fmu, run = fmu_loop(fmu_dir, md, params, outs)
            run(50)
            t_fmu = median_us(run, steps, repeats)
            fmu.terminate()
            fmu.freeInstance()
            rows.append((label, t_fmu))
        print(f"   trivial step: bare model call {bare:8.2f} us")
        for label, t_fmu in rows:
            print(f"   trivial step: fmpy set(6 inputs) + doStep + get({label}) {t_fmu:8.2f} us  -> overhead "
                  f"{t_fmu - bare:6.2f} us (ratio {t_fmu / bare:5.1f}x)  target <= 30 us: "
                  f"{'met' if t_fmu - bare <= 30 else 'NOT met'}")
    finally:
        slave.Simulator = real_cls
    n_real = max(20, steps // 20)
    bare = median_us(bare_loop(params, Simulator), n_real, repeats)
    fmu, run = fmu_loop(fmu_dir, md, params, FEW_OUTPUTS)
    run(5)
    t_fmu = median_us(run, n_real, repeats)
    fmu.terminate()
    fmu.freeInstance()
    print(f"   rigid/rk4 step (h = 1 ms, reference): bare {bare:9.1f} us, FMU {t_fmu:9.1f} us, difference "
          f"{t_fmu - bare:7.1f} us (ratio {t_fmu / bare:5.3f})")


def startup(fmu_dir, md, repeats, label="Python FMU"):
    """fmi2Instantiate + fmi2SetupExperiment + enter/exit initialisation, default parameters:
    the first instance of the process (imports the FMU's package) and later ones (median)."""
    times = []
    for i in range(repeats + 1):
        t0, c0 = time.perf_counter(), time.process_time()
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(fmu_dir),
                        modelIdentifier=md.coSimulation.modelIdentifier, instanceName=f"start{i}")
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0, stopTime=2.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        times.append((time.perf_counter() - t0, time.process_time() - c0))
        fmu.terminate()
        fmu.freeInstance()
    later = times[1:]
    print(f"0. start-up, {label} (instantiate + initialise, default parameters): first instance {times[0][0]:.3f} s wall "
          f"({times[0][1]:.3f} s CPU), later instances median {statistics.median(t[0] for t in later):.4f} s wall "
          f"({statistics.median(t[1] for t in later):.4f} s CPU); target <= 0.2 s")


def c_host(fmu_dir, md, repeats, label="Python FMU"):
    """The paper scene in the plain C host of the tests (a separate process: interpreter start,
    imports, basis from the FMU's bundled cache, the run), CPU of the child process."""
    import resource
    import shutil
    import subprocess
    cc = shutil.which("cc")
    if cc is None:
        print("3. C host: no C compiler, skipped")
        return
    host = Path(fmu_dir).parent / "rotorblade_host"
    subprocess.run([cc, "-O2", "-o", str(host), str(ROOT / "tests" / "c_host" / "rotorblade_host.c"), "-ldl", "-lm"],
                   check=True)
    de = md.defaultExperiment
    stop, h = float(de.stopTime), float(de.stepSize)
    walls, cpus = [], []
    for _ in range(repeats):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run([str(host), str(fmu_dir), repr(stop), repr(h)], check=True, stdout=subprocess.DEVNULL)
        walls.append(time.perf_counter() - t0)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpus.append(after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime)
    cpu, wall = statistics.median(cpus), statistics.median(walls)
    print(f"3. C host (tests/c_host/rotorblade_host.c), {label}, paper scene 0-{stop:g} s in steps {h:g} s, whole process: "
          f"{cpu:.3f} s CPU ({min(cpus):.3f}-{max(cpus):.3f}), {wall:.3f} s wall, median of {repeats}: "
          f"{stop / cpu:.1f}x real time (CPU)  (target >= 100x)")


def scene(fmus, md, repeats=3):
    """fmus: [(label, path)]; the runs of the FMUs interleaved, repeat by repeat."""
    de = md.defaultExperiment
    stop = float(de.stopTime)
    print(f"2. paper scene: fmpy.simulate_fmu(FMU) at default settings "
          f"(0-{stop:g} s, output interval = stepSize {float(de.stepSize):g} s, default parameters), "
          f"median of {repeats}")
    walls = {label: [] for label, _ in fmus}
    cpus = {label: [] for label, _ in fmus}
    results = {}
    for _ in range(repeats):
        for label, fmu_path in fmus:
            t0, c0 = time.perf_counter(), time.process_time()
            results[label] = simulate_fmu(str(fmu_path))
            walls[label].append(time.perf_counter() - t0)
            cpus[label].append(time.process_time() - c0)
    ref = np.load(ROOT / "benchmarks" / "data" / "paper_fe_reference.npz")
    y_ref = ref["tip_height"][:, 0]
    for label, _ in fmus:
        res = results[label]
        wall, cpu = statistics.median(walls[label]), statistics.median(cpus[label])
        ok = all(np.all(np.isfinite(res[n])) for n in res.dtype.names)
        tip_err = np.max(np.abs(np.interp(ref["time"], res["time"], res["tip_height"]) - y_ref)) / np.max(np.abs(y_ref))
        print(f"   fmpy simulate, {label}: {cpu:7.3f} s CPU ({min(cpus[label]):.3f}-{max(cpus[label]):.3f}), "
              f"{wall:7.3f} s wall; {stop / cpu:6.1f}x real time (CPU; target >= 25x: "
              f"{'met' if stop / cpu >= 25 else 'NOT met'}); {len(res) - 1} steps, finite: {ok}; "
              f"tip-height error {100 * tip_err:.3f} % of its peak (target <= 1 %)")
    h = float(de.stepSize)
    while stop / h > 1000:     # fmpy's output interval (= its communication step)
        h *= 2
    for backend in ("compiled", "numpy"):
        cpus = []
        for _ in range(repeats if backend == "compiled" else 1):
            c0 = time.process_time()
            sim = Simulator(RotorParameters(backend=backend))
            for _ in range(int(round(stop / h))):
                sim.do_step(h)
                sim.outputs()
            cpus.append(time.process_time() - c0)
        bare = statistics.median(cpus)
        print(f"   bare Simulator ({backend}), same scene and steps: {bare:7.3f} s CPU, {stop / bare:6.1f}x real time")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fmu", help="a built RotorBlade.fmu (default: build one into a temporary directory)")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--native-fmu", help="a built RotorBladeNative.fmu (default: build one unless --fmu is given)")
    ap.add_argument("--skip-scene", action="store_true", help="only the overhead measurement")
    args = ap.parse_args(argv)
    import shutil
    with tempfile.TemporaryDirectory(prefix="bench_fmu_") as d:
        import build_fmu
        if args.fmu:
            fmu_path = Path(args.fmu).resolve()
        else:
            fmu_path = build_fmu.build(out=Path(d) / "RotorBlade.fmu", check=False, quiet=True)
        if args.native_fmu:
            native_path = Path(args.native_fmu).resolve()
        elif not args.fmu and shutil.which(os.environ.get("CC") or "cc"):
            native_path = build_fmu.build_native(out=Path(d) / "RotorBladeNative.fmu", check=False, quiet=True)
        else:
            native_path = None
        fmu_dir = Path(d) / "unzipped"
        with zipfile.ZipFile(fmu_path) as z:
            z.extractall(fmu_dir)
        md = read_model_description(str(fmu_path))
        print(f"FMU: {fmu_path}  (Python {sys.version.split()[0]}, numpy {np.__version__})")
        if native_path is not None:
            native_dir = Path(d) / "native"
            with zipfile.ZipFile(native_path) as z:
                z.extractall(native_dir)
            md_native = read_model_description(str(native_path))
            print(f"native FMU: {native_path}")
        startup(fmu_dir, md, args.repeats)
        if native_path is not None:
            startup(native_dir, md_native, args.repeats, "native FMU")
        overhead(fmu_dir, md, args.repeats, args.steps)
        if not args.skip_scene:
            scene([("Python FMU", fmu_path)] + ([("native FMU", native_path)] if native_path else []), md)
            c_host(fmu_dir, md, 3)
            if native_path is not None:
                c_host(native_dir, md_native, 5, "native FMU")
    return 0


if __name__ == "__main__":
    sys.exit(main())
