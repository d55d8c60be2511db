#!/usr/bin/env python3
"""Kane-Ryan-Banerjee spin-up: why a rotating blade needs centrifugal stiffening.

    python scenarios/kane_spinup.py [--out out]

Hingeless blade (L = 10 m, in-plane bending) spun up to 6 rad/s over 15 s.
Runs the modal blade with stiffening (RK4), the FE blade with stiffening
(generalized-alpha) and the paper's linear model without stiffening, writes
``out/kane_spinup.csv`` and ``out/kane_spinup.png``.
"""
from __future__ import annotations

import argparse
import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
from rotor_fmu.integrators import StepFailure  # noqa: E402
from rotor_fmu.scenarios import kane_parameters, kane_speed, run_kane  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=os.path.join(ROOT, "out"))
    args = ap.parse_args(argv)
    t, modal, _ = run_kane(kane_parameters("modal", integrator="rk4"), 0.04)
    t_fe, fe, _ = run_kane(kane_parameters("fe", integrator="generalized-alpha"), 0.01, every=4)
    try:
        t_lin, lin, _ = run_kane(kane_parameters("modal", integrator="rk4", stiffening=False), 0.04,
                                 t_end=10.0)
    except StepFailure:
        t_lin, lin = np.array([0.0]), np.array([0.0])
    fe_on_t = np.interp(t, t_fe, fe)
    lin_on_t = np.interp(t, t_lin, lin, right=np.nan)
    os.makedirs(args.out, exist_ok=True)
    csv = os.path.join(args.out, "kane_spinup.csv")
    np.savetxt(csv, np.column_stack([t, kane_speed(t)[1], modal, fe_on_t, lin_on_t]), delimiter=",",
               header="time_s,omega_rad_s,tip_lag_modal_m,tip_lag_fe_m,tip_lag_linear_m", comments="")
    i = np.argmin(modal)
    print(f"peak tip lag: modal {modal[i]:.4f} m at {t[i]:.2f} s, FE {fe.min():.4f} m "
          f"(Kane et al.: -0.574 m at ~6.8 s); max |modal - FE| = {np.max(np.abs(modal - fe_on_t)):.2e} m")
    print(f"wrote {csv}")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.plot(t, modal, label="modal, 3 modes, stiffening (RK4, h = 0.04 s)")
    ax.plot(t_fe, fe, "--", label="FE, 10 elements, nonlinear strain (generalized-alpha)")
    ax.plot(t_lin, lin, ":", label="paper's linear K (no stiffening)")
    ax.set_ylim(-1.5, 0.3)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("tip in-plane deflection [m] (lead +)")
    ax.set_title("Kane-Ryan-Banerjee spin-up to 6 rad/s in 15 s")
    ax.grid(True)
    ax.legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    png = os.path.join(args.out, "kane_spinup.png")
    fig.savefig(png, dpi=110)
    print(f"wrote {png}")


if __name__ == "__main__":
    main()
