"""``pin-dem bench``: what a period, a query, a run, a campaign and ``pin-dem paper`` cost,
against raw Pinocchio, MuJoCo, the Robotics Toolbox and the frozen baseline loop, all
measured in one run (ratios mean something on a busy machine). The one home of the
project's benchmark code; the scripts of ``benchmarks/`` in a source checkout are thin
wrappers around it (``benchmarks/README.md``).

Sections of the report, one module each (``--json FILE`` writes it whole, the console gets
tables; ``--only SECTION ...`` picks; :data:`~pin_dem.sim.bench.report.SECTIONS`):

- ``queries`` (:mod:`~pin_dem.sim.bench.queries`): every ``pin_dem`` dynamics query beside
  the raw Pinocchio calls it wraps and the same math written inline in plain numpy.
- ``closed_loop`` (:mod:`~pin_dem.sim.bench.closed_loop`): microseconds per control period
  of every shipped scenario for every registered loop (:func:`register_loop`: ``python``,
  its clear twin ``python_reference``, the frozen pre-issue-11 loop ``baseline`` when run
  from a source checkout, the compiled backends with the ``[fast]`` extra), with the ratio
  to ``python``.
- ``floor`` (:mod:`~pin_dem.sim.bench.floor`): the raw Pinocchio calls one period of
  ``paper_disturbed`` needs, timed alone.
- ``external`` (:mod:`~pin_dem.sim.bench.external`): MuJoCo and roboticstoolbox-python on
  the same robots, each checked against Pinocchio before it is timed.
- ``scaling`` (:mod:`~pin_dem.sim.bench.scaling`): cost per period against the number of
  joints (2 to 12); a figure (PNG + SVG) and ``scaling.json`` under ``results/bench``.
- ``trials`` (:mod:`~pin_dem.sim.bench.trials`): paper_disturbed trials per second with 1
  and 2 processes.

Run only when asked for (``--only``), being longer or narrower:

- ``speed`` (:mod:`~pin_dem.sim.bench.speed`): the project's speed targets beside their
  measured values and the frozen baseline loop, "met" or "not met" (minutes).
- ``compiled`` (:mod:`~pin_dem.sim.bench.compiled`): the compiled path's period, bare chunk
  calls and batched trials.
- ``mujoco_compiled`` (:mod:`~pin_dem.sim.bench.mujoco_compiled`): the MuJoCo plant's loop,
  the Python controller against the compiled one.
- ``breakdown`` (:mod:`~pin_dem.sim.bench.breakdown`): where a period of the Python loop
  goes, beside its clear twin.
- ``plants`` (:mod:`~pin_dem.sim.bench.plants`): the pressing case on the DEM, SM and MuJoCo
  plants.

Timings of calls and periods are per-call CPU time of this thread (``time.thread_time``),
best of the repeats: on a shared machine wall time mostly measures the neighbours. Whole runs,
campaigns and commands are wall time (what a user waits), medians. Benchmarks are never
asserted in the tests (``--quick`` is the suite's smoke test).
"""

from __future__ import annotations

import importlib
from typing import Any

#: public name -> the module of this package that defines it (loaded on first use, so that
#: the command line can list the sections without importing MuJoCo, dask or the loops)
_EXPORTS = {
    "bench_closed_loop": "closed_loop",
    "bench_mujoco": "external",
    "bench_rtb": "external",
    "mjcf_from_pinocchio": "external",
    "bench_floor": "floor",
    "LOOPS": "loops",
    "LoopEntry": "loops",
    "register_loop": "loops",
    "QUERY_MODELS": "queries",
    "bench_queries": "queries",
    "inline_calls": "queries",
    "query_calls": "queries",
    "SECTIONS": "report",
    "run": "report",
    "tables": "report",
    "DEFAULT_SECTIONS": "names",
    "bench_scaling": "scaling",
    "plot_scaling": "scaling",
    "DEFAULT_DIR": "names",
    "REPO": "timing",
    "SCENARIO_DIR": "timing",
    "time_us": "timing",
    "bench_trials": "trials",
}

__all__ = ["DEFAULT_DIR", "DEFAULT_SECTIONS", "LOOPS", "LoopEntry", "QUERY_MODELS", "REPO",
           "SCENARIO_DIR", "SECTIONS", "bench_closed_loop", "bench_floor", "bench_mujoco",
           "bench_queries", "bench_rtb", "bench_scaling", "bench_trials", "inline_calls",
           "mjcf_from_pinocchio", "plot_scaling", "query_calls", "register_loop", "run",
           "tables", "time_us"]


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(f"pin_dem.sim.bench.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module 'pin_dem.sim.bench' has no attribute {name!r}")
