"""``pin-dem study NAME``: run one study into ``results/studies/NAME`` (or ``--out``)."""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any, cast

from pin_dem.errors import PinDemError
from pin_dem.sim.studies.common import STUDY_ROOT

STUDIES = ("pressing", "attenuation", "workspace", "constraint", "variants", "contact")


def _print_summary(name: str, s: dict[str, Any]) -> None:
    if name == "pressing":
        print(f"pull tolerance {s['pull_tolerance']:g} (multiplier units)")
        for key, v in s["keeps_contact"].items():
            print(f"  {key}: lambda_d keeping contact strictly: {v['strict_ok'] or 'none'}; "
                  f"within tolerance: {v['within_tolerance_ok'] or 'none'}")
    elif name == "attenuation":
        g = s["gamma"]
        for variant, w in s["sweep"].items():
            b = w["finished"]
            if b:
                print(f"  {variant}: sweep's largest incremental gain {b['gain']:.3f} at "
                      f"{b['frequency_hz']:g} Hz (amplitude x{b['amplitude_scale']:g}); "
                      f"hypotheses broken on {len(w['hypotheses_broken'])} runs")
            wc = s["worst_case"].get(variant)
            if wc:
                print(f"  {variant}: searched {wc['searched_gain']:.3f} (linearised "
                      f"{wc['linearised_gain']:.3f}); worst case found "
                      f"{wc['worst_case_gain']:.3f}, over the weightings "
                      f"{wc['max_gain_over_weightings']:.3f} (linearised "
                      f"{wc['linearised_gain_over_weightings']:.3f}); the loop frozen at "
                      f"the start: H-infinity norm {wc['hinf_norm_at_start']:.3f} (over the "
                      f"weightings {wc['hinf_norm_at_start_over_weightings']:.3f}); a torque "
                      f"with w = 0 "
                      f"moves s~ by {wc['null_direction_gain_per_nm']:.3f} per N m; "
                      f"gamma = {g:g} (all lower bounds)")
    elif name == "workspace":
        print(f"  static conditions hold on {s['fraction_of_valid_starts_stable']:.0%} of the "
              f"non-singular starts (position gain > 0: "
              f"{s['fraction_position_gain_positive']:.0%}; g_f < 0: "
              f"{s['fraction_force_gain_negative']:.0%}; |k_lambda g_f| >= 1: "
              f"{s['fraction_force_loop_unstable']:.0%}); prediction vs runs: "
              f"{s['prediction_agrees_with_runs']}; predicted unstable and not ok: "
              f"{s['predicted_unstable_not_ok']}; predicted stable and ok: "
              f"{s['predicted_stable_ok']}; "
              f"stable along the run and ok: {s['stable_along_run_ok']}")
    elif name == "contact":
        print("  runs ok per controller, of " + str(s["cases"]) + " cases: "
              + ", ".join(f"{c} {n}" for c, n in s["ok"].items()))
        for r in s["ablation"]:
            print(f"  ablation {r['variant']}: {r['status']} (t = {r['sim_time_s']:.2f} s)")
    else:
        print(json.dumps({k: v for k, v in s.items() if k != "rows"}, indent=1,
                         default=str)[:3000])


def _runner(name: str) -> Callable[..., dict[str, Any]]:
    """The ``run_study`` of study ``name`` (imported on demand)."""
    import importlib

    return cast(Callable[..., dict[str, Any]],
                importlib.import_module(f"pin_dem.sim.studies.{name}").run_study)


#: the small grids of ``--quick``
QUICK: dict[str, dict[str, Any]] = {
    "pressing": {"lambda_d": (0.02, 0.05), "ramps": (0.5,)},
    "attenuation": {"frequencies": (1.0, 10.0), "amplitudes": (1.0,), "search_duration": 1.0,
                    "iterations": 3},
    "workspace": {"points": 15, "run_points": 2},
    "constraint": {"tilts": (0.0, 0.05), "offsets": (0.0,)},
    "variants": {},
    "contact": {"frictions": (0.5,), "cones": ("elliptic",), "lambda_d": (0.02,),
                "distances": (0.1,), "controllers": ("contact", "paper"), "spatial": False,
                "ablation": False, "duration": 1.0},
}


def _cmd_study(args: argparse.Namespace) -> int:
    from pin_dem.sim.reporting.io import check_output_dir

    out = Path(args.out) if args.out is not None else STUDY_ROOT / args.name
    check_output_dir(out if args.out is None else args.out)  # first: it writes last
    kw: dict[str, Any] = {"duration": args.duration, "show_progress": not args.quiet}
    if args.quick:
        kw.update(QUICK[args.name])
        if args.duration is not None:
            kw["duration"] = args.duration
    if args.name == "variants" and args.duration is None:
        kw.pop("duration")
    if args.workers != 1:
        if args.name != "contact":
            raise PinDemError("--workers: only the contact study runs in several processes")
        kw["workers"] = args.workers
    summary = _runner(args.name)(out, **kw)
    _print_summary(args.name, summary)
    print(f"results in {out}")
    return 0


def _positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if not 1 <= n <= 64:
        raise argparse.ArgumentTypeError(f"must be 1 to 64, got {n}")
    return n


def add_study_command(sub: argparse._SubParsersAction) -> None:
    """Register ``pin-dem study``."""
    p = sub.add_parser("study", help="run a study (sweep of runs) into results/studies/NAME")
    p.add_argument("name", choices=STUDIES,
                   help="pressing (lambda_d a one-sided contact needs), attenuation (sweep and "
                        "searched worst-case L2 gain, lower bounds, vs gamma), workspace "
                        "(literal-law loop gains over start configurations), constraint "
                        "(tilted/offset surface), variants (literal vs coupled input map), "
                        "contact (every controller on one-sided, frictional surfaces of the SM "
                        "and MuJoCo plants)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="output folder (default results/studies/NAME)")
    p.add_argument("--duration", type=float, default=None, help="override run length [s]")
    p.add_argument("--quick", action="store_true", help="a small grid (a smoke test)")
    p.add_argument("--workers", type=_positive_int, default=1, metavar="N",
                   help="processes for the runs (contact study; default 1)")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=_cmd_study)
