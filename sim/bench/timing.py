"""Where the benchmarks look and how they time: the repository paths, CPU time per call
(:func:`time_us`), the median wall time of whole calls (:func:`median_wall`), and the frozen
baseline loop of a source checkout (:func:`baseline_loop`)."""

from __future__ import annotations

import statistics
import sys
import time
import timeit
from collections.abc import Callable
from pathlib import Path
from typing import Any

#: the repository of a source checkout (``sim/bench/`` resolved through the ``pin_dem/sim``
#: symlink); in an installed wheel this is the ``pin_dem`` package folder
REPO = Path(__file__).resolve().parent.parent.parent
SCENARIO_DIR = Path(__file__).resolve().parent.parent / "scenarios"

#: the frozen pre-optimisation loop; it lives in a source checkout only (never installed)
BASELINE_FILE = REPO / "benchmarks" / "baseline_loop.py"
BASELINE_ABSENT = ("the frozen baseline loop (benchmarks/baseline_loop.py) is part of a source "
                   "checkout only; not found here, so its columns are left out")


def time_us(fn: Callable[[], object], repeat: int, budget: float) -> float:
    """Best over ``repeat`` batches of the CPU time per call [us]; each batch ~``budget`` s."""
    fn()
    timer = timeit.Timer(fn, timer=time.thread_time)
    one = max(min(timer.repeat(repeat=3, number=1)), 1e-7)
    number = max(1, int(budget / one))
    return min(timer.repeat(repeat=repeat, number=number)) / number * 1e6


def median_wall(fn: Callable[[], object], repeats: int) -> float:
    """Median wall time [s] of ``repeats`` calls of ``fn`` (whole runs: what a user waits)."""
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return statistics.median(out)


def baseline_loop() -> Callable[[Any], Any] | None:
    """``simulate_baseline(setup)`` of ``benchmarks/baseline_loop.py`` from a source checkout,
    or None where it is absent (an installed wheel: :data:`BASELINE_ABSENT` says so)."""
    if not BASELINE_FILE.is_file():
        return None
    folder = str(BASELINE_FILE.parent)
    if folder not in sys.path:
        sys.path.insert(0, folder)
    from baseline_loop import simulate_baseline  # type: ignore[import-not-found]

    return simulate_baseline  # type: ignore[no-any-return]
