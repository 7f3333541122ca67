"""Monte Carlo campaign throughput: trials per second with 1 and 2 LocalCluster workers.

    python benchmarks/bench_campaign.py            # 12 trials x paper, 4 s runs: ~1 min
    python benchmarks/bench_campaign.py --quick    # a few seconds, for the smoke test

Each configuration runs a fresh campaign (``sim.campaign.runner.run_campaign``, the code
``pin-dem montecarlo`` runs) into a temporary directory. ``trials_per_s`` is the steady rate:
the rows after each worker's first (whose task also imports the packages) over the time they
took; ``trials_per_s_with_startup`` divides all runs by the whole wall time, cluster start
included. ``per_run_s`` is the median task wall time on a worker (draw + build + simulate +
metrics), from which ``cluster_estimate`` extrapolates: W single-threaded workers give about
W / per_run_s runs per second while the scheduler is not the bottleneck (dask's overhead is
~1 ms per task). Backends: ``python``, and ``compiled`` when ``sim.loop.run.simulate`` accepts it.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import tempfile
from pathlib import Path

from pin_dem.sim.campaign.runner import CampaignSpec, run_campaign
from pin_dem.sim.campaign.table import read_table
from pin_dem.sim.loop.compiled import available
from pin_dem.sim.setup.scenario import load_scenario

REPO = Path(__file__).resolve().parent.parent
DEFAULT_OUTPUT = REPO / "results" / "bench" / "campaign.json"


def measure(backend: str, workers: int, trials: int, duration: float,
            controllers: tuple[str, ...]) -> dict[str, float]:
    base = load_scenario("paper_disturbed").replace(sim={"duration": duration})
    spec = CampaignSpec(base, trials, controllers, seed=0, backend=backend)
    with tempfile.TemporaryDirectory() as tmp:
        info = run_campaign(spec, Path(tmp) / "mc", workers=workers, progress=False)
        rows = read_table(Path(tmp) / "mc").to_pylist()
    per_run = statistics.median(r["task_wall_time_s"] for r in rows)
    t = info["row_times_s"]
    # steady rate: after every worker's first row (its first task also imports the packages)
    k = min(workers, len(t) - 1)
    steady = (len(t) - k) / (t[-1] - t[k - 1]) if k >= 1 and t[-1] > t[k - 1] else \
        len(t) / t[-1]
    return {"backend": backend, "workers": workers, "runs": info["to_run"],
            "wall_time_s": info["wall_time_s"], "submit_to_last_row_s": t[-1],
            "trials_per_s": steady / len(controllers), "runs_per_s": steady,
            "trials_per_s_with_startup": info["to_run"] / info["wall_time_s"]
            / len(controllers), "per_run_s": per_run,
            "statuses": sorted({r["status"] for r in rows})}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--trials", type=int, default=12)
    ap.add_argument("--duration", type=float, default=4.0, help="simulated time per run [s]")
    ap.add_argument("-o", "--output", default=str(DEFAULT_OUTPUT))
    args = ap.parse_args(argv)
    trials, duration = (2, 0.2) if args.quick else (args.trials, args.duration)
    controllers = ("paper",)
    # the compiled backend builds its generated terms on first use: not in the smoke test
    backends = ["python"] + (["compiled"] if available() is None and not args.quick else [])
    results = []
    for backend in backends:
        for workers in (1, 2):
            r = measure(backend, workers, trials, duration, controllers)
            results.append(r)
            print(f"{backend:8s} {workers} worker(s): {r['trials_per_s']:.3f} trials/s "
                  f"({r['runs']} runs in {r['wall_time_s']:.1f} s, {r['per_run_s']:.3f} s per "
                  f"run on a worker)", flush=True)
    py = [r for r in results if r["backend"] == "python"]
    per_run = statistics.median(r["per_run_s"] for r in py)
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
