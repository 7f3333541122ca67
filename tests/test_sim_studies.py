"""The studies on tiny grids: they run, write their files, and measure what they claim."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pin_dem.sim.cli.main import main
from pin_dem.sim.loop.run import simulate
from pin_dem.sim.setup.scenario import load_scenario


def test_pressing_study_outcomes_follow_the_multiplier(tmp_path):
    from pin_dem.sim.studies.pressing import run_study

    s = run_study(tmp_path, lambda_d=(0.05,), ramps=(0.5,), variants=("paper",),
                  duration=0.3, show_progress=False)
    (row,) = s["rows"]
    assert s["plant"] == "sm"  # the contact verdict on the free-floating plant
    assert (tmp_path / "summary.json").is_file() and (tmp_path / "pressing.png").is_file()
    # strict: any pulling sample loses the contact; within 1e-3 this one keeps it
    assert row["min_lambda"] < 0 and row["unilateral_strict"] == "contact_lost"
    assert row["min_lambda"] > -1e-3 and row["unilateral_tol"] == row["status"] == "ok"


def test_measured_l2_gain_is_a_gain(tmp_path):
    """The incremental L2 gain does not depend on the amplitude (the loop is linear for small
    disturbances) and is positive; the supremum over the weighting family is not below the
    design weighting's gain; the hypotheses are monitored on every run."""
    from pin_dem.sim.studies.attenuation import run_study

    s = run_study(tmp_path, frequencies=(5.0,), amplitudes=(1.0, 2.0), variants=("paper",),
                  duration=0.6, show_progress=False, iterations=0)
    g1, g2 = (r["gain"] for r in s["rows"])
    assert 0.05 < g1 < 10
    assert g2 == pytest.approx(g1, rel=0.02)
    # w = L^T G(q) tau_d: twice tau_d, twice w (to the small change of q)
    assert s["rows"][1]["w_l2"] == pytest.approx(2 * s["rows"][0]["w_l2"], rel=3e-3)
    for r in s["rows"]:
        assert r["gain_over_weightings"] >= r["gain"]
        h = r["hypotheses"]
        assert h["det_j_margin"] and h["theta_inside"]
        assert h["hold"] == (h["min_lambda"] >= 0)  # lambda_d = 0: the guide pulls
    assert (tmp_path / "attenuation.svg").is_file()


def test_entering_disturbance_against_pinocchio():
    """The compiled w = L^T G tau_d (passive rows eliminated) and the literal map equal the
    ones built from Pinocchio's task-space mass (DEMModel.task_mass) at 1e-10."""
    from pin_dem.sim.studies.attenuation import entering_disturbance

    sc = load_scenario("paper_nominal").replace(
        sim={"duration": 0.05}, disturbance={"kind": "paper", "t_on": 0.0, "decay": 0.0,
                                              "frequency": 5.0, "time_origin": "onset"})
    res = simulate(sc)
    ent = entering_disturbance(res)
    L, dem, con = res.log.trimmed(), res.setup.nominal, res.setup.constraint
    for k in (3, 20, 45):
        td = dem.task_mass(L["q_dem"][k])
        G = td.J_bar_aa - td.M_efau @ np.linalg.solve(td.M_efuu, td.J_bar_ua)
        p_a = L["p"][k, dem.n_u:]
        Lk = con.L(p_a[list(con.x1_index)], p_a)
        np.testing.assert_allclose(ent["w"][k], Lk.T @ G @ L["taud"][k], atol=1e-10)
        np.testing.assert_allclose(ent["w_literal"][k], Lk.T @ td.J_bar_aa @ L["taud"][k],
                                   atol=1e-10)


def test_weighting_family_in_closed_form():
    """z^2(beta) of the module doc equals the criterion's weights (weights_from_gains) at
    every beta, and its closed-form supremum is the maximum over a fine grid."""
    from pin_dem.control import design_gains, weights_from_gains
    from pin_dem.sim.studies.worst_case import z2_at, z2_over_family

    gamma, p, k0 = 2.0, 1.5, 55.0
    rng = np.random.default_rng(3)
    ds = rng.standard_normal((50, 2))
    s1, s2 = ds[:, :1], ds[:, 1:]
    a = k0**2 * float(np.sum((s2 - p * s1) ** 2) + p**2 * np.sum(s1**2))
    b = k0**2 * float(np.sum(s2**2))
    for beta in (0.1, 1.0, 2.0, 3.9):
        Q, R = weights_from_gains(gamma, p, k0, beta=beta)
        g = design_gains(gamma, Q, R)
        z2 = float(np.einsum("ti,ij,tj->", ds, g.Q_paper(), ds)
                   + k0**2 * np.einsum("ti,ij,tj->", s2, g.R, s2))
        assert z2_at(a, b, gamma, beta) == pytest.approx(z2, rel=1e-12)
    grid = np.linspace(1e-6, gamma**2, 20001)
    for aa, bb in ((a, b), (3.0, 1.0), (1.0, 3.0)):
        sup, beta = z2_over_family(aa, bb, gamma)
        assert sup == pytest.approx(max(z2_at(aa, bb, gamma, x) for x in grid), rel=1e-6)
        assert 0 < beta <= gamma**2


