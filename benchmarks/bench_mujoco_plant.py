"""Microseconds per 1 ms control period of the pressing case on the MuJoCo, DEM and SM
plants, in one process: a wrapper of ``pin-dem bench --only plants``
(:mod:`pin_dem.sim.bench.plants`, where the measurement is described) that keeps this
script's JSON file.

    python benchmarks/bench_mujoco_plant.py          # ~30 s: results/bench/mujoco_plant.json
    python benchmarks/bench_mujoco_plant.py --quick  # a few seconds, for the smoke test
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
from pathlib import Path

from pin_dem.sim.bench import plants

REPO = Path(__file__).resolve().parent.parent
DEFAULT_OUTPUT = REPO / "results" / "bench" / "mujoco_plant.json"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="short runs, one repeat")
    ap.add_argument("-o", "--output", type=Path, default=DEFAULT_OUTPUT)
    args = ap.parse_args(argv)
    out = plants.bench_plants(args.quick)
    print(plants.table(out))
    if not out["available"]:
        return 1
    report = {"meta": {"quick": args.quick, "duration_s": out["duration_s"],
                       "repeats": out["repeats"], "python": platform.python_version(),
                       "mujoco": out["mujoco"], "machine": platform.machine()},
              "results": out["results"]}
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
