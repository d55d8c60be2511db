"""Command line: Campbell diagram and the Python-model simulation write CSV + PNG."""
import csv

import numpy as np
import pytest

from rotor_fmu.__main__ import main
from rotor_fmu.campbell import campbell
from rotor_fmu.parameters import RotorParameters


def test_campbell_cli_writes_csv_and_png(tmp_path):
    assert main(["campbell", "--omega-max", "40", "--points", "3", "--modes", "4", "--out", str(tmp_path),
                 "fidelity=rigid", "k_flap=0", "d_flap=0", "d_lag=0", "rotary_inertia_flap=0",
                 "rotary_inertia_lag=0", "torsional_inertia=0"]) == 0
    rows = list(csv.reader(open(tmp_path / "campbell.csv")))
    assert rows[0][:3] == ["omega_rad_s", "f1_rad_s", "f2_rad_s"]
    assert len(rows) == 4
    assert (tmp_path / "campbell.png").stat().st_size > 1000
    # rigid flap of an articulated blade without spring: nu_beta^2 = 1 + 3e/(2(1-e)) at any speed
    om, f_lag, f_flap = (float(x) for x in rows[-1][:3])
    eb = 0.5 / 5.5
    assert f_flap / om == pytest.approx(np.sqrt(1 + 1.5 * eb / (1 - eb)), rel=1e-6)


def test_campbell_flap_frequency_rises_with_speed():
    rows, labels = campbell(RotorParameters(fidelity="modal", n_modes=3), [0.0, 20.0, 40.0], n_modes=4)
    flap1 = [r[1 + lab.index("flap")] for r, lab in zip(rows, labels)]
    assert flap1[0] < flap1[1] < flap1[2]


def test_bad_override_is_a_clear_error(capsys):
    assert main(["campbell", "--points", "2", "radius=-3"]) == 2
    assert "'radius' = -3.0" in capsys.readouterr().err


def test_simulate_cli(tmp_path):
    assert main(["simulate", "--t-end", "0.05", "--dt", "0.01", "--out", str(tmp_path), "--no-plot",
                 "fidelity=rigid"]) == 0
    rows = list(csv.reader(open(tmp_path / "paper_scene.csv")))
    assert rows[0][0] == "time" and "phi[4]" in rows[0] and len(rows) == 7
