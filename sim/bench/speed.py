"""The ``speed`` section (``pin-dem bench --only speed``): the project's speed targets, each
beside its measured value and the frozen baseline loop, with "met" or "not met".

Measured in one run (the machine may be shared: the ratios measured side by side are the
result, absolute times are noisy):

- ``per_call``: ``simulate(paper_disturbed, backend=B)`` for a 4 s run, a different gain k0 on
  every call (the notebook user's case), second call onwards, setup building inside the call,
  median of 7 interleaved calls, for B = compiled (CasADi's VM), compiled-c (generated C),
  auto (the default), python (the Python loop), beside the frozen plain numpy + Pinocchio
  loop of ``benchmarks/baseline_loop.py`` (``baseline``, from a source checkout only).
- ``first_call``: the first such call in a fresh process (the disk cache warm: the structure's
  period and its C built once before), and the import of the package.
- ``campaign``: runs per second of ``pin-dem montecarlo``'s runner
  (:mod:`pin_dem.sim.bench.campaign`), every trial a new draw of the model, on 1 and 2
  LocalCluster workers, :data:`CAMPAIGN_TRIALS` trials on the compiled path (enough for its
  batches to reach their full size and the rate to be steady; 8 in the Python loop):
  ``paper_disturbed`` (DEM plant) for compiled-c, compiled and python, and
  ``paper_disturbed_sm`` (SM plant) with the default backend; ``baseline_runs_per_s`` is
  the frozen loop's serial rate in this process (one build + run after another).
- ``paper``: wall time of ``pin-dem paper --out DIR --quiet`` in a subprocess, twice with the
  default backend (the first builds what the disk cache lacks, once per structure; the second
  is the one the target judges), then with ``--backend python`` (not with ``--quick``).
- ``scaling``: the figure of the ``scaling`` section (cost per period against 2 to 12 joints)
  and its growth, read from the ``--out`` folder.

``--quick`` is a smoke run (0.5 s runs, few calls and trials, a 0.3 s ``pin-dem paper``): its
verdicts are not judged, the targets speak of 4 s runs and the full command.
"""

from __future__ import annotations

import os
import platform
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

from pin_dem.sim.bench import scaling
from pin_dem.sim.bench.campaign import campaign_rate
from pin_dem.sim.bench.paper import paper_wall
from pin_dem.sim.bench.timing import BASELINE_ABSENT, baseline_loop, median_wall
from pin_dem.sim.loop.run import simulate
from pin_dem.sim.setup.build import build
from pin_dem.sim.setup.scenario import load_scenario

BACKENDS = ("compiled", "compiled-c", "auto", "python")
#: the parts of the section (``parts=`` of :func:`bench_speed` runs a subset)
PARTS = ("per_call", "first_call", "campaign", "paper")
#: the campaign rows' backends: the DEM plant's three, ``auto`` for the SM plant's rows
CAMPAIGN_BACKENDS = ("compiled-c", "compiled", "python", "auto")
#: trials of a compiled campaign measure: with 2 workers its batches reach their full size
#: (:data:`sim.campaign.batch.MAX_BATCH` pairs per task) after the first 120 pairs, and the
#: rate is steady well after that: 300 trials on the DEM plant last about 1.5 s on 2 workers,
#: of which that ramp and the last batches, when one worker is idle, are a large share
#: (measured on the same code: 186-213 runs/s with 300 trials, 237-245 with 1000)
CAMPAIGN_TRIALS = 1000
#: (key, what, bound, sense, unit): the project's speed targets
TARGETS = (
    ("per_call_ratio", "per call / frozen baseline loop, 4 s paper run, auto", 0.01, "<=", ""),
    ("per_call_ms", "per call, 4 s paper run, auto", 20.0, "<=", "ms"),
    ("campaign_dem", "campaign, DEM plant, generated C, 2 workers", 200.0, ">=", "runs/s"),
    ("campaign_sm", "campaign, SM plant, auto, 2 workers", 50.0, ">=", "runs/s"),
    ("paper_wall", "pin-dem paper wall, after the one-time build", 30.0, "<=", "s"),
)
#: the width of the target column of :func:`table`
_WHAT = max(len(t[1]) for t in TARGETS)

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


