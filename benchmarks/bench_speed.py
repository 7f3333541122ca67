"""The project's speed targets beside their measured values and the frozen baseline loop: a
thin wrapper of ``pin-dem bench --only speed`` (:mod:`pin_dem.sim.bench.speed`, where the
measurements are described) that keeps this script's options and its JSON file.

    python benchmarks/bench_speed.py                 # minutes, writes results/bench/speed.json
    python benchmarks/bench_speed.py --quick         # a smoke run
    python benchmarks/bench_speed.py --only-paper-split   # adds paper_split (~3 min)
    python benchmarks/bench_speed.py --sections per_call,campaign --campaign-backends compiled-c
    python benchmarks/bench_speed.py --sections per_call --clock cpu --reps 9

``paper_split`` (``--only-paper-split``, added to the same JSON): ``pin-dem paper``'s jobs in
one process, the time of ``simulate`` (auto, and the Python loop, interleaved job by job)
beside the time of writing the run directories (:func:`pin_dem.sim.bench.paper.paper_split`).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from pin_dem.sim.bench import speed
from pin_dem.sim.bench.paper import paper_split

REPO = Path(__file__).resolve().parent.parent
DEFAULT_OUTPUT = REPO / "results" / "bench" / "speed.json"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-o", "--output", default=str(DEFAULT_OUTPUT))
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--trials", type=int, default=None,
                    help="campaign trials per measure (default: the section's)")
    ap.add_argument("--no-paper-python", action="store_true",
                    help="skip timing pin-dem paper with --backend python (minutes)")
    ap.add_argument("--only-paper-split", action="store_true",
                    help="only the split of pin-dem paper's time (simulate vs outputs)")
    ap.add_argument("--sections", default=",".join(speed.PARTS),
                    help="comma-separated parts to run (default: all)")
    ap.add_argument("--campaign-backends", default=",".join(speed.CAMPAIGN_BACKENDS),
                    help="comma-separated backends of the campaign part (auto: the SM plant)")
    ap.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                    help="per_call: wall time, or this process's CPU time (a shared machine)")
    ap.add_argument("--reps", type=int, default=None, help="per_call: calls per backend")
    args = ap.parse_args(argv)
    path = Path(args.output)
    path.parent.mkdir(parents=True, exist_ok=True)
    if args.only_paper_split:
        split = paper_split(args.quick)
        print("pin-dem paper's jobs in one process: " + ", ".join(
            f"{k} {v:.1f}" for k, v in split.items()))
        data = json.loads(path.read_text()) if path.is_file() else {}
        data["paper_split"] = split
    else:
        data = speed.bench_speed(args.quick, REPO / "results" / "bench", args.trials,
                                 False if args.no_paper_python else None,
                                 tuple(args.sections.split(",")),
                                 tuple(args.campaign_backends.split(",")), args.clock,
                                 args.reps)
        print(speed.table(data))
    path.write_text(json.dumps(data, indent=2) + "\n")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
