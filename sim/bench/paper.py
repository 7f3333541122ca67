"""What ``pin-dem paper`` costs: its wall time in a subprocess (:func:`paper_wall`, the
``speed`` section's last target) and, in one process, the split of its jobs' time between
``simulate`` and writing the run directories (:func:`paper_split`)."""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path


def paper_wall(backend: str, quick: bool) -> float:
    """Wall time [s] of ``pin-dem paper --out DIR --quiet --backend B`` in a fresh process
    (``--quick``: a 0.3 s nominal case without the sweep, a smoke run)."""
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "pin_dem.sim.cli", "paper", "--out", f"{tmp}/paper",
               "--quiet", "--backend", backend]
        if quick:
            cmd += ["--duration", "0.3", "--no-sweep", "--case", "nominal"]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"pin-dem paper --backend {backend} failed (exit "
                           f"{proc.returncode}): {proc.stderr.strip()[-500:]}")
    return wall


def paper_split(quick: bool) -> dict[str, float]:
    """The jobs of ``pin-dem paper`` in one process: the total of ``simulate`` with the
    default backend (auto) and with the Python loop, interleaved job by job, and of writing
    the run directories (``write_run``: CSV, URDFs, metrics, H-infinity criterion, figures)
    of the auto runs [s]. The disk cache is warmed by a first pass over the jobs."""
    from pin_dem.sim.loop.run import simulate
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
