"""The report of ``pin-dem bench``: its sections (:data:`SECTIONS`, in the order they run),
:func:`run` (the whole report, a JSON-ready dict) and :func:`tables` (the console text)."""

from __future__ import annotations

import os
import platform
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from pin_dem.sim.bench import (
    breakdown,
    closed_loop,
    compiled,
    external,
    floor,
    mujoco_compiled,
    names,
    plants,
    queries,
    scaling,
    setup,
    sm_campaign,
    speed,
    trials,
)
from pin_dem.sim.bench.loops import LOOPS
from pin_dem.sim.bench.names import DEFAULT_DIR


@dataclass(frozen=True)
class Run:
    """What every section's measurement is given."""

    quick: bool
    repeat: int  #: batches of :func:`~pin_dem.sim.bench.timing.time_us`
    budget: float  #: seconds per batch
    out: Path  #: folder of the figures


@dataclass(frozen=True)
class Section:
    """One section of the report: its measurement, its console table, whether a bare
    ``pin-dem bench`` runs it (the others take ``--only``) and what stderr says it does."""

    measure: Callable[[Run], Any]
    table: Callable[[Any], str]
    default: bool
    label: str


def _scaling(r: Run) -> list[dict[str, Any]]:
    rows = scaling.bench_scaling([2, 6] if r.quick else list(range(2, 13)), r.repeat, r.budget)
    scaling.plot_scaling(rows, r.out)  # before the speed section, which refers to the figure
    return rows


SECTIONS: dict[str, Section] = {
    "queries": Section(lambda r: queries.bench_queries(r.repeat, r.budget), queries.table,
                       True, "queries"),
    "closed_loop": Section(lambda r: closed_loop.bench_closed_loop(
        0.05 if r.quick else 1.0, 1 if r.quick else 5), closed_loop.table, True, "closed loop"),
    "floor": Section(lambda r: floor.bench_floor(r.repeat, r.budget), floor.table, True,
                     "floor"),
    "external": Section(lambda r: external.bench_external(r.repeat, r.budget), external.table,
                        True, "MuJoCo, roboticstoolbox"),
    "scaling": Section(_scaling, scaling.table, True, "scaling"),
    "trials": Section(lambda r: trials.bench_trials(2 if r.quick else 8,
                                                    0.05 if r.quick else None),
                      trials.table, True, "trials"),
    "breakdown": Section(lambda r: breakdown.bench_breakdown(r.quick), breakdown.table, False,
                         "where a period of the Python loop goes"),
    "plants": Section(lambda r: plants.bench_plants(r.quick), plants.table, False,
                      "the pressing case on the DEM, SM and MuJoCo plants"),
    "compiled": Section(lambda r: compiled.bench_compiled(r.quick), compiled.table, False,
                        "the compiled path"),
    "setup": Section(lambda r: setup.bench_setup(r.quick), setup.table, False,
                     "a compiled run's setup: scenario, models, controller, loop, noise"),
    "mujoco_compiled": Section(lambda r: mujoco_compiled.bench_mujoco_compiled(r.quick),
                               mujoco_compiled.table, False,
                               "the MuJoCo loop with the compiled controller"),
    "sm_campaign": Section(lambda r: sm_campaign.bench_sm_campaign(r.quick),
                           sm_campaign.table, False,
                           "campaigns on the SM plant, compiled and Python (minutes)"),
    "speed": Section(lambda r: speed.bench_speed(r.quick, r.out), speed.table, False,
                     "the speed targets (minutes: campaigns and pin-dem paper)"),
}
DEFAULT_SECTIONS = tuple(k for k, s in SECTIONS.items() if s.default)
if tuple(SECTIONS) != names.SECTION_NAMES or DEFAULT_SECTIONS != names.DEFAULT_SECTIONS:
    raise ImportError("pin_dem.sim.bench.names does not list the sections of "
                      "pin_dem.sim.bench.report")  # pragma: no cover - a developer's slip


def run(quick: bool = False, sections: tuple[str, ...] | None = None,
        out: Path = DEFAULT_DIR) -> dict[str, Any]:
    """The report of ``sections`` (default :data:`DEFAULT_SECTIONS`), in the order of
    :data:`SECTIONS`; figures under ``out``."""
    sec = sections or DEFAULT_SECTIONS
    unknown = [s for s in sec if s not in SECTIONS]
    if unknown:
        raise ValueError(f"unknown bench section {unknown[0]!r} (choose from "
                         f"{', '.join(SECTIONS)})")
    repeat, budget = (2, 2e-3) if quick else (7, 5e-2)
    ctx = Run(quick, repeat, budget, Path(out))
    report: dict[str, Any] = {"meta": {
        "quick": quick, "python": platform.python_version(), "pinocchio": pin.__version__,
        "numpy": np.__version__, "machine": platform.machine(), "cpus": os.cpu_count(),
        "loadavg": os.getloadavg() if hasattr(os, "getloadavg") else None,
        "statistic": "best over repeats of the CPU time (thread_time) per call or period",
        "loops": {e.name: e.description for e in LOOPS.values()}}}
    for name, section in SECTIONS.items():
        if name in sec:
            print(f"{section.label} ...", file=sys.stderr, flush=True)
            report[name] = section.measure(ctx)
    if "scaling" in report:
        report["figures"] = [str(ctx.out / "scaling.png"), str(ctx.out / "scaling.svg")]
    return report


def tables(report: dict[str, Any]) -> str:
    """The console tables of a report, one block per section, blank lines between."""
    return "\n\n".join(SECTIONS[name].table(report[name]) for name in SECTIONS
                       if name in report)
