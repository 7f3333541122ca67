"""Cost of one closed-loop control period on the compiled path (sim.loop.compiled) beside today's
Python loop (``simulate``), all measured in one run on ``paper_disturbed`` (4 s at 1 kHz):

- ``baseline``: the frozen loop before issue 11 (``baseline_loop.py``, the "today's simulate"
  of the issue's targets); ``python``: ``simulate(setup)`` (the fast Python loop) and
  ``simulate(reference=True)``; every Python run on a fresh setup built outside the timing;
- ``vm``: the compiled period in ``mapaccum`` chunks in CasADi's virtual machine (no C compiler
  at run time), a whole checked run (``run``) and the bare chunk calls (``bare``);
- ``c``: the same as generated C (``gcc -O3``);
- trials per second of whole 4 s runs through ``map`` over 16 trials: 1 and 2 threads of
  CasADi's map, and 2 worker processes with 8 trials each.

    python benchmarks/bench_compiled.py            # ~1 min, writes results/bench/compiled.json
    python benchmarks/bench_compiled.py --quick    # shorter runs, for the smoke test

Ratios are to ``baseline`` and ``python`` in the same run (the machine may be shared: read
ratios, not absolutes). Medians over repeats.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import platform
import statistics
import sys
import time
from functools import partial
from pathlib import Path

import numpy as np
from baseline_loop import simulate_baseline  # type: ignore[import-not-found]

from pin_dem.sim.loop.compiled.loop import CompiledLoop, run_trials
from pin_dem.sim.loop.run import simulate
from pin_dem.sim.setup.build import build
from pin_dem.sim.setup.scenario import load_scenario

REPO = Path(__file__).resolve().parent.parent
DEFAULT_OUTPUT = REPO / "results" / "bench" / "compiled.json"


_WORKER: dict = {}


def _worker_init(name: str, duration: float, codegen: bool) -> None:
    """Build the loop once per worker process (not timed)."""
    sc = load_scenario(name).replace(sim={"duration": duration})
    loop = CompiledLoop.build(build(sc), codegen=codegen, verbose=False).prepare()
    _WORKER["loop"] = loop


def _worker_trials(trials: int) -> int:
    loop = _WORKER["loop"]
    run_trials(loop, np.repeat(loop.x0()[:, None], trials, axis=1))
    return trials


def _median(f, repeats: int) -> float:
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        out.append(time.perf_counter() - t0)
    return statistics.median(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-o", "--output", default=str(DEFAULT_OUTPUT))
    ap.add_argument("--scenario", default="paper_disturbed")
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    sc = load_scenario(args.scenario)
    if args.quick:
        sc = sc.replace(sim={"duration": 0.5})
    reps = 2 if args.quick else 5
    trials = 4 if args.quick else 16
    N = int(round(sc.sim.duration / sc.sim.dt_control)) + 1
    setup_time = {}
    t0 = time.perf_counter()
    vm = CompiledLoop.build(build(sc)).prepare()
    setup_time["vm_build_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    c = CompiledLoop.build(build(sc), codegen=True).prepare()
    setup_time["c_build_and_compile_s"] = time.perf_counter() - t0

    # interleaved rounds: on a shared machine every variant sees the same load. A case is
    # (prepare, periods): prepare() does the untimed work (a fresh setup for the Python
    # loops) and returns the timed call. "baseline" is the loop before issue 11, the
    # "today's simulate" the targets are ratios to.
    cases = {"baseline": (lambda: partial(simulate_baseline, build(sc)), N),
             "python": (lambda: partial(simulate, build(sc)), N)}
    for name, loop in (("vm", vm), ("c", c)):
        cases[f"{name}_run"] = (lambda loop=loop: loop.run, N)
        ev = loop.evaluator()
        x0 = loop.x0()
        s = np.arange(loop.chunk, dtype=float)
        n_calls = max(N // loop.chunk, 1)

        def bare(ev=ev, x0=x0, s=s, n_calls=n_calls) -> None:
            for _ in range(n_calls):
                ev(x0, s)

        cases[f"{name}_bare"] = (lambda bare=bare: bare, n_calls * loop.chunk)
    for name, loop in (("vm", vm), ("c", c)):
        xs = np.repeat(loop.x0()[:, None], trials, axis=1)
        for threads in (1, 2):
            cases[f"trials_{name}_{threads}_threads"] = (
                lambda loop=loop, xs=xs, threads=threads: partial(run_trials, loop, xs,
                                                                  threads),
                N * trials)
    pools = {}
    for name, codegen in (("vm", False), ("c", True)):
        pool = multiprocessing.get_context("spawn").Pool(
            2, _worker_init, (sc.name, sc.sim.duration, codegen))
        pool.map(_worker_trials, [1, 1])  # warm up both workers
        pools[name] = pool
        cases[f"trials_{name}_2_processes"] = (
            lambda pool=pool: partial(pool.map, _worker_trials,
                                      [trials // 2, trials - trials // 2]),
            N * trials)
    times: dict[str, list[float]] = {k: [] for k in cases}
    cpu: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(reps):
        for k, (prepare, _n) in cases.items():
            f = prepare()
            c0, t0 = time.process_time(), time.perf_counter()
            f()
            times[k].append(time.perf_counter() - t0)
            cpu[k].append(time.process_time() - c0)
    for pool in pools.values():
        pool.close()
        pool.join()
    us = {k: statistics.median(times[k]) / cases[k][1] * 1e6 for k in cases
          if not k.startswith("trials_")}
    us["python_reference"] = _median(lambda: simulate(sc, reference=True), 1) / N * 1e6
    # CPU time of this process (robust to other load on a shared machine; not meaningful for
    # the worker-process cases, whose work runs elsewhere)
    cpu_us = {k: statistics.median(cpu[k]) / cases[k][1] * 1e6 for k in cases
              if not k.startswith("trials_")}
    tps = {k[len("trials_"):]: trials / statistics.median(times[k]) for k in cases
           if k.startswith("trials_")}
    tps["python_1_process"] = 1e6 / (us["python"] * N)
    ratio = {k: us["python"] / v for k, v in us.items() if k != "python"}
    ratio_base = {k: us["baseline"] / v for k, v in us.items() if k != "baseline"}
    out = {
        "scenario": sc.name, "duration_s": sc.sim.duration, "samples": N,
        "instructions_per_period": int(vm.period.n_instructions()),
        "us_per_period": us, "speedup_vs_python": ratio,
        "speedup_vs_baseline": ratio_base, "trials_per_s": tps,
        "cpu_us_per_period": cpu_us,
        "cpu_speedup_vs_python": {k: cpu_us["python"] / v for k, v in cpu_us.items()
                                  if k != "python"},
        "cpu_speedup_vs_baseline": {k: cpu_us["baseline"] / v for k, v in cpu_us.items()
                                    if k != "baseline"},
        "trials_in_map": trials, **setup_time,
        "machine": {"python": sys.version.split()[0], "platform": platform.platform()},
    }
    path = Path(args.output)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(f"{sc.name}: {N} samples, {out['instructions_per_period']} SX instructions per "
          "period")
    for k, v in us.items():
        extra = (f"  ({ratio_base[k]:.2f}x faster than baseline, {ratio[k]:.2f}x than "
                 "python)") if k in ratio and k in ratio_base else ""
        print(f"  {k:18s} {v:9.2f} us/period{extra}")
    for k, v in cpu_us.items():
        print(f"  cpu {k:14s} {v:9.2f} us/period of process CPU time "
              f"({cpu_us['baseline'] / v:.2f}x baseline, {cpu_us['python'] / v:.2f}x python)")
    for k, v in tps.items():
        print(f"  {k:18s} {v:9.1f} trials/s ({sc.sim.duration:g} s runs)")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
