"""Microseconds per call of each pin_dem dynamics query beside the raw Pinocchio calls it
wraps: a wrapper of ``pin-dem bench --only queries`` (:mod:`pin_dem.sim.bench.queries`) that
keeps this script's JSON file.

    python benchmarks/bench_dynamics.py            # ~10 s, writes results/bench/dynamics.json
    python benchmarks/bench_dynamics.py --quick    # a few repeats, for the smoke test

Timings are those of ``pin-dem bench``: the best over repeats of the CPU time per call
(``time.thread_time``) of timeit batches, each statement run once before timing.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin

from pin_dem.sim.bench import queries

REPO = Path(__file__).resolve().parent.parent
DEFAULT_OUTPUT = REPO / "results" / "bench" / "dynamics.json"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="few short repeats (smoke test)")
    parser.add_argument("-o", "--output", type=Path, default=DEFAULT_OUTPUT,
                        help=f"JSON output (default {DEFAULT_OUTPUT.relative_to(REPO)})")
    args = parser.parse_args(argv)
    repeat, budget = (2, 2e-3) if args.quick else (7, 5e-2)  # as pin-dem bench
    rows = queries.bench_queries(repeat, budget)
    print(queries.table(rows))
    report = {"meta": {"python": sys.version.split()[0], "pinocchio": pin.__version__,
                       "numpy": np.__version__, "machine": platform.machine(),
                       "processor": platform.processor() or platform.machine(),
                       "repeat": repeat, "batch_budget_s": budget, "quick": args.quick,
                       "statistic": "best over repeats of the CPU time per call [us]"},
              "results": rows}
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {args.output}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
