"""The ``breakdown`` section: microseconds per 1 ms control period of the paper's nominal
case (DEM plant), the fast Python loop beside its slow, clear twin
(``simulate(reference=True)``), for both controller variants with the network on and off,
and where the time goes.

``us_per_period`` is the wall time of ``simulate`` over its samples (the number a run's
metrics.json reports), best of the repeats. The breakdown replays the same loop with a timer
around each part: plant step (4 RK4 stages + lambda at the sampling instant), controller
step, plant output + Measurement; ``logging_and_checks`` is the rest of a ``simulate`` period
(log writes, det J diagnostic, divergence checks). Both paths run in the same process, so
their ratio is meaningful on a noisy machine.
"""

from __future__ import annotations

import sys
import time
from typing import Any

import numpy as np

from pin_dem.control import Measurement
from pin_dem.sim.loop.run import simulate
from pin_dem.sim.reporting.paper import _sc
from pin_dem.sim.setup.build import build
from pin_dem.sim.setup.scenario import Scenario

#: (label, controller overrides) on the paper's nominal case
CONFIGS = (
    ("paper", {"variant": "paper"}),
    ("paper_no_nn", {"variant": "paper", "kind": "hinf_no_nn"}),
    ("coupled", {"variant": "coupled"}),
    ("coupled_no_nn", {"variant": "coupled", "kind": "hinf_no_nn"}),
)
PARTS = ("plant_step", "controller_step", "output_measurement")


def _scenario(overrides: dict[str, str], duration: float) -> Scenario:
    return _sc("nominal", "dem", duration, **overrides)


def per_period(overrides: dict[str, str], duration: float, repeats: int,
               reference: bool) -> float:
    """Best-of-``repeats`` us per control period of ``simulate`` (the Python loop)."""
    best = np.inf
    for _ in range(repeats):
        res = simulate(build(_scenario(overrides, duration)), reference=reference,
                       backend="python")
        if res.status != "ok":
            raise RuntimeError(f"benchmark run failed: {res.error}")
        best = min(best, 1e6 * res.wall_time / res.log.count)
    return float(best)


def parts(overrides: dict[str, str], duration: float, reference: bool) -> dict[str, float]:
    """Median us per period of each part of the loop (see module doc)."""
    setup = build(_scenario(overrides, duration))
    plant, ref = setup.plant, setup.reference
    ctrl: Any = setup.controller  # the adaptive law (it has the clear twin step_reference)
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


def bench_breakdown(quick: bool = False) -> dict[str, Any]:
    """The section (module doc): one row per (config, path) and the speed-up per config."""
    duration = 0.05 if quick else 4.0
    ref_duration = 0.05 if quick else 1.0
    repeats = 1 if quick else 3
    rows = []
    for label, overrides in CONFIGS:
        fast = per_period(overrides, duration, repeats, reference=False)
        slow = per_period(overrides, ref_duration, 1 if quick else 2, reference=True)
        parts_fast = parts(overrides, min(duration, 1.0), reference=False)
        parts_slow = parts(overrides, min(ref_duration, 0.5), reference=True)
        for name, total, split in (("fast", fast, parts_fast), ("reference", slow, parts_slow)):
            split = dict(split)
            split["logging_and_checks"] = max(total - sum(split.values()), 0.0)
            rows.append({"config": label, "path": name, "us_per_period": total, **split})
        print(f"  {label}: {fast:.1f} us (reference {slow:.1f} us)", file=sys.stderr)
    speedup = {label: _us(rows, label, "reference") / _us(rows, label, "fast")
               for label, _ in CONFIGS}
    return {"case": "paper_nominal", "plant": "dem", "duration_s": duration,
            "reference_duration_s": ref_duration, "repeats": repeats, "results": rows,
            "speedup": speedup}


def _us(rows: list[dict[str, Any]], config: str, path: str) -> float:
    return float(next(r["us_per_period"] for r in rows
                      if r["config"] == config and r["path"] == path))


def table(out: dict[str, Any]) -> str:
    """The console table of :func:`bench_breakdown`."""
    cols = ("us_per_period",) + PARTS + ("logging_and_checks",)
    lines = [f"{'config':15s} {'path':10s}" + "".join(f"{c:>20s}" for c in cols)]
    lines += [f"{r['config']:15s} {r['path']:10s}" + "".join(f"{r[c]:20.1f}" for c in cols)
              for r in out["results"]]
    lines.append("speed-up (reference / fast): "
                 + ", ".join(f"{k} {v:.1f}x" for k, v in out["speedup"].items()))
    return "\n".join(lines)
