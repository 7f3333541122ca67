"""The ``sm_campaign`` section: campaigns on the free-floating SM plant, the compiled SM plant
(generated C) against the Python loop, measured in one session.

``per_trial_s``: the median wall time of one campaign trial in this process, no cluster
(:func:`sim.campaign.trial.run_trial`: draw, build, simulate, metrics), on
``paper_disturbed_sm`` and on the DEM plant's ``paper_disturbed`` interleaved, a new draw every
call, after one warm-up call each; the Python loop on the SM plant for three calls.
``campaigns``: :func:`pin_dem.sim.bench.campaign.campaign_rate` on ``paper_disturbed_sm`` (the
paper's controller, every trial its own draw) for each backend and worker count: the steady
rate after each worker's first task and the rate with the cluster start.
"""

from __future__ import annotations

import statistics
import time
from typing import Any

from pin_dem.sim.bench.campaign import campaign_rate

SCENARIO = "paper_disturbed_sm"


def per_trial(reps: int, duration: float) -> dict[str, float]:
    """Median seconds per in-process trial (module doc), by case."""
    from pin_dem.sim.campaign.trial import run_trial
    from pin_dem.sim.setup.scenario import load_scenario

    cases = {"sm_compiled-c": (SCENARIO, "compiled-c"),
             "dem_compiled-c": ("paper_disturbed", "compiled-c"),
             "sm_python": (SCENARIO, "python")}
    times: dict[str, list[float]] = {k: [] for k in cases}
    for i in range(reps + 1):
        for key, (name, backend) in cases.items():
            if backend == "python" and i > 3:
                continue
            base = load_scenario(name).replace(sim={"duration": duration})
            t0 = time.perf_counter()
            row = run_trial(base, 0, i, "paper", backend, len(base.initial.q))
            if i and row["status"] != "failed":
                times[key].append(time.perf_counter() - t0)
    return {k: statistics.median(v) for k, v in times.items() if v}


def bench_sm_campaign(quick: bool = False, trials: int = 60, python_trials: int = 8,
                      duration: float = 4.0, workers: tuple[int, ...] = (1, 2),
                      backends: tuple[str, ...] = ("compiled-c", "python"),
                      reps: int = 20) -> dict[str, Any]:
    """The section (module doc); ``quick``: 2 trials of 0.2 s, 2 in-process repeats."""
    from pin_dem.sim.loop.compiled import available

    why = available()
    if why is not None:
        return {"available": False, "reason": why}
    if quick:
        trials, python_trials, duration, reps = 2, 2, 0.2, 2
    single = per_trial(reps, duration) if reps else {}
    rates = []
    for backend in backends:
        n = python_trials if backend in ("python", "reference") else trials
        for w in workers:
            rates.append(campaign_rate(backend, w, n, duration, ("paper",), SCENARIO))
    return {"available": True, "scenario": SCENARIO, "duration_s": duration,
            "per_trial_s": single, "campaigns": rates}


def table(out: dict[str, Any]) -> str:
    """The console lines of :func:`bench_sm_campaign`."""
    if not out["available"]:
        return f"sm_campaign: not run ({out['reason']})"
    lines = [f"one trial in-process, {k}: {1e3 * v:.0f} ms (median)"
             for k, v in out["per_trial_s"].items()]
    lines += [f"{r['scenario']} {r['backend']:10s} {r['workers']} worker(s): "
              f"{r['runs_per_s']:.1f} runs/s steady, {r['trials_per_s_with_startup']:.1f} with "
              f"the cluster start ({r['runs']} runs, {1e3 * r['per_run_s']:.0f} ms per run on a "
              f"worker, statuses {r['statuses']})" for r in out["campaigns"]]
    return "\n".join(lines)