def per_call(duration: float, reps: int,
             baseline: Callable[[Any], Any] | None, clock: str = "wall") -> dict[str, Any]:
    """Median wall time [s] of one call per backend (and of the baseline loop on a setup built
    inside the timing, as ``simulate`` builds it), a new gain each call, interleaved; with the
    backend each actually ran on. ``clock="cpu"``: the CPU time of this process instead
    (other work on a shared machine inflates it less)."""
    now = time.process_time if clock == "cpu" else time.perf_counter
    base = load_scenario("paper_disturbed").replace(sim={"duration": duration})
    used = {}
    for b in BACKENDS:  # the first call of each: builds (or loads) the structure's period
        used[b] = simulate(base, backend=b).backend
    runs: dict[str, Callable[[Any], Any]] = {b: partial(_simulate, backend=b) for b in BACKENDS}
    if baseline is not None:
        runs["baseline"] = partial(_baseline, baseline)
    times: dict[str, list[float]] = {b: [] for b in runs}
    k0 = 40.0
    for _ in range(reps):
        for b, run in runs.items():
            k0 += 0.37  # a changed gain on every call
            sc = base.replace(controller={"k0": k0})
            t0 = now()
            run(sc)
            times[b].append(now() - t0)
    med = {b: statistics.median(v) for b, v in times.items()}
    out: dict[str, Any] = {"per_call_s": med, "backend_used": used, "clock": clock}
    if baseline is not None:
        out["ratio_to_baseline"] = {b: v / med["baseline"] for b, v in med.items()}
    return out


def _simulate(sc: Any, backend: str) -> Any:
    return simulate(sc, backend=backend)


def _baseline(baseline: Callable[[Any], Any], sc: Any) -> Any:
    return baseline(build(sc))  # the setup built inside the timing, as simulate builds it


def first_call(duration: float, backend: str) -> dict[str, Any]:
    """The import and the first call of ``simulate`` in a fresh process [s]."""
    code = _FIRST.format(duration=duration, backend=backend)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    return {"import_s": float(out[0]), "first_call_s": float(out[1]), "backend": out[2]}


def _auto_is_python(scenario: str) -> bool:
    """Whether the default backend runs ``scenario`` in the Python loop (then its campaign
    gets fewer trials: about a second each)."""
    try:
        from pin_dem.sim.loop.compiled import auto_backend
    except ImportError:
        return True
    return auto_backend(build(load_scenario(scenario)))[0] not in ("compiled", "compiled-c")


def campaigns(trials: int, duration: float, quick: bool,
              backends: tuple[str, ...] = CAMPAIGN_BACKENDS) -> list[dict[str, Any]]:
    """The campaign rows (module doc) of ``backends`` (``auto``: the SM plant's rows);
    ``--quick`` measures only the targets' 2-worker rows."""
    configs = [("paper_disturbed", b, w) for b in ("compiled-c", "compiled", "python")
               for w in (1, 2)] + [("paper_disturbed_sm", "auto", w) for w in (1, 2)]
    if quick:
        configs = [("paper_disturbed", "compiled-c", 2), ("paper_disturbed_sm", "auto", 2)]
    configs = [c for c in configs if c[1] in backends]
    rows = []
    for scenario, backend, workers in configs:
        slow = backend == "python" or (backend == "auto" and _auto_is_python(scenario))
        n = min(trials, 8) if slow else trials
        r = campaign_rate(backend, workers, n, duration, ("paper",), scenario)
        rows.append(r)
        print(f"  campaign {scenario} {backend} {workers} worker(s): {r['runs_per_s']:.1f} "
              f"runs/s", file=sys.stderr, flush=True)
    return rows


def baseline_rates(duration: float, reps: int,
                   baseline: Callable[[Any], Any]) -> dict[str, float]:
    """The frozen loop's serial runs per second (build + run, one after another) per plant."""
    out = {}
    for scenario in ("paper_disturbed", "paper_disturbed_sm"):
        sc = load_scenario(scenario).replace(sim={"duration": duration})
        out[scenario] = 1.0 / median_wall(partial(_baseline, baseline, sc), reps)
    return out


def _rate(rows: list[dict[str, Any]], scenario: str, backend: str, workers: int) -> Any:
    return next((r["runs_per_s"] for r in rows if (r["scenario"], r["backend"], r["workers"])
                 == (scenario, backend, workers)), None)


