"""Write a run directory: trajectory.csv, plant.urdf, model.urdf, config.json, metrics.json,
the figures and, last, run.json (the list of the run's files).

A run directory is always one whole run: the files are written into a hidden sibling folder
(``.NAME.partial-*``) that replaces ``NAME`` only once every file is there, so an interrupted
rerun leaves the earlier run as it was, and a rerun leaves no file of the earlier run behind.
"""

from __future__ import annotations

import functools
import json
import os
import platform
import shutil
import tempfile
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from pin_dem import chain_to_urdf
from pin_dem.sim.evaluation.criterion import hinf_criterion
from pin_dem.sim.evaluation.metrics import compute_metrics
from pin_dem.sim.loop.runlog import RunResult
from pin_dem.sim.reporting.figures import force_figure, paper_figure, save
from pin_dem.sim.reporting.io import (
    OutputPathError,
    _umask,
    atomic_write_json,
    atomic_write_text,
    check_run_dir,
)

#: log entries that go to the CSV (Xi, the regressor, is large and kept out)
CSV_LOGS = ("q", "v", "tau", "taud", "lam", "lamd", "x1", "x1d", "phi", "theta_norm", "p",
            "pdot", "s_tilde", "det_j", "q_dem")


def versions() -> dict[str, str]:
    """Versions of the packages a result depends on."""
    return dict(_versions())


@functools.lru_cache(maxsize=1)
def _versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for pkg in ("pin-dem", "pin", "numpy", "scipy", "yourdfpy", "matplotlib"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "not installed"
    return out


def trajectory_csv(res: RunResult) -> str:
    """The per-sample logs as CSV text (``%.12g``), one row per controller sample."""
    L = res.log.trimmed()
    cols = [c for c in res.log.columns() if c[1] == "t" or c[1] in CSV_LOGS]
    table = np.column_stack([L[name][:, i] for _, name, i in cols]) if L["t"].size else \
        np.zeros((0, len(cols)))
    head = ",".join(c[0] for c in cols) + "\n"
    if not table.shape[0]:
        return head
    # what np.savetxt(fmt="%.12g", delimiter=",") writes, one format over all rows at once
    # (tests/test_reporting_parallel.py holds the two equal)
    row = ",".join(["%.12g"] * table.shape[1]) + "\n"
    return head + "".join([row % tuple(r) for r in table.tolist()])


def write_run(res: RunResult, out: Path, title: str | None = None,
              criterion: bool = True) -> dict[str, Any]:
    """Write every output of ``res`` into the run directory ``out`` (replacing an earlier
    run there as a whole, see the module docstring); return the metrics."""
    out = Path(out)
    check_run_dir(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.partial-"))
    try:
        os.chmod(stage, 0o777 & ~_umask())
        metrics = _write_files(res, stage, title, criterion)
        _replace_dir(stage, out)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
    return metrics


def _replace_dir(stage: Path, out: Path) -> None:
    """Move the finished ``stage`` to ``out``; an earlier run at ``out`` goes as a whole."""
    if not out.exists():
        os.replace(stage, out)
        return
    old = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.old-"))
    os.replace(out, old / "run")  # out is now absent for an instant, never mixed
    try:
        os.replace(stage, out)
    except BaseException:
        os.replace(old / "run", out)
        raise
    finally:
        shutil.rmtree(old, ignore_errors=True)


def _write_files(res: RunResult, out: Path, title: str | None,
                 criterion: bool) -> dict[str, Any]:
    atomic_write_text(out / "trajectory.csv", trajectory_csv(res))
    setup = res.setup
    plant_chain = setup.sm_chain if setup.sm_chain is not None else setup.plant_chain
    atomic_write_text(out / "plant.urdf", chain_to_urdf(plant_chain, comment=(
        f"plant of scenario {res.scenario.name} ({res.scenario.plant_kind}), uncertainty "
        "applied")))
    atomic_write_text(out / "model.urdf", chain_to_urdf(setup.nominal_chain, comment=(
        f"controller's nominal model for scenario {res.scenario.name}")))
    config = {"scenario": res.scenario.to_dict(), "seed": res.scenario.seed,
              "backend": {"requested": getattr(res, "backend_requested", "python"),
                          "used": getattr(res, "backend", "python"),
                          "note": getattr(res, "backend_note", "")},
              "versions": versions()}
    atomic_write_json(out / "config.json", config)
    crit = hinf_criterion(res) if criterion and res.log.count > 4 else {}
    metrics = compute_metrics(res, crit)
    atomic_write_json(out / "metrics.json", metrics)
    contact = getattr(setup.plant, "contact_events", None)
    if contact is not None:  # one-sided surface: the event list next to the metrics
        atomic_write_json(out / "contact_events.json", {"events": contact()})
    label = title or res.scenario.name
    save(paper_figure(res, label), out / "trajectory", tight=False)  # fixed layouts
    save(force_figure(res, label), out / "force", tight=False)
    files = sorted(p.name for p in out.iterdir() if not p.name.startswith("."))
    atomic_write_json(out / RUN_MARK, {"files": files, "status": metrics["status"],
                                       "scenario": res.scenario.name})
    return metrics


#: the file a run directory gets last: the names of its files (a folder without it, or with
#: one of those files missing, is not a whole run)
RUN_MARK = "run.json"


def check_whole_run(out: Path) -> str | None:
    """``None`` when ``out`` is one whole run, else one line saying what is wrong with it.

    Raises :class:`OutputPathError` when ``run.json`` names a file that is missing.
    """
    out = Path(out)
    mark = out / RUN_MARK
    if not mark.is_file():
        if not any((out / f).exists() for f in ("config.json", "trajectory.csv")):
            return None  # not a run at all: the reader says what is missing
        return (f"'{out}' has no {RUN_MARK}: it may be incomplete (written by an earlier "
                "pin-dem version, or put together by hand)")
    try:
        files = json.loads(mark.read_text())["files"]
    except (json.JSONDecodeError, KeyError, TypeError) as exc:
        raise OutputPathError(str(mark), f"not a run's {RUN_MARK} ({exc})") from exc
    missing = [f for f in files if not (out / f).is_file()]
    if missing:
        raise OutputPathError(str(out), f"incomplete run folder: {', '.join(missing)} "
                              f"missing (listed in {RUN_MARK})")
    return None


def read_metrics(out: Path) -> dict[str, Any]:
    """metrics.json of a run directory."""
    return json.loads((Path(out) / "metrics.json").read_text())
