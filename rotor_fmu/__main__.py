"""Command line: ``python -m rotor_fmu simulate`` (paper scene, CSV + PNG) and ``campbell``."""
from __future__ import annotations

import argparse
import csv
import dataclasses
import os
import sys
import time

import numpy as np

from .parameters import ParameterError, RotorParameters


def parse_overrides(pairs):
    """``name=value`` pairs -> typed parameter overrides (type from the dataclass field)."""
    kinds = {f.name: f.metadata["kind"] for f in dataclasses.fields(RotorParameters)}
    out = {}
    for pair in pairs:
        if "=" not in pair:
            raise SystemExit(f"override {pair!r} is not name=value")
        name, text = pair.split("=", 1)
        if name not in kinds:
            raise SystemExit(f"unknown parameter {name!r}; known: {', '.join(sorted(kinds))}")
        kind = kinds[name]
        if kind is bool:
            value = text.lower() in ("1", "true", "yes", "on")
        elif kind is str:
            value = text
        else:
            try:
                value = kind(float(text)) if kind is int else float(text)
            except ValueError:
                raise SystemExit(f"parameter {name!r}: {text!r} is not a number") from None
        out[name] = value
    return out


def write_csv(path, series: dict):
    """Columns: time, then every output (per-blade arrays as name[k], k = 1..n)."""
    cols, data = [], []
    for name, arr in series.items():
        arr = np.asarray(arr)
        if arr.ndim == 1:
            cols.append(name)
            data.append(arr)
        else:
            for k in range(arr.shape[1]):
                cols.append(f"{name}[{k + 1}]")
                data.append(arr[:, k])
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        w.writerows(np.column_stack(data).tolist())


def cmd_simulate(args):
    from .simulation import Simulator, run
    p = RotorParameters(**parse_overrides(args.set))
    sim = Simulator(p)
    keys = ("beta", "beta_dot", "phi", "theta", "tip_defl_y", "tip_defl_z", "tip_slope_y", "tip_slope_z",
            "root_force_y", "root_moment_flap", "root_moment_lag", "hub_torque", "energy")
    t0 = time.perf_counter()
    series = run(sim, args.t_end, args.dt, keys=keys)
    wall = time.perf_counter() - t0
    os.makedirs(args.out, exist_ok=True)
    csv_path = os.path.join(args.out, "paper_scene.csv")
    write_csv(csv_path, series)
    print(f"simulated {args.t_end} s ({p.fidelity}, {p.integrator}) in {wall:.2f} s "
          f"({args.t_end / wall:.1f}x real time); wrote {csv_path}")
    if not args.no_plot:
        png = os.path.join(args.out, "paper_scene.png")
        from .plotting import plot_tip_panels
        plot_tip_panels(series["time"], series, png, title=f"paper scene: {p.n_blades} blades, {p.fidelity}")
        print(f"wrote {png}")


def cmd_campbell(args):
    from .campbell import campbell
    p = RotorParameters(**parse_overrides(args.set))
    speeds = np.linspace(args.omega_min, args.omega_max, args.points)
    rows, labels = campbell(p, speeds, args.modes, damped=args.damped)
    os.makedirs(args.out, exist_ok=True)
    path = os.path.join(args.out, "campbell.csv")
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["omega_rad_s"] + [f"f{i + 1}_rad_s" for i in range(args.modes)]
                   + [f"label{i + 1}" for i in range(args.modes)])
        for r, lab in zip(rows, labels):
            w.writerow(list(r) + list(lab) + [""] * (args.modes - len(lab)))
    print(f"wrote {path}")
    if not args.no_plot:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(7, 5))
        colors = {"flap": "C0", "lag": "C1", "torsion": "C2", "axial": "C3"}
        for i in range(args.modes):
            for j in range(len(speeds)):
                if i < len(labels[j]):
                    ax.plot(rows[j, 0], rows[j, 1 + i], "o", ms=3, color=colors[labels[j][i]])
        for n in range(1, 6):
            ax.plot(speeds, n * speeds, "k:", lw=0.7)
        for name, c in colors.items():
            ax.plot([], [], "o", color=c, label=name)
        ax.set_xlabel("rotor speed [rad/s]")
        ax.set_ylabel("frequency [rad/s]")
        ax.set_title(f"Campbell diagram ({p.fidelity}); dotted: 1..5/rev")
        ax.legend()
        ax.grid(True)
        png = os.path.join(args.out, "campbell.png")
        fig.savefig(png, dpi=110)
        print(f"wrote {png}")


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m rotor_fmu", description=__doc__)
    sub = ap.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("simulate", help="paper scene with the Python model: CSV + PNG")
    s.add_argument("--t-end", type=float, default=2.0)
    s.add_argument("--dt", type=float, default=1e-2, help="output / communication step [s]")
    s.add_argument("--out", default="out")
    s.add_argument("--no-plot", action="store_true")
    s.add_argument("set", nargs="*", help="parameter overrides name=value")
    c = sub.add_parser("campbell", help="Campbell diagram: CSV + PNG")
    c.add_argument("--omega-min", type=float, default=0.0)
    c.add_argument("--omega-max", type=float, default=50.0)
    c.add_argument("--points", type=int, default=11)
    c.add_argument("--modes", type=int, default=6)
    c.add_argument("--out", default="out")
    c.add_argument("--no-plot", action="store_true")
    c.add_argument("--damped", action="store_true",
                   help="keep hinge dampers and structural damping (damped frequencies)")
    c.add_argument("set", nargs="*", help="parameter overrides name=value, e.g. fidelity=fe")
    args = ap.parse_args(argv)
    try:
        {"simulate": cmd_simulate, "campbell": cmd_campbell}[args.cmd](args)
    except ParameterError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
