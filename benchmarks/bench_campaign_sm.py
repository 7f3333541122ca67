"""Monte Carlo campaign throughput on the free-floating SM plant: runs per second of
``pin-dem montecarlo paper_disturbed_sm`` (``sim.campaign.runner.run_campaign``) with the
compiled SM plant (generated C) and with the Python loop, in one session.

    python benchmarks/bench_campaign_sm.py                  # 60 compiled, 8 Python trials
    python benchmarks/bench_campaign_sm.py --trials 120 --python-trials 8

Rates as :func:`bench_campaign.measure`: the steady rate after each worker's first row, and
the rate with the cluster start included. Every trial draws its own numbers from the
scenario's ``[montecarlo]`` distributions (the defaults: masses, inertias, lengths, centres of
mass, disturbance, start, surface, sensor noise).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_campaign import measure  # type: ignore[import-not-found]  # noqa: E402

from pin_dem.sim.campaign.trial import run_trial  # noqa: E402
from pin_dem.sim.setup.scenario import load_scenario  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
DEFAULT_OUTPUT = REPO / "results" / "bench" / "campaign_sm.json"


def per_trial(reps: int, duration: float) -> dict[str, float]:
    """Median wall time [s] of one campaign trial (``run_trial``: draw, build, simulate,
    metrics) in this process, no cluster, the SM and the DEM scenario interleaved, a new draw
    every call (after one warm-up call each); the Python loop on the SM plant for 3 calls."""
    import statistics
    import time

    cases = {"sm_compiled-c": ("paper_disturbed_sm", "compiled-c"),
             "dem_compiled-c": ("paper_disturbed", "compiled-c"),
             "sm_python": ("paper_disturbed_sm", "python")}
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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=int, default=60, help="compiled trials per measure")
    ap.add_argument("--python-trials", type=int, default=8)
    ap.add_argument("--duration", type=float, default=4.0, help="simulated time per run [s]")
    ap.add_argument("--workers", default="1,2", help="comma-separated worker counts")
    ap.add_argument("--scenario", default="paper_disturbed_sm")
    ap.add_argument("--backends", default="compiled-c,python", help="comma-separated")
    ap.add_argument("--per-trial", type=int, default=20, metavar="N",
                    help="interleaved single-process trials per case (0: skip)")
    ap.add_argument("-o", "--output", default=str(DEFAULT_OUTPUT))
    args = ap.parse_args(argv)
    single = per_trial(args.per_trial, args.duration) if args.per_trial else {}
    for key, sec in single.items():
        print(f"one trial in-process, {key}: {1e3 * sec:.0f} ms (median)", flush=True)
    results = []
    for backend in args.backends.split(","):
        trials = args.python_trials if backend in ("python", "reference") else args.trials
        for workers in (int(w) for w in args.workers.split(",")):
            r = measure(backend, workers, trials, args.duration, ("paper",), args.scenario)
            results.append(r)
            print(f"{args.scenario} {backend:10s} {workers} worker(s): {r['runs_per_s']:.1f} "
                  f"runs/s steady, {r['trials_per_s_with_startup']:.1f} with the cluster "
                  f"start ({r['runs']} runs, {1e3 * r['per_run_s']:.0f} ms per run on a "
                  f"worker, statuses {r['statuses']})", flush=True)
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    report = {"meta": vars(args), "per_trial_s": single, "results": results}
    out.write_text(json.dumps(report, indent=2))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
