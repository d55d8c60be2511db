#!/usr/bin/env python3
"""The compiled kernel on the quasi-steady aerodynamics and the elastic hub, against the numpy
model; and the paper scene (prescribed loads) against an earlier build of the kernel.

    python benchmarks/bench_kernel_physics.py [--repeats 5] [--t-end 0.5] [--old-kernel path/to/_rotor_kernel.so]

Scenes, each through ``Simulator`` with the scene's communication step, its inputs sampled at
every communication point and the outputs asked for after every step (as an FMU importer does):

* ``hover-aero`` (scenarios/hover-aero.toml: 4 modal blades, quasi-steady strip theory with
  the momentum inflow, collective pitch for 35 kN, generalized-alpha): compiled vs numpy;
* ``ground-resonance`` (scenarios/ground-resonance.toml: 4 rigid blades on the elastic hub,
  speed drive, the cyclic lift pulse at 0.5 s): compiled vs numpy;
* ``paper`` (scenarios/paper.toml's rotor: the prescribed 35 kN, modal and rigid blades):
  this kernel vs ``--old-kernel`` (a build of the kernel before the quasi-steady and
  elastic-hub terms, loaded next to this one), so the prescribed-load model must not be slower.

CPU time (``time.process_time``; the machine is shared), BLAS pinned to one thread; every
repeat runs the variants of a scene one after the other (side by side in this process), and
the table gives the median over the repeats with the spread (min-max), the load average, and
the largest difference of the final states of the two variants (they compute the same model).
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
from rotor_fmu import kernel  # noqa: E402
from rotor_fmu.parameters import RotorParameters  # noqa: E402
from rotor_fmu.rotor import Inputs  # noqa: E402
from rotor_fmu.scene import load_scene  # noqa: E402
from rotor_fmu.simulation import Simulator, paper_inputs  # noqa: E402


def scene_setup(name):
    """(RotorParameters, inputs(t) -> Inputs, communication step, stop time) of a scene file."""
    scene = load_scene(os.path.join(ROOT, "scenarios", f"{name}.toml"))
    signals = scene.inputs

    def inputs(t):
        return Inputs(**{k: float(s.value(t)) for k, s in signals.items() if hasattr(Inputs, k)})
    return scene.rotor, inputs, scene.step, scene.stop_time


def make_sim(p, library=None):
    """A Simulator on ``p``; ``library``: the compiled model runs that kernel build."""
    if library is None:
        return Simulator(p)
    saved = kernel._lib
    kernel._lib = library
    try:
        return Simulator(p)
    finally:
        kernel._lib = saved


def every_blade(sim):
    """sim with the kernel's axisymmetric shortcut off (an older build has none)."""
    if hasattr(sim.model, "blade_symmetry"):
        sim.model.blade_symmetry = False
    return sim


def run(sim, inputs, step, t_end):
    """CPU seconds of the run to ``t_end``, the final state."""
    n = int(round(t_end / step))
    c0 = time.process_time()
    for _ in range(n):
        sim.inputs = inputs(sim.t)
        sim.do_step(step)
        sim.outputs()
    return time.process_time() - c0, sim.y.copy()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--t-end", type=float, default=0.5, help="simulated time of every run [s]")
    ap.add_argument("--old-kernel", default=None, help="an earlier kernel build for the paper-scene rows")
    ap.add_argument("--scenes", default="hover-aero,ground-resonance,paper")
    args = ap.parse_args(argv)
    if not kernel.available():
        sys.exit(f"no compiled kernel: {kernel.unavailable_reason()}")
    old = kernel.open_library(args.old_kernel) if args.old_kernel else None
    cases = []        # (label, [(variant, make Simulator)], inputs, step)
    for scene in args.scenes.split(","):
        if scene == "paper":
            if old is None:
                print("paper: no --old-kernel given, skipped")
                continue
            for fid in ("modal", "rigid"):
                p = RotorParameters(fidelity=fid)
                u = paper_inputs(p)
                cases.append((f"paper, {fid}, prescribed 35 kN",
                              [("old kernel", lambda p=p: make_sim(p.replace(), old)),
                               ("this kernel", lambda p=p: make_sim(p.replace()))], lambda t, u=u: u, 0.01))
                # the same without the axisymmetric shortcut (every blade evaluated: a rotor whose
                # blades differ), so that the ratio is the code's other changes alone
                cases.append((f"paper, {fid}, every blade evaluated",
                              [("old kernel", lambda p=p: every_blade(make_sim(p.replace(), old))),
                               ("this kernel", lambda p=p: every_blade(make_sim(p.replace())))],
                              lambda t, u=u: u, 0.01))
        else:
            p, inputs, step, _ = scene_setup(scene)
            cases.append((f"{scene}, {p.fidelity}, {p.aero_model}, hub {p.hub_support}",
                          [("numpy", lambda p=p: make_sim(p.replace(backend="numpy"))),
                           ("compiled", lambda p=p: make_sim(p.replace(backend="compiled")))], inputs, step))
    print(f"load average before: {os.getloadavg()}; t_end {args.t_end} s, {args.repeats} repeats")
    rows = []
    for label, variants, inputs, step in cases:
        times = {v: [] for v, _ in variants}
        finals = {}
        for _ in range(args.repeats):
            for v, make in variants:
                sim = make()
                kind = type(sim.model).__name__
                cpu, y = run(sim, inputs, step, args.t_end)
                times[v].append(cpu)
                finals[v] = (y, kind, sim.integrator.n_steps)
        (va, _), (vb, _) = variants
        ya, yb = finals[va][0], finals[vb][0]
        n = ya.size
        diff = float(np.max(np.abs(ya - yb)) / max(np.max(np.abs(yb)), 1e-300))
        med = {v: statistics.median(t) for v, t in times.items()}
        rows.append((label, variants, times, med, diff, finals))
        for v, _ in variants:
            t = times[v]
            print(f"{label:48s} {v:11s} ({finals[v][1]:18s} {finals[v][2]:5d} steps) CPU median {med[v]:7.3f} s "
                  f"[{min(t):.3f}-{max(t):.3f}]")
        print(f"{'':48s} ratio {va}/{vb} = {med[va] / med[vb]:.2f}; final states differ by {diff:.1e} (relative, "
              f"{n} entries)")
    print(f"load average after: {os.getloadavg()}")
    return rows


if __name__ == "__main__":
    main()
