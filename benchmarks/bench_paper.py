#!/usr/bin/env python3
"""Paper scene benchmark: time and error per fidelity x integrator x step x backend.

Superseded by ``rotor-fmu bench`` (rotor_fmu/bench.py: both scenes, CPU time with BLAS
pinned to one thread, failed runs kept, CSV + PNG; ``--quick`` in under a minute); this
script keeps the wall-time table of the earlier studies and shares its error metric.

    python benchmarks/bench_paper.py [--repeats 3] [--quick] [--plot benchmarks/out/work_precision.png]

Backends: the compiled kernel (default) and the numpy reference on a few rows, side by
side in this process; BLAS pinned to one thread.  Columns: CPU time (process time:
the machine is shared, wall time is printed too), evaluations of the equations of
motion and the CPU per evaluation, against the arithmetic of one evaluation
(``eval_flops``: multiply-adds of the Gauss-point sums, counted from the kernel's loops).
The scene's four blades stay alike, so the kernel evaluates one blade for all (rk_set_blade_symmetry);
rows marked ``blade_symmetry=False`` ("every blade" in the chart) evaluate all four, the cost of a
rotor whose blades differ, with the same results.
Failures (a StepFailure: the integrator or the energy guard refused) are rows that say
so, and crosses in the chart.

Scene: 4 blades, 2 s, Omega0 = 36.63 rad/s, 35 kN thrust (paper inputs), through
``Simulator`` with 0.01 s communication steps (outputs every step, as an FMU
importer would ask).  Reference: benchmarks/data/paper_fe_reference.npz (FE, 20
elements, max_step 1e-4 s; benchmarks/make_references.py).  ``tip err``: the
largest deviation of blade 1's tip height (hinge flap plus elastic flap: the tip's
physical displacement out of the rotor plane) over the run, relative to its largest
value; ``worst ch.``: the same for the worst of phi, theta, the speed change,
tip_defl_y/z and the root moments after the first 0.1 s (the impulsive start rings
the higher modes, which the modal blade leaves out: see docs/model.md).  Times are
medians of ``--repeats`` runs measured side by side in this process, with the spread.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from rotor_fmu.parameters import RotorParameters  # noqa: E402
from rotor_fmu.simulation import Simulator, run  # noqa: E402

T_END, DT = 2.0, 0.01
REF = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", "paper_fe_reference.npz")
CHANNELS = ("phi", "theta", "beta_dot", "tip_defl_y", "tip_defl_z", "root_moment_flap", "root_moment_lag")


def simulate(blade_symmetry=True, **kw):
    """blade_symmetry=False: the kernel evaluates every blade even when they are alike (the cost of a
    rotor whose blades differ; the results are the same)."""
    sim = Simulator(RotorParameters(**kw))
    if hasattr(sim.model, "blade_symmetry"):
        sim.model.blade_symmetry = blade_symmetry
    t0, c0 = time.perf_counter(), time.process_time()
    r = run(sim, T_END, DT, keys=("tip_height",) + CHANNELS)
    return time.perf_counter() - t0, time.process_time() - c0, r, sim


def eval_flops(sim) -> int:
    """Multiply-adds of one evaluation (RotorModel.solve) as the kernel's loops do them:
    per Gauss point the H and S contractions, the L columns and a_c; per blade the mass
    block (hinge rows x all columns over 3g rows, elastic block over g rows), the forces
    over 3g rows, the rotary and turned-inertia sums, the blade block's LU; one blade for the
    evaluations that found the blades alike (rk_set_blade_symmetry), all of them for the others."""
    m = sim.model
    if not hasattr(m, "n_hinge"):
        return 0          # the constrained formulation: another set of loops, not counted here
    g, n, nb, nh1 = m.basis.x.size, m.n_elastic, m.n_blades, 1 + m.n_hinge
    nc = nh1 + n
    per_point = 2 * n * n + 6 * n + 3 * nc + 30 + (9 * n if m._turning else 0)
    per_blade = g * per_point + 3 * g * (nh1 * nc) + g * n * (n + 1) // 2 + 3 * g * nc \
        + (2 * (n + nh1) ** 3) // 3
    blades = nb
    if hasattr(m, "symmetry_counts"):
        terms, alike = m.symmetry_counts()
        blades = (alike + nb * (terms - alike)) / max(terms, 1)
    return int(round(blades * per_blade))


def errors(r, ref):
    """(tip error, worst channel after 0.1 s): the metric of rotor-fmu bench (rotor_fmu.bench.paper_errors)."""
    from rotor_fmu.bench import paper_errors
    return paper_errors(r, ref)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="fewer configurations, coarser reference")
    ap.add_argument("--plot", default=os.path.join(os.path.dirname(__file__), "out", "work_precision.png"))
    args = ap.parse_args(argv)

    ref = dict(np.load(REF))
    print(f"reference: {REF} (fe {int(ref['n_elements'])} elements, max_step {float(ref['max_step']):g} s); "
          f"max tip height {np.max(np.abs(ref['tip_height'][:, 0])):.4f} m")
    configs = [("rigid", "generalized-alpha", 5e-3), ("rigid", "rk4", 5e-3), ("rigid", "radau-iia", 5e-3),
               ("rigid", "generalized-alpha", 5e-3, dict(backend="numpy")),
               ("modal", "generalized-alpha", 1e-2), ("modal", "generalized-alpha", 5e-3),
               ("modal", "generalized-alpha", 2.5e-3),
               ("modal", "generalized-alpha", 2.5e-3, dict(blade_symmetry=False)),
               ("modal", "generalized-alpha", 1.5e-3),
               ("modal", "generalized-alpha", 1.5e-3, dict(backend="numpy")),
               ("modal", "generalized-alpha", 1e-3), ("modal", "generalized-alpha", 1.5e-3, dict(rtol=1e-3)),
               ("modal", "generalized-alpha", 5e-3, dict(rtol=1e-5, atol=2e-7)),
               ("modal", "radau-iia", 1e-2), ("modal", "radau-iia", 5e-3), ("modal", "radau-iia", 2.5e-3),
               ("modal", "radau-iia", 1e-3),
               ("modal", "rk4", 1e-3), ("modal", "radau", 1e-2), ("modal", "dop853", 1e-2),
               ("modal", "rk4", 2.5e-3, dict(static_correction=False, coupling_correction=False)),
               ("modal", "generalized-alpha", 5e-3, dict(static_correction=False, coupling_correction=False)),
               ("fe", "generalized-alpha", 5e-3), ("fe", "generalized-alpha", 5e-3, dict(blade_symmetry=False)),
               ("fe", "generalized-alpha", 1e-3),
               # the paper's constrained formulation (docs/constrained.md): same motion, its cost
               ("fe", "generalized-alpha", 5e-3, dict(formulation="constrained")),
               ("fe", "generalized-alpha", 5e-3, dict(formulation="constrained", constraint_method="index3"))]
    if args.quick:
        configs = [c for c in configs if c[0] != "fe" and c[1] not in ("radau", "dop853")]
    print(f"{'fidelity':8s} {'integrator':18s} {'max_step':>9s} {'options':26s} {'CPU [s]':>8s} {'spread':>11s} "
          f"{'wall [s]':>8s} {'x real':>7s} {'evals':>6s} {'us/eval':>7s} {'Gflop/s':>7s} {'tip err':>9s} "
          f"{'worst ch.':>9s}")
    rows = []
    for cfg in configs:
        fid, integ, h = cfg[:3]
        extra = cfg[3] if len(cfg) > 3 else {}
        cpus, walls, failure = [], [], None
        # the scipy references (Radau, DOP853: minutes on the stiff modal blade) run once
        for _ in range(1 if integ in ("radau", "dop853") else args.repeats):
            try:
                w, c, r, sim = simulate(fidelity=fid, integrator=integ, max_step=h, **extra)
            except Exception as exc:  # a benchmark reports failures, it does not stop
                failure = str(exc)
                print(f"{fid:8s} {integ:18s} {h:9.1e} {str(extra):26s}  FAILED: {failure}")
                break
            cpus.append(c)
            walls.append(w)
        if failure is not None:
            rows.append((fid, integ, h, extra, None, None, failure))
            continue
        cpu, wall = float(np.median(cpus)), float(np.median(walls))
        e_tip, e_worst = errors(r, ref)
        n_eval = sim.integrator.n_eval
        us = 1e6 * cpu / max(n_eval, 1)
        flops = eval_flops(sim)
        gflops = 2 * flops / (us * 1e3) if flops else float("nan")
        rows.append((fid, integ, h, extra, cpu, e_tip, None))
        print(f"{fid:8s} {integ:18s} {h:9.1e} {str(extra):26s} {cpu:8.3f} {min(cpus):5.2f}-{max(cpus):5.2f} "
              f"{wall:8.3f} {T_END / cpu:7.1f} {n_eval:6d} {us:7.1f} {gflops:7.2f} {e_tip:9.2e} {e_worst:9.2e}")
    default = RotorParameters()
    for fid, integ, h, extra, cpu, e_y, failure in rows:
        if (fid, integ, h) == (default.fidelity, default.integrator, default.max_step) and not extra and cpu:
            print(f"default configuration ({fid}, {integ}, max_step {h:g} s, compiled): {T_END / cpu:.1f}x real "
                  f"time (CPU), tip error {100 * e_y:.2f} % (targets: >= 50x, <= 1 %)")
    if args.plot:
        plot(rows, args.plot)


def plot(rows, path):
    """Work-precision chart of the rows (fid, integ, h, extra, cpu or None, tip err, failure); the
    failed configurations listed in a box, each with a cross."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig, ax = plt.subplots(figsize=(8.5, 6))
    label = lambda f, i, x: f + ("-light" if x.get("static_correction") is False else "") + "/" + i + \
        (" (numpy)" if x.get("backend") == "numpy" else "") + \
        (" (every blade)" if x.get("blade_symmetry") is False else "") + \
        ({"constrained": " (constrained" + (", index-3)" if x.get("constraint_method") == "index3" else ")")}
         .get(x.get("formulation"), ""))
    groups = sorted({label(f, i, x) for f, i, h, x, c, e, fl in rows})
    cmap = plt.get_cmap("tab20")
    failed_lines = []
    for k, name in enumerate(groups):
        pts = sorted((c, e) for f, i, h, x, c, e, fl in rows if label(f, i, x) == name and c is not None)
        if pts:
            ax.loglog([p[0] for p in pts], [max(p[1], 1e-8) for p in pts], marker="os^dv<>p*h"[k % 10],
                      color=cmap(k), label=name)
        for f, i, h, x, c, e, fl in rows:
            if label(f, i, x) == name and c is None:
                why = "energy guard" if "energy balance" in fl else "non-finite state" if "non-finite" in fl else fl[:40]
                failed_lines.append(f"x  {name}, max_step {h:g} s: {why}")
                ax.plot([], [], marker="x", ls="none", color=cmap(k), ms=8, mew=2)
    if failed_lines:
        # right, between the legend and the 1 % line: no rows there
        ax.text(0.98, 0.47, "StepFailure (no time, no error):\n" + "\n".join(failed_lines), transform=ax.transAxes,
                fontsize=7, va="bottom", ha="right", multialignment="left", bbox=dict(boxstyle="round", fc="w", ec="0.6"))
    ax.axhline(0.01, color="k", ls=":", lw=0.8)
    ax.axvline(T_END / 50, color="k", ls=":", lw=0.8)
    ax.set_xlabel("CPU time for the 2 s scene [s] (dotted: 50x real time)")
    ax.set_ylabel("max tip height error / max tip height (dotted: 1 %)")
    ax.set_title("paper scene: work-precision, compiled kernel unless marked numpy")
    ax.legend(fontsize=6, ncol=2, loc="upper right")
    ax.grid(True, which="both", alpha=0.3)
    ax.set_ylim(1e-4, 3.0)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
