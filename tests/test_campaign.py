"""Monte Carlo campaigns on dask.distributed: table, resume, replay, faults (worker killed, a
trial that raises, Ctrl-C). Short runs (0.2-0.5 s of simulated time) keep them lean."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("distributed")
pytest.importorskip("pyarrow")

from campaign_helpers import kill_a_busy_worker  # noqa: E402
from distributed import LocalCluster  # noqa: E402

from pin_dem.sim.campaign import trial as trial_mod  # noqa: E402
from pin_dem.sim.campaign.runner import (  # noqa: E402
    MAX_TRIALS,
    CampaignSpec,
    prepare_dir,
    run_campaign,
)
from pin_dem.sim.campaign.sampling import draw_trial  # noqa: E402
from pin_dem.sim.campaign.summary import wilson, write_summary  # noqa: E402
from pin_dem.sim.campaign.table import CampaignError, duplicate_keys, part_files, read_table  # noqa
from pin_dem.sim.cli.main import main  # noqa: E402
from pin_dem.sim.evaluation.metrics import compute_metrics  # noqa: E402
from pin_dem.sim.loop.run import simulate  # noqa: E402
from pin_dem.sim.setup.scenario import load_scenario  # noqa: E402


def _keys(out: Path) -> list[tuple[int, str]]:
    t = read_table(out)
    return list(zip(t.column("trial").to_pylist(), t.column("controller").to_pylist(),
                    strict=True))


def _spec(trials: int, controllers=("paper", "pd"), duration: float = 0.2, seed: int = 5
          ) -> CampaignSpec:
    base = load_scenario("paper_disturbed").replace(sim={"duration": duration})
    return CampaignSpec(base, trials, tuple(controllers), seed)


def test_cli_campaign_table_summary_resume(tmp_path, capsys):
    out = tmp_path / "mc"
    args = ["montecarlo", "paper_disturbed", "--trials", "3", "--controllers", "paper,pd",
            "--duration", "0.2", "--seed", "5", "--workers", "1", "--out", str(out), "--quiet"]
    assert main(args) == 0
    keys = _keys(out)
    assert sorted(keys) == [(t, c) for t in range(3) for c in ("paper", "pd")]
    rows = read_table(out).to_pylist()
    # paired: the same drawn parameters for both controllers, equal to an in-process draw
    for t in range(3):
        a, b = [r for r in rows if r["trial"] == t]
        d = draw_trial(load_scenario("paper_disturbed").montecarlo, 5, t, 3, 3).columns()
        for k, v in d.items():
            assert a[k] == b[k] == v, k
        assert a["status"] == "ok" and math_finite(a["rms_tracking_error_m"])
    for name in ("summary.md", "summary.json", "scenario.toml", "campaign.json",
                 "command.txt", "figures/success_rate.png", "figures/success_rate.svg",
                 "figures/errors.png", "figures/outcomes.svg", "figures/paired.png"):
        assert (out / name).is_file(), name
    assert "| paper | 3 | 3 |" in (out / "summary.md").read_text()
    capsys.readouterr()
    # rerun: nothing to run; more trials: only the new ones
    parts = part_files(out)
    assert main(args) == 0
    assert part_files(out) == parts
    assert main([*args[:3], "4", *args[4:]]) == 0
    assert sorted(_keys(out)) == [(t, c) for t in range(4) for c in ("paper", "pd")]
    assert len(part_files(out)) > len(parts)
    # the campaign reruns from its own directory with the recorded command
    rerun = (out / "command.txt").read_text().splitlines()[-1].split()
    assert rerun[:2] == ["pin-dem", "montecarlo"]
    assert main([*rerun[1:], "--quiet"]) == 0


def math_finite(x) -> bool:
    return x is not None and np.isfinite(x)


def test_worst_trial_toml_replays_its_row(tmp_path):
    out = tmp_path / "mc"
    spec = _spec(2, controllers=("paper",))
    run_campaign(spec, out, workers=1, progress=False)
    summary = write_summary(out, spec)
    w = summary["worst"][0]
    row = next(r for r in read_table(out).to_pylist() if r["trial"] == w["trial"])
    res = simulate(load_scenario(w["scenario_toml"]))
    m = compute_metrics(res)
    assert res.status == row["status"]
    for key in ("rms_tracking_error_m", "rms_force_error", "max_torque_nm"):
        assert m[key] == pytest.approx(row[key], rel=1e-12, abs=0), key
    assert w["replay"].startswith(f"pin-dem run {w['scenario_toml']}")


@pytest.mark.slow  # measured 7-16 s, mostly the cluster start and the summary figures
def test_wide_contact_scenario_runs_a_tiny_campaign(tmp_path, capsys):
    """campaign_contact_wide (MuJoCo, friction, both directions) with the contact controller
    and the paper law: 2 trials of 0.2 s; the rows carry the drawn travel, direction and
    friction, the summary compares over every trial with Holm-corrected p-values."""
    import json

    out = tmp_path / "wide"
    args = ["montecarlo", "campaign_contact_wide", "--trials", "2", "--controllers",
            "contact,paper", "--duration", "0.2", "--workers", "1", "--out", str(out),
            "--quiet"]
    assert main(args) == 0
    printed = capsys.readouterr().out
    assert "| contact vs | trials | verdict" in printed and "| rank | controller |" in printed
    rows = read_table(out).to_pylist()
    mc = load_scenario("campaign_contact_wide").montecarlo
    for r in rows:
        d = draw_trial(mc, 0, r["trial"], 3, 3)
        assert r["applied_friction"] and r["p_friction"] == d.friction
        assert mc.friction[0] <= r["p_friction"] <= mc.friction[1]
        assert r["p_reversed"] == d.reversed and r["p_travel"] == d.travel
        assert r["kind"] == ("contact" if r["controller"] == "contact" else "adaptive_hinf")
    s = json.loads((out / "summary.json").read_text())
    comp = s["all_trials"]["paper"]
    assert comp["trials"] == 2 and comp["verdict"]["verdict"] in (
        "better", "worse", "no difference detected")
    assert "mcnemar_exact_p_holm" in comp["success"] and s["holm_family"] >= 1
    assert sorted(s["leaderboard"]) == ["contact", "paper"]


def test_wilson_interval_closed_form():
    """Against the closed form (z = 1.95996): k = 7 of n = 10."""
    z, n, p = 1.959963984540054, 10, 0.7
    c = (p + z * z / (2 * n)) / (1 + z * z / n)
    h = z / (1 + z * z / n) * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    lo, hi = wilson(7, 10)
    assert lo == pytest.approx(c - h, abs=1e-9) and hi == pytest.approx(c + h, abs=1e-9)


def test_trial_that_raises_is_a_failed_row(tmp_path, monkeypatch):
    """Threads in this process (processes=False) so the patched trial_scenario is the one
    used; the failed row carries the applied_* flags like every other row."""
    real = trial_mod.trial_scenario

    def flaky(base, draw, controller):
        if draw.trial == 1:
            raise RuntimeError("injected failure")
        return real(base, draw, controller)

    monkeypatch.setattr(trial_mod, "trial_scenario", flaky)
    out = tmp_path / "mc"
    spec = _spec(3)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                      dashboard_address="127.0.0.1:0") as cluster:
        run_campaign(spec, out, scheduler=cluster.scheduler_address, progress=False)
    rows = {(r["trial"], r["controller"]): r for r in read_table(out).to_pylist()}
    assert len(rows) == 6
    for c in ("paper", "pd"):
        assert rows[(1, c)]["status"] == "failed"
        assert rows[(1, c)]["error"] == "RuntimeError: injected failure"
        assert rows[(1, c)]["applied_sensor"] is True
        assert rows[(1, c)]["applied_disturbance"] == rows[(0, c)]["applied_disturbance"]
        assert rows[(0, c)]["status"] == rows[(2, c)]["status"] == "ok"
    s = write_summary(out, spec)
    assert s["controllers"]["paper"]["ok"] == 2


def test_compiled_backend_rows_match_python_rows(tmp_path):
    """The same draws (model, disturbance, start, surface tilt/offset, sensor noise: every
    draw group) through --backend compiled give the Python loop's metrics (the compiled
    period is held to the reference twin at 1e-10 in tests/test_compiled.py); a delay is
    the one sensor feature that falls back, with its note in the row."""
    pytest.importorskip("casadi")
    base = _spec(2).base
    assert base.montecarlo.noise_q[1] > 0 and base.montecarlo.surface_tilt[1] > 0
    rows = {}
    for backend in ("python", "compiled"):
        out = tmp_path / backend
        spec = CampaignSpec(base, 2, ("paper",), 5, backend)
        run_campaign(spec, out, workers=1, progress=False)
        rows[backend] = sorted(read_table(out).to_pylist(), key=lambda r: r["trial"])
    for a, b in zip(rows["python"], rows["compiled"], strict=True):
        assert a["status"] == b["status"] == "ok"
        assert a["applied_surface"] and a["applied_sensor"]
        assert b["backend"] == "compiled" and b["backend_note"] == ""
        for key in ("rms_tracking_error_m", "rms_force_error", "max_torque_nm"):
            assert b[key] == pytest.approx(a[key], rel=1e-8), key
    delayed = tmp_path / "delayed"
    run_campaign(CampaignSpec(_spec(1).base.replace(sensor={"delay_periods": 1}), 1,
                              ("paper",), 5, "compiled"), delayed, workers=1, progress=False)
    row = read_table(delayed).to_pylist()[0]
    assert "running the Python loop" in row["backend_note"] and "delay" in row["backend_note"]
    # the row records what ran the trial beside what was asked
    assert (row["backend"], row["backend_requested"]) == ("python", "compiled")
    assert {(r["backend"], r["backend_requested"]) for r in rows["compiled"]} == \
        {("compiled", "compiled")}


def test_auto_rows_record_the_backend_that_ran(monkeypatch):
    """``--backend auto`` (the default): each row names the backend auto chose for it
    (generated C with a compiler, CasADi's VM without one), and ``backend_requested`` auto."""
    pytest.importorskip("casadi")
    base = _spec(1).base
    n_links, _ = trial_mod.chain_sizes(base)
    row = trial_mod.run_trial(base, 5, 0, "paper", "auto", n_links)
    assert row["status"] == "ok" and row["backend_requested"] == "auto"
    assert row["backend"] == ("compiled-c" if shutil.which("gcc") else "compiled")
    monkeypatch.setenv("CC", "no-such-compiler-here")
    row = trial_mod.run_trial(base, 5, 0, "paper", "auto", n_links)
    assert (row["backend"], row["backend_requested"]) == ("compiled", "auto")


def test_other_campaign_in_the_directory_is_refused(tmp_path):
    out = tmp_path / "mc"
    prepare_dir(out, _spec(1, controllers=("pd",)), ["pin-dem", "montecarlo"])
    with pytest.raises(CampaignError, match="another scenario, seed or backend"):
        run_campaign(_spec(1, controllers=("pd",), seed=6), out, workers=1, progress=False)


def test_campaign_of_another_backend_names_the_flag_that_resumes_it(tmp_path):
    """A directory of a campaign run with --backend python (the default before auto),
    resumed with the default: the error names --backend python, and that resumes it."""
    import dataclasses

    from pin_dem.sim.campaign.spec import check_record

    out = tmp_path / "mc"
    old = dataclasses.replace(_spec(1, controllers=("pd",)), backend="python")
    prepare_dir(out, old, ["pin-dem", "montecarlo"])
    with pytest.raises(CampaignError, match="rerun with --backend python"):
        check_record(out, _spec(1, controllers=("pd",)))
    assert check_record(out, dataclasses.replace(_spec(1, controllers=("pd",)),
                                                 backend="python")) is not None


@pytest.mark.slow
def test_killed_worker_tasks_rerun_elsewhere_exactly_once(tmp_path):
    """SIGKILL one of two worker processes while it runs trials, with
    ``allowed-failures = 0``: its running and queued tasks are KilledWorker on the scheduler,
    the campaign resubmits them (not failure rows); every (trial, controller) once, ok."""
    out = tmp_path / "mc"
    info, in_flight, killed = kill_a_busy_worker(_spec(8, duration=0.5), out, bool)
    keys = _keys(out)
    assert not duplicate_keys(keys)
    assert sorted(keys) == [(t, c) for t in range(8) for c in ("paper", "pd")]
    rows = {(r["trial"], r["controller"]): r for r in read_table(out).to_pylist()}
    assert {r["status"] for r in rows.values()} == {"ok"}
    assert info["resubmitted"] >= len(in_flight)
    for key in in_flight:  # the interrupted tasks finished on another process
        _, _, _, trial, ctrl = str(key).rsplit("-", 4)
        row = rows[(int(trial), ctrl)]
        assert row["status"] == "ok" and not row["worker"].endswith(killed), row["worker"]


@pytest.mark.slow
def test_sigterm_keeps_a_readable_table_and_rerun_resumes(tmp_path):
    """Stop a campaign of the largest --trials (its first rows come as soon as with 8) with
    SIGTERM (the path of Ctrl-C, through a handler): the finished rows are flushed; a rerun
    of 8 trials runs the rest of those 8; the directory still records the larger campaign."""
    out = tmp_path / "mc"
    # the Python loop: one pair per task and ~0.1 s per row (compiled rows of 0.5 s runs
    # come in batches and within milliseconds: eight could arrive before the signal does)
    cmd = [sys.executable, "-m", "pin_dem.sim.cli", "montecarlo", "paper_disturbed",
           "--trials", "8",
           "--controllers", "paper", "--duration", "0.5", "--workers", "1",
           "--flush-every", "1", "--backend", "python", "--out", str(out)]
    env = {**os.environ, "MPLBACKEND": "Agg"}
    proc = subprocess.Popen([*cmd[:6], str(MAX_TRIALS), *cmd[7:]], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env=env, text=True)
    deadline = time.monotonic() + 90
    while not part_files(out) and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)
    assert part_files(out), proc.communicate()
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "rerun the same command" in err
    kept = _keys(out)
    assert 1 <= len(kept) < 8 and not duplicate_keys(kept)
    done = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=120)
    assert done.returncode == 0, done.stderr
    assert f"{len(kept)} rows in" in done.stderr and f"{8 - len(kept)} to run" in done.stderr
    keys = _keys(out)
    assert not duplicate_keys(keys) and sorted(keys) == [(t, "paper") for t in range(8)]
    assert f"--trials {MAX_TRIALS}" in (out / "command.txt").read_text()


