"""Microseconds per 1 ms control period of the paper's nominal case (DEM plant), fast path
beside its slow, clear twin (``simulate(reference=True)``), for both controller variants with
the network on and off, and where the time goes.

    python benchmarks/bench_closed_loop.py           # ~1 min, writes results/bench/closed_loop.json
    python benchmarks/bench_closed_loop.py --quick   # a few seconds, for the smoke test

``us_per_period`` is the wall time of ``sim.loop.run.simulate`` over its samples (the number the
run's metrics.json reports), best of the repeats. The breakdown replays the same loop with a
timer around each part: plant step (4 RK4 stages + lambda at the sampling instant),
controller step, plant output + Measurement; ``logging_and_checks`` is the rest of a
``simulate`` period (log writes, det J diagnostic, divergence checks). Both paths run in the
same process, so their ratio is meaningful on a noisy machine.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from pin_dem.control import Measurement
from pin_dem.sim.loop.run import simulate
from pin_dem.sim.reporting.paper import _sc
from pin_dem.sim.setup.build import build

REPO = Path(__file__).resolve().parent.parent
DEFAULT_OUTPUT = REPO / "results" / "bench" / "closed_loop.json"

#: (label, controller overrides) on the paper's nominal case
CONFIGS = (
    ("paper", {"variant": "paper"}),
    ("paper_no_nn", {"variant": "paper", "kind": "hinf_no_nn"}),
    ("coupled", {"variant": "coupled"}),
    ("coupled_no_nn", {"variant": "coupled", "kind": "hinf_no_nn"}),
)
PARTS = ("plant_step", "controller_step", "output_measurement")


def _scenario(overrides: dict[str, str], duration: float):  # noqa: ANN202
    return _sc("nominal", "dem", duration, **overrides)


def per_period(overrides: dict[str, str], duration: float, repeats: int,
               reference: bool) -> float:
    """Best-of-``repeats`` us per control period of ``simulate``."""
    best = np.inf
    for _ in range(repeats):
        res = simulate(build(_scenario(overrides, duration)), reference=reference)
        if res.status != "ok":
            raise RuntimeError(f"benchmark run failed: {res.error}")
        best = min(best, 1e6 * res.wall_time / res.log.count)
    return float(best)


def breakdown(overrides: dict[str, str], duration: float, reference: bool) -> dict[str, float]:
    """Median us per period of each part of the loop (see module doc)."""
    setup = build(_scenario(overrides, duration))
    plant, ctrl, ref = setup.plant, setup.controller, setup.reference
    dt, sub = setup.scenario.sim.dt_control, setup.scenario.sim.substeps
    N = int(round(setup.scenario.sim.duration / dt))
    tau = np.zeros(plant.n)
    (plant.accel_reference if reference else plant.accel)(plant.t, plant.q, plant.v, tau)
    times = np.empty((N, len(PARTS)))
    clock = time.perf_counter
    for k in range(N):
        t0 = clock()
        out = plant.output()
        if reference:
            meas = Measurement(out.t, out.q_dem, out.qdot_m, out.p, out.pdot, out.lam)
        else:
            meas = Measurement.trusted(out.t, out.q_dem, out.qdot_m, out.p, out.pdot, out.lam)
        if k == 0:
            ctrl.reset(meas)
        t1 = clock()
        tau = ctrl.step_reference(meas, ref) if reference else ctrl.step(meas, ref)
        t2 = clock()
        if reference:
            plant.step_reference(tau, dt, sub)
        else:
            plant.step(tau, dt, sub)
        t3 = clock()
        times[k] = (t3 - t2, t2 - t1, t1 - t0)
    med = 1e6 * np.median(times, axis=0)
    return {name: float(v) for name, v in zip(PARTS, med, strict=True)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="short runs, one repeat")
    ap.add_argument("-o", "--output", type=Path, default=DEFAULT_OUTPUT)
    args = ap.parse_args(argv)
    duration = 0.05 if args.quick else 4.0
    ref_duration = 0.05 if args.quick else 1.0
    repeats = 1 if args.quick else 3
    rows = []
    for label, overrides in CONFIGS:
        fast = per_period(overrides, duration, repeats, reference=False)
        slow = per_period(overrides, ref_duration, 1 if args.quick else 2, reference=True)
        parts_fast = breakdown(overrides, min(duration, 1.0), reference=False)
        parts_slow = breakdown(overrides, min(ref_duration, 0.5), reference=True)
        for name, total, parts in (("fast", fast, parts_fast), ("reference", slow, parts_slow)):
            parts = dict(parts)
            parts["logging_and_checks"] = max(total - sum(parts.values()), 0.0)
            rows.append({"config": label, "path": name, "us_per_period": total, **parts})
        print(f"  {label}: {fast:.1f} us (reference {slow:.1f} us)", file=sys.stderr)
    cols = ("us_per_period",) + PARTS + ("logging_and_checks",)
    head = f"{'config':15s} {'path':10s}" + "".join(f"{c:>20s}" for c in cols)
    print(head)
    for r in rows:
        print(f"{r['config']:15s} {r['path']:10s}" + "".join(f"{r[c]:20.1f}" for c in cols))
    speedup = {label: next(r["us_per_period"] for r in rows if r["config"] == label
                           and r["path"] == "reference")
               / next(r["us_per_period"] for r in rows if r["config"] == label
                      and r["path"] == "fast") for label, _ in CONFIGS}
    print("speed-up (reference / fast): "
          + ", ".join(f"{k} {v:.1f}x" for k, v in speedup.items()))
    report = {
        "meta": {"quick": args.quick, "case": "paper_nominal", "plant": "dem",
                 "duration_s": duration, "reference_duration_s": ref_duration,
                 "repeats": repeats, "python": platform.python_version(),
                 "numpy": np.__version__, "pinocchio": pin.__version__,
                 "machine": platform.machine(), "processor": platform.processor()},
        "results": rows,
        "speedup": speedup,
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
