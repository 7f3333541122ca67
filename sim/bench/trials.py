"""The ``trials`` section: ``paper_disturbed`` trials (build + run) per second with 1 and 2
processes."""

from __future__ import annotations

import sys
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from pin_dem.sim.loop.run import simulate
from pin_dem.sim.setup.build import build
from pin_dem.sim.setup.scenario import load_scenario


def _trial(args: tuple[str, float | None]) -> int:
    name, duration = args
    sc = load_scenario(name)
    if duration is not None:
        sc = sc.replace(sim={"duration": duration})
    return simulate(build(sc)).log.count


def bench_trials(count: int, duration: float | None,
                 processes: tuple[int, ...] = (1, 2)) -> list[dict[str, Any]]:
    """paper_disturbed trials (build + simulate) per second, wall clock, per process count."""
    import multiprocessing as mp

    rows = []
    ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
    for p in processes:
        with ProcessPoolExecutor(p, mp_context=ctx) as ex:
            list(ex.map(_trial, [("paper_disturbed", 0.01)] * p))  # warm the workers
            t0 = time.perf_counter()
            samples = sum(ex.map(_trial, [("paper_disturbed", duration)] * count))
            wall = time.perf_counter() - t0
        rows.append({"processes": p, "trials": count, "wall_s": wall,
                     "trials_per_s": count / wall, "samples": samples})
        print(f"  {p} process(es): {count / wall:.2f} trials/s", file=sys.stderr)
    return rows



def table(rows: list[dict[str, Any]]) -> str:
    """The console lines of :func:`bench_trials`."""
    return "\n".join(f"{r['processes']} process(es): {r['trials_per_s']:.2f} trials/s "
                     f"({r['trials']} paper_disturbed trials)" for r in rows)
