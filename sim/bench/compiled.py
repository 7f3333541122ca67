"""The ``compiled`` section: one closed-loop control period on the compiled path
(:mod:`pin_dem.sim.loop.compiled`) beside the Python loop, all measured in one run on
``paper_disturbed`` (4 s at 1 kHz; ``--quick`` 0.5 s).

- ``baseline``: the frozen loop before issue 11 (``benchmarks/baseline_loop.py``, a source
  checkout only); ``python``: ``simulate(setup)`` and ``simulate(reference=True)``; every
  Python run on a fresh setup built outside the timing;
- ``vm``: the compiled period in ``mapaccum`` chunks in CasADi's virtual machine, a whole
  checked run (``run``) and the bare chunk calls (``bare``); ``c``: the same as generated C,
  the period in a plain C loop (:class:`~pin_dem.sim.loop.compiled.native.PeriodLoop`);
- trials per second of whole runs through ``map`` of the ``mapaccum`` chunk over 16 trials:
  1 and 2 threads of CasADi's map, and 2 worker processes with 8 trials each.

Wall and process CPU time per period, medians over interleaved rounds; ratios to
``baseline`` and ``python`` of the same run. Needs the ``[fast]`` extra (a note without it).
"""

from __future__ import annotations

import multiprocessing
import statistics
import time
from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np

from pin_dem.sim.bench.timing import BASELINE_ABSENT, baseline_loop, median_wall
from pin_dem.sim.loop.run import simulate
from pin_dem.sim.setup.build import build
from pin_dem.sim.setup.scenario import load_scenario

_WORKER: dict[str, Any] = {}


def _worker_init(name: str, duration: float, codegen: bool) -> None:
    """Build the loop once per worker process (not timed)."""
    from pin_dem.sim.loop.compiled.loop import CompiledLoop

    sc = load_scenario(name).replace(sim={"duration": duration})
    _WORKER["loop"] = CompiledLoop.build(build(sc), codegen=codegen, verbose=False).prepare()


def _worker_trials(trials: int) -> int:
    from pin_dem.sim.loop.compiled.loop import run_trials

    loop = _WORKER["loop"]
    run_trials(loop, np.repeat(loop.x0()[:, None], trials, axis=1))
    return trials


def _returns(f: Callable[[], object]) -> Callable[[], Callable[[], object]]:
    """A case's preparation that has nothing to prepare."""
    return lambda: f


def _bare(loop: Any, n_calls: int) -> Callable[[], None]:
    """``n_calls`` bare chunk calls of a prepared compiled loop (no checks, no logs kept): the
    caller a run uses (as C the period loop, in the VM the ``mapaccum`` chunk)."""
    ev, x0, theta = loop._one_trial(loop.chunk), loop.x0(), loop.theta
    s = np.arange(loop.chunk, dtype=float)
    Y = np.empty((loop.chunk, loop.layout.ny))

    def bare() -> None:
        for _ in range(n_calls):
            ev.into(x0, s, Y, None, theta)

    return bare


