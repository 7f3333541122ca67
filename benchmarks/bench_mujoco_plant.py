"""Microseconds per 1 ms control period of the pressing case (``paper_force_mujoco``) on the
MuJoCo plant, next to the same case on the DEM and SM plants, measured in one process.

    python benchmarks/bench_mujoco_plant.py          # ~30 s: results/bench/mujoco_plant.json
    python benchmarks/bench_mujoco_plant.py --quick  # a few seconds, for the smoke test

``us_per_period`` is the wall time of ``sim.loop.run.simulate`` over its samples (as metrics.json
reports it), best of 5 interleaved rounds; ``plant_step_us`` replays the logged torques
through a fresh plant and times ``plant.step`` + ``plant.output`` alone (the MuJoCo plant: one
RK4 ``mj_step`` of 1 ms, one ``mj_forward`` for the contact force at the sampling instant, the
state maps, the SM plant's sensors; the constrained plants: one RK4 step of 1 ms with four KKT
solves).
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

from pin_dem.sim.evaluation.outcome import FINISHED
from pin_dem.sim.loop.run import simulate
from pin_dem.sim.setup.build import build
from pin_dem.sim.setup.scenario import load_scenario
from pin_dem.sim.studies.mujoco import on_plant

REPO = Path(__file__).resolve().parent.parent
DEFAULT_OUTPUT = REPO / "results" / "bench" / "mujoco_plant.json"
PLANTS = ("dem", "sm", "mujoco")


def measure_once(kind: str, duration: float) -> tuple[float, float]:
    """(us per period of simulate, us of plant step + output) of one run on ``kind``."""
    sc = on_plant(load_scenario("paper_force_mujoco"), kind).replace(
        sim={"duration": duration})
    res = simulate(build(sc))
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


def measure(duration: float, repeats: int) -> dict[str, dict[str, float]]:
    """Best of ``repeats`` rounds, each round running every plant once (interleaved, so that
    a busy machine slows all three alike)."""
    rows = {k: {"us_per_period": np.inf, "plant_step_us": np.inf} for k in PLANTS}
    for _ in range(repeats):
        for kind in PLANTS:
            sim_us, plant_us = measure_once(kind, duration)
            rows[kind]["us_per_period"] = min(rows[kind]["us_per_period"], sim_us)
            rows[kind]["plant_step_us"] = min(rows[kind]["plant_step_us"], plant_us)
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="short runs, one repeat")
    ap.add_argument("-o", "--output", type=Path, default=DEFAULT_OUTPUT)
    args = ap.parse_args(argv)
    duration, repeats = (0.2, 1) if args.quick else (2.0, 5)
    rows = measure(duration, repeats)
    dem = rows["dem"]["us_per_period"]
    print("| plant | us per control period (simulate) | plant step + output [us] | "
          "ratio to DEM |")
    print("|---|---|---|---|")
    for kind, r in rows.items():
        print(f"| {kind} | {r['us_per_period']:.0f} | {r['plant_step_us']:.0f} | "
              f"{r['us_per_period'] / dem:.2f} |")
    import mujoco

    report = {"meta": {"quick": args.quick, "duration_s": duration, "repeats": repeats,
                       "python": platform.python_version(), "mujoco": mujoco.__version__,
                       "machine": platform.machine()},
              "results": [{"plant": k, **v} for k, v in rows.items()]}
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