def test_worst_case_search_against_the_linearisation():
    """On a short run: the disturbance input of the compiled period with d = 0 is the
    undisturbed run; the adjoint gradient matches central differences; at small amplitude the
    nonlinear gain of the linearised worst input equals the linearised norm, which no random
    input exceeds."""
    from pin_dem.sim.studies.worst_case import (
        WorstCaseProblem,
        _z_weight,
        frozen_hinf,
        linearisation,
        linearised_gains,
        search,
    )

    sc = load_scenario("paper_nominal").replace(sim={"duration": 0.2})
    prob = WorstCaseProblem.build(sc, segment=10)
    ref = simulate(sc, backend="compiled").log.trimmed()
    sl = prob.layout.slices()
    np.testing.assert_allclose(prob.Y0[sl["s_tilde"]].T, ref["s_tilde"][:prob.N], atol=1e-12)
    value, grad = prob.functions()
    rng = np.random.default_rng(0)
    c = 0.05 * rng.standard_normal((1, prob.K))
    beta = 2.0
    g = np.asarray(grad(c, beta))
    v = rng.standard_normal(c.shape)

    def obj(cc: np.ndarray) -> float:
        a, b, W, _ = (float(np.asarray(x).ravel()[0]) if i < 3 else x
                      for i, x in enumerate(value(cc)))
        return (beta * (1 - beta / 4.0) * a + beta * b) / W

    h = 1e-6
    fd = (obj(c + h * v) - obj(c - h * v)) / (2 * h)
    assert float(np.sum(g * v)) == pytest.approx(fd, rel=1e-4)
    lin = linearisation(prob)
    (gl, u), = linearised_gains(prob, lin, prob.entering, (beta,))
    small = search(prob, 1e-4 * u / np.linalg.norm(u), beta, 0, (value, grad))["gain"]
    assert small == pytest.approx(gl, rel=0.02)
    for _ in range(3):
        rnd = search(prob, 1e-4 * rng.standard_normal((1, prob.K)), beta, 0,
                     (value, grad))["gain"]
        assert rnd <= gl * 1.001
    # the loop frozen at the start: its H-infinity norm against a frequency grid
    (hf,) = frozen_hinf(prob, lin, 0, (beta,))
    A, B, C = lin
    Wh = np.linalg.cholesky(_z_weight(prob, beta)).T
    Bw, Cz = B[0] @ prob.entering[0], Wh @ C[0]
    grid = max(np.linalg.svd(Cz @ np.linalg.solve(np.exp(1j * t) * np.eye(A.shape[1]) - A[0],
                                                   Bw), compute_uv=False)[0]
               for t in np.logspace(-5, np.log10(np.pi), 3000))
    assert hf == pytest.approx(grid, rel=1e-3)


def test_attenuation_summary_bounds(tmp_path):
    """worst_case_gain is never below the sweep's largest gain and max_gain_over_weightings
    never below worst_case_gain."""
    from pin_dem.sim.studies.attenuation import run_study

    s = run_study(tmp_path, frequencies=(5.0,), amplitudes=(1.0,), variants=("coupled",),
                  duration=0.3, search_duration=0.3, iterations=1, segment=10,
                  show_progress=False)
    sweep = s["sweep"]["coupled"]["finished"]["gain"]
    assert s["worst_case_gain"]["coupled"] >= sweep
    assert s["max_gain_over_weightings"]["coupled"] >= s["worst_case_gain"]["coupled"]
    wc = s["worst_case"]["coupled"]
    assert wc["history"] == sorted(wc["history"])  # ascent
    assert (tmp_path / "worst_input_coupled.npz").is_file()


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
    # reference projects away from the end-effector: a clearly larger error along the
    # controller's line, while along the plant's own line (the point with the commanded x1)
    # the error stays that of the flat case
    assert tilted["rms_tracking_error_nominal_m"] > 3 * flat["rms_tracking_error_nominal_m"]
    assert tilted["rms_tracking_error_m"] < 2 * flat["rms_tracking_error_m"]
    assert flat["rms_tracking_error_nominal_m"] == flat["rms_tracking_error_m"]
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
