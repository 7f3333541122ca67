"""Run one (trial, controller) of a campaign into one table row (the dask task).

The task never raises for a trial's own failure: a run that diverges, loses contact or is
stopped keeps the status ``simulate`` gives it; a trial that raises (bad draw, singular start,
a backend error) is a row with status ``failed`` and the error. The loss of the worker, the
scheduler or a connection is infrastructure, never a row: the runner retries those tasks or
leaves their pairs missing for a rerun.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import socket
import time
from typing import Any

from pin_dem.sim.campaign.sampling import TrialDraw, applied_groups, draw_trial, trial_scenario
from pin_dem.sim.evaluation.metrics import compute_metrics
from pin_dem.sim.loop.run import simulate
from pin_dem.sim.setup.scenario import Scenario

#: string-valued columns of a row (everything else is a number or a flag)
STRING_COLUMNS = ("controller", "status", "reason", "error", "backend", "backend_requested",
                  "backend_note", "worker", "scenario", "variant", "plant", "kind")


def chain_sizes(base: Scenario) -> tuple[int, int]:
    """(bodies of the DEM chain, entries of q) of a scenario's robot."""
    from pin_dem import chain_from_urdf
    from pin_dem.sim.setup.build import resolve_urdf

    chain = chain_from_urdf(resolve_urdf(base.robot.dem))
    return len(chain.bodies), len(base.initial.q)


_TEXT_KEYS = frozenset(("status", "error", "reason", "controller", "scenario"))


def _numeric(metrics: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in metrics.items():
        if key in _TEXT_KEYS:
            continue
        if type(value) is float:  # the usual value: kept as it is (float() of it is it)
            out[key] = value
        elif isinstance(value, bool):
            out[key] = value
        elif isinstance(value, (int, float)):
            out[key] = float(value)
        elif isinstance(value, str):
            out[key] = value
    return out


_WORKER: dict[int, str] = {}


def _worker() -> str:
    """``host:pid`` of the process running the task (asked once per process)."""
    pid = os.getpid()
    if pid not in _WORKER:
        _WORKER[pid] = f"{socket.gethostname()}:{pid}"
    return _WORKER[pid]


def run_trial(base: Scenario, seed: int, trial: int, controller: str, backend: str,
              n_links: int) -> dict[str, Any]:
    """One row: the draw, the flags of what was applied, every metric, status and reason."""
    t0 = time.perf_counter()
    draw: TrialDraw = draw_trial(base.montecarlo, seed, trial, n_links, len(base.initial.q))
    # "backend": what ran the trial (auto's choice, or the Python loop a compiled backend fell
    # back to); the requested one until the run says
    row: dict[str, Any] = {"trial": trial, "controller": controller, "seed": seed,
                           "backend": backend, "backend_requested": backend,
                           "worker": _worker()}
    row.update(draw.columns())
    row.update(applied_groups(base))  # also in a failed row: every row has the same flags
    try:
        sc, applied = trial_scenario(base, draw, controller)
        row.update(applied, kind=sc.controller.kind)
        kwargs: dict[str, Any] = {"backend": backend}
        note = io.StringIO()  # a compiled backend that falls back says so on stderr
        with contextlib.redirect_stderr(note):
            res = simulate(sc, **kwargs)
        row["backend"] = res.backend or backend
        row["backend_note"] = note.getvalue().strip()
        metrics = compute_metrics(res)
        row.update(_numeric(metrics))
        reason = getattr(res, "reason", None) or res.error
        row.update(status=str(res.status), reason=reason or "", error=res.error or "")
    except Exception as exc:  # the trial's own failure: a row, never a lost task
        msg = f"{type(exc).__name__}: {exc}"
        row.update(status="failed", reason=msg, error=msg)
    row["task_wall_time_s"] = time.perf_counter() - t0
    for key, value in row.items():  # values replaced in place: the keys stay as they are
        if isinstance(value, float) and not math.isfinite(value):
            row[key] = math.nan
    return row
