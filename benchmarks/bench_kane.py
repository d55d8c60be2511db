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

The direct rows run ``rotor_fmu.scenarios.run_kane_simulator``: the Simulator on the
compiled kernel (the default backend), the schedule as the speed drive's input with
its slope over each step of h (the kernel's steps take a constant hub acceleration: the
schedule's mean over the step).  ``--numpy`` adds the rows of ``run_kane``, the numpy
model with Kane's analytic acceleration inside every step (the reference's path).

The last rows run the scene as an FMU user would: the 1-blade FMU (built here) at its
default settings, the speed schedule as an fmpy input table every 10 ms, through
``fmpy.simulate_fmu``:

* the table held over each step (fmpy's default): the speed drive reaches the commanded
  speed at the step's end, so a ramp lags one step;
* the same schedule written one step ahead (the table's value at t is Omega(t + 10 ms),
  what the drive should reach at the step's end), held;
* ``set_input_derivatives=True``: fmpy sends the table's slope as FMI input derivatives.
  fmpy 0.3.32 sizes its derivative buffer for exactly 9 inputs (``Input.__init__``:
  ``derivatives=(value_type * 9)()``), so the table carries 9 of the FMU's 10 real inputs
  (``cyclic_sin`` keeps its start value 0); it also takes the slope of the segment that
  ends at the communication point (a backward difference);
* ``rotor_fmu.cosim.run`` (the master of ``rotor-fmu run``, fmpy's low-level API), which
  sends the slope of the segment ahead as the input derivative;
* the held table with an FMU whose Simulator only advances time: fmpy's own loop, the
  FMU's C entry points and the adapter, without the model.

The CPU time is the whole call (extracting the FMU, instantiation, the modal basis from
the FMU's bundled cache, the master's loop).  ``--max-step`` runs the FMU rows with that
max_step instead of the FMU's default.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from rotor_fmu.scenarios import kane_parameters, run_kane, run_kane_simulator  # noqa: E402

REF = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", "kane_reference.npz")


def make_reference():
    t0 = time.process_time()
    # reproduces the stored file (made 2026-12-13) to 1.2e-6 m since the Jacobian is formed again
    # as the rotor speeds up (GeneralizedAlpha._jacobian_stale; 1.8 cm off without it)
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
    ap.add_argument("--no-fmu", action="store_true", help="skip the rows through the FMU")
    ap.add_argument("--numpy", action="store_true", help="also the numpy rows (run_kane, analytic acceleration)")
    ap.add_argument("--max-step", type=float, default=None, help="max_step of the FMU rows (default: the FMU's)")
    args = ap.parse_args(argv)
    if args.make_reference or not os.path.exists(REF):
        make_reference()
    ref = np.load(REF)
    # defaults: modal (3 modes at rest and at 6 rad/s, static and coupling corrections),
    # generalized-alpha with error control; max_step = h of the row
    light = dict(static_correction=False, coupling_correction=False)
    configs = [("modal", {}, "generalized-alpha", 0.01), ("modal", {}, "generalized-alpha", 0.04),
               ("modal", dict(rtol=1e-3, atol=1e-5), "generalized-alpha", 0.04),
               ("modal", light, "generalized-alpha", 0.04),
               ("modal", dict(n_modes=2, **light), "rk4", 0.005), ("modal", dict(n_modes=3, **light), "rk4", 0.004),
               ("modal", dict(stiffening=False, **light), "rk4", 0.004),
               ("fe", dict(n_elements=10), "generalized-alpha", 0.01)]
    print(f"{'fidelity':8s} {'options':32s} {'integrator':18s} {'path':30s} {'h [s]':>6s} {'CPU [s]':>8s} "
          f"{'max err [m]':>11s} {'peak [m]':>9s}")
    paths = [("Simulator, compiled", run_kane_simulator, "compiled")]
    if args.numpy:
        paths.append(("run_kane, numpy, analytic", run_kane, "numpy"))
    for fid, opts, integ, h in configs:
        for label, run, backend in paths:
            cpus = []
            for _ in range(args.repeats if fid != "fe" else 1):
                t0 = time.process_time()
                try:
                    t, tip, _ = run(kane_parameters(fid, integrator=integ, backend=backend, **opts), h)
                except Exception as exc:  # report, do not stop
                    print(f"{fid:8s} {str(opts):32s} {integ:18s} {label:30s} {h:6.3f}  failed: {exc}")
                    break
                cpus.append(time.process_time() - t0)
            if not cpus:
                continue
            err = np.max(np.abs(tip - np.interp(t, ref["t"], ref["tip"])))
            print(f"{fid:8s} {str(opts):32s} {integ:18s} {label:30s} {h:6.3f} {np.median(cpus):8.3f} "
                  f"{err:11.2e} {tip.min():9.5f}   (spread {min(cpus):.3f}-{max(cpus):.3f} s)")
    if not args.no_fmu:
        through_fmu(ref, args.repeats, args.max_step)


def through_fmu(ref, repeats, max_step=None):
    """The spin-up through the FMU at its defaults: Kane's schedule as an fmpy input table."""
    import shutil
    import tempfile

    from fmpy import simulate_fmu

    import build_fmu
    from rotor_fmu import cosim
    from rotor_fmu.scenarios import KANE, kane_speed
    from rotor_fmu.signals import Constant, Table
    with tempfile.TemporaryDirectory() as tmp:
        fmu = str(build_fmu.build(blades=1, out=os.path.join(tmp, "RotorBlade1.fmu"), check=False, quiet=True))
        p = kane_parameters("modal")
        # the native FMU has Kane's parameters baked in; max_step it takes at run time
        native = None
        if shutil.which(os.environ.get("CC") or "cc"):
            native = str(build_fmu.build_native(out=os.path.join(tmp, "RotorBladeNative1.fmu"), check=False,
                                                quiet=True, params=p))
        native_start = {} if max_step is None else {"max_step": max_step}
        defaults = {d["name"]: d["default"] for d in type(p).describe()}
        start = {k: v for k, v in p.as_dict().items() if k != "n_blades" and v != defaults[k]}
        if max_step is not None:
            start["max_step"] = max_step
        times = np.arange(0.0, KANE["t_end"] + 0.005, 0.01)
        names = ("shaft_speed", "shaft_torque", "aero_lift", "aero_drag", "aero_lift_cos", "aero_lift_sin")

        def make_table(names, ahead=0.0):
            tab = np.zeros(times.size, dtype=[("time", float)] + [(n, float) for n in names])
            tab["time"], tab["shaft_speed"] = times, kane_speed(times + ahead)[1]
            return tab
        table = make_table(names)
        table_ahead = make_table(names, ahead=0.01)
        # fmpy 0.3.32 can send input derivatives for exactly 9 real inputs (see the docstring)
        table9 = make_table(names + ("climb_speed", "collective", "cyclic_cos"))

        def fmpy_table(tab=table, **options):        # fmpy holds each sample over the step
            return simulate_fmu(fmu, stop_time=KANE["t_end"], step_size=0.01, output_interval=0.01,
                                input=tab, start_values=start, output=["tip_defl_z"], **options)

        def fmpy_ahead():
            return fmpy_table(table_ahead)

        def native_ahead():
            return simulate_fmu(native, stop_time=KANE["t_end"], step_size=0.01, output_interval=0.01,
                                input=table_ahead, start_values=native_start, output=["tip_defl_z"])

        def fmpy_derivatives():
            return fmpy_table(table9, set_input_derivatives=True)

        def with_derivatives():  # rotor-fmu's fmpy master: samples plus their slopes
            sig = {"shaft_speed": Table(times, table["shaft_speed"]), "aero_lift": Constant(0.0)}
            r = cosim.run(fmu, start, sig, KANE["t_end"], 0.01, record=["tip_defl_z"])
            return {"time": r.time, "tip_defl_z": r["tip_defl_z"]}

        def trivial_table():     # fmpy's own loop: the same call with a Simulator that only advances time
            import importlib

            from rotor_fmu.simulation import Simulator

            class TrivialSimulator(Simulator):
                def do_step(self, h):
                    self.t += h
            slave = importlib.import_module(next(n for n in sys.modules if n.startswith("_rotorblade_fmu_")
                                                 and n.endswith(".fmu.rotorblade_slave")))
            real = slave.Simulator
            slave.Simulator = TrivialSimulator
            try:
                return fmpy_table()
            finally:
                slave.Simulator = real

        import contextlib
        import io
        quiet = io.StringIO()    # fmpy prints a warning per input the table leaves out
        jobs = (("fmpy simulate_fmu, table held", fmpy_table),
                ("fmpy simulate_fmu, table one step ahead", fmpy_ahead),
                ("fmpy simulate_fmu, set_input_derivatives", fmpy_derivatives),
                ("rotor-fmu run (input derivatives)", with_derivatives),
                ("fmpy simulate_fmu, table held, trivial FMU step", trivial_table))
        if native is not None:
            jobs = jobs[:2] + (("fmpy simulate_fmu, native FMU, table one step ahead", native_ahead),) + jobs[2:]
        cpus = {label: [] for label, _ in jobs}
        results = {}
        print(f"through the 1-blade FMU, max_step {'the default' if max_step is None else max_step}, "
              f"CPU of the whole call, median of {repeats} (runs interleaved)")
        with contextlib.redirect_stdout(quiet):
            for _ in range(repeats):
                for label, job in jobs:
                    t0 = time.process_time()
                    results[label] = job()
                    cpus[label].append(time.process_time() - t0)
        for label, _ in jobs:
            res, c = results[label], cpus[label]
            err = np.max(np.abs(res["tip_defl_z"] - np.interp(res["time"], ref["t"], ref["tip"])))
            print(f"  {label:48s} {np.median(c):8.3f} s CPU (spread {min(c):.3f}-{max(c):.3f})  "
                  f"max error {err:9.2e} m  peak {res['tip_defl_z'].min():9.5f} m")

if __name__ == "__main__":
    main()
