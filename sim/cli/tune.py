"""``pin-dem tune``: Optuna over a controller's gains on campaign draws (see :mod:`.run`)."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path
from typing import Any


def _cmd_tune(args: argparse.Namespace) -> int:
    from pin_dem.sim.setup.scenario import load_scenario
    from pin_dem.sim.tune.run import run_tune

    base = load_scenario(args.scenario)
    if args.duration is not None:
        base = base.replace(sim={"duration": args.duration})
    over: dict[str, Any] = {k: v for k, v in (
        ("draws", args.draws), ("objective", args.objective), ("sampler", args.sampler),
        ("holdout", args.holdout), ("seed", args.seed)) if v is not None}
    if over:
        base = base.replace(tune=over)
    out = Path(args.out)
    command = shlex.join(["pin-dem", "tune", *args.argv[1:]]) if args.argv else ""
    try:
        run_tune(base, out, args.trials, storage=args.storage, workers=args.workers,
                 scheduler=args.scheduler, backend=args.backend, progress=not args.quiet,
                 timeout=args.timeout, command=command)
    except KeyboardInterrupt:
        print(f"interrupted: every finished candidate is in the study; rerun the same "
              f"command to run the missing ones ({out})", file=sys.stderr)
        return 130
    print((out / "report.md").read_text())
    print(f"best gains in {out / 'best.toml'}")
    return 0


def add_tune_command(sub: argparse._SubParsersAction) -> None:
    """Register ``pin-dem tune``."""
    p = sub.add_parser("tune", help="tune a controller's gains with Optuna over campaign "
                       "draws (resumable study, held-out comparison)")
    p.add_argument("scenario", help="scenario TOML (its [tune] table: gains, ranges, cost; "
                   "its [montecarlo] table: the draws), or a shipped scenario's name")
    p.add_argument("--trials", type=int, required=True, help="finished candidates the study "
                   "should hold (a rerun resumes up to this number)")
    p.add_argument("--draws", type=int, default=None, help="campaign draws per candidate "
                   "(overrides tune.draws)")
    p.add_argument("--objective", choices=("cvar", "mean"), default=None,
                   help="aggregation over the draws (overrides tune.objective)")
    p.add_argument("--sampler", choices=("tpe", "cmaes"), default=None,
                   help="Optuna sampler (overrides tune.sampler)")
    p.add_argument("--holdout", type=int, default=None, help="held-out draws of the final "
                   "comparison, 0 for none (overrides tune.holdout)")
    p.add_argument("--seed", type=int, default=None, help="campaign seed of the tuning "
                   "draws, also the sampler's (overrides tune.seed)")
    p.add_argument("--storage", default=None, metavar="URL", help="SQLAlchemy URL of the "
                   "study (default: sqlite:///DIR/study.db)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None, help="LocalCluster worker "
                       "processes (default: one per core; 1: in this process, no cluster)")
    where.add_argument("--scheduler", default=None, help="address of a running dask "
                       "scheduler, tcp://HOST:PORT")
    p.add_argument("--timeout", type=float, default=30.0, metavar="S",
                   help="wait at most S seconds for the scheduler and its first worker")
    p.add_argument("--backend", choices=("auto", "python", "reference", "compiled",
                                         "compiled-c"),
                   default="auto", help="simulate backend (default auto: generated C, "
                   "compiled once per robot structure and controller, every gain and draw "
                   "an input; what it does not compile, e.g. the contact controller on the "
                   "pinned DEM plant, runs in Python)")
    p.add_argument("--duration", type=float, default=None, help="override sim.duration [s]")
    p.add_argument("--out", required=True, help="directory of the study and its outputs")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=_cmd_tune)