def targets(data: dict[str, Any]) -> list[dict[str, Any]]:
    """Each target of :data:`TARGETS` with its measured value, the frozen baseline loop's
    value where one exists, and ``met`` (None when not judged: a ``--quick`` run or a value
    not measured)."""
    calls = data.get("per_call") or {"per_call_s": {}}
    camp = data.get("campaign") or []
    base_rates = data.get("baseline_runs_per_s") or {}
    auto_s = calls["per_call_s"].get("auto")
    base_s = calls["per_call_s"].get("baseline")
    measured = {
        "per_call_ratio": calls.get("ratio_to_baseline", {}).get("auto"),
        "per_call_ms": 1e3 * auto_s if auto_s is not None else None,
        "campaign_dem": _rate(camp, "paper_disturbed", "compiled-c", 2),
        "campaign_sm": _rate(camp, "paper_disturbed_sm", "auto", 2),
        "paper_wall": (data.get("paper_wall_s") or {}).get("auto"),
    }
    baseline = {
        "per_call_ratio": 1.0 if base_s is not None else None,
        "per_call_ms": 1e3 * base_s if base_s is not None else None,
        "campaign_dem": base_rates.get("paper_disturbed"),
        "campaign_sm": base_rates.get("paper_disturbed_sm"),
        "paper_wall": None,  # the frozen loop has no pin-dem paper; see the python row
    }
    rows = []
    for key, what, bound, sense, unit in TARGETS:
        value = measured[key]
        met = None
        if value is not None and not data["quick"]:
            met = bool(value <= bound) if sense == "<=" else bool(value >= bound)
        rows.append({"target": key, "what": what, "bound": bound, "sense": sense,
                     "unit": unit, "measured": value, "baseline": baseline[key], "met": met})
    return rows


def bench_speed(quick: bool = False, out: Path | None = None,
                trials: int | None = None,
                paper_python: bool | None = None, parts: tuple[str, ...] = PARTS,
                campaign_backends: tuple[str, ...] = CAMPAIGN_BACKENDS, clock: str = "wall",
                reps: int | None = None) -> dict[str, Any]:
    """The section (module doc); ``out`` is the folder of the scaling figure it refers to;
    ``parts`` of :data:`PARTS` and ``campaign_backends`` run a part of it (a target whose
    part is left out is not judged); ``clock`` and ``reps``: the per-call part's clock
    (:func:`per_call`) and calls per backend."""
    unknown = sorted(set(parts) - set(PARTS))
    if unknown:
        raise ValueError(f"unknown speed part {unknown[0]!r} (choose from {', '.join(PARTS)})")
    duration = 0.5 if quick else 4.0
    reps = reps or (2 if quick else 7)
    baseline = baseline_loop()
    if baseline is None:
        print(f"  {BASELINE_ABSENT}", file=sys.stderr)
    load0 = os.getloadavg() if hasattr(os, "getloadavg") else None
    data: dict[str, Any] = {"quick": quick, "scenario": "paper_disturbed",
                            "duration_s": duration, "calls": reps,
                            "baseline": "benchmarks/baseline_loop.py" if baseline else None}
    if baseline is None:
        data["baseline_note"] = BASELINE_ABSENT
    if "per_call" in parts:
        print("  per call ...", file=sys.stderr, flush=True)
        data["per_call"] = per_call(duration, reps, baseline, clock)
    if "first_call" in parts:
        data["first_call"] = {b: first_call(duration, b) for b in ("compiled", "compiled-c")}
    if "campaign" in parts:
        data["campaign"] = campaigns(4 if quick else trials or CAMPAIGN_TRIALS, duration,
                                     quick, campaign_backends)
        if baseline is not None:
            data["baseline_runs_per_s"] = baseline_rates(duration, 1 if quick else 3,
                                                         baseline)
    if "paper" in parts:
        print("  pin-dem paper ...", file=sys.stderr, flush=True)
        # the first run builds what the disk cache lacks (once per structure); the second
        # is the one judged
        walls = {"auto_first": paper_wall("auto", quick), "auto": paper_wall("auto", quick)}
        if paper_python if paper_python is not None else not quick:
            walls["python"] = paper_wall("python", quick)
        data["paper_wall_s"] = walls
    data["scaling"] = scaling.figure_reference(out if out is not None else Path("results")
                                               / "bench")
    data["targets"] = targets(data)
    data["machine"] = {"python": sys.version.split()[0], "platform": platform.platform(),
                       "cpus": os.cpu_count(), "loadavg_start": load0,
                       "loadavg_end": os.getloadavg() if hasattr(os, "getloadavg") else None}
    return data


