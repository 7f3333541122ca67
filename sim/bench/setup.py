"""What a compiled run pays before its generated C: ``pin-dem bench --only setup``.

On ``paper_disturbed`` (4 s), the CPU time (``thread_time``) of one call of each step, for a
new gain ``k0`` on every call (``simulate``'s per-call case) and for a new Monte Carlo trial
on every call (its own masses, inertias, lengths, centres of mass, start, surface and sensor
noise: a campaign row): the scenario (``Scenario.replace``, ``trial_scenario``), the setup
(``build``), the compiled loop (``CompiledLoop.build`` and ``prepare``, the chunks loaded
once before the timing) and the trial's sensor noise (``CompiledLoop.noise``). Every call
gets inputs of its own (no step sees a scenario twice); best and median over the calls.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import Any

from pin_dem.sim.setup.build import build
from pin_dem.sim.setup.scenario import load_scenario

SCENARIO = "paper_disturbed"


def _times(fn: Callable[[Any], Any], inputs: list[Any]) -> dict[str, float]:
    """Best and median CPU time [ms] of ``fn(x)`` over ``inputs`` (one call each)."""
    out = []
    for x in inputs:
        t0 = time.thread_time()
        fn(x)
        out.append(time.thread_time() - t0)
    return {"best_ms": 1e3 * min(out), "median_ms": 1e3 * statistics.median(out)}


def bench_setup(quick: bool = False) -> dict[str, Any]:
    """Per-call CPU time of the steps before a compiled run's C (module doc); empty without
    the ``[fast]`` extra."""
    from pin_dem.sim.loop.compiled import available

    why = available()
    if why is not None:
        return {"available": False, "why": why, "rows": []}
    from pin_dem.sim.campaign.sampling import draw_trial, trial_scenario
    from pin_dem.sim.campaign.spec import CampaignSpec
    from pin_dem.sim.campaign.trial import chain_sizes
    from pin_dem.sim.loop.compiled.loop import CompiledLoop

    calls = 20 if quick else 300
    base = load_scenario(SCENARIO)
    camp = CampaignSpec(base, calls, ("paper",), seed=0, backend="compiled-c").base
    nb, nq = chain_sizes(camp)
    draws = [draw_trial(camp.montecarlo, 0, i, nb, nq) for i in range(4 * calls)]
    trials = [trial_scenario(camp, d, "paper")[0] for d in draws]
    gains = [{"k0": 40.0 + 0.37 * i} for i in range(4 * calls)]
    gained = [base.replace(controller=g) for g in gains]
    codegen = True
    try:  # the chunks of both structures built (or loaded) before the timing
        for sc in (gained[0], trials[0]):
            CompiledLoop.build(build(sc), codegen=True).prepare()
    except Exception:  # noqa: BLE001 - no C compiler: time the VM's loop
        codegen = False

    def loop(setup: Any) -> Any:
        return CompiledLoop.build(setup, codegen=codegen).prepare()

    setups = [build(sc) for sc in trials[3 * calls:]]
    rows = [
        ("new gain", "Scenario.replace", _times(lambda g: base.replace(controller=g),
                                                gains[:calls])),
        ("new gain", "build", _times(build, gained[calls:2 * calls])),
        ("new gain", "CompiledLoop.build + prepare",
         _times(loop, [build(sc) for sc in gained[2 * calls:3 * calls]])),
        ("new gain", "all three", _times(lambda g: loop(build(base.replace(controller=g))),
                                         gains[3 * calls:])),
        ("new trial", "trial_scenario", _times(lambda d: trial_scenario(camp, d, "paper"),
                                               draws[:calls])),
        ("new trial", "build", _times(build, trials[calls:2 * calls])),
        ("new trial", "CompiledLoop.build + prepare",
         _times(loop, [build(sc) for sc in trials[2 * calls:3 * calls]])),
        ("new trial", "CompiledLoop.noise", _times(lambda lp: lp.noise(),
                                                   [loop(s) for s in setups])),
        ("new trial", "all four", _times(
            lambda d: loop(build(trial_scenario(camp, d, "paper")[0])).noise(),
            draws[3 * calls:])),
    ]
    return {"available": True, "scenario": SCENARIO, "calls": calls,
            "backend": "compiled-c" if codegen else "compiled",
            "rows": [{"case": c, "step": s, **t} for c, s, t in rows]}


def table(out: dict[str, Any]) -> str:
    """The console table of :func:`bench_setup`."""
    if not out.get("available"):
        return f"setup: not measured ({out.get('why')})"
    lines = [f"setup of a compiled run ({out['scenario']}, {out['backend']}, {out['calls']} "
             "calls each, CPU time per call [ms])",
             "| case | step | best | median |", "|---|---|---|---|"]
    lines += [f"| {r['case']} | {r['step']} | {r['best_ms']:.3f} | {r['median_ms']:.3f} |"
              for r in out["rows"]]
    return "\n".join(lines)
