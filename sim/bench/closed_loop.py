"""The ``closed_loop`` section: us per control period of every shipped scenario for every
registered loop (:mod:`pin_dem.sim.bench.loops`), with the ratio to ``python``."""

from __future__ import annotations

import math
import sys
import time
from functools import partial
from typing import Any

from pin_dem.sim.bench.loops import LOOPS, LoopEntry
from pin_dem.sim.bench.timing import SCENARIO_DIR
from pin_dem.sim.setup.build import build
from pin_dem.sim.setup.scenario import load_scenario


def _per_period(entry: LoopEntry, scenario: Any) -> float:
    """us per period of one run; NaN when the entry does not run this plant (the frozen
    baseline has no copy of the MuJoCo plant)."""
    from pin_dem.sim.loop.compiled import CompiledPathUnavailable

    # time the loop on the bilateral plant: a one-sided scenario may stop at its first
    # pulling sample (paper_force at 2 ms: an outcome, not a cost)
    setup = build(scenario.replace(contact={"unilateral": False}))
    try:
        run = entry.prepare(setup) if entry.prepare is not None else partial(entry.run, setup)
        t0 = time.thread_time()
        res = run()
    except (NotImplementedError, CompiledPathUnavailable):
        return math.nan
    cpu = time.thread_time() - t0
    # a run that ends in an outcome (degraded: beyond the tolerances; contact_lost: a real
    # contact, e.g. MuJoCo's, that separates) still costs what its logged periods cost; an
    # error or divergence is a broken benchmark
    if res.status not in ("ok", "degraded", "contact_lost"):
        raise RuntimeError(f"{entry.name} on {scenario.name}: {res.error}")
    return 1e6 * cpu / res.log.count


def _has_mujoco() -> bool:
    try:
        import mujoco  # noqa: F401
    except ImportError:
        return False
    return True


def bench_closed_loop(duration: float | None, repeat: int,
                      loops: list[str] | None = None) -> list[dict[str, Any]]:
    """us per period of each shipped scenario and registered loop (interleaved repeats)."""
    names = loops or list(LOOPS)
    rows = []
    for path in sorted(SCENARIO_DIR.glob("*.toml")):
        sc = load_scenario(path.stem)
        if duration is not None:
            sc = sc.replace(sim={"duration": duration})
        if sc.plant_kind == "mujoco" and not _has_mujoco():
            from pin_dem.install import install_hint

            print(f"  {path.stem}: skipped (MuJoCo plant: mujoco is not installed; "
                  f"{install_hint('mujoco')})", file=sys.stderr)
            continue
        best = {n: math.inf for n in names}
        for _ in range(repeat):
            for n in names:
                us = _per_period(LOOPS[n], sc)
                best[n] = us if math.isnan(us) else min(best[n], us)
        for n in names:
            if math.isnan(best[n]):
                continue  # not available for this plant
            rows.append({"scenario": path.stem, "loop": n, "us_per_period": best[n],
                         "ratio_to_python": best[n] / best["python"] if "python" in best
                         else None})
        print(f"  {path.stem}: " + ", ".join(f"{n} {best[n]:.1f} us" for n in names
                                               if not math.isnan(best[n])), file=sys.stderr)
    return rows



def table(rows: list[dict[str, Any]]) -> str:
    """The console table of :func:`bench_closed_loop`."""
    out = [f"{'scenario':<20} {'loop':<18} {'us/period':>10} {'/ python':>9}"]
    out += [f"{r['scenario']:<20} {r['loop']:<18} {r['us_per_period']:>10.1f} "
            f"{r['ratio_to_python']:>9.2f}" for r in rows]
    return "\n".join(out)
