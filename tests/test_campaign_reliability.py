"""Campaigns that never record the cluster's failures as results: a lost scheduler (on a
LocalCluster and on `dask scheduler` / `dask worker` processes killed with SIGKILL), one writer
per directory, bounded submission, a damaged table, subset reruns, bad sizes and addresses.
Most tests share one in-process cluster and 0.2 s runs to stay quick."""

from __future__ import annotations

import json
import os
import shlex
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

pytest.importorskip("distributed")
pytest.importorskip("pyarrow")

from distributed import LocalCluster  # noqa: E402

from pin_dem.sim.campaign import cluster as cluster_mod  # noqa: E402
from pin_dem.sim.campaign import runner  # noqa: E402
from pin_dem.sim.campaign import summary as summary_mod  # noqa: E402
from pin_dem.sim.campaign.errors import (  # noqa: E402
    CampaignError,
    CampaignIncomplete,
    DuplicateRowsError,
)
from pin_dem.sim.campaign.lock import DirLock  # noqa: E402
from pin_dem.sim.campaign.runner import CampaignSpec, pending_pairs, run_campaign  # noqa: E402
from pin_dem.sim.campaign.spec import MAX_TRIALS  # noqa: E402
from pin_dem.sim.campaign.summary import write_summary  # noqa: E402
from pin_dem.sim.campaign.table import duplicate_keys, part_files, read_table  # noqa: E402
from pin_dem.sim.cli.main import main  # noqa: E402
from pin_dem.sim.setup.scenario import load_scenario  # noqa: E402

BASE = load_scenario("paper_disturbed").replace(sim={"duration": 0.2})


def _spec(trials: int, controllers: tuple[str, ...] = ("paper",)) -> CampaignSpec:
    # the Python loop: rows arrive one by one (a compiled run is fast enough for two rows to
    # come back in one batch, and so in one part file, which the part counts here exclude)
    return CampaignSpec(BASE, trials, controllers, 5, backend="python")


def _keys(out: Path) -> list[tuple[int, str]]:
    t = read_table(out)
    return list(zip(t.column("trial").to_pylist(), t.column("controller").to_pylist(),
                    strict=True))


def _all(trials: int, controllers: tuple[str, ...] = ("paper",)) -> list[tuple[int, str]]:
    return sorted((t, c) for t in range(trials) for c in controllers)


@pytest.fixture(scope="module")
def cluster() -> Iterator[LocalCluster]:
    """One in-process worker thread: trials run in this process, no start-up per test."""
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                      dashboard_address="127.0.0.1:0") as c:
        yield c


def _cli(*extra: str, out: Path) -> list[str]:
    return ["montecarlo", "paper_disturbed", "--trials", "2", "--controllers", "paper",
            "--duration", "0.2", "--seed", "5", "--quiet", "--out", str(out), *extra]


@pytest.mark.parametrize("extra, message", [
    (["--workers", "0"], "--workers must be between 1 and"),
    (["--workers", "-1"], "--workers must be between 1 and"),
    (["--workers", "100000"], "--workers must be between 1 and"),
    (["--scheduler", "garbage"], "is not HOST:PORT"),
    (["--scheduler", "tcp://127.0.0.1:99999"], "is not HOST:PORT"),
    (["--scheduler", "udp://127.0.0.1:8786"], "protocol 'udp'"),
    (["--scheduler", "tcp://127.0.0.1:1", "--timeout", "1"], "cannot reach the dask scheduler"),
    (["--scheduler-file", "no-such-file.json"], "not a dask scheduler file"),
    (["--trials", str(10**12)], f"--trials must be between 1 and {MAX_TRIALS:_}"),
    (["--trials", "0"], "--trials must be between 1 and"),
    (["--flush-every", "0", "--workers", "1"], "--flush-every must be >= 1"),
    (["--timeout", "0", "--workers", "1"], "--timeout must be > 0"),
])
def test_bad_sizes_and_addresses_are_one_line_errors(tmp_path, capsys, extra, message):
    out = tmp_path / "mc"
    args = _cli(out=out)
    if extra[0] == "--trials":
        args[args.index("--trials") + 1] = extra[1]
        extra = []
    assert main([*args, *extra]) == 2
    err = capsys.readouterr().err
    assert err.startswith("pin-dem: error: ") and err.count("\n") == 1, err
    assert message in err, err
    assert not out.exists()  # nothing is created before the cluster is reachable


