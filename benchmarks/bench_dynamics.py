"""Microseconds per call of each pin_dem dynamics query, beside the raw Pinocchio calls it
wraps, so that the Python-wrapper overhead (validation, copies, symmetrisation, the Euler
rate transform) is visible.

Models: the paper's planar DEM (urdf/uarm_dem.urdf) and the spatial three-joint DEM (every
query), and the UR5 on a spacecraft, SM and DEM (joint-space queries).

    python benchmarks/bench_dynamics.py            # ~10 s, writes results/bench/dynamics.json
    python benchmarks/bench_dynamics.py --quick    # a few repeats, for the smoke test

Timings are the median over repeats of timeit batches (one core, no warm-up effects: each
statement is run once before timing).
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import timeit
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pinocchio as pin

from pin_dem.sim.bench import QUERY_MODELS, query_calls

REPO = Path(__file__).resolve().parent.parent
DEFAULT_OUTPUT = REPO / "results" / "bench" / "dynamics.json"

#: (label, class, URDF, queries): the models of ``pin-dem bench``
MODELS = QUERY_MODELS


def time_us(fn: Callable[[], object], repeat: int, budget: float) -> float:
    """Median over ``repeat`` batches of the time per call [us]; each batch ~``budget`` s."""
    fn()
    timer = timeit.Timer(fn)
    one = min(timer.repeat(repeat=3, number=1))
    number = max(1, int(budget / max(one, 1e-7)))
    return statistics.median(t / number for t in timer.repeat(repeat=repeat, number=number)) * 1e6


def run(quick: bool = False) -> dict[str, object]:
    repeat, budget = (3, 2e-4) if quick else (7, 2e-2)
    rows = []
    from pin_dem.examples import urdf_path

    for label, cls, urdf, queries in MODELS:
        rigid = cls.from_urdf(urdf_path(urdf))
        calls = query_calls(rigid)
        for query in queries:
            ours, raw = calls[query]
            wrapper_us = time_us(ours, repeat, budget)
            raw_us = time_us(raw, repeat, budget)
            rows.append({
                "model": label, "nv": rigid.nv, "query": query,
                "wrapper_us": wrapper_us, "raw_us": raw_us,
                "overhead_us": wrapper_us - raw_us, "ratio": wrapper_us / raw_us,
            })
    return {
        "meta": {
            "python": sys.version.split()[0], "pinocchio": pin.__version__,
            "numpy": np.__version__, "machine": platform.machine(),
            "processor": platform.processor() or platform.machine(),
            "repeat": repeat, "batch_budget_s": budget, "quick": quick,
            "statistic": "median over repeats of the mean time per call in a batch [us]",
        },
        "results": rows,
    }


def table(report: dict[str, object]) -> str:
    lines = [f"{'model':<13} {'nv':>3} {'query':<29} {'pin_dem':>9} {'raw pin':>9} "
             f"{'overhead':>9} {'ratio':>6}",
             f"{'':<13} {'':>3} {'':<29} {'[us]':>9} {'[us]':>9} {'[us]':>9}"]
    for r in report["results"]:  # type: ignore[union-attr]
        lines.append(f"{r['model']:<13} {r['nv']:>3} {r['query']:<29} {r['wrapper_us']:>9.2f} "
                     f"{r['raw_us']:>9.2f} {r['overhead_us']:>9.2f} {r['ratio']:>6.2f}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="few short repeats (smoke test)")
    parser.add_argument("-o", "--output", type=Path, default=DEFAULT_OUTPUT,
                        help=f"JSON output (default {DEFAULT_OUTPUT.relative_to(REPO)})")
    args = parser.parse_args(argv)
    report = run(quick=args.quick)
    print(table(report))
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {args.output}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
