"""``pin-dem montecarlo``: a Monte Carlo robustness campaign of one scenario."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pin_dem.sim.campaign.cluster import MAX_WORKERS_PER_CORE
from pin_dem.sim.campaign.sampling import CONTROLLERS
from pin_dem.sim.campaign.spec import BACKENDS, FLUSH_EVERY, MAX_TRIALS


def _cmd_montecarlo(args: argparse.Namespace) -> int:
    from pin_dem.sim.campaign.errors import CampaignError

    try:
        import distributed  # noqa: F401
        import pyarrow  # noqa: F401
    except ImportError as exc:
        raise CampaignError(f"montecarlo needs the [dist] extra ({exc.name} is missing): "
                            "pip install 'pin-dem[dist]'") from None
    from pin_dem.sim.campaign.cluster import check_workers
    from pin_dem.sim.campaign.lock import DirLock
    from pin_dem.sim.campaign.runner import CampaignSpec, run_campaign, tidy
    from pin_dem.sim.campaign.summary import write_summary
    from pin_dem.sim.setup.scenario import load_scenario

    check_workers(args.workers)
    base = load_scenario(args.scenario)
    if args.duration is not None:
        base = base.replace(sim={"duration": args.duration})
    controllers = tuple(c.strip() for c in args.controllers.split(",") if c.strip())
    seed = base.seed if args.seed is None else args.seed
    spec = CampaignSpec(base, args.trials, controllers, seed, args.backend)
    spec.validate()
    out = Path(args.out)
    if args.summary_only:
        if not (out / "campaign.json").is_file():
            raise CampaignError(f"{out} holds no campaign (no campaign.json); run it without "
                                "--summary-only first")
        with DirLock(out):
            tidy(out, args.repair)
            summary = write_summary(out, spec)
    else:
        command = ["pin-dem", *sys.argv[1:]] if Path(sys.argv[0]).name == "pin-dem" else None
        try:
            info = run_campaign(spec, out, scheduler=args.scheduler, workers=args.workers,
                                scheduler_file=args.scheduler_file, timeout=args.timeout,
                                flush_every=args.flush_every, flush_seconds=args.flush_seconds,
                                progress=not args.quiet, command=command, repair=args.repair,
                                summarize=True)
        except KeyboardInterrupt:
            print(f"interrupted: every finished row is in {out / 'table'}; rerun the same "
                  "command to run the missing ones", file=sys.stderr)
            return 130
        if info["to_run"]:
            rate = info["to_run"] / info["wall_time_s"] if info["wall_time_s"] else 0.0
            print(f"ran {info['to_run']} runs on {info['workers']} workers in "
                  f"{info['wall_time_s']:.1f} s ({rate:.2f} runs/s)")
        summary = info["summary"]
    print(summary["table_md"])
    print(f"summary in {out / 'summary.md'}")
    return 0


def add_montecarlo_command(sub: argparse._SubParsersAction) -> None:
    """Register ``pin-dem montecarlo``."""
    p = sub.add_parser("montecarlo", help="Monte Carlo robustness campaign on dask.distributed")
    p.add_argument("scenario", help="scenario TOML (its [montecarlo] table gives the "
                   "distributions), or a name in sim/scenarios/")
    p.add_argument("--trials", type=int, required=True,
                   help=f"number of trials (draws), 1 to {MAX_TRIALS:_}")
    p.add_argument("--controllers", default="paper,coupled,nn_off,model_based,pd",
                   help=f"comma-separated, the first is the main one ({', '.join(CONTROLLERS)})")
    p.add_argument("--seed", type=int, default=None, help="campaign seed (default: the "
                   "scenario's seed)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--scheduler", default=None, help="address of a running dask "
                       "scheduler, tcp://HOST:PORT (default: a LocalCluster)")
    where.add_argument("--scheduler-file", default=None, metavar="PATH", help="the file "
                       "`dask scheduler --scheduler-file PATH` writes (instead of --scheduler)")
    where.add_argument("--workers", type=int, default=None, help="LocalCluster worker "
                       f"processes (default: one per core; at most {MAX_WORKERS_PER_CORE} "
                       "per core)")
    p.add_argument("--timeout", type=float, default=30.0, metavar="S", help="wait at most S "
                   "seconds for the scheduler and its first worker (default 30)")
    p.add_argument("--backend", choices=BACKENDS, default="auto",
                   help="simulate backend of every run (auto, the default: generated C "
                   "where the [fast] extra and the scenario allow, else python; compiled: "
                   "CasADi's VM; compiled-c: generated C, compiled once per robot structure "
                   "and controller, cached; the compiled ones fall back to python, with a "
                   "note in the row, for what they do not compile: the contact "
                   "controller on the pinned DEM plant, arms of more than three joints on the "
                   "DEM plant (or on MuJoCo with another controller than contact), a "
                   "sensor delay on the DEM and SM plants; the MuJoCo plant runs with the "
                   "compiled controller, the contact controller's included)")
    p.add_argument("--duration", type=float, default=None, help="override sim.duration [s]")
    p.add_argument("--flush-every", type=int, default=FLUSH_EVERY, metavar="N",
                   help=f"rows per Parquet part file (default {FLUSH_EVERY})")
    p.add_argument("--flush-seconds", type=float, default=10.0, metavar="S",
                   help="flush finished rows at least every S seconds (default 10)")
    p.add_argument("--summary-only", action="store_true",
                   help="write the summary from the table without running")
    p.add_argument("--repair", action="store_true", help="first remove duplicate rows "
                   "from the table (keeps the oldest copy of each (trial, controller))")
    p.add_argument("--out", required=True, help="campaign directory")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_montecarlo)
