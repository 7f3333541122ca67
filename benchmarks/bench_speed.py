"""Speed where users feel it, measured side by side in one run (the ratios are the result;
the machine may be shared, so absolute times are noisy):

- ``per_call``: ``simulate(paper_disturbed, backend=B)`` for a 4 s run, a different gain k0 on
  every call (the notebook user's case), second call onwards, for B = compiled (CasADi's VM),
  compiled-c (generated C), auto (the default), python (the Python loop), beside the frozen
  plain numpy + Pinocchio loop of ``baseline_loop.py`` (``baseline``); the ratio of each to
  ``baseline``. Setup building is inside the call (what the user pays).
- ``first_call``: the first such call in a fresh process (the disk cache warm: the structure's
  period and its C already built once), and the import of the package.
- ``campaign``: runs per second of ``sim.campaign.runner.run_campaign`` (``pin-dem
  montecarlo``) on ``paper_disturbed`` with every trial drawing its own masses, inertias,
  lengths, centres of mass, disturbance, surface and noise (a new model per trial), 1 and 2
  LocalCluster workers, steady rate (after each worker's first row), for compiled-c,
  compiled and python (the last on fewer trials).
- ``paper``: wall time of ``pin-dem paper --out DIR --quiet`` in a subprocess: with the
  default backend auto twice (the first builds what the cache lacks, once per structure;
  the second is the timed one), and with ``--backend python`` unless ``--no-paper-python``.

    python benchmarks/bench_speed.py                 # ~5 min, writes results/bench/speed.json
    python benchmarks/bench_speed.py --quick         # a smoke run (seconds)
    python benchmarks/bench_speed.py --only-paper-split   # adds paper_split (~3 min)

``paper_split`` (``--only-paper-split``, added to the same JSON): ``pin-dem paper``'s jobs in
one process, the time of ``simulate`` (auto, and the Python loop, interleaved job by job)
beside the time of writing the run directories.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from baseline_loop import simulate_baseline  # type: ignore[import-not-found]
from bench_campaign import measure  # type: ignore[import-not-found]

from pin_dem.sim.loop.run import simulate
from pin_dem.sim.setup.build import build
from pin_dem.sim.setup.scenario import load_scenario

REPO = Path(__file__).resolve().parent.parent
DEFAULT_OUTPUT = REPO / "results" / "bench" / "speed.json"
BACKENDS = ("compiled", "compiled-c", "auto", "python")

_FIRST = """
import time, sys
t0 = time.perf_counter()
from pin_dem.sim.loop.run import simulate
from pin_dem.sim.setup.scenario import load_scenario
t1 = time.perf_counter()
sc = load_scenario("paper_disturbed").replace(sim={{"duration": {duration}}},
                                              controller={{"k0": 51.0}})
