#!/usr/bin/env python3
"""The paper scene (DefaultExperiment: 0-2 s, h = 0.01 s) through the native FMU and the Python FMU.

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_native_fmu.py [--repeat 3]

Builds both FMUs into a temporary directory, then, ``repeat`` times each, in a fresh Python
process: the CPU time (time.process_time) of ``fmpy.simulate_fmu`` alone (instantiation, every
step, the outputs; not the interpreter's start-up nor fmpy's import); and the native FMU
through the plain C host (tests/c_host/rotorblade_host.c), the child's CPU time (rusage: user +
sys) of the whole process, and the Python FMU through the same host.  Prints the medians.
"""
from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

_FMPY_RUN = ("import sys, time, fmpy\n"
             "t0 = time.process_time()\n"
             "fmpy.simulate_fmu(sys.argv[1])\n"
             "print(time.process_time() - t0)\n")


def fmpy_cpu(fmu: Path, env: dict) -> float:
    r = subprocess.run([sys.executable, "-c", _FMPY_RUN, str(fmu)], capture_output=True, text=True, env=env,
                       check=True, timeout=600)
    return float(r.stdout.strip().splitlines()[-1])


def host_cpu(host: Path, fmu_dir: Path, env: dict) -> float:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run([str(host), str(fmu_dir), "2.0", "0.01"], capture_output=True, env=env, check=True, timeout=600)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    import build_fmu
    env = dict(os.environ, OPENBLAS_NUM_THREADS=os.environ.get("OPENBLAS_NUM_THREADS", "1"))
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    with tempfile.TemporaryDirectory(prefix="bench_native_") as d:
        d = Path(d)
        native = build_fmu.build_native(out=d / "RotorBladeNative.fmu", check=False, quiet=True)
        python = build_fmu.build(out=d / "RotorBlade.fmu", check=False, quiet=True)
        native_dir, python_dir = d / "native", d / "python"
        with zipfile.ZipFile(native) as z:
            z.extractall(native_dir)
        with zipfile.ZipFile(python) as z:
            z.extractall(python_dir)
        cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
        host = d / "rotorblade_host"
        subprocess.run([cc, "-O1", "-o", str(host), str(ROOT / "tests" / "c_host" / "rotorblade_host.c"), "-ldl",
                        "-lm"], check=True)
        results = {}
        for name, fn in (("fmpy, native FMU", lambda: fmpy_cpu(native, env)),
                         ("fmpy, Python FMU", lambda: fmpy_cpu(python, env)),
                         ("C host, native FMU", lambda: host_cpu(host, native_dir, env)),
                         # the Python FMU finds the building interpreter (compiled in) and checks it
                         # in a child process: that child's CPU time is counted too
                         ("C host, Python FMU", lambda: host_cpu(host, python_dir, env))):
            runs = [fn() for _ in range(args.repeat)]
            results[name] = runs
            print(f"{name}: median {statistics.median(runs):.4f} s CPU  (runs: {', '.join(f'{x:.4f}' for x in runs)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
