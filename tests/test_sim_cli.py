"""End to end through the CLI: a short paper case into a temporary directory."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from pin_dem.sim.cli.main import main

FILES = ("trajectory.csv", "plant.urdf", "model.urdf", "config.json", "metrics.json",
         "trajectory.png", "trajectory.svg", "force.png", "force.svg")
METRICS = ("rms_tracking_error_m", "max_tracking_error_m", "final_tracking_error_m",
           "rms_force_error", "max_force_error", "max_distance_across_m", "min_contact_force_n",
           "pull_fraction", "base_attitude_drift_rad", "peak_disturbance_nm",
           "max_torque_nm", "min_abs_det_j", "hinf_criterion_lhs", "hinf_criterion_rhs",
           "sim_time_s", "wall_time_s", "real_time_factor", "com_drift_m", "reach_margin_m")


def test_paper_command_writes_every_file(tmp_path, capsys):
    out = tmp_path / "paper"
    rc = main(["paper", "--case", "disturbed", "--duration", "0.4", "--out", str(out),
               "--quiet"])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "| disturbed | ok |" in printed
    run = out / "disturbed"
    for name in FILES:
        assert (run / name).is_file(), name
    m = json.loads((run / "metrics.json").read_text())
    assert m["status"] == "ok"
    for key in METRICS:
        assert math.isfinite(m[key]), key
    assert m["hinf_criterion_lhs"] <= m["hinf_criterion_rhs"]
    header = (run / "trajectory.csv").read_text().splitlines()[0].split(",")
    for col in ("t", "q0", "q2", "v0", "tau0", "tau1", "taud0", "lam0", "lamd0", "x1_0",
                "x1d_0", "phi0", "theta_norm"):
        assert col in header, col
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["scenario"]["uncertainty"]["mass"] == 0.7 and "pin" in cfg["versions"]
    assert (out / "metrics_table.md").is_file() and (out / "summary.json").is_file()


def test_same_command_same_trajectory(tmp_path):
    """The same command gives the same bytes, whether the directories are written over the
    default worker processes or one after the other (``--workers 1``)."""
    texts = []
    for i, workers in enumerate(([], ["--workers", "1"])):
        rc = main(["paper", "--case", "nominal", "--duration", "0.2", "--out",
                   str(tmp_path / str(i)), "--quiet", *workers])
        assert rc == 0
        texts.append((tmp_path / str(i) / "nominal" / "trajectory.csv").read_bytes())
    assert texts[0] == texts[1]


def test_run_command_and_bad_scenario(tmp_path, capsys):
    sc = tmp_path / "s.toml"
    sc.write_text('name = "s"\n[initial]\nq = [0.785, 1.6, 1.2]\n[sim]\nduration = 0.1\n')
    assert main(["run", str(sc), "--out", str(tmp_path / "r"), "--quiet"]) == 0
    assert (tmp_path / "r" / "metrics.json").is_file()
    sc.write_text('name = "s"\n[initial]\nq = [0.785, 1.6, 1.2]\n[sim]\nduraton = 0.1\n')
    assert main(["run", str(sc), "--quiet"]) == 2
    assert "sim.duraton" in capsys.readouterr().err


@pytest.mark.slow
def test_console_script_help():
    out = subprocess.run([sys.executable, "-m", "pin_dem.sim.cli", "paper", "--help"],
                         capture_output=True, text=True, check=True)
    assert "--case" in out.stdout


def test_open_loop_plant_difference_is_small_and_grows():
    from pin_dem.sim.loop.run import simulate
    from pin_dem.sim.reporting.paper import open_loop_plant_difference
    from pin_dem.sim.setup.scenario import load_scenario

    short = open_loop_plant_difference(simulate(load_scenario("paper_force").replace(
        sim={"duration": 0.2}, contact={"unilateral": False})))
    longer = open_loop_plant_difference(simulate(load_scenario("paper_force").replace(
        sim={"duration": 0.6}, contact={"unilateral": False})))
    # the pinned DEM misses the CoM translation the contact force causes: it grows with time
    assert 0.0 < short < longer < 1e-3