res = simulate(sc, backend="{backend}")
t2 = time.perf_counter()
print(t1 - t0, t2 - t1, res.backend)
"""


def per_call(duration: float, reps: int) -> dict[str, float]:
    """Median wall time [s] of one call per backend, a new gain each call, interleaved."""
    base = load_scenario("paper_disturbed").replace(sim={"duration": duration})
    for b in BACKENDS[:3]:  # the first call of each: builds (or loads) the structure's period
        simulate(base, backend=b)
    times: dict[str, list[float]] = {b: [] for b in (*BACKENDS, "baseline")}
    k0 = 40.0
    for _ in range(reps):
        for b in times:
            k0 += 0.37  # a changed gain on every call
            sc = base.replace(controller={"k0": k0})
            t0 = time.perf_counter()
            if b == "baseline":
                simulate_baseline(build(sc))
            else:
                res = simulate(sc, backend=b)
                assert res.backend == ("compiled-c" if b == "auto" else b), res.backend
            times[b].append(time.perf_counter() - t0)
    return {b: statistics.median(v) for b, v in times.items()}


def first_call(duration: float, backend: str) -> dict[str, float]:
    code = _FIRST.format(duration=duration, backend=backend)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    return {"import_s": float(out[0]), "first_call_s": float(out[1]), "backend": out[2]}


def paper_wall(backend: str, quick: bool) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "pin_dem.sim.cli", "paper", "--out", f"{tmp}/paper",
               "--quiet", "--backend", backend]
        if quick:
            cmd += ["--duration", "0.3", "--no-sweep", "--case", "nominal"]
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True)
        return time.perf_counter() - t0


def paper_split(quick: bool) -> dict[str, float]:
    """The jobs of ``pin-dem paper`` in one process: the total of ``simulate`` with the
    default backend (auto) and with the Python loop, interleaved job by job, and of writing
    the run directories (``write_run``: CSV, URDFs, metrics, H-infinity criterion, figures)
    of the auto runs [s]. The disk cache is warmed by a first pass over the jobs."""
    from pin_dem.sim.reporting.outputs import write_run
    from pin_dem.sim.reporting.paper import jobs, sweep_jobs

    todo = jobs("all", "dem", 0.3 if quick else None) + sweep_jobs("dem", 0.3 if quick else None)
    if quick:
        todo = todo[:3]
    for job in todo:  # warm: builds what the cache lacks, once per structure
        simulate(job.scenario)
    tot = {"simulate_auto_s": 0.0, "simulate_python_s": 0.0, "write_run_s": 0.0}
    with tempfile.TemporaryDirectory() as tmp:
        for i, job in enumerate(todo):
            t0 = time.perf_counter()
            res = simulate(job.scenario)
            t1 = time.perf_counter()
            simulate(job.scenario, backend="python")
            t2 = time.perf_counter()
            write_run(res, Path(tmp) / f"run{i}", job.title)
            t3 = time.perf_counter()
            tot["simulate_auto_s"] += t1 - t0
            tot["simulate_python_s"] += t2 - t1
            tot["write_run_s"] += t3 - t2
    tot["jobs"] = len(todo)
    return tot


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-o", "--output", default=str(DEFAULT_OUTPUT))
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--trials", type=int, default=60, help="campaign trials per measure")
    ap.add_argument("--no-paper-python", action="store_true",
                    help="skip timing pin-dem paper with --backend python (minutes)")
    ap.add_argument("--only-paper-split", action="store_true",
                    help="only the split of pin-dem paper's time (simulate vs outputs)")
    args = ap.parse_args(argv)
    if args.only_paper_split:
        split = paper_split(args.quick)
        print("pin-dem paper's jobs in one process: " + ", ".join(
            f"{k} {v:.1f}" for k, v in split.items()))
        path = Path(args.output)
        data = json.loads(path.read_text()) if path.is_file() else {}
        data["paper_split"] = split
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(data, indent=2) + "\n")
        print(f"wrote {path}")
        return 0
    duration = 0.5 if args.quick else 4.0
    reps = 2 if args.quick else 7
    out: dict = {"duration_s": duration, "scenario": "paper_disturbed"}
    calls = per_call(duration, reps)
    out["per_call_s"] = calls
    out["per_call_ratio_to_baseline"] = {b: v / calls["baseline"] for b, v in calls.items()}
    print(f"per call ({duration:g} s run, a new gain each call, median of {reps}):")
    for b, v in calls.items():
        print(f"  {b:11s} {v * 1e3:8.1f} ms  ratio to baseline {v / calls['baseline']:.4f}")
    out["first_call"] = {b: first_call(duration, b) for b in ("compiled", "compiled-c")}
    for b, v in out["first_call"].items():
        print(f"  first call in a fresh process, {b}: {v['first_call_s'] * 1e3:.0f} ms "
              f"(import {v['import_s'] * 1e3:.0f} ms)")
    trials = 4 if args.quick else args.trials
    camp = []
    for backend in ("compiled-c", "compiled", "python"):
        for workers in (1, 2):
            # the Python loop: fewer trials (about a second each)
            n = trials if backend != "python" else min(trials, 8)
            r = measure(backend, workers, n, duration, ("paper",))
            camp.append(r)
            print(f"  campaign {backend:10s} {workers} worker(s): {r['runs_per_s']:.1f} runs/s "
                  f"steady, {r['per_run_s'] * 1e3:.0f} ms per run on a worker, statuses "
                  f"{r['statuses']}", flush=True)
    out["campaign"] = camp
    # the first run builds what the cache lacks (once per structure); the second is timed
    first = paper_wall("auto", args.quick)
    out["paper_wall_s"] = {"auto_first": first, "auto": paper_wall("auto", args.quick)}
    if not args.no_paper_python:
        out["paper_wall_s"]["python"] = paper_wall("python", args.quick)
    print("  pin-dem paper wall: " + ", ".join(f"{k} {v:.1f} s"
                                               for k, v in out["paper_wall_s"].items()))
    out["machine"] = {"python": sys.version.split()[0], "platform": platform.platform()}
    path = Path(args.output)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
