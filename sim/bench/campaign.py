"""Monte Carlo campaign throughput: runs per second of
:func:`pin_dem.sim.campaign.runner.run_campaign` (the code ``pin-dem montecarlo`` runs) with
every trial drawing its own model (masses, inertias, lengths, centres of mass), disturbance,
surface and sensor noise, on W LocalCluster workers.

``runs_per_s`` is the steady rate: the rows after each worker's first task (which also
imports the packages) over the time they took; ``trials_per_s_with_startup`` divides all runs
by the whole wall time, cluster start included. ``per_run_s`` is the median task wall time
on a worker (draw + build + simulate + metrics)."""

from __future__ import annotations

import statistics
import tempfile
from pathlib import Path
from typing import Any

from pin_dem.sim.setup.scenario import load_scenario


def campaign_rate(backend: str, workers: int, trials: int, duration: float,
                  controllers: tuple[str, ...] = ("paper",),
                  scenario: str = "paper_disturbed") -> dict[str, Any]:
    """One fresh campaign of ``trials`` x ``controllers`` runs into a temporary directory;
    its rates (module doc), the statuses of its rows and the backends they ran on."""
    # imported here: the campaign needs the [dist] extra, the rest of pin-dem bench does not
    # (and pin-dem montecarlo names the missing extra itself)
    from pin_dem.sim.campaign.runner import CampaignSpec, run_campaign
    from pin_dem.sim.campaign.table import read_table

    base = load_scenario(scenario).replace(sim={"duration": duration})
    spec = CampaignSpec(base, trials, controllers, seed=0, backend=backend)
    with tempfile.TemporaryDirectory() as tmp:
        info = run_campaign(spec, Path(tmp) / "mc", workers=workers, progress=False)
        rows = read_table(Path(tmp) / "mc").to_pylist()
    per_run = statistics.median(r["task_wall_time_s"] for r in rows)
    t = info["row_times_s"]
    # steady rate: after every worker's first task (it also imports the packages); the rows
    # of a batch (compiled campaigns may run several pairs per task) arrive at one time
    arrivals = sorted(set(t))
    k = min(workers, len(arrivals) - 1)
    start = arrivals[k - 1] if k >= 1 else 0.0
    steady = sum(x > start for x in t) / (t[-1] - start) if k >= 1 and t[-1] > start else \
        len(t) / t[-1]
    # a compiled backend that fell back says so in the row's note (the Python loop ran)
    notes = sorted({r.get("backend_note") or "" for r in rows} - {""})
    return {"scenario": scenario, "backend": backend, "workers": workers,
            "runs": info["to_run"], "wall_time_s": info["wall_time_s"],
            "submit_to_last_row_s": t[-1], "trials_per_s": steady / len(controllers),
            "runs_per_s": steady, "trials_per_s_with_startup": info["to_run"]
            / info["wall_time_s"] / len(controllers), "per_run_s": per_run,
            "statuses": sorted({r["status"] for r in rows}), "backend_notes": notes,
            "batch_size": info.get("batch_size", 1)}
