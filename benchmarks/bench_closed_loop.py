"""Microseconds per 1 ms control period of the paper's nominal case (DEM plant), the fast
Python loop beside its clear twin, and where the time goes: a wrapper of ``pin-dem bench
--only breakdown`` (:mod:`pin_dem.sim.bench.breakdown`, where the measurement is described)
that keeps this script's JSON file.

    python benchmarks/bench_closed_loop.py           # ~1 min, writes results/bench/closed_loop.json
    python benchmarks/bench_closed_loop.py --quick   # a few seconds, for the smoke test
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin

from pin_dem.sim.bench import breakdown

REPO = Path(__file__).resolve().parent.parent
DEFAULT_OUTPUT = REPO / "results" / "bench" / "closed_loop.json"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="short runs, one repeat")
    ap.add_argument("-o", "--output", type=Path, default=DEFAULT_OUTPUT)
    args = ap.parse_args(argv)
    out = breakdown.bench_breakdown(args.quick)
    print(breakdown.table(out))
    meta = {"quick": args.quick, "python": platform.python_version(), "numpy": np.__version__,
            "pinocchio": pin.__version__, "machine": platform.machine(),
            "processor": platform.processor(),
            **{k: out[k] for k in ("case", "plant", "duration_s", "reference_duration_s",
                                   "repeats")}}
    report = {"meta": meta, "results": out["results"], "speedup": out["speedup"]}
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
