#!/usr/bin/env python3
"""The kernel's axisymmetric shortcut (rk_set_blade_symmetry) on every scene: time with it on and
off, side by side, how many evaluations found the blades alike, and whether the results differ.

    python benchmarks/bench_symmetry.py [--repeats 5] [--t-end 2.0] [--scenes paper,hover,...]

When every blade's coordinates and rates are equal bit for bit and nothing tells the blades apart
(no cyclic lift or pitch, no elastic hub, no quasi-steady strip loads), the kernel evaluates blade 0
and copies its terms, its block solves and its iteration-matrix factors to the others: the same
numbers the other blades would give, so the final states and every output must be identical, bit
for bit (printed: ``identical``).  Scenes whose blades differ (cyclic inputs, the elastic hub) or
whose loads couple the blades through the inflow (quasi-steady) show 0 alike evaluations and a
ratio near 1.

Each scene runs through ``Simulator`` at its communication step with its input signals sampled at
every communication point (before the clock starts) and all outputs asked for after every step (as
an FMU importer does).
CPU time (``time.process_time``), BLAS on one thread, medians of the repeats with the spread.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
import numpy as np  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
from bench_kernel_physics import scene_setup  # noqa: E402  (this directory)
from rotor_fmu import kernel  # noqa: E402
from rotor_fmu.simulation import Simulator  # noqa: E402

SCENES = "paper,hover,spinup,startup,governor,gust,forward-flight,hover-aero,ground-resonance"


def run(p, inputs, step, t_end, symmetry):
    """(CPU seconds, final state, outputs of every step, symmetry counts, evaluations)."""
    sim = Simulator(p)
    sim.model.blade_symmetry = symmetry
    n = int(round(t_end / step))
    schedule = [inputs(k * step) for k in range(n)]    # the scene's signals, sampled before the clock runs
    outs = []
    c0 = time.process_time()
    for k in range(n):
        sim.inputs = schedule[k]
        sim.do_step(step)
        outs.append(sim.outputs())
    cpu = time.process_time() - c0
    flat = np.array([np.concatenate([np.ravel(np.asarray(v, dtype=float)) for v in o.values()]) for o in outs])
    return cpu, sim.y.copy(), flat, sim.model.symmetry_counts(), sim.integrator.n_eval


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--t-end", type=float, default=None, help="simulated time [s] (default: each scene's stop time, at most 2 s)")
    ap.add_argument("--scenes", default=SCENES)
    args = ap.parse_args(argv)
    if not kernel.available():
        sys.exit(f"no compiled kernel: {kernel.unavailable_reason()}")
    print(f"load average before: {os.getloadavg()}; {args.repeats} repeats")
    print(f"{'scene':18s} {'blades':>6s} {'fidelity':8s} {'t_end':>5s} {'on [s]':>22s} {'off [s]':>22s} {'off/on':>6s} "
          f"{'alike evals':>15s} {'results':9s}")
    rows = []
    for name in args.scenes.split(","):
        p, inputs, step, stop = scene_setup(name)
        if not (p.backend == "compiled"):
            p = p.replace(backend="compiled")
        t_end = args.t_end if args.t_end is not None else min(stop, 2.0)
        times = {True: [], False: []}
        res = {}
        for _ in range(args.repeats):
            for on in (True, False):
                r = run(p, inputs, step, t_end, on)
                times[on].append(r[0])
                res[on] = r
        same = np.array_equal(res[True][1], res[False][1]) and np.array_equal(res[True][2], res[False][2],
                                                                               equal_nan=True)
        med = {k: statistics.median(v) for k, v in times.items()}
        terms, alike = res[True][3]
        ton, toff = times[True], times[False]
        print(f"{name:18s} {p.n_blades:6d} {p.fidelity:8s} {t_end:5.2f} {med[True]:8.4f} [{min(ton):.4f}-{max(ton):.4f}] "
              f"{med[False]:8.4f} [{min(toff):.4f}-{max(toff):.4f}] {med[False] / med[True]:6.2f} "
              f"{alike:6d}/{terms:<8d} {'identical' if same else 'DIFFER'}")
        rows.append(dict(scene=name, on=med[True], off=med[False], alike=alike, terms=terms, same=same))
    print(f"load average after: {os.getloadavg()}")
    return rows


if __name__ == "__main__":
    main()
