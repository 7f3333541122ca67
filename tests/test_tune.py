"""pin-dem tune: the [tune] table, the cost, the draws (campaign draws, held-out disjoint), a
seeded study is reproducible, a resumed study repeats no finished candidate, best.toml replays,
and bad inputs are one line."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from pin_dem.errors import ScenarioError
from pin_dem.sim.campaign.sampling import draw_trial, trial_scenario
from pin_dem.sim.campaign.trial import chain_sizes
from pin_dem.sim.cli.main import main
from pin_dem.sim.setup.scenario import load_scenario, scenario_from_dict

optuna = pytest.importorskip("optuna", reason="tune extra not installed (optuna)")

from pin_dem.sim.tune import objective, study  # noqa: E402
from pin_dem.sim.tune.figures import pareto_mask  # noqa: E402
from pin_dem.sim.tune.holdout import compare, draws_disjoint  # noqa: E402
from pin_dem.sim.tune.run import run_tune  # noqa: E402


def _tiny(draws: int = 2, holdout: int = 0, **tune: object):
    """paper_disturbed over 0.2 s (two tuning draws): a candidate costs two short runs."""
    return load_scenario("paper_disturbed").replace(
        sim={"duration": 0.2}, tune={"draws": draws, "holdout": holdout, **tune})


def _data(**tune: object) -> dict:
    d = load_scenario("paper_disturbed").to_dict()
    d["tune"] = {**d["tune"], **tune}
    return d


# ------------------------------------------------------------------ the [tune] table
@pytest.mark.parametrize("tune, key, needle", [
    ({"gains": ["k0", "gamma"]}, "tune.gains", "unknown gain 'gamma'"),
    ({"ranges": {"k0": [50.0, 5.0]}}, "tune.ranges.k0", "must be below high"),
    ({"ranges": {"kappa": [1.0, 2.0]}}, "tune.ranges.kappa", "unknown key"),
    ({"ranges": {"p": [0.0, 2.0]}}, "tune.ranges.p", "must be positive"),
    ({"holdout_seed": 0}, "tune.holdout_seed", "must differ"),
    ({"draws": 0}, "tune.draws", "must be in"),
    ({"cvar_alpha": 0.0}, "tune.cvar_alpha", "(0, 1]"),
    ({"sampler": "grid"}, "tune.sampler", "tpe"),
])
def test_bad_tune_table_names_the_key(tune, key, needle):
    d = load_scenario("paper_disturbed").to_dict()
    d["tune"] = {**{k: v for k, v in d["tune"].items() if k != "ranges"}, **tune}
    with pytest.raises(ScenarioError) as e:
        scenario_from_dict(d)
    assert e.value.key == key and needle in str(e.value), str(e.value)


def test_gains_of_the_controller_kind():
    sc = scenario_from_dict(_data(gains=["k0", "k_i"]))
    with pytest.raises(ScenarioError, match="'k_i' is not a gain of the 'adaptive_hinf'"):
        sc.tune.gains_for(sc.controller.kind)
    assert load_scenario("contact_sm_short").tune.gains_for("contact")[-1] == "d_n"
    assert load_scenario("paper_disturbed").tune.gains_for("adaptive_hinf") == (
        "p", "k0", "k_lambda", "Z_inv")


def test_apply_gains_sets_the_controller_and_its_contact_table():
    sc = load_scenario("contact_sm_short")
    new = objective.apply_gains(sc, {"k0": 12.0, "k_i": 3.5})
    assert (new.controller.k0, new.controller.contact.k_i) == (12.0, 3.5)
    assert new.controller.contact.k_n == sc.controller.contact.k_n
    assert objective.gains_of(new, ["k0", "k_i"]) == {"k0": 12.0, "k_i": 3.5}


# ------------------------------------------------------------------ the cost
def test_cost_terms_scale_cap_and_penalise():
    sc = load_scenario("paper_disturbed")
    cfg, tol = sc.tune, sc.tolerances
    row = {"status": "ok", "rms_tracking_error_m": 0.5 * tol.rms_tracking_m,
           "rms_force_error": 0.25 * tol.force_floor, "max_torque_nm": 0.1}  # lambda_d = 0
    t = objective.run_terms(row, sc, cfg)
    assert t["tracking"] == pytest.approx(0.5) and t["force"] == pytest.approx(0.25)
    assert t["cost"] == pytest.approx(0.5 + 0.25 + 0.1 / tol.max_torque_nm)
    bad = dict(row, status="diverged", rms_tracking_error_m=1e9, rms_force_error=float("nan"))
    t = objective.run_terms(bad, sc, cfg)
    assert t["tracking"] == t["force"] == cfg.penalty  # capped; not finite counts the cap
    assert t["cost"] == pytest.approx(2 * cfg.penalty + t["torque"] + cfg.penalty)


def test_force_term_is_scaled_by_the_runs_force_allowance():
    sc = load_scenario("contact_sm_short")  # pressing: the allowance is relative to lambda_d
    tol, lambda_d = sc.tolerances, float(np.linalg.norm(sc.reference.lambda_d))
    allowance = max(tol.force_floor, tol.force_relative * lambda_d)
    assert objective.term_scales(sc)["force"] == pytest.approx(allowance)
    row = {"status": "ok", "rms_tracking_error_m": 0.0, "rms_force_error": 0.5 * allowance,
           "max_torque_nm": 0.0}
    assert objective.run_terms(row, sc, sc.tune)["force"] == pytest.approx(0.5)


def test_cvar_is_the_mean_of_the_worst_fraction():
    costs = [1.0, 7.0, 3.0, 5.0, 2.0, 4.0, 6.0, 8.0]
    assert objective.aggregate(costs, "cvar", 0.25) == pytest.approx((8 + 7) / 2)
    assert objective.aggregate(costs, "cvar", 1.0) == pytest.approx(np.mean(costs))
    assert objective.aggregate(costs, "cvar", 0.1) == 8.0  # ceil(0.8) = 1 draw
    assert objective.aggregate(costs, "mean", 0.25) == pytest.approx(4.5)


# ------------------------------------------------------------------ the draws
def test_tuning_draws_are_the_campaigns_draws_with_the_scenario_controller():
    base = load_scenario("contact_sm_short")
    n_links, nq = chain_sizes(base)
    sc = objective.draw_scenario(base, 3, 5, n_links)
    camp, _ = trial_scenario(base, draw_trial(base.montecarlo, 3, 5, n_links, nq), "paper")
    assert sc.controller == base.controller  # the contact controller, not the campaign's
    assert dataclasses.replace(sc, controller=camp.controller) == camp


def test_held_out_draws_are_disjoint_from_the_tuning_draws():
    base = load_scenario("paper_disturbed_wide")
    n_links, nq = chain_sizes(base)
    cfg = base.tune
    assert draws_disjoint(base, n_links)
    tune = [draw_trial(base.montecarlo, cfg.seed, t, n_links, nq) for t in range(cfg.draws)]
    held = [draw_trial(base.montecarlo, cfg.holdout_seed, t, n_links, nq)
            for t in range(cfg.holdout)]
    for a in tune:  # no parameter of one tuning draw recurs in any held-out draw
        for b in held:
            assert a.mass[0] != b.mass[0] and a.sim_seed != b.sim_seed
    same = base.replace(tune={"holdout_seed": cfg.seed + 7, "holdout": 4})
    assert draws_disjoint(same, n_links)
    # the check can fail: held-out trials drawn from the tuning seed's stream are not disjoint
    shared = dataclasses.replace(base, tune=dataclasses.replace(cfg, holdout_seed=cfg.seed))
    assert not draws_disjoint(shared, n_links)


# ------------------------------------------------------------------ held-out statistics
def test_paired_comparison_against_scipy():
    rng = np.random.default_rng(1)
    own = [{"status": "ok" if c < 2 else "degraded", "cost": float(c), "tracking": float(c),
            "force": 0.1, "torque": 0.01} for c in rng.uniform(0, 3, 30)]
    tuned = [dict(r, cost=r["cost"] * 0.8, tracking=r["tracking"] * 0.8,
                  status="ok" if r["cost"] * 0.8 < 2 else "degraded") for r in own]
    h = compare(own, tuned)
    d = np.array([t["cost"] - o["cost"] for t, o in zip(tuned, own, strict=True)])
    ci = stats.ttest_1samp(d, 0.0).confidence_interval(0.95)
    assert h["cost_difference"]["t95"] == pytest.approx([ci.low, ci.high], rel=1e-12)
    assert h["cost_difference"]["tuned_better"] == 30
    assert h["cost_ratio"]["value"] == pytest.approx(0.8)
    lo, hi = h["cost_ratio"]["bootstrap95"]
    assert lo == pytest.approx(0.8) and hi == pytest.approx(0.8)  # a constant ratio
    k = sum(r["status"] == "ok" for r in tuned)
    assert h["tuned"]["ok"] == k and h["only_own_ok"] == 0
    ci = stats.binomtest(k, 30).proportion_ci(method="wilson")
    assert h["tuned"]["wilson95"] == pytest.approx([ci.low, ci.high])


def test_pareto_mask():
    P = np.array([[1, 3, 1], [2, 2, 1], [2, 3, 1], [3, 1, 2], [3, 1, 3]], dtype=float)
    assert pareto_mask(P).tolist() == [True, True, False, True, False]


# ------------------------------------------------------------------ the study
def _values(out: Path) -> list[tuple[dict, float]]:
    st = optuna.load_study(study_name="pin-dem-tune-paper_disturbed",
                           storage=f"sqlite:///{out / 'study.db'}")
    return [(t.params, t.value) for t in st.trials if t.state.name == "COMPLETE"]


@pytest.mark.slow
def test_seeded_study_is_reproducible_and_best_toml_replays(tmp_path, capsys):
    base = _tiny()
    a = run_tune(base, tmp_path / "a", 3, workers=1, backend="python", progress=False)
    b = run_tune(base, tmp_path / "b", 3, workers=1, backend="python", progress=False)
    assert _values(tmp_path / "a") == _values(tmp_path / "b")
    va = _values(tmp_path / "a")
    assert va[0][0] == {"p": 1.5, "k0": 55.0, "k_lambda": 0.5, "Z_inv": 1.0}  # own first
    assert a["best_value"] == min(v for _, v in va) == b["best_value"]
    c = run_tune(base.replace(tune={"seed": 5, "holdout_seed": 6}), tmp_path / "c", 2,
                 workers=1, backend="python", progress=False)
    assert _values(tmp_path / "c")[1][0] != va[1][0]  # another seed, another candidate
    assert c["best_value"] <= c["own_value"]
    best = load_scenario(tmp_path / "a" / "best.toml")
    assert objective.gains_of(best, a["gains"]) == pytest.approx(a["best_gains"], rel=1e-15)
    assert main(["run", str(tmp_path / "a" / "best.toml"), "--out", str(tmp_path / "run"),
                 "--quiet"]) in (0, 1)
    assert json.loads((tmp_path / "run" / "metrics.json").read_text())["samples"] == 201
    for fig in ("history", "pareto"):
        for ext in ("png", "svg"):
            assert (tmp_path / "a" / "figures" / f"{fig}.{ext}").stat().st_size > 2000


@pytest.mark.slow
def test_resume_repeats_no_finished_candidate(tmp_path, monkeypatch):
    base = _tiny()
    out = tmp_path / "s"
    calls: list[tuple[tuple, int]] = []
    real = objective.evaluate_draw

    def counting(b, gains, seed, trial, backend, n_links):
        calls.append((tuple(sorted(gains.items())), trial))
        if len(calls) == 5:  # Ctrl-C while the 3rd candidate runs
            raise KeyboardInterrupt
        return real(b, gains, seed, trial, backend, n_links)

    monkeypatch.setattr(study, "evaluate_draw", counting)
    with pytest.raises(KeyboardInterrupt):
        run_tune(base, out, 4, workers=1, backend="python", progress=False)
    first = _values(out)
    assert len(first) == 2
    # a crash: a candidate left RUNNING by a session that died
    st = optuna.load_study(study_name="pin-dem-tune-paper_disturbed",
                           storage=f"sqlite:///{out / 'study.db'}")
    crashed = st.ask()
    crashed_p = study._suggest(crashed, ("p", "k0", "k_lambda", "Z_inv"), base.tune)["p"]
    calls.clear()
    s = run_tune(base, out, 4, workers=1, backend="python", progress=False)
    assert s["run"]["requeued_stale"] == 1 and s["run"]["already_done"] == 2
    done = _values(out)
    assert len(done) == 4 and done[:2] == first  # the finished ones kept, none rerun
    assert len(calls) == 2 * base.tune.draws  # only the two missing candidates ran
    ran = {c[0] for c in calls}
    assert not ran & {tuple(sorted(p.items())) for p, _ in first}
    failed = [t for t in st.get_trials() if t.state.name == "FAIL"]
    # the candidate interrupted (requeued at once), then its retry, taken by the crashed
    # session's ask and left RUNNING (requeued when the next session starts)
    assert len(failed) == 2 and failed[0].params == failed[1].params
    assert crashed.number == failed[1].number
    retried = [t for t in st.get_trials() if t.state.name == "COMPLETE"
               and t.params == failed[0].params]
    assert len(retried) == 1 and retried[0].user_attrs["retry_of"] == crashed.number
    assert crashed_p == failed[0].params["p"]
    calls.clear()
    run_tune(base, out, 4, workers=1, backend="python", progress=False)
    assert calls == []  # a rerun of a finished study runs nothing


# ------------------------------------------------------------------ bad inputs
def _one_line(capsys, code, needle):
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert len(err.splitlines()) == 1 and err.startswith("pin-dem: error:"), err
    assert needle in err, err


def test_bad_inputs_are_one_line(tmp_path, capsys):
    toml = tmp_path / "bad.toml"
    text = (Path(__file__).parents[1] / "sim" / "scenarios" / "paper_disturbed.toml").read_text()
    toml.write_text(text + '\n[tune]\ngains = ["k0", "kappa"]\n')
    _one_line(capsys, main(["tune", str(toml), "--trials", "3", "--out", str(tmp_path / "o")]),
              "tune.gains")
    toml.write_text(text + "\n[tune.ranges]\nk0 = [100.0, 10.0]\n")
    _one_line(capsys, main(["tune", str(toml), "--trials", "3", "--out", str(tmp_path / "o")]),
              "tune.ranges.k0")
    _one_line(capsys, main(["tune", "paper_disturbed", "--trials", "0", "--out",
                            str(tmp_path / "o")]), "--trials")
    url = f"sqlite:///{tmp_path}/no/such/dir/study.db"
    _one_line(capsys, main(["tune", "paper_disturbed", "--trials", "2", "--workers", "1",
                            "--storage", url, "--out", str(tmp_path / "o")]), "--storage")
    _one_line(capsys, main(["tune", "paper_disturbed", "--trials", "2", "--workers", "1",
                            "--storage", "nosuchdb://x", "--out", str(tmp_path / "o")]),
              "--storage")


def test_another_scenario_in_the_same_study_is_refused(tmp_path):
    run_tune(_tiny(), tmp_path, 1, workers=1, backend="python", progress=False)
    with pytest.raises(study.TuneError, match="another scenario"):
        run_tune(_tiny().replace(tune={"w_torque": 3.0}), tmp_path, 2, workers=1,
                 backend="python", progress=False)


@pytest.mark.slow
def test_on_a_dask_cluster_and_with_cmaes(tmp_path):
    """Candidates in flight on a dask scheduler (threads in this process, two workers): the
    study reaches its size and every finished candidate ran every draw; CMA-ES runs too."""
    distributed = pytest.importorskip("distributed")
    base = _tiny()
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address="127.0.0.1:0") as cluster:
        s = run_tune(base, tmp_path / "d", 4, scheduler=cluster.scheduler_address,
                     backend="python", progress=False)
    assert s["run"]["told"] == 4 and s["run"]["window"] == 2
    st = optuna.load_study(study_name="pin-dem-tune-paper_disturbed",
                           storage=f"sqlite:///{tmp_path / 'd' / 'study.db'}")
    done = [t for t in st.trials if t.state.name == "COMPLETE"]
    assert len(done) == 4 and all(len(t.user_attrs["costs"]) == 2 for t in done)
    c = run_tune(base.replace(tune={"sampler": "cmaes"}), tmp_path / "c", 3, workers=1,
                 backend="python", progress=False)
    assert c["candidates"] == 3 and c["best_value"] <= c["own_value"]
