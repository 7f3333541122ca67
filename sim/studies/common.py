"""Shared helpers of the studies: output folder, progress, one-line run summaries."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pin_dem.sim.evaluation.metrics import compute_metrics
from pin_dem.sim.loop.run import simulate as _simulate
from pin_dem.sim.loop.runlog import RunResult
from pin_dem.sim.reporting.figures import plt, save
from pin_dem.sim.reporting.io import atomic_write_json, atomic_write_text
from pin_dem.sim.setup.scenario import Scenario

#: default output root of ``pin-dem study``
STUDY_ROOT = Path("results") / "studies"


def simulate(sc: Scenario, **kwargs: Any) -> RunResult:
    """:func:`sim.loop.run.simulate` for a study: a run stopped by Ctrl-C stops the whole study
    (``simulate`` itself keeps the samples and returns status ``interrupted``)."""
    res = _simulate(sc, **kwargs)
    if res.status == "interrupted":
        raise KeyboardInterrupt
    return res


def progress(enabled: bool, i: int, n: int, label: str) -> None:
    """One progress line per run on stderr."""
    if enabled:
        print(f"[{i + 1}/{n}] {label}", file=sys.stderr, flush=True)


def run_row(res: RunResult) -> dict[str, Any]:
    """The metrics a study table quotes for one run (status and reason first)."""
    m = compute_metrics(res)
    keys = ("status", "reason", "rms_tracking_error_m", "rms_tracking_error_nominal_m",
            "max_tracking_error_m",
            "rms_force_error", "max_force_error", "min_lambda", "min_contact_force_n",
            "pull_fraction", "longest_pull_s", "max_torque_nm", "base_attitude_drift_rad",
            "com_drift_m", "reach_margin_m", "max_distance_across_m", "samples", "sim_time_s")
    return {k: m[k] for k in keys}


def write_study(out: Path, name: str, data: dict[str, Any], figure: Callable[[], plt.Figure],
                table: str | None = None, data_name: str = "summary") -> None:
    """A study's files in ``out`` (made if missing): ``<data_name>.json`` (``data``), the
    Markdown table ``<name>.md`` when given, then the figure ``<name>.png`` and ``.svg``,
    drawn once the data are on disk (a figure that fails loses no run)."""
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / f"{data_name}.json", data)
    if table is not None:
        atomic_write_text(out / f"{name}.md", table)
    save(figure(), out / name)