def test_scheduler_without_workers_creates_nothing(tmp_path, capsys):
    out = tmp_path / "mc"
    with LocalCluster(n_workers=0, processes=False, dashboard_address="127.0.0.1:0") as c:
        assert main([*_cli("--timeout", "0.5", out=out), "--scheduler",
                     c.scheduler_address]) == 2
    err = capsys.readouterr().err
    assert "no worker joined the dask scheduler" in err and "dask worker" in err, err
    assert not out.exists()


def test_worker_that_cannot_import_pin_dem_is_named(tmp_path, cluster, monkeypatch):
    monkeypatch.setattr(cluster_mod, "WORKER_MODULE", "pin_dem.sim.campaign.not_installed")
    out = tmp_path / "mc"
    with pytest.raises(CampaignError, match=r"worker .* cannot run trials \(Module"
                       r"NotFoundError.*install pin-dem with the \[dist\] extra"):
        run_campaign(_spec(1), out, scheduler=cluster.scheduler_address, progress=False)
    assert not out.exists()


def test_missing_extra_is_named():
    code = ("import sys; sys.modules['pyarrow'] = None\n"
            "from pin_dem.sim.cli.main import main\n"
            "sys.exit(main(['montecarlo', 'paper_disturbed', '--trials', '1', '--out', 'x']))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2, r.stderr
    assert r.stderr == ("pin-dem: error: montecarlo needs the [dist] extra (pyarrow is "
                        "missing): pip install 'pin-dem[dist]'\n")


def test_one_writer_per_directory(tmp_path, capsys, cluster):
    out = tmp_path / "mc"
    with DirLock(out):
        assert main([*_cli(out=out), "--scheduler", cluster.scheduler_address]) == 2
    err = capsys.readouterr().err
    assert f"pin-dem: error: {out} is in use by pid {os.getpid()}" in err, err
    assert not (out / "table").exists() and not (out / "campaign.json").exists()


def test_damaged_table_is_quarantined_and_its_pairs_rerun(tmp_path, capsys, cluster):
    """A truncated part goes to table/bad/ (named in one warning line) and its pairs run
    again; a stray temporary part is removed; a lock left by a dead process is taken over."""
    out = tmp_path / "mc"
    run_campaign(_spec(3), out, scheduler=cluster.scheduler_address, progress=False,
                 flush_every=1)
    parts = part_files(out)
    assert len(parts) == 3
    victim = parts[1]
    victim.write_bytes(victim.read_bytes()[:40])
    stray = out / "table" / ".part-x.parquet.tmp"
    stray.write_bytes(b"half")
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (out / ".lock").write_text(f"{dead.pid}\n")
    with pytest.raises(CampaignError, match=f"part {victim} is unreadable .*rerun the "
                       "campaign command"):
        read_table(out)
    capsys.readouterr()
    info = run_campaign(_spec(3), out, scheduler=cluster.scheduler_address, progress=False)
    err = capsys.readouterr().err
    warning = [line for line in err.splitlines() if "warning" in line]
    assert len(warning) == 1 and victim.name in warning[0] and "table/bad" in warning[0]
    assert (out / "table" / "bad" / victim.name).is_file() and not stray.exists()
    assert info["to_run"] == 1 and sorted(_keys(out)) == _all(3)
    assert (out / ".lock").read_text() == f"{os.getpid()}\n"


@pytest.fixture
def no_figures(monkeypatch):
    """The summary's figures take seconds and are tested in test_campaign.py."""
    monkeypatch.setattr(summary_mod, "_figures", lambda *a, **k: None)


def test_duplicate_rows_are_named_and_repaired(tmp_path, capsys, cluster, no_figures):
    out = tmp_path / "mc"
    spec = _spec(2)
    run_campaign(spec, out, scheduler=cluster.scheduler_address, progress=False, flush_every=1)
    first = part_files(out)[0]
    shutil.copy(first, first.with_name("part-99999999T000000-1-00000.parquet"))
    with pytest.raises(DuplicateRowsError, match="holds 1 duplicate rows") as caught:
        write_summary(out, spec)
    suggestion = shlex.split(caught.value.repair)
    assert suggestion[:2] == ["pin-dem", "montecarlo"] and "--repair" in suggestion
    assert main([*suggestion[1:], "--quiet"]) == 0  # the suggested command works
    assert sorted(_keys(out)) == _all(2) and not duplicate_keys(_keys(out))
    assert "removed 1 duplicate rows" in capsys.readouterr().err


def test_subset_rerun_summarises_the_subset_and_keeps_the_record(tmp_path, cluster,
                                                                 no_figures):
    out = tmp_path / "mc"
    addr = cluster.scheduler_address
    run_campaign(_spec(3, ("paper", "pd")), out, scheduler=addr, progress=False,
                 summarize=True)
    record = (out / "campaign.json").read_text()
    command = (out / "command.txt").read_text()
    info = run_campaign(_spec(2, ("pd",)), out, scheduler=addr, progress=False,
                        summarize=True)
    assert info["to_run"] == 0
    assert (out / "campaign.json").read_text() == record
    assert (out / "command.txt").read_text() == command
    assert "--trials 3 --controllers paper,pd" in command
    s = json.loads((out / "summary.json").read_text())
    assert s["rows"] == 2 and list(s["controllers"]) == ["pd"]
    assert s["record"] == {"trials": 3, "controllers": ["paper", "pd"]}
    assert "the directory records 3 trials of paper, pd" in (out / "summary.md").read_text()
    worst = sorted(p.name for p in (out / "worst").glob("*.toml"))
    assert worst == ["trial_00000_pd.toml", "trial_00001_pd.toml"]  # no stale paper files
    assert sorted(_keys(out)) == _all(3, ("paper", "pd"))


def test_submission_is_bounded_at_the_largest_trials(tmp_path, cluster, monkeypatch):
    """--trials at its upper bound: the first row comes as soon as one run ends, with a few
    tasks known to the scheduler; Ctrl-C then keeps it (flushed before the cluster closes)."""
    assert isinstance(pending_pairs(_spec(MAX_TRIALS), set()), Iterator)
    seen: list[int] = []

    def stop(self, status, final=False):
        seen.append(len(cluster.scheduler.tasks))
        raise KeyboardInterrupt

    monkeypatch.setattr(runner._Progress, "update", stop)
    out = tmp_path / "mc"
    t0 = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        run_campaign(_spec(MAX_TRIALS), out, scheduler=cluster.scheduler_address,
                     progress=False)
    assert time.perf_counter() - t0 < 20
    assert seen and seen[0] <= runner.WINDOW_PER_WORKER  # one worker: a window of 4
    assert _keys(out) == [(0, "paper")]


def test_window_widens_as_workers_join(tmp_path, monkeypatch):
    monkeypatch.setattr(runner, "WORKER_COUNT_SECONDS", 0.0)
    out = tmp_path / "mc"
    infos: list[dict] = []
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                      dashboard_address="127.0.0.1:0") as c:
        th = threading.Thread(target=lambda: infos.append(run_campaign(
            _spec(8, ("paper", "pd")), out, scheduler=c.scheduler_address, progress=False,
            flush_every=1)))
        th.start()
        deadline = time.monotonic() + 60
        while not part_files(out) and time.monotonic() < deadline:
            time.sleep(0.02)
        c.scale(2)
        th.join(timeout=60)
    assert infos and infos[0]["max_in_flight"] == 2 * runner.WINDOW_PER_WORKER
    assert sorted(_keys(out)) == _all(8, ("paper", "pd"))


