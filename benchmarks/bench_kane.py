#!/usr/bin/env python3
"""Kane-Ryan-Banerjee spin-up benchmark: CPU time and max tip error over the 20 s history.

    python benchmarks/bench_kane.py [--repeats 5] [--make-reference]

Reference: the geometrically nonlinear FE model (16 elements, foreshortening =
nonlinear axial strain) with generalized-alpha at h = 2.5e-3 s, stored in
``benchmarks/data/kane_reference.npz`` (``--make-reference`` recomputes it, about
a minute; a 12-element, 5e-3 s run differs from it by < 1e-5 m).  Each
configuration is timed by ``time.process_time`` (CPU), median of ``--repeats``
runs side by side in this process; model set-up (the modal basis) is included.
Targets (issue 2): max tip error <= 2e-4 m in <= 0.35 s CPU.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from rotor_fmu.scenarios import kane_parameters, run_kane  # noqa: E402

REF = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", "kane_reference.npz")


def make_reference():
    t0 = time.process_time()
    t, tip, _ = run_kane(kane_parameters("fe", n_elements=16, integrator="generalized-alpha", rho_inf=0.9),
                         2.5e-3)
    os.makedirs(os.path.dirname(REF), exist_ok=True)
    np.savez_compressed(REF, t=t, tip=tip, note="fe 16 elements, generalized-alpha rho_inf 0.9, h 2.5e-3")
    print(f"reference written to {REF} ({time.process_time() - t0:.1f} s CPU); peak {tip.min():.5f} m "
          f"at t = {t[np.argmin(tip)]:.2f} s")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--make-reference", action="store_true")
    args = ap.parse_args(argv)
    if args.make_reference or not os.path.exists(REF):
        make_reference()
    ref = np.load(REF)
    configs = [("modal", dict(n_modes=3), "rk4", 0.04), ("modal", dict(n_modes=3), "rk4", 0.02),
               ("modal", dict(n_modes=2), "rk4", 0.05), ("modal", dict(n_modes=4), "rk4", 0.02),
               ("modal", dict(n_modes=3), "generalized-alpha", 0.02),
               ("modal", dict(n_modes=3, stiffening=False), "rk4", 0.04),
               ("fe", dict(n_elements=10), "generalized-alpha", 0.01)]
    print(f"{'fidelity':8s} {'options':32s} {'integrator':18s} {'h [s]':>6s} {'CPU [s]':>8s} "
          f"{'max err [m]':>11s} {'peak [m]':>9s}")
    for fid, opts, integ, h in configs:
        cpus = []
        for _ in range(args.repeats if fid != "fe" else 1):
            t0 = time.process_time()
            try:
                t, tip, _ = run_kane(kane_parameters(fid, integrator=integ, **opts), h)
            except Exception as exc:  # report, do not stop
                print(f"{fid:8s} {str(opts):32s} {integ:18s} {h:6.3f}  failed: {exc}")
                break
            cpus.append(time.process_time() - t0)
        if not cpus:
            continue
        err = np.max(np.abs(tip - np.interp(t, ref["t"], ref["tip"])))
        print(f"{fid:8s} {str(opts):32s} {integ:18s} {h:6.3f} {np.median(cpus):8.3f} {err:11.2e} "
              f"{tip.min():9.5f}")


if __name__ == "__main__":
    main()
