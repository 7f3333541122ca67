"""The ``plants`` section: microseconds per 1 ms control period of the pressing case
(``paper_force_mujoco``) on the MuJoCo plant, next to the same case on the DEM and SM plants,
measured in one process, the Python loop on all three (so that the plants compare).

``us_per_period`` is the wall time of ``simulate`` over its samples (as metrics.json reports
it), best of interleaved rounds; ``plant_step_us`` replays the logged torques through a fresh
plant and times ``plant.step`` + ``plant.output`` alone (the MuJoCo plant: one RK4 ``mj_step``
of 1 ms, one ``mj_forward`` for the contact force at the sampling instant, the state maps,
the SM plant's sensors; the constrained plants: one RK4 step of 1 ms with four KKT solves).
Needs MuJoCo (a note without it).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from pin_dem.sim.evaluation.outcome import FINISHED
from pin_dem.sim.loop.run import simulate
from pin_dem.sim.setup.build import build
from pin_dem.sim.setup.scenario import load_scenario

PLANTS = ("dem", "sm", "mujoco")


def measure_once(kind: str, duration: float) -> tuple[float, float]:
    """(us per period of simulate, us of plant step + output) of one run on ``kind``."""
    from pin_dem.sim.studies.mujoco import on_plant

    sc = on_plant(load_scenario("paper_force_mujoco"), kind).replace(
        sim={"duration": duration})
    res = simulate(build(sc), backend="python")
    if res.status not in FINISHED:  # timed runs must reach their end; degraded still counts
        raise RuntimeError(f"benchmark run failed on {kind}: {res.status}: {res.reason}")
    taus = res.log.trimmed()["tau"]
    plant = build(sc).plant
    dt = sc.sim.dt_control
    t0 = time.perf_counter()
    for tau in taus[:-1]:
        plant.output()
        plant.step(tau, dt, sc.sim.substeps)
    plant_us = 1e6 * (time.perf_counter() - t0) / max(len(taus) - 1, 1)
    return 1e6 * res.wall_time / res.log.count, plant_us


def bench_plants(quick: bool = False) -> dict[str, Any]:
    """Best of the rounds, each round running every plant once (interleaved, so that a busy
    machine slows all three alike)."""
    try:
        import mujoco
    except ImportError:
        from pin_dem.install import install_hint

        return {"available": False,
                "reason": f"mujoco is not installed ({install_hint('mujoco')})"}
    duration, repeats = (0.2, 1) if quick else (2.0, 5)
    rows = {k: {"us_per_period": np.inf, "plant_step_us": np.inf} for k in PLANTS}
    for _ in range(repeats):
        for kind in PLANTS:
            sim_us, plant_us = measure_once(kind, duration)
            rows[kind]["us_per_period"] = min(rows[kind]["us_per_period"], sim_us)
            rows[kind]["plant_step_us"] = min(rows[kind]["plant_step_us"], plant_us)
    return {"available": True, "scenario": "paper_force_mujoco", "duration_s": duration,
            "repeats": repeats, "mujoco": mujoco.__version__,
            "results": [{"plant": k, **v} for k, v in rows.items()]}


def table(out: dict[str, Any]) -> str:
    """A Markdown table of :func:`bench_plants`."""
    if not out["available"]:
        return f"plants: not run ({out['reason']})"
    dem = next(r["us_per_period"] for r in out["results"] if r["plant"] == "dem")
    lines = ["| plant | us per control period (simulate) | plant step + output [us] | "
             "ratio to DEM |", "|---|---|---|---|"]
    lines += [f"| {r['plant']} | {r['us_per_period']:.0f} | {r['plant_step_us']:.0f} | "
              f"{r['us_per_period'] / dem:.2f} |" for r in out["results"]]
    return "\n".join(lines)
