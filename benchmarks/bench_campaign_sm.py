"""Monte Carlo campaigns on the free-floating SM plant, the compiled SM plant against the Python
loop: a wrapper of ``pin-dem bench --only sm_campaign`` (:mod:`pin_dem.sim.bench.sm_campaign`,
where the measurement is described) with its own options and JSON file.

    python benchmarks/bench_campaign_sm.py --trials 120 --python-trials 8   # a few minutes
    python benchmarks/bench_campaign_sm.py --quick                         # a smoke test
"""

from __future__ import annotations

import argparse
import json
import platform
from pathlib import Path

from pin_dem.sim.bench import sm_campaign

REPO = Path(__file__).resolve().parent.parent
DEFAULT_OUTPUT = REPO / "results" / "bench" / "campaign_sm.json"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--trials", type=int, default=60, help="compiled trials per campaign")
    ap.add_argument("--python-trials", type=int, default=8)
    ap.add_argument("--duration", type=float, default=4.0, help="simulated time per run [s]")
    ap.add_argument("--workers", default="1,2", help="comma-separated worker counts")
    ap.add_argument("--backends", default="compiled-c,python", help="comma-separated")
    ap.add_argument("--per-trial", type=int, default=20, metavar="N",
                    help="interleaved in-process trials per case (0: skip)")
    ap.add_argument("-o", "--output", type=Path, default=DEFAULT_OUTPUT)
    args = ap.parse_args(argv)
    out = sm_campaign.bench_sm_campaign(
        args.quick, args.trials, args.python_trials, args.duration,
        tuple(int(w) for w in args.workers.split(",")), tuple(args.backends.split(",")),
        args.per_trial)
    print(sm_campaign.table(out))
    if not out["available"]:
        return 1
    report = {"python": platform.python_version(), "machine": platform.machine(), **out}
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(report, indent=2))
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
