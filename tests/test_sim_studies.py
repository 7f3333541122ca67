"""The studies on tiny grids: they run, write their files, and measure what they claim."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pin_dem.sim.cli import main
from pin_dem.sim.run import simulate
from pin_dem.sim.scenario import load_scenario


def test_pressing_study_outcomes_follow_the_multiplier(tmp_path):
    from pin_dem.sim.studies.pressing import run_study

    s = run_study(tmp_path, lambda_d=(0.05,), ramps=(0.5,), variants=("paper",),
                  duration=0.3, show_progress=False)
    (row,) = s["rows"]
    assert (tmp_path / "summary.json").is_file() and (tmp_path / "pressing.png").is_file()
    # strict: any pulling sample loses the contact; within 1e-3 this one keeps it
    assert row["min_lambda"] < 0 and row["unilateral_strict"] == "contact_lost"
    assert row["min_lambda"] > -1e-3 and row["unilateral_tol"] == row["status"] == "ok"


def test_measured_l2_gain_is_a_gain(tmp_path):
    """The incremental L2 gain does not depend on the amplitude (the loop is linear for small
    disturbances) and is positive; measured 0.60 at 5 Hz over 0.6 s."""
    from pin_dem.sim.studies.attenuation import run_study

    s = run_study(tmp_path, frequencies=(5.0,), amplitudes=(1.0, 2.0), variants=("paper",),
                  duration=0.6, show_progress=False)
    g1, g2 = (r["gain"] for r in s["rows"])
    assert 0.05 < g1 < 10
    assert g2 == pytest.approx(g1, rel=0.02)
    # w = L^T J_bar_aa(q) tau_d: twice tau_d, twice w (to the small change of q)
    assert s["rows"][1]["w_l2"] == pytest.approx(2 * s["rows"][0]["w_l2"], rel=3e-3)
    assert (tmp_path / "attenuation.svg").is_file()


def test_literal_force_gain_predicts_the_first_pull():
    """At the shipped start the literal law's force-loop gain g_f is negative: a step in
    lambda_d makes the (bilateral) surface pull on the very next sample."""
    from pin_dem.sim.studies.workspace import gains_at

    sc = load_scenario("paper_nominal").replace(
        sim={"duration": 0.01}, reference={"lambda_d": (0.05,)})
    res = simulate(sc)
    gp, gf, _ = gains_at(res.setup.nominal, np.asarray(sc.initial.q),
                         np.asarray(sc.constraint.normal))
    assert gp > 0 and gf < 0
    lam1 = res.log.trimmed()["lam"][1, 0]
    assert np.sign(lam1) == np.sign(gf)
    coupled = simulate(sc.replace(controller={"variant": "coupled"}))
    assert coupled.log.trimmed()["lam"][1, 0] > 0  # the coupled law's g_f is 1


def test_study_command_writes_its_files(tmp_path, capsys):
    out = tmp_path / "ws"
    assert main(["study", "workspace", "--quick", "--duration", "0.2", "--out", str(out),
                 "--quiet"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert 0 < s["fraction_of_valid_starts_stable"] < 1
    assert (out / "workspace.png").is_file() and (out / "workspace.svg").is_file()
    assert "static conditions hold" in capsys.readouterr().out


def test_constraint_study_tilt_shows_in_the_error_along_the_line(tmp_path):
    from pin_dem.sim.studies.constraint import run_study

    s = run_study(tmp_path, tilts=(0.0, 0.1), offsets=(0.0,), duration=1.0,
                  show_progress=False)
    flat, tilted = s["rows"]
    # the controller tracks x1 on the nominal line; on a line turned by 0.1 rad the nominal
    # reference projects away from the end-effector: a clearly larger error along the line
    assert tilted["rms_tracking_error_m"] > 3 * flat["rms_tracking_error_m"]
    assert (tmp_path / "constraint.png").is_file()


def test_variants_study_writes_table_and_figure(tmp_path):
    from pin_dem.sim.studies.variants import run_study

    s = run_study(tmp_path, duration=0.05, show_progress=False)
    assert len(s["rows"]) == 24
    assert s["configs"]["B"]["literal_position_gain_q0"] < 0 < \
        s["configs"]["A"]["literal_position_gain_q0"]
    text = (tmp_path / "variants.md").read_text()
    assert text.count("\n") == 26 and "| B | nominal | paper |" in text
    assert (tmp_path / "variants.png").is_file()
