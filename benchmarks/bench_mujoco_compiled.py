"""Microseconds per control period of the MuJoCo plant's closed loop, the Python loop against
the compiled controller (CasADi's VM and generated C, :mod:`sim.loop.compiled.mujoco_loop`),
measured in one process.

    python benchmarks/bench_mujoco_compiled.py          # ~1 min: results/bench/mujoco_compiled.json
    python benchmarks/bench_mujoco_compiled.py --quick  # a few seconds, for a smoke test

``us_per_period`` is ``RunResult.wall_time`` (the loop alone, as metrics.json reports it) over
the run's periods, best of ``--rounds`` interleaved rounds; ``controller_us`` times the
controller alone on the Python run's logged measurements (``controller.step`` against one
call of the compiled function).
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

from pin_dem.control import Measurement
from pin_dem.sim.loop.compiled.controller_fn import CompiledController
from pin_dem.sim.loop.run import simulate
from pin_dem.sim.setup.build import build
from pin_dem.sim.setup.scenario import load_scenario

REPO = Path(__file__).resolve().parent.parent
DEFAULT_OUTPUT = REPO / "results" / "bench" / "mujoco_compiled.json"
BACKENDS = ("python", "compiled", "compiled-c")


def per_period(name: str, backend: str, duration: float | None) -> tuple[float, str, int]:
    """(us per period, status, samples) of one run."""
    sc = load_scenario(name)
    if duration is not None:
        sc = sc.replace(sim={"duration": duration})
    res = simulate(build(sc), backend=backend)
    assert res.backend == backend, (res.backend, res.backend_note)
    return 1e6 * res.wall_time / max(res.log.count - 1, 1), res.status, res.log.count


def controller_cost(name: str, duration: float | None) -> dict[str, float]:
    """us per call of the Python controller and of the compiled one (VM, C) on the same
    measurements."""
    sc = load_scenario(name)
    if duration is not None:
        sc = sc.replace(sim={"duration": duration})
    L = simulate(build(sc), backend="python").log.trimmed()
    out = {}
    for label in ("python", "compiled", "compiled-c"):
        setup = build(sc)
        ctrl, ref = setup.controller, setup.reference
        n = setup.nominal.n_active
        meas = [Measurement.trusted(float(L["t"][k, 0]), L["q_dem"][k], L["v"][k, -n:],
                                    L["p"][k], L["pdot"][k], L["lam"][k])
                for k in range(len(L["t"]))]
        ctrl.reset(meas[0], ref)
        if label == "python":
            t0 = time.perf_counter()
            for m in meas:
                ctrl.step(m, ref)
        else:
            cc = CompiledController(setup, codegen=label == "compiled-c", verbose=False)
            t0 = time.perf_counter()
            for m in meas:
                cc.step(m.t, m.q, m.qdot_m, m.p, m.pdot, m.lam)
        out[label] = 1e6 * (time.perf_counter() - t0) / len(meas)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short runs, one round")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("-o", "--output", type=Path, default=DEFAULT_OUTPUT)
    args = ap.parse_args()
    rounds = 1 if args.quick else args.rounds
    cases = {"paper_disturbed_mujoco": None,
             "paper_force_mujoco": 0.3 if args.quick else None}
    for name in cases:  # build and compile once, outside the timing
        for b in BACKENDS[1:]:
            per_period(name, b, 0.01)
    best: dict[str, dict[str, float]] = {n: {} for n in cases}
    info: dict[str, dict[str, object]] = {n: {} for n in cases}
    for _ in range(rounds):
        for name, dur in cases.items():
            for b in BACKENDS:
                us, status, count = per_period(name, b, dur)
                best[name][b] = min(best[name].get(b, np.inf), us)
                info[name] = {"status": status, "samples": count}
    ctrl = {name: controller_cost(name, dur) for name, dur in cases.items()}
    report = {"python": platform.python_version(), "machine": platform.machine(),
              "rounds": rounds,
              "cases": {n: {**info[n], "us_per_period": best[n], "controller_us": ctrl[n]}
                        for n in cases}}
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(report, indent=2))
    for n in cases:
        b = best[n]
        print(f"{n} ({info[n]['samples']} samples, {info[n]['status']}): us/period "
              + ", ".join(f"{k} {v:.0f}" for k, v in b.items())
              + "; controller us/call " + ", ".join(f"{k} {v:.1f}" for k, v in ctrl[n].items()))
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
