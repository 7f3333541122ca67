"""``pin-dem paper``, ``pin-dem run`` and ``pin-dem scan`` (the simulation commands)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

#: sim.loop.run.BACKENDS, spelled out so that building the parser imports no numerics
BACKENDS = ("auto", "python", "reference", "compiled", "compiled-c")


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {value}")
    return value


def _cmd_paper(args: argparse.Namespace) -> int:
    from pin_dem.errors import ScenarioError
    from pin_dem.sim.reporting.io import check_output_dir
    from pin_dem.sim.reporting.paper import run_paper

    if args.duration is not None and not (0 < args.duration < float("inf")):
        raise ScenarioError("sim.duration", f"--duration must be positive, got {args.duration}")
    check_output_dir(args.out)  # validate first; run_paper creates it

    summary = run_paper(args.case, args.plant, Path(args.out), duration=args.duration,
                        sweep=not args.no_sweep, progress=not args.quiet,
                        backend=args.backend, workers=args.workers)
    print(summary["table"])
    for key, value in summary.get("ratios", {}).items():
        print(f"rms tracking error, adaptive / network-off ({key}): {value:.3f}")
    for key, value in summary.get("dem_vs_sm_max_ee_difference_m", {}).items():
        print(f"DEM plant vs SM plant, max end-effector difference ({key}): {value:.3e} m "
              "closed loop, "
              f"{summary['dem_vs_sm_open_loop_max_ee_difference_m'][key]:.3e} m open loop "
              "(same torques)")
    for key, value in summary.get("fastest_stable_Z_inv", {}).items():
        print(f"fastest stable adaptation rate Z^-1 ({key}): {value}")
    print(f"results in {args.out}")
    for key, value in summary.get("pull_fraction", {}).items():
        print(f"fraction of samples where the contact pulls ({key}): {value:.1%}")
    # statuses are results (degraded, contact_lost, diverged are findings); exit 1 only when
    # a run of the job could not be carried out
    failed = [k for k, m in summary["runs"].items() if m["status"] in ("failed", "interrupted")]
    return 1 if failed else 0


def _cmd_run(args: argparse.Namespace) -> int:
    from pin_dem.sim.loop.run import simulate
    from pin_dem.sim.reporting.io import check_run_dir
    from pin_dem.sim.reporting.outputs import write_run
    from pin_dem.sim.reporting.paper import metrics_table
    from pin_dem.sim.setup.scenario import load_scenario

    sc = load_scenario(args.scenario)
    out = Path(args.out) if args.out is not None else Path("results") / sc.name
    check_run_dir(out if args.out is None else args.out)  # before a long run, not after
    res = simulate(sc, progress=not args.quiet, backend=args.backend)
    metrics = write_run(res, out)
    print(metrics_table([(sc.name, metrics)]))
    print(f"results in {out}")
    if res.status == "interrupted":  # the samples taken are kept; Ctrl-C still stops
        raise KeyboardInterrupt
    if res.status != "ok":
        print(f"run {res.status}: {res.reason}", file=sys.stderr)
        return 1
    return 0


def _cmd_mujoco(args: argparse.Namespace) -> int:
    from pin_dem.sim.reporting.io import check_output_dir
    from pin_dem.sim.studies.mujoco import run_mujoco_study

    check_output_dir(args.out)  # validate first
    summary = run_mujoco_study(Path(args.out), duration=args.duration, sweep=not args.no_sweep,
                               progress=not args.quiet)
    print(summary["table"])
    if "sweep" in summary:
        print(summary["sweep"]["table"])
    print(f"results in {args.out}")
    return 0


def _cmd_scan(args: argparse.Namespace) -> int:
    import numpy as np

    from pin_dem import DEMModel
    from pin_dem.control import LineConstraint
    from pin_dem.errors import ScenarioError
    from pin_dem.sim.setup.build import resolve_urdf
    from pin_dem.sim.setup.workspace import scan

    normal = np.asarray(args.normal, dtype=float)
    if not np.all(np.isfinite(normal)) or np.linalg.norm(normal) < 1e-12:
        raise ScenarioError("--normal", f"the line normal must be a non-zero finite vector, "
                            f"got {normal.tolist()}")
    dem = DEMModel.from_urdf(resolve_urdf(args.dem))
    if not dem.planar:
        print("scan: only planar DEMs with the line constraint are supported", file=sys.stderr)
        return 2
    # x2 is the coordinate the normal weighs most (d phi / d x2 != 0), x1 the other one
    x1 = int(np.argmin(np.abs(normal)))
    line = LineConstraint(point=np.zeros(2), normal=normal, x1_index=(x1,))
    L = np.asarray(line.L(np.zeros(1), np.zeros(2)))
    print(f"line normal {normal.tolist()}: x1 = {'xy'[x1]}_ef travels, x2 = "
          f"{'yx'[x1]}_ef follows")
    grid = np.linspace(-2.6, 2.6, args.points)
    res = scan(dem, L, np.linspace(-np.pi, np.pi, args.base_points, endpoint=False),
               [grid] * dem.n_active, np.asarray(args.distances, dtype=float))
    print("q0 [rad] | distance [m] | min |det J| [m^2] | min Hadamard ratio")
    for r in res[: args.top]:
        print(f"{np.round(r.q0, 3)} | {r.distance:+.3f} | {r.min_abs_det:.4f} | "
              f"{r.min_ratio:.3f}")
    return 0


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Register the simulation subcommands on the ``pin-dem`` parser."""
    p = sub.add_parser("paper", help="reproduce section 4 of the paper (Figures 2 and 3)")
    p.add_argument("--case", choices=("nominal", "uncertain_only", "disturbance_only",
                                      "disturbed", "all"), default="all",
                   help="which runs: one paper case alone (uncertain_only: delta without tau_d; "
                        "disturbance_only: tau_d on the nominal plant), or all comparisons "
                        "(default)")
    p.add_argument("--plant", choices=("dem", "sm", "mujoco"), default="dem",
                   help="plant of the paper runs: constrained DEM, free-floating SM or MuJoCo")
    p.add_argument("--out", default="results/paper", metavar="DIR",
                   help="output folder (default results/paper)")
    p.add_argument("--duration", type=float, default=None, help="override run length [s]")
    p.add_argument("--no-sweep", action="store_true", help="skip the adaptation-rate sweep")
    p.add_argument("--backend", choices=BACKENDS, default="auto",
                   help="closed loop of every run (see pin-dem run --backend)")
    p.add_argument("--workers", type=_positive_int, default=None, metavar="N",
                   help="processes writing the run directories after the runs (default: the "
                        "CPUs available; 1: one after the other)")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=_cmd_paper)

    p = sub.add_parser("run", help="run one scenario TOML")
    p.add_argument("scenario", help="path, or a shipped name (paper_nominal, spatial_plane, "
                   "... in sim/scenarios/)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="run directory to write (default results/<scenario name>)")
    p.add_argument("--backend", choices=BACKENDS, default="auto",
                   help="auto (default): compiled to C where the [fast] extra and the "
                        "scenario allow, else the Python loop; python: the Python loop; "
                        "reference: its slow reference twin; compiled: CasADi's virtual "
                        "machine; compiled-c: generated C (the compiled ones fall back to "
                        "Python with one line saying why; config.json records the choice)")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("mujoco", help="the paper's cases on the DEM, SM and MuJoCo plants, "
                       "and a friction/stiffness sweep on MuJoCo (needs the mujoco extra)")
    p.add_argument("--out", default="results/mujoco", metavar="DIR",
                   help="output folder (default results/mujoco)")
    p.add_argument("--duration", type=float, default=None, help="override run length [s]")
    p.add_argument("--no-sweep", action="store_true", help="skip the friction/stiffness sweep")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=_cmd_mujoco)

    p = sub.add_parser("scan", help="scan start configurations of a planar DEM on a line")
    p.add_argument("--dem", default="uarm_dem", help="planar DEM: shipped name or URDF path")
    p.add_argument("--normal", type=float, nargs=2, default=(-1.0, -1.0), metavar=("NX", "NY"),
                   help="normal of the line (default -1 -1, the paper's)")
    p.add_argument("--distances", type=float, nargs="+", default=(-0.1, 0.1), metavar="M",
                   help="travels of x1 along the line [m]")
    p.add_argument("--points", type=_positive_int, default=7,
                   help="grid points per active joint in [-2.6, 2.6] rad")
    p.add_argument("--base-points", type=_positive_int, default=4,
                   help="passive-angle samples in [-pi, pi)")
    p.add_argument("--top", type=_positive_int, default=10, help="rows to print (best first)")
    p.set_defaults(func=_cmd_scan)

    from pin_dem.sim.cli.studies import add_study_command
    add_study_command(sub)

    from pin_dem.sim.cli.viz import add_viz_command
    add_viz_command(sub)

    from pin_dem.sim.cli.campaign import add_montecarlo_command
    add_montecarlo_command(sub)
