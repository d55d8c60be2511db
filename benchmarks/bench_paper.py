#!/usr/bin/env python3
"""Paper scene benchmark: wall time and tip-deflection error per fidelity x integrator.

    python benchmarks/bench_paper.py [--repeats 3] [--quick] [--plot benchmarks/out/work_precision.png]

Scene: 4 blades, 2 s, Omega0 = 36.63 rad/s, 35 kN thrust (paper inputs), through
``Simulator`` with 0.01 s communication steps (outputs every step, as an FMU
importer would ask).  Reference: FE blades (10 elements, the geometrically
nonlinear model) with generalized-alpha at 2.5e-4 s.  The error is the largest
deviation of blade 1's tip height (hinge flap plus elastic flap deflection: the
physical tip displacement out of the rotor plane) over the run, relative to the
largest reference value; the error of the elastic flap deflection alone
(``tip_defl_y``, relative to the hinged frame, so it also measures how a fidelity
splits the motion between hinge and root bending) is printed the same way.
Times are medians of ``--repeats`` runs measured side by side in this process.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from rotor_fmu.parameters import RotorParameters  # noqa: E402
from rotor_fmu.simulation import Simulator, run  # noqa: E402

T_END, DT = 2.0, 0.01


def simulate(**kw):
    sim = Simulator(RotorParameters(**kw))
    t0 = time.perf_counter()
    r = run(sim, T_END, DT, keys=("tip_height", "tip_defl_y"))
    return time.perf_counter() - t0, r["tip_height"][:, 0], r["tip_defl_y"][:, 0]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="fewer configurations, coarser reference")
    ap.add_argument("--plot", default=os.path.join(os.path.dirname(__file__), "out", "work_precision.png"))
    args = ap.parse_args(argv)

    ref_step = 1e-3 if args.quick else 2.5e-4
    t_ref, ref_y, ref_z = simulate(fidelity="fe", integrator="generalized-alpha", max_step=ref_step)
    print(f"reference: fe/generalized-alpha/{ref_step:g} s in {t_ref:.1f} s; "
          f"max tip height {np.max(np.abs(ref_y)):.4f} m, elastic tip flap {np.max(np.abs(ref_z)):.4f} m")
    configs = [("rigid", "generalized-alpha", 5e-3), ("rigid", "rk4", 5e-3),
               ("modal", "generalized-alpha", 1e-2), ("modal", "generalized-alpha", 5e-3),
               ("modal", "generalized-alpha", 2.5e-3), ("modal", "generalized-alpha", 1.5e-3),
               ("modal", "generalized-alpha", 1e-3), ("modal", "rk4", 1e-3),
               ("modal", "radau", 1e-2), ("modal", "dop853", 1e-2),
               ("modal", "rk4", 2.5e-3, dict(static_correction=False)),
               ("modal", "generalized-alpha", 5e-3, dict(static_correction=False)),
               ("fe", "generalized-alpha", 5e-3), ("fe", "generalized-alpha", 1e-3)]
    if args.quick:
        configs = [c for c in configs if c[0] != "fe"]
    print(f"{'fidelity':8s} {'integrator':18s} {'max_step':>9s} {'wall [s]':>9s} {'x real':>7s} "
          f"{'tip err':>9s} {'defl err':>9s}")
    rows = []
    for cfg in configs:
        fid, integ, h = cfg[:3]
        extra = cfg[3] if len(cfg) > 3 else {}
        walls = []
        for _ in range(args.repeats):
            try:
                w, y, z = simulate(fidelity=fid, integrator=integ, max_step=h, **extra)
            except Exception as exc:  # a benchmark reports failures, it does not stop
                print(f"{fid:8s} {integ:18s} {h:9.1e}  failed: {exc}")
                break
            walls.append(w)
        if not walls:
            continue
        wall = float(np.median(walls))
        e_y = np.max(np.abs(y - ref_y)) / np.max(np.abs(ref_y))
        e_z = np.max(np.abs(z - ref_z)) / np.max(np.abs(ref_z))
        tag = fid + ("-nosc" if extra.get("static_correction") is False else "")
        rows.append((tag, integ, h, wall, e_y))
        print(f"{tag:8s} {integ:18s} {h:9.1e} {wall:9.3f} {T_END / wall:7.1f} {e_y:9.2e} {e_z:9.2e}")
    default = RotorParameters()
    for fid, integ, h, wall, e_y in rows:
        if (fid, integ, h) == (default.fidelity, default.integrator, default.max_step):
            print(f"default configuration ({fid}, {integ}, max_step {h:g} s): {T_END / wall:.1f}x real time "
                  f"(target >= 20x), tip error {100 * e_y:.2f} % (target <= 1 %)")
    if args.plot:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        os.makedirs(os.path.dirname(args.plot), exist_ok=True)
        fig, ax = plt.subplots(figsize=(7, 5))
        for (fid, integ), mk in zip(sorted({(r[0], r[1]) for r in rows}), "osd^v<>p*"):
            pts = sorted((r[3], r[4]) for r in rows if (r[0], r[1]) == (fid, integ))
            ax.loglog([p[0] for p in pts], [max(p[1], 1e-8) for p in pts], marker=mk, label=f"{fid}/{integ}")
        ax.axhline(0.01, color="k", ls=":", lw=0.8)
        ax.axvline(T_END / 20, color="k", ls=":", lw=0.8)
        ax.set_xlabel("wall time for 2 s [s]")
        ax.set_ylabel("max tip height error / max tip height")
        ax.set_title("paper scene: work-precision (dotted: targets)")
        ax.legend(fontsize=8)
        ax.grid(True, which="both", alpha=0.3)
        fig.tight_layout()
        fig.savefig(args.plot, dpi=110)
        print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()
