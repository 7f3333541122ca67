"""Shared helpers of the campaign tests: a campaign on a two-worker cluster whose one worker is
killed (SIGKILL) while it runs the campaign's tasks."""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any


def kill_a_busy_worker(spec: Any, out: Path, wanted: Callable[[list[str]], bool],
                       poll: float = 0.05) -> tuple[dict[str, Any], list[str], str]:
    """Run ``spec`` into ``out`` on a LocalCluster of two single-threaded worker processes with
    ``distributed.scheduler.allowed-failures = 0`` (a killed worker's tasks are KilledWorker at
    once) and SIGKILL one worker as soon as rows exist and its campaign tasks in flight satisfy
    ``wanted(keys)``. Returns (the campaign's info, the killed worker's campaign task keys then,
    the ``:pid`` its rows would end with); fails when no such moment comes within 60 s or the
    campaign raises."""
    import dask
    from distributed import Client, LocalCluster

    from pin_dem.sim.campaign.runner import run_campaign
    from pin_dem.sim.campaign.table import part_files

    with dask.config.set({"distributed.scheduler.allowed-failures": 0}), \
            LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                         dashboard_address="127.0.0.1:0", host="127.0.0.1") as cluster, \
            Client(cluster) as client:
        infos: list[dict[str, Any]] = []
        errors: list[BaseException] = []

        def campaign() -> None:
            try:
                infos.append(run_campaign(spec, out, scheduler=cluster.scheduler_address,
                                          progress=False, flush_every=1))
            except BaseException as exc:  # pragma: no cover - reported below
                errors.append(exc)

        th = threading.Thread(target=campaign)
        th.start()
        pids = client.run(os.getpid)
        victim, in_flight = None, []
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:  # wait until some rows exist and a task runs
            busy = {w: ks for w, ks in client.processing().items() if ks}
            if part_files(out) and busy:
                victim = next(iter(busy))
                in_flight = [str(k) for k in busy[victim] if "pin-dem-mc" in str(k)]
                if in_flight and wanted(in_flight):
                    break
            time.sleep(poll)
        assert victim is not None and in_flight and wanted(in_flight), in_flight
        os.kill(pids[victim], signal.SIGKILL)
        th.join(timeout=120)
        assert not th.is_alive() and not errors, errors
    return infos[0], in_flight, f":{pids[victim]}"