def _fmt(value: Any, unit: str) -> str:
    if value is None:
        return "-"
    return f"{value:.4f}" if unit == "" else f"{value:.1f} {unit}"


def table(data: dict[str, Any]) -> str:
    """The targets beside their measured values, then the measurements behind them."""
    head = "speed targets" + (" (--quick: a smoke run, not judged)" if data["quick"] else "")
    out = [head, f"{'target':<{_WHAT}} {'bound':>14} {'measured':>14} {'baseline loop':>14}"
                 "  verdict"]
    for t in data["targets"]:
        verdict = {True: "met", False: "not met", None: "not judged"}[t["met"]]
        out.append(f"{t['what']:<{_WHAT}} {t['sense'] + ' ' + _fmt(t['bound'], t['unit']):>14} "
                   f"{_fmt(t['measured'], t['unit']):>14} {_fmt(t['baseline'], t['unit']):>14}"
                   f"  {verdict}")
    calls = data.get("per_call")
    if calls:
        out.append(f"\nper call ({data['duration_s']:g} s paper_disturbed run, a new gain each "
                   f"call, median of {data['calls']}):")
        for b, v in calls["per_call_s"].items():
            ratio = calls.get("ratio_to_baseline", {}).get(b)
            used = calls["backend_used"].get(b, b)
            out.append(f"  {b:<11} {1e3 * v:9.1f} ms" + (f"  ratio to baseline {ratio:.4f}"
                                                         if ratio is not None else "")
                       + (f"  (ran on {used})" if used != b else ""))
    if data.get("baseline_note"):
        out.append(f"  {data['baseline_note']}")
    for b, v in (data.get("first_call") or {}).items():
        out.append(f"  first call in a fresh process, {b}: {1e3 * v['first_call_s']:.0f} ms "
                   f"(import {1e3 * v['import_s']:.0f} ms)")
    if data.get("campaign"):
        out.append("campaigns (every trial a new model draw; steady runs/s after each "
                   "worker's first task):")
    for r in data.get("campaign") or []:
        note = ("; " + r["backend_notes"][0].removeprefix("pin-dem: ")
                if r["backend_notes"] else "")
        out.append(f"  {r['scenario']:<20} {r['backend']:<10} {r['workers']} worker(s) "
                   f"{r['runs']:>3} runs {r['runs_per_s']:8.1f} runs/s, "
                   f"{1e3 * r['per_run_s']:.0f} ms per run on a worker, statuses "
                   f"{', '.join(r['statuses'])}{note}")
    for scenario, rate in (data.get("baseline_runs_per_s") or {}).items():
        out.append(f"  {scenario:<20} frozen baseline loop, serial in one process: "
                   f"{rate:.2f} runs/s")
    if data.get("paper_wall_s"):
        out.append("pin-dem paper wall: " + ", ".join(
            f"{k} {v:.1f} s" for k, v in data["paper_wall_s"].items())
            + " (auto_first builds what the disk cache lacks)")
    machine = data.get("machine", {})
    load = machine.get("loadavg_start"), machine.get("loadavg_end")
    if None not in load:
        out.append(f"load average (1 min) {load[0][0]:.1f} at the start, {load[1][0]:.1f} at "
                   f"the end, {machine['cpus']} CPUs")
    sc = data["scaling"]
    if sc["figures"]:
        out.append(f"cost per plant period, {sc['n_from']} -> {sc['n_to']} joints: "
                   f"{sc['plant_period_us'][0]:.0f} -> {sc['plant_period_us'][1]:.0f} us "
                   f"(x{sc['factor']:.2f}); figure {', '.join(sc['figures'])}")
    else:
        out.append(f"cost against the number of joints: no figure yet (`{sc['missing']}`)")
    return "\n".join(out)
