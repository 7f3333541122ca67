"""The closed loop: divergence is caught, named, and what was computed is kept and saved."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pin_dem.sim.loop.run import simulate
from pin_dem.sim.reporting.outputs import write_run
from pin_dem.sim.setup.scenario import SCENARIO_DIR, load_scenario


def _short(name: str = "paper_nominal", **sections):
    sc = load_scenario(name).replace(sim={"duration": 0.3})
    return sc.replace(**sections) if sections else sc


def test_short_run_tracks_and_holds_the_constraint():
    res = simulate(_short())
    assert res.status == "ok", res.error
    L = res.log.trimmed()
    assert L["t"].shape[0] == 301
    assert np.all(np.isfinite(L["q"]))
    assert np.abs(L["phi"]).max() < 1e-9
    # the paper's gains track the quintic within a millimetre over the first 0.3 s
    assert np.abs(L["x1"] - L["x1d"]).max() < 1e-3


def test_divergence_is_caught_and_partial_run_saved(tmp_path):
    # an absurd adaptation rate with no bound on the weights blows the loop up
    sc = _short(controller={"Z_inv": 1e7, "M_theta": 1e9}, sim={"duration": 1.0})
    res = simulate(sc)
    assert res.status == "diverged"
    assert "diverged" in res.reason
    n = res.log.count
    assert 0 < n < 1001
    m = write_run(res, tmp_path / "run", criterion=False)
    assert m["status"] == "diverged" and m["reason"]
    rows = (tmp_path / "run" / "trajectory.csv").read_text().strip().splitlines()
    assert len(rows) == n + 1  # header + every sample taken before the failure
    assert json.loads((tmp_path / "run" / "metrics.json").read_text())["samples"] == n


def test_runs_are_deterministic():
    a = simulate(_short("paper_disturbed")).log.trimmed()
    b = simulate(_short("paper_disturbed")).log.trimmed()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])


def test_uncertainty_reaches_the_plant_only():
    from pin_dem.sim.setup.build import build

    setup = build(_short("paper_disturbed"))
    nominal, plant = setup.nominal_chain, setup.plant_chain
    for b_n, b_p in zip(nominal.bodies, plant.bodies, strict=True):
        assert b_p.mass == pytest.approx(0.7 * b_n.mass, rel=1e-15)
        np.testing.assert_allclose(b_p.com, 0.8 * b_n.com, rtol=1e-15)
        np.testing.assert_allclose(b_p.inertia, 1.2 * b_n.inertia, rtol=1e-15)
    for j_n, j_p in zip(nominal.joints, plant.joints, strict=True):
        np.testing.assert_allclose(j_p.translation, 1.1 * j_n.translation, rtol=1e-15)
    np.testing.assert_allclose(plant.ee_translation, 1.1 * nominal.ee_translation, rtol=1e-15)
    assert setup.nominal.chain is nominal  # the controller keeps the nominal model
    assert setup.controller.model is setup.nominal
    # the SM plant is the SM of the perturbed DEM, its base 30 % lighter too
    from pin_dem import dem_to_sm

    sm_setup = build(_short("paper_disturbed_sm"))
    expect = dem_to_sm(sm_setup.plant_chain, 0.7 * 5.0)
    for b_e, b_p in zip(expect.bodies, sm_setup.sm_chain.bodies, strict=True):
        assert b_p.mass == b_e.mass
        np.testing.assert_array_equal(b_p.com, b_e.com)
    assert sm_setup.sm_chain.bodies[0].mass == pytest.approx(3.5)


def test_disturbance_switches_on_at_one_second():
    sc = load_scenario("paper_disturbed").replace(sim={"duration": 1.2})
    L = simulate(sc).log.trimmed()
    t = L["t"][:, 0]
    assert np.all(L["taud"][t < 1.0 - 1e-9] == 0.0)
    on = t >= 1.0
    expect = 0.02 * np.exp(-2 * t[on]) * np.sin(2 * np.pi * t[on])  # as written: absolute t
    np.testing.assert_allclose(L["taud"][on, 0], expect, atol=1e-15)


def test_sm_plant_run():
    res = simulate(_short("paper_nominal_sm"))
    assert res.status == "ok", res.error
    L = res.log.trimmed()
    assert L["q"].shape[1] == 6  # planar root (x, y, cos, sin) + two joints
    assert np.abs(L["phi"]).max() < 1e-9


@pytest.mark.parametrize("name", sorted(p.stem for p in SCENARIO_DIR.glob("*.toml")))
def test_every_shipped_scenario_runs_and_writes(name, tmp_path):
    sc = load_scenario(name).replace(sim={"duration": 0.15})
    res = simulate(sc)
    # a unilateral (pressing) scenario may end with the contact lost; the files still come
    expected = ("ok", "contact_lost") if sc.contact.unilateral else ("ok",)
    if sc.plant_kind == "mujoco" and max(sc.reference.lambda_d) == 0.0:
        # lambda_d = 0 on a one-sided surface: touching at zero force, never pushed
        expected = ("degraded",)
        assert "no sample in contact" in str(res.reason), res.reason
    assert res.status in expected, res.reason
    m = write_run(res, tmp_path / name)
    assert m["status"] == res.status
    for fig in ("trajectory.png", "trajectory.svg", "force.png", "force.svg"):
        assert (tmp_path / name / fig).stat().st_size > 1000


def test_criterion_says_which_runs_the_theorem_covers():
    from pin_dem.sim.evaluation.criterion import hinf_criterion

    for ctl, covered in (({}, True), ({"variant": "coupled"}, False),
                         ({"kind": "pd_force"}, False)):
        res = simulate(_short(controller=ctl))
        out = hinf_criterion(res)
        assert out["hinf_criterion_covered_by_theorem"] is covered
        assert out["hinf_criterion_lhs"] > 0 and out["hinf_criterion_rhs"] > 0
        if covered:
            assert out["hinf_criterion_holds"]


def test_metrics_on_a_synthetic_log():
    from pin_dem.sim.evaluation.metrics import compute_metrics

    res = simulate(_short())
    log = res.log
    n = log.count
    D = log.data
    e = np.where(np.arange(n) % 2 == 0, 3e-3, -4e-3)  # alternating error, rms 3.54 mm
    # put the end-effector on the paper's line (phi = -x - y + c), x1 = x_ef off by e
    x1d = D["x1d"][:n, 0]
    c = D["p"][0, 1] + D["p"][0, 2]
    D["p"][:n, 1] = x1d + e
    D["p"][:n, 2] = c - (x1d + e)
    D["x1"][:n, 0] = x1d + e
    D["lamd"][:n, 0] = 0.01
    D["lam"][:n, 0] = 0.01 + 0.5 * e  # pushes (> 0) ...
    D["lam"][:10, 0] = -1e-3  # pulls over the first 10 samples (10 ms)
    D["phi"][:n, 0] = 0.0
    D["phi"][7, 0] = -2e-6
    res.measures = None  # the verdict's measures were of the log as the run left it
    m = compute_metrics(res)
    # along the line the distance is sqrt(2) |x1 - x1^d|
    rms_e = np.sqrt((9e-6 + 16e-6) / 2)
    assert m["rms_tracking_error_m"] == pytest.approx(np.sqrt(2) * rms_e, rel=2e-3)
    assert m["rms_x1_error_m"] == pytest.approx(rms_e, rel=2e-3)
    assert m["max_tracking_error_m"] == pytest.approx(np.sqrt(2) * 4e-3)
    assert m["final_tracking_error_m"] == pytest.approx(np.sqrt(2) * abs(e[-1]))
    assert m["max_distance_across_m"] == pytest.approx(2e-6 / np.sqrt(2))
    # force error in multiplier units; contact force lambda |J_c| [N]
    assert m["max_force_error"] == pytest.approx(0.011)  # at the pulling samples
    assert m["rms_force_error"] == pytest.approx(np.sqrt(
        (10 * 0.011**2 + np.sum((0.5 * e[10:]) ** 2)) / n))
    assert m["min_lambda"] == pytest.approx(-1e-3)
    assert m["min_contact_force_n"] == pytest.approx(-np.sqrt(2) * 1e-3)
    assert m["pull_fraction"] == pytest.approx(10 / n, abs=1 / n)
    assert m["longest_pull_s"] == pytest.approx(0.010, abs=1.1e-3)
