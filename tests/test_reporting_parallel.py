"""The paper job's output writing: the run directories written over worker processes are the
ones written one after the other; the CSV writer is numpy's savetxt; the vectorised lift of
the trajectory figure is the per-sample one."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest

from pin_dem.sim.loop.run import simulate
from pin_dem.sim.reporting import parallel
from pin_dem.sim.reporting.figures import lift_all
from pin_dem.sim.reporting.outputs import CSV_LOGS, trajectory_csv
from pin_dem.sim.setup.scenario import load_scenario

#: files whose bytes do not depend on when they were written (the figures carry a date)
SAME = ("trajectory.csv", "plant.urdf", "model.urdf", "config.json")


@pytest.fixture(scope="module")
def runs():
    out = {}
    for name in ("paper_nominal", "paper_disturbed", "paper_nominal_sm"):
        out[name] = simulate(load_scenario(name).replace(sim={"duration": 0.1}))
    return out


def _metrics_without_timing(m: dict) -> dict:
    return {k: v for k, v in m.items() if k not in ("wall_time_s", "real_time_factor",
                                                     "us_per_control_period")}


@pytest.mark.skipif(not parallel.can_fork(), reason="writes over forked processes")
def test_workers_write_what_one_process_writes(runs, tmp_path: Path) -> None:
    pick = {nm: runs[nm] for nm in ("paper_nominal", "paper_nominal_sm")}  # DEM and SM
    items = {w: [(nm, r, tmp_path / str(w) / nm, f"title {nm}") for nm, r in pick.items()]
             for w in (1, 2)}
    seq = parallel.write_runs(items[1], workers=1)
    par = parallel.write_runs(items[2], workers=2)
    assert list(par) == list(seq) == list(pick)  # the order given
    for nm in pick:
        assert par[nm]["status"] == seq[nm]["status"] == pick[nm].status
        assert json.dumps(par[nm], sort_keys=True, default=str) == json.dumps(
            seq[nm], sort_keys=True, default=str)
        a, b = tmp_path / "1" / nm, tmp_path / "2" / nm
        assert sorted(p.name for p in a.iterdir()) == sorted(p.name for p in b.iterdir())
        for f in SAME:
            assert (a / f).read_bytes() == (b / f).read_bytes(), (nm, f)
        for f in ("trajectory.png", "trajectory.svg", "force.png", "force.svg"):
            assert (b / f).stat().st_size > 10_000
        ma, mb = (json.loads((d / "metrics.json").read_text()) for d in (a, b))
        assert _metrics_without_timing(ma) == _metrics_without_timing(mb)
    assert not any(p.name.startswith(".") for p in (tmp_path / "2").iterdir())


@pytest.mark.skipif(not parallel.can_fork(), reason="writes over forked processes")
def test_a_run_that_cannot_be_written_fails_alone(runs, tmp_path: Path) -> None:
    """A run directory under a file cannot be written: that run is ``failed`` with the
    reason, the others are written."""
    (tmp_path / "blocker").write_text("a file, not a folder")
    items = [("a", runs["paper_nominal"], tmp_path / "a", None),
             ("bad", runs["paper_disturbed"], tmp_path / "blocker" / "bad", None),
             ("c", runs["paper_nominal_sm"], tmp_path / "c", None)]
    done = parallel.write_runs(items, workers=2)
    assert done["bad"]["status"] == "failed"
    assert "writing outputs" in done["bad"]["error"] and "blocker" in done["bad"]["error"]
    assert done["a"]["status"] == "ok" and (tmp_path / "a" / "run.json").is_file()
    assert done["c"]["status"] == "ok" and (tmp_path / "c" / "run.json").is_file()


@pytest.mark.skipif(not parallel.can_fork(), reason="writes over forked processes")
def test_ctrl_c_finishes_the_directories_being_written(runs, tmp_path: Path) -> None:
    """Ctrl-C while the workers write (raised here in the parent's own work): the directories
    being written are finished and reported, the rest are not started, none is half
    written, and KeyboardInterrupt reaches the caller."""
    items = [(f"r{i}", runs["paper_nominal"], tmp_path / f"r{i}", None) for i in range(5)]

    def ctrl_c() -> None:
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt) as info:
        parallel.write_runs(items, workers=2, meanwhile=ctrl_c)
    done = info.value.done  # type: ignore[attr-defined]
    written = sorted(p.name for p in tmp_path.iterdir())
    assert written == sorted(done)  # nothing hidden, nothing half written
    for label in done:
        assert done[label]["status"] == "ok" and (tmp_path / label / "run.json").is_file()
    assert len(done) < len(items)


def test_csv_is_what_savetxt_writes(runs) -> None:
    """Same bytes as np.savetxt(fmt="%.12g", delimiter=","), also with NaN and infinities
    (a diverged run's last rows)."""
    res = runs["paper_disturbed"]
    L = res.log.trimmed()
    cols = [c for c in res.log.columns() if c[1] == "t" or c[1] in CSV_LOGS]

    def reference() -> str:
        table = np.column_stack([L[name][:, i] for _, name, i in cols])
        buf = io.StringIO()
        buf.write(",".join(c[0] for c in cols) + "\n")
        np.savetxt(buf, table, delimiter=",", fmt="%.12g")
        return buf.getvalue()

    assert trajectory_csv(res) == reference()
    res.log.data["q"][3, 0] = np.nan  # the log's storage, as a failed run leaves it
    res.log.data["v"][4, 1] = -np.inf
    res.log.data["tau"][5, 0] = 1e300
    try:
        L = res.log.trimmed()
        text = trajectory_csv(res)
        assert text == reference() and ",nan," in text and "-inf" in text
    finally:
        runs.pop("paper_disturbed")  # changed: no later test may use it


@pytest.mark.parametrize("name, constraint", [
    ("paper_nominal", {}),  # line
    ("paper_nominal", {"kind": "circle", "normal": (-1.0, -1.0), "radius": 0.3}),
    ("ur5_press", {}),  # a plane inside a task vector with orientation rows
])
def test_lift_of_the_figure_is_the_per_sample_lift(name, constraint) -> None:
    sc = load_scenario(name).replace(sim={"duration": 0.02})
    res = simulate(sc.replace(constraint=constraint) if constraint else sc, backend="python")
    con, n_u = res.setup.constraint, res.setup.nominal.n_u
    L = res.log.trimmed()
    rng = np.random.default_rng(3)
    x1 = L["x1"][0] + 0.01 * rng.standard_normal((40, con.r))  # about the run's start
    guess = np.tile(L["p"][0, n_u:][list(con.x2_index)], (40, 1))
    want = np.array([con.lift(x, guess[k]) for k, x in enumerate(x1)])
    np.testing.assert_allclose(lift_all(con, x1, guess), want, rtol=0, atol=1e-14)


@pytest.mark.skipif(not parallel.can_fork(), reason="writes over forked processes")
def test_paper_job_stopped_while_writing_keeps_what_was_written(tmp_path: Path,
                                                                monkeypatch) -> None:
    """Ctrl-C in the paper job while its run directories are written (here: in the work
    the parent does meanwhile): the summary and the table list the directories written, the
    summary says interrupted, and the interruption reaches the caller."""
    from pin_dem.sim.reporting import paper

    short = [j for j in paper.jobs("all", duration=0.05)
             if j.label in ("nominal", "disturbed", "sm_nominal")]
    monkeypatch.setattr(paper, "jobs", lambda *a, **k: short)

    def ctrl_c(*_: object) -> dict:
        import time

        t0 = time.monotonic()  # once a worker has written one directory
        while not any(tmp_path.glob("*/run.json")) and time.monotonic() - t0 < 120:
            time.sleep(0.05)
        raise KeyboardInterrupt

    monkeypatch.setattr(paper, "_comparisons", ctrl_c)
    with pytest.raises(KeyboardInterrupt):
        paper.run_paper("all", out=tmp_path, sweep=False, progress=False, workers=2)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["interrupted"] is True
    written = sorted(p.name for p in tmp_path.iterdir() if p.is_dir())
    assert written and sorted(summary["runs"]) == written
    assert set(written) <= {j.label for j in short}
    assert all((tmp_path / label / "run.json").is_file() for label in written)
    table = (tmp_path / "metrics_table.md").read_text()
    assert all(f"| {label} |" in table for label in written)
