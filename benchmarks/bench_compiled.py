"""Cost of one closed-loop control period on the compiled path beside the Python loop and
the frozen baseline loop, bare chunk calls and batched trials: a wrapper of ``pin-dem bench
--only compiled`` (:mod:`pin_dem.sim.bench.compiled`, where the measurement is described)
that keeps this script's options and its JSON file.

    python benchmarks/bench_compiled.py            # ~1 min, writes results/bench/compiled.json
    python benchmarks/bench_compiled.py --quick    # shorter runs, for the smoke test
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
from pathlib import Path

from pin_dem.sim.bench import compiled

REPO = Path(__file__).resolve().parent.parent
DEFAULT_OUTPUT = REPO / "results" / "bench" / "compiled.json"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-o", "--output", default=str(DEFAULT_OUTPUT))
    ap.add_argument("--scenario", default="paper_disturbed")
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    out = compiled.bench_compiled(args.quick, args.scenario)
    print(compiled.table(out))
    out["machine"] = {"python": sys.version.split()[0], "platform": platform.platform()}
    path = Path(args.output)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {path}")
    return 0 if out["available"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
