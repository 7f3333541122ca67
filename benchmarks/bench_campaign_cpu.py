"""The CPU time a campaign run costs, on a machine shared with other work.

    python benchmarks/bench_campaign_cpu.py     # ~1 min, writes results/bench/campaign_cpu.json

Runs ``sim.campaign.runner.run_campaign`` (what ``pin-dem montecarlo`` runs) on
``paper_disturbed`` (4 s runs, every trial its own draw, generated C) twice per worker count,
with 40 and with 160 trials, and takes the difference of the CPU time of this process and of
its reaped children (the LocalCluster's nannies and workers) over the 120 extra runs: the
marginal CPU time per run of the whole campaign (driver, scheduler, workers; start-up and
imports cancel). Other work on the machine does not count in it, unlike in a rate of runs
per second; the marginal wall-time rate is printed beside it.
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import tempfile
import time
from pathlib import Path

from pin_dem.sim.campaign.runner import CampaignSpec, run_campaign
from pin_dem.sim.setup.scenario import load_scenario

REPO = Path(__file__).resolve().parent.parent
DEFAULT_OUTPUT = REPO / "results" / "bench" / "campaign_cpu.json"


def _cpu() -> float:
    s = resource.getrusage(resource.RUSAGE_SELF)
    c = resource.getrusage(resource.RUSAGE_CHILDREN)
    return s.ru_utime + s.ru_stime + c.ru_utime + c.ru_stime


def _campaign(trials: int, workers: int, duration: float, backend: str
              ) -> tuple[float, float, int]:
    base = load_scenario("paper_disturbed").replace(sim={"duration": duration})
    spec = CampaignSpec(base, trials, ("paper",), seed=0, backend=backend)
    with tempfile.TemporaryDirectory() as tmp:
        c0, w0 = _cpu(), time.perf_counter()
        info = run_campaign(spec, Path(tmp) / "mc", workers=workers, progress=False)
        return _cpu() - c0, time.perf_counter() - w0, int(info.get("batch_size", 1))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-o", "--output", default=str(DEFAULT_OUTPUT))
    ap.add_argument("--small", type=int, default=40)
    ap.add_argument("--big", type=int, default=160)
    ap.add_argument("--duration", type=float, default=4.0)
    ap.add_argument("--backend", default="compiled-c")
    args = ap.parse_args(argv)
    extra = args.big - args.small
    out = []
    for workers in (1, 2):
        small = _campaign(args.small, workers, args.duration, args.backend)
        big = _campaign(args.big, workers, args.duration, args.backend)
        r = {"workers": workers, "backend": args.backend,
             "cpu_per_run_ms": (big[0] - small[0]) / extra * 1e3,
             "marginal_runs_per_s": extra / (big[1] - small[1]),
             "batch_size": big[2], "wall_small_s": small[1], "wall_big_s": big[1]}
        out.append(r)
        print(f"{workers} worker(s): {r['cpu_per_run_ms']:.1f} ms of CPU per run, "
              f"{r['marginal_runs_per_s']:.1f} runs/s marginal wall rate, "
              f"{r['batch_size']} runs per task at most", flush=True)
    path = Path(args.output)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"results": out, "python": sys.version.split()[0]}, indent=2)
                    + "\n")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