def test_lost_scheduler_is_not_a_result_local_cluster(tmp_path, cluster):
    """Close a LocalCluster's scheduler mid-campaign: the run ends with the pairs missing
    (CampaignIncomplete), no row for them; a rerun on another cluster runs each once."""
    out = tmp_path / "mc"
    spec = _spec(12)
    caught: list[BaseException] = []
    doomed = LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                          dashboard_address="127.0.0.1:0")

    def campaign() -> None:
        try:
            run_campaign(spec, out, scheduler=doomed.scheduler_address, progress=False,
                         flush_every=1)
        except BaseException as exc:
            caught.append(exc)

    th = threading.Thread(target=campaign)
    th.start()
    deadline = time.monotonic() + 60
    while not part_files(out) and time.monotonic() < deadline:
        time.sleep(0.02)
    doomed.sync(doomed.scheduler.close)
    th.join(timeout=60)
    try:  # its worker would wait 30 s for the scheduler it lost
        doomed.close(timeout=1)
    except Exception:  # noqa: S110 - a timeout closing a broken cluster
        pass
    assert not th.is_alive()
    assert len(caught) == 1 and isinstance(caught[0], CampaignIncomplete), caught
    kept = _keys(out)
    assert 1 <= len(kept) < 12 and caught[0].missing == 12 - len(kept)
    assert "lost the dask scheduler" in str(caught[0]) and "rerun" in str(caught[0])
    assert {r["status"] for r in read_table(out).to_pylist()} == {"ok"}
    info = run_campaign(spec, out, scheduler=cluster.scheduler_address, progress=False)
    assert info["to_run"] == 12 - len(kept)
    assert sorted(_keys(out)) == _all(12)
    assert {r["status"] for r in read_table(out).to_pylist()} == {"ok"}


