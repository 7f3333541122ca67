"""Microseconds per control period of the MuJoCo plant's closed loop, the Python loop against
the compiled controller: a wrapper of ``pin-dem bench --only mujoco_compiled``
(:mod:`pin_dem.sim.bench.mujoco_compiled`, where the measurement is described) that keeps
this script's options and its JSON file.

    python benchmarks/bench_mujoco_compiled.py          # ~1 min: results/bench/mujoco_compiled.json
    python benchmarks/bench_mujoco_compiled.py --quick  # a few seconds, for a smoke test
"""

from __future__ import annotations

import argparse
import json
import platform
from pathlib import Path

from pin_dem.sim.bench import mujoco_compiled

REPO = Path(__file__).resolve().parent.parent
DEFAULT_OUTPUT = REPO / "results" / "bench" / "mujoco_compiled.json"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short runs, one round")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("-o", "--output", type=Path, default=DEFAULT_OUTPUT)
    args = ap.parse_args()
    out = mujoco_compiled.bench_mujoco_compiled(args.quick, args.rounds)
    print(mujoco_compiled.table(out))
    if not out["available"]:
        return 1
    report = {"python": platform.python_version(), "machine": platform.machine(),
              "rounds": out["rounds"], "cases": out["cases"]}
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(report, indent=2))
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
