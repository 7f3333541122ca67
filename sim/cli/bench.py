"""``pin-dem bench``: the command line of :mod:`pin_dem.sim.bench`."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from pin_dem.sim.bench.names import DEFAULT_DIR, DEFAULT_SECTIONS, SECTION_NAMES


def add_commands(sub: argparse._SubParsersAction) -> None:
    """``pin-dem bench``."""
    p = sub.add_parser("bench", help="benchmark queries, the closed loop, campaigns and the "
                                     "speed targets (against Pinocchio, MuJoCo, "
                                     "roboticstoolbox and the frozen baseline loop)")
    p.add_argument("--json", metavar="FILE", help="write the whole report as JSON")
    p.add_argument("--quick", action="store_true", help="short runs (a smoke test, ~1 min)")
    p.add_argument("--only", nargs="+", metavar="SECTION", choices=SECTION_NAMES,
                   help=f"run only these sections (default: {', '.join(DEFAULT_SECTIONS)}; "
                        f"on request: "
                        f"{', '.join(k for k in SECTION_NAMES if k not in DEFAULT_SECTIONS)}; "
                        f"'speed' reports the project's speed targets)")
    p.add_argument("--out", default=str(DEFAULT_DIR),
                   help="folder of the scaling figure (PNG + SVG) and its scaling.json, which "
                        "the speed section refers to")
    p.set_defaults(func=_cmd_bench)


def _cmd_bench(args: argparse.Namespace) -> int:
    from pin_dem.sim.bench.report import run, tables

    if args.json:
        from pin_dem.sim.reporting.io import check_output_file

        check_output_file(args.json)  # before minutes of timing
    report = run(args.quick, tuple(args.only) if args.only else None, Path(args.out))
    print(tables(report))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(report, indent=2) + "\n")
        print(f"wrote {args.json}", file=sys.stderr)
    return 0