def test_task_errors_on_the_cluster_are_resubmitted_never_rows(tmp_path, cluster,
                                                               monkeypatch):
    """A task that errs (the trial's own exceptions are rows, so this is the cluster: a lost
    worker, a comm) is resubmitted; one that keeps erring is left missing, not a row."""
    real = runner.run_trial
    log = tmp_path / "attempts"  # the task is pickled by value: count its calls in a file

    def shaky(base, seed, trial, *args):
        with open(log, "a") as fh:
            fh.write(f"{trial}\n")
        if trial == 1 or log.read_text().split().count("0") == 1:
            raise OSError("connection to the worker lost")
        return real(base, seed, trial, *args)

    monkeypatch.setattr(runner, "run_trial", shaky)
    out = tmp_path / "mc"
    with pytest.raises(CampaignIncomplete, match=r"1 of 2 .* pairs are missing \(1 tasks "
                       r"erred 4 times on the cluster, last OSError: connection"):
        run_campaign(_spec(2), out, scheduler=cluster.scheduler_address, progress=False)
    calls = log.read_text().split()
    assert calls.count("0") == 2 and calls.count("1") == 1 + runner.RESUBMITS
    assert _keys(out) == [(0, "paper")] and read_table(out).to_pylist()[0]["status"] == "ok"


def _wait_file(path: Path, proc: subprocess.Popen, timeout: float = 60) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.is_file() and path.stat().st_size and proc.poll() is None:
            try:
                json.loads(path.read_text())
                return
            except ValueError:
                pass
        time.sleep(0.05)
    raise AssertionError(f"{path} did not appear")


