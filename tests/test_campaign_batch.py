"""Batched campaign tasks on the compiled path (sim/campaign/batch.py): each row of a batch
equals the row of its pair run alone, a trial's own failure stays its row, and a batch that
errs on the cluster (its worker lost) is run again pair by pair, never recorded as failures.
Short runs (0.2 s) in an in-process cluster keep them quick."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("distributed")
pytest.importorskip("pyarrow")
pytest.importorskip("casadi")

from campaign_helpers import kill_a_busy_worker  # noqa: E402
from distributed import LocalCluster  # noqa: E402

from pin_dem.sim.campaign import batch as batch_mod  # noqa: E402
from pin_dem.sim.campaign import runner  # noqa: E402
from pin_dem.sim.campaign import trial as trial_mod  # noqa: E402
from pin_dem.sim.campaign.errors import CampaignIncomplete  # noqa: E402
from pin_dem.sim.campaign.runner import CampaignSpec, run_campaign  # noqa: E402
from pin_dem.sim.campaign.table import duplicate_keys, read_table  # noqa: E402
from pin_dem.sim.campaign.trial import chain_sizes, run_trial  # noqa: E402
from pin_dem.sim.evaluation.metrics import compute_metrics  # noqa: E402
from pin_dem.sim.evaluation.tracking import pulling_stats  # noqa: E402
from pin_dem.sim.loop.run import simulate  # noqa: E402
from pin_dem.sim.setup.scenario import load_scenario  # noqa: E402

BASE = load_scenario("paper_disturbed").replace(sim={"duration": 0.2})
#: columns that time the run or name its process: not results
TIMING = ("worker", "task_wall_time_s", "wall_time_s", "real_time_factor",
          "us_per_control_period")


def _spec(trials: int, controllers: tuple[str, ...] = ("paper", "pd"),
          backend: str = "compiled-c", base=BASE) -> CampaignSpec:
    return CampaignSpec(base, trials, controllers, 5, backend=backend)


@pytest.fixture(scope="module")
def cluster():
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                      dashboard_address="127.0.0.1:0") as c:
        yield c


def _rows(out) -> dict[tuple[int, str], dict]:
    return {(r["trial"], r["controller"]): r for r in read_table(out).to_pylist()}


def _same(a: dict, b: dict) -> None:
    assert set(a) == set(b)
    for key, value in a.items():
        if key in TIMING:
            continue
        other = b[key]
        if isinstance(value, float) and isinstance(other, float):
            if math.isnan(value):
                assert math.isnan(other), key
            else:
                assert other == pytest.approx(value, rel=1e-12, abs=1e-12), key
        else:
            assert other == value, key


def test_batch_sizes():
    assert batch_mod.batch_size(False, 10_000, 8) == 1  # the Python loop: one per task
    assert batch_mod.batch_size(True, 2, 4) == 1
    assert batch_mod.batch_size(True, 60, 8) == 4  # the window filled about twice
    assert batch_mod.batch_size(True, 10**6, 8) == batch_mod.MAX_BATCH
    got = list(batch_mod.batches(iter([(t, "paper") for t in range(5)]), 2))
    assert got == [[(0, "paper")], [(1, "paper"), (2, "paper")], [(3, "paper"), (4, "paper")]]
    sizes = [len(b) for b in batch_mod.batches(iter([(t, "pd") for t in range(40)]), 4, 2)]
    assert sizes == [1, 1, 2, 2, 4, 4, 4, 4, 4, 4, 4, 4, 2]  # doubling each window
    assert batch_mod.task_key("id", [(3, "pd")], 0) == "pin-dem-mc-id-0000003-pd"
    assert batch_mod.task_key("id", [(3, "pd"), (4, "pd")], 2) == \
        "pin-dem-mc-id-b2-0000003-pd-r2"
    assert batch_mod.compiled_campaign(_spec(1))
    assert not batch_mod.compiled_campaign(_spec(1, backend="python"))
    assert batch_mod.compiled_campaign(_spec(1, base=load_scenario("paper_disturbed_sm")))
    contact = load_scenario("contact_sm")  # the contact controller: compiled on the SM plant
    assert batch_mod.compiled_campaign(_spec(1, base=contact, backend="auto"))
    on_dem = load_scenario("spatial_plane")  # ... but not on the DEM plant
    assert on_dem.controller.kind == "contact"
    assert not batch_mod.compiled_campaign(_spec(1, base=on_dem, backend="auto"))


def test_batched_rows_equal_the_pairs_run_alone(tmp_path, cluster):
    """A campaign of batches (sizes > 1) against run_trial of every pair in this process:
    every column but the timings equal to 1e-12, the verdicts (status, reason) the same."""
    spec = _spec(6)
    n_links, _ = chain_sizes(spec.base)
    for c in spec.controllers:  # the structures built (and compiled) first: a first build
        run_trial(spec.base, spec.seed, 99, c, spec.backend, n_links)  # notes it in its row
    out = tmp_path / "mc"
    info = run_campaign(spec, out, scheduler=cluster.scheduler_address, progress=False)
    assert info["batch_size"] >= 2 and info["written"] == 12
    rows = _rows(out)
    for (t, c), row in rows.items():
        alone = run_trial(spec.base, spec.seed, t, c, spec.backend, n_links)
        assert row["backend"] == "compiled-c" and row["status"] in ("ok", "degraded")
        _same(alone, row)
    finals = {r["rms_tracking_error_m"] for r in rows.values()}
    assert len(finals) == 12  # every draw its own run


def test_a_trial_that_raises_in_a_batch_is_its_own_failed_row(tmp_path, cluster,
                                                               monkeypatch):
    real = trial_mod.trial_scenario

    def flaky(base, draw, controller):
        if draw.trial == 1:
            raise RuntimeError("injected failure")
        return real(base, draw, controller)

    monkeypatch.setattr(trial_mod, "trial_scenario", flaky)
    out = tmp_path / "mc"
    info = run_campaign(_spec(8), out, scheduler=cluster.scheduler_address, progress=False)
    assert info["batch_size"] >= 2
    rows = _rows(out)
    assert len(rows) == 16
    for (t, _), row in rows.items():
        if t == 1:
            assert row["status"] == "failed" and row["error"] == "RuntimeError: injected failure"
        else:
            assert row["status"] in ("ok", "degraded"), row["reason"]


def test_a_batch_that_errs_on_the_cluster_is_rerun_pair_by_pair(tmp_path, cluster,
                                                                 monkeypatch):
    """Every batch task errs (as when its worker is lost): its pairs are resubmitted one per
    task and give the rows they give alone; a pair that keeps erring is left missing (a
    rerun runs it), never a failure row."""
    def lost(*args, **kwargs):
        raise OSError("connection to the worker lost")

    monkeypatch.setattr(runner, "run_batch", lost)
    out = tmp_path / "mc"
    info = run_campaign(_spec(8), out, scheduler=cluster.scheduler_address, progress=False)
    assert info["batch_size"] >= 2 and info["resubmitted"] >= 2  # the pairs of batches
    rows = _rows(out)
    assert sorted(rows) == [(t, c) for t in range(8) for c in ("paper", "pd")]
    assert {r["status"] for r in rows.values()} <= {"ok", "degraded"}

    real = runner.run_trial

    def shaky(base, seed, trial, *args):
        if trial == 2:
            raise OSError("connection to the worker lost")
        return real(base, seed, trial, *args)

    monkeypatch.setattr(runner, "run_trial", shaky)
    out2 = tmp_path / "mc2"
    with pytest.raises(CampaignIncomplete, match=r"2 of 16 .* pairs are missing"):
        run_campaign(_spec(8), out2, scheduler=cluster.scheduler_address, progress=False)
    kept = _rows(out2)
    assert sorted(kept) == [(t, c) for t in range(8) if t != 2 for c in ("paper", "pd")]
    assert all(r["status"] != "failed" for r in kept.values())


@pytest.mark.slow
def test_killed_worker_batches_rerun_elsewhere_exactly_once(tmp_path):
    """SIGKILL one of two worker processes while its batches run (``allowed-failures`` 0):
    its batches are KilledWorker, their pairs run again elsewhere, every pair once."""
    out = tmp_path / "mc"
    info, _, _ = kill_a_busy_worker(_spec(24, base=BASE.replace(sim={"duration": 1.0})), out,
                                    lambda keys: any("-b" in k for k in keys), poll=0.01)
    keys = [(r["trial"], r["controller"]) for r in read_table(out).to_pylist()]
    assert not duplicate_keys(keys)
    assert sorted(keys) == [(t, c) for t in range(24) for c in ("paper", "pd")]
    assert info["batch_size"] >= 2 and info["resubmitted"] >= 2
    assert {r["status"] for r in read_table(out).to_pylist()} <= {"ok", "degraded"}


@pytest.mark.parametrize("backend", ["compiled-c", "python"])
def test_metrics_reuse_the_verdicts_measures(backend):
    """The measures the verdict judged are the metrics' (kept on the result, not measured
    twice): the same metrics as measured afresh from the log."""
    res = simulate(BASE.replace(sim={"duration": 0.5}), backend=backend)
    assert res.measures is not None and res.measures[0] == res.log.count
    kept = compute_metrics(res)
    res.measures = None
    fresh = compute_metrics(res)
    assert kept.keys() == fresh.keys()
    for key, value in fresh.items():
        same = (value == kept[key]) or (isinstance(value, float) and math.isnan(value)
                                         and math.isnan(kept[key]))
        assert same, key


def _pulling_loop(t, lam):
    """pulling_stats as a sample-by-sample scan (its earlier form, the reference)."""
    pull = np.any(lam < 0.0, axis=1)
    longest, start = 0.0, None
    for k, p in enumerate(pull):
        if p and start is None:
            start = k
        if start is not None and (not p or k == len(pull) - 1):
            end = k if p else k - 1
            dt = float(t[1] - t[0]) if len(t) > 1 else 0.0
            longest = max(longest, float(t[end] - t[start]) + dt)
            start = None
    return float(pull.mean()), longest


def test_pulling_stats_equal_a_sample_by_sample_scan():
    rng = np.random.default_rng(3)
    cases = [np.ones((1, 1)), -np.ones((1, 1)), -np.ones((50, 1)), np.ones((50, 2))]
    for _ in range(40):
        n = int(rng.integers(2, 300))
        lam = rng.normal(size=(n, int(rng.integers(1, 3)))) + rng.uniform(-1, 1)
        lam[rng.uniform(size=lam.shape) < 0.05] = np.nan
        cases.append(lam)
    for lam in cases:
        t = np.arange(lam.shape[0]) * 1e-3 + 0.25
        assert pulling_stats(t, lam) == _pulling_loop(t, lam)