def _worker_settings(dask_worker: object) -> tuple[str | None, bool]:
    return os.environ.get("MALLOC_TRIM_THRESHOLD_"), "profile" in dask_worker.periodic_callbacks


def test_local_cluster_workers_keep_glibc_malloc_and_run_no_profiler(monkeypatch) -> None:
    """The LocalCluster a campaign starts: its workers' environment has no
    MALLOC_TRIM_THRESHOLD_ (dask's default sets one) and they run no statistical profiler, and
    this process's environment is left as it was (the nanny writes its pre-spawn variables
    into it)."""
    import dask

    from pin_dem.sim.campaign.cluster import connect

    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)
    # dask's own defaults do set both (what the test guards against)
    assert dask.config.get("distributed.nanny.pre-spawn-environ")["MALLOC_TRIM_THRESHOLD_"]
    assert dask.config.get("distributed.worker.profile.enabled") is True
    with connect(workers=1) as client:
        answers = client.run(_worker_settings)
    assert list(answers.values()) == [(None, False)]
    assert "MALLOC_TRIM_THRESHOLD_" not in os.environ
    assert dask.config.get("distributed.worker.profile.enabled") is True  # only the cluster's


def test_cluster_how_to_gives_the_local_cluster_settings_as_a_dask_config_file() -> None:
    """The how-to's configuration file for workers started by hand sets exactly the
    LocalCluster's settings (read with dask's own config loader)."""
    import re

    import dask
    import yaml

    from pin_dem.sim.campaign.cluster import LOCAL_CLUSTER_CONFIG

    text = (Path(__file__).parents[1] / "docs/how-to/run-on-a-cluster.md").read_text()
    block = re.search(r"```yaml\n(.*?)```", text, re.S)
    assert block is not None
    cfg = dask.config.update({}, yaml.safe_load(block.group(1)))
    for key, value in LOCAL_CLUSTER_CONFIG.items():
        got = cfg
        for part in key.split("."):
            got = got[part]
        assert got == value, key