@pytest.mark.slow
def test_sigkill_cli_scheduler_then_rerun_on_a_new_one(tmp_path, no_figures):
    """`dask scheduler` and `dask worker` processes; SIGKILL the scheduler mid-campaign: the
    client exits 2 saying how many pairs are missing, records none of them; on a new
    scheduler the same command runs each missing pair once, and none is a failure."""
    dask = Path(sys.executable).with_name("dask")
    if not dask.is_file():
        pytest.skip("no dask command beside this Python")
    env = {**os.environ, "MPLBACKEND": "Agg"}
    procs: list[subprocess.Popen] = []

    def cluster_up(sf: Path, suggested_worker: bool = False) -> subprocess.Popen:
        sf.unlink(missing_ok=True)
        sched = subprocess.Popen([str(dask), "scheduler", "--host", "127.0.0.1", "--port",
                                  "0", "--no-dashboard", "--scheduler-file", str(sf)],
                                 env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        procs.append(sched)
        _wait_file(sf, sched)
        if suggested_worker:  # what the error of a scheduler without workers suggests
            with pytest.raises(CampaignError, match="no worker joined") as caught:
                run_campaign(_spec(1), tmp_path / "none", scheduler_file=str(sf), timeout=0.5)
            worker = shlex.split(str(caught.value).split("start one: ")[1])
        else:
            worker = ["dask", "worker", "--scheduler-file", str(sf), "--nthreads", "1",
                      "--no-nanny", "--host", "127.0.0.1"]
        procs.append(subprocess.Popen([str(dask), *worker[1:], "--no-dashboard"], env=env,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        return sched

    out = tmp_path / "mc"

    def campaign(sf: Path) -> list[str]:
        return [sys.executable, "-m", "pin_dem.sim.cli", "montecarlo", "paper_disturbed",
                "--trials", "4", "--controllers", "paper,pd", "--duration", "0.2",
                "--seed", "5", "--flush-every", "1", "--quiet", "--scheduler-file", str(sf),
                "--out", str(out)]

    sf = tmp_path / "scheduler.json"
    try:
        sched = cluster_up(sf)
        proc = subprocess.Popen(campaign(sf), env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 90
        while not part_files(out) and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.02)
        assert part_files(out), proc.communicate()
        os.kill(sched.pid, signal.SIGKILL)
        _, err = proc.communicate(timeout=90)
        assert proc.returncode == 2, err
        last = err.strip().splitlines()[-1]
        kept = _keys(out)
        assert last.startswith(f"pin-dem: error: {8 - len(kept)} of 8 (trial, controller) "
                               "pairs are missing (lost the dask scheduler"), last
        assert "Traceback" not in err, err  # one line says what happened
        assert 1 <= len(kept) < 8 and not duplicate_keys(kept)
        assert {r["status"] for r in read_table(out).to_pylist()} == {"ok"}
        for p in procs[1:]:  # the first worker: it would wait for its scheduler
            p.terminate()
            p.wait(timeout=30)
        cluster_up(sf, suggested_worker=True)  # a new scheduler writes the same file
        rerun = shlex.split(last.split("rerun to run the missing ones: ")[1])
        assert rerun[-2:] == ["--scheduler-file", str(sf)]
        assert main([*rerun[1:], "--quiet"]) == 0  # the suggested command, in this process
        keys = _keys(out)
        assert sorted(keys) == _all(4, ("paper", "pd")) and not duplicate_keys(keys)
        assert {r["status"] for r in read_table(out).to_pylist()} == {"ok"}
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.terminate()
                try:
                    p.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    p.kill()


def test_a_part_never_overwrites_another(tmp_path):
    """Two writes with the same sequence number in the same second (a rerun in the same
    process) keep both parts (the second used to replace the first: its rows were lost)."""
    from pin_dem.sim.campaign.table import write_part

    rows = [{"trial": 0, "controller": "paper", "status": "ok"}]
    a = write_part(tmp_path, rows, 0)
    b = write_part(tmp_path, [{**rows[0], "trial": 1}], 0)
    assert a is not None and b is not None and a != b
    assert a.is_file() and b.is_file() and len(part_files(tmp_path)) == 2


def test_a_closed_batched_comm_logs_no_traceback_during_a_campaign():
    """dask logs "Batched Comm Closed" at INFO with a traceback when the scheduler dies
    mid-send (seen once in the SIGKILL test above); the campaign's client quiets that logger
    for the run and restores it afterwards (a fresh interpreter: dask's own log handler)."""
    code = (
        "import logging, distributed\n"
        "from pin_dem.sim.campaign.runner import _quiet_client_log\n"
        "log = logging.getLogger('distributed.batched')\n"
        "before = log.level\n"
        "def closed():\n"
        "    try:\n"
        "        raise ConnectionError('comm closed')\n"
        "    except ConnectionError:\n"
        "        log.info('Batched Comm Closed', exc_info=True)\n"
        "restore = _quiet_client_log()\n"
        "closed()\n"
        "restore()\n"
        "assert log.level == before\n"
        "print('restored', flush=True)\n"
        "closed()\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert "restored" in out.stdout
    # one traceback, the one after the restore (dask logs it again: the check can fail)
    assert out.stderr.count("Traceback") == 1, out.stderr
