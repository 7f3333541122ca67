"""Monte Carlo campaign throughput, trials per second with 1 and 2 LocalCluster workers, and
what it extrapolates to on a cluster: a wrapper of :mod:`pin_dem.sim.bench.campaign` (the
measurement, described there; ``pin-dem bench --only speed`` reports the targets).

    python benchmarks/bench_campaign.py            # 12 trials x paper, 4 s runs: ~1 min
    python benchmarks/bench_campaign.py --quick    # a few seconds, for the smoke test

``cluster_estimate`` extrapolates from the median task time on a worker: W single-threaded
workers give about W / per_run_s runs per second while the scheduler is not the bottleneck
(dask's overhead is ~1 ms per task). Backends: ``python``, and ``compiled`` with the
``[fast]`` extra (not in the smoke test: it may build its period first).
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
from pathlib import Path

from pin_dem.sim.bench.campaign import campaign_rate
from pin_dem.sim.loop.compiled import available

#: the measurement under its former name here (scripts beside this one import it)
measure = campaign_rate
REPO = Path(__file__).resolve().parent.parent
DEFAULT_OUTPUT = REPO / "results" / "bench" / "campaign.json"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--trials", type=int, default=12)
    ap.add_argument("--duration", type=float, default=4.0, help="simulated time per run [s]")
    ap.add_argument("-o", "--output", default=str(DEFAULT_OUTPUT))
    args = ap.parse_args(argv)
    trials, duration = (2, 0.2) if args.quick else (args.trials, args.duration)
    controllers = ("paper",)
    backends = ["python"] + (["compiled"] if available() is None and not args.quick else [])
    results = []
    for backend in backends:
        for workers in (1, 2):
            r = campaign_rate(backend, workers, trials, duration, controllers)
            results.append(r)
            print(f"{backend:8s} {workers} worker(s): {r['trials_per_s']:.3f} trials/s "
                  f"({r['runs']} runs in {r['wall_time_s']:.1f} s, {r['per_run_s']:.3f} s per "
                  f"run on a worker)", flush=True)
    per_run = statistics.median(r["per_run_s"] for r in results if r["backend"] == "python")
    estimate = {f"{w}_workers_runs_per_s": w / per_run for w in (2, 16, 64, 256)}
    print(f"cluster estimate from {per_run:.3f} s per run: " + ", ".join(
        f"{k.split('_')[0]} workers ~{v:.0f} runs/s" for k, v in estimate.items()))
    report = {"meta": {"quick": args.quick, "trials": trials, "duration_s": duration,
                       "controllers": list(controllers), "scenario": "paper_disturbed",
                       "python": platform.python_version(), "platform": platform.platform(),
                       "compiled_backend": available() is None},
              "results": results, "per_run_s": per_run, "cluster_estimate": estimate}
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