def bench_compiled(quick: bool = False, scenario: str = "paper_disturbed") -> dict[str, Any]:
    """The section (module doc)."""
    from pin_dem.sim.loop.compiled import available

    why = available()
    if why is not None:
        return {"available": False, "reason": str(why)}
    from pin_dem.sim.loop.compiled.loop import CompiledLoop, run_trials

    sc = load_scenario(scenario)
    if quick:
        sc = sc.replace(sim={"duration": 0.5})
    reps, trials = (2, 4) if quick else (5, 16)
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
    # loops) and returns the timed call
    cases: dict[str, tuple[Callable[[], Callable[[], object]], int]] = {
        "python": (lambda: partial(simulate, build(sc), backend="python"), N)}
    baseline = baseline_loop()
    if baseline is not None:
        base_run = baseline
        cases["baseline"] = (lambda: partial(base_run, build(sc)), N)
    for name, loop in (("vm", vm), ("c", c)):
        cases[f"{name}_run"] = (_returns(loop.run), N)
        n_calls = max(N // loop.chunk, 1)
        cases[f"{name}_bare"] = (_returns(_bare(loop, n_calls)), n_calls * loop.chunk)
    for name, loop in (("vm", vm), ("c", c)):
        xs = np.repeat(loop.x0()[:, None], trials, axis=1)
        for threads in (1, 2):
            cases[f"trials_{name}_{threads}_threads"] = (
                _returns(partial(run_trials, loop, xs, threads)), N * trials)
    pools = {}
    for name, codegen in (("vm", False), ("c", True)):
        pool = multiprocessing.get_context("spawn").Pool(
            2, _worker_init, (sc.name, sc.sim.duration, codegen))
        pool.map(_worker_trials, [1, 1])  # warm up both workers
        pools[name] = pool
        cases[f"trials_{name}_2_processes"] = (
            _returns(partial(pool.map, _worker_trials, [trials // 2, trials - trials // 2])),
            N * trials)
    times: dict[str, list[float]] = {k: [] for k in cases}
    cpu: dict[str, list[float]] = {k: [] for k in cases}
    try:
        for _ in range(reps):
            for k, (prepare, _n) in cases.items():
                f = prepare()
                c0, t0 = time.process_time(), time.perf_counter()
                f()
                times[k].append(time.perf_counter() - t0)
                cpu[k].append(time.process_time() - c0)
    finally:
        for pool in pools.values():
            pool.close()
            pool.join()
    loops = [k for k in cases if not k.startswith("trials_")]
    us = {k: statistics.median(times[k]) / cases[k][1] * 1e6 for k in loops}
    us["python_reference"] = median_wall(lambda: simulate(sc, reference=True), 1) / N * 1e6
    # CPU time of this process (robust to other load on a shared machine; not meaningful for
    # the worker-process cases, whose work runs elsewhere)
    cpu_us = {k: statistics.median(cpu[k]) / cases[k][1] * 1e6 for k in loops}
    tps = {k[len("trials_"):]: trials / statistics.median(times[k]) for k in cases
           if k.startswith("trials_")}
    tps["python_1_process"] = 1e6 / (us["python"] * N)

    def ratios(d: dict[str, float], to: str) -> dict[str, float]:
        return {k: d[to] / v for k, v in d.items() if k != to} if to in d else {}

    return {"available": True, "scenario": sc.name, "duration_s": sc.sim.duration,
            "samples": N, "instructions_per_period": int(vm.period.n_instructions()),
            "us_per_period": us, "speedup_vs_python": ratios(us, "python"),
            "speedup_vs_baseline": ratios(us, "baseline"), "trials_per_s": tps,
            "cpu_us_per_period": cpu_us, "cpu_speedup_vs_python": ratios(cpu_us, "python"),
            "cpu_speedup_vs_baseline": ratios(cpu_us, "baseline"), "trials_in_map": trials,
            "baseline_note": None if baseline is not None else BASELINE_ABSENT,
            **setup_time}


def table(out: dict[str, Any]) -> str:
    """The console lines of :func:`bench_compiled`."""
    if not out["available"]:
        return f"compiled: not run ({out['reason']})"
    lines = [f"compiled path, {out['scenario']}: {out['samples']} samples, "
             f"{out['instructions_per_period']} SX instructions per period"]
    base, py = out["speedup_vs_baseline"], out["speedup_vs_python"]
    for k, v in out["us_per_period"].items():
        extra = (f"  ({base[k]:.2f}x faster than baseline, {py[k]:.2f}x than python)"
                 if k in base and k in py else "")
        lines.append(f"  {k:18s} {v:9.2f} us/period{extra}")
    cpu = out["cpu_us_per_period"]
    for k, v in cpu.items():
        rel = ", ".join(f"{cpu[r] / v:.2f}x {r}" for r in ("baseline", "python") if r in cpu)
        lines.append(f"  cpu {k:14s} {v:9.2f} us/period of process CPU time ({rel})")
    for k, v in out["trials_per_s"].items():
        lines.append(f"  {k:18s} {v:9.1f} trials/s ({out['duration_s']:g} s runs)")
    if out["baseline_note"]:
        lines.append(f"  {out['baseline_note']}")
    return "\n".join(lines)
