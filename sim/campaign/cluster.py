"""Reach the dask cluster a campaign runs on, and check it can run trials, before anything is
written: a bad address, a closed port, a scheduler without workers or a worker without
pin-dem is a :class:`~.errors.ClusterError` (one line), never a half-made campaign directory.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Any

from pin_dem.sim.campaign.errors import ClusterError

#: LocalCluster worker processes allowed per core (each runs one trial at a time)
MAX_WORKERS_PER_CORE = 4
#: what a worker must import to run a trial
WORKER_MODULE = "pin_dem.sim.campaign.trial"
PROTOCOLS = ("tcp", "tls")
#: dask settings of the LocalCluster a campaign starts (its workers run many short trials of a
#: few milliseconds each; measured on the paper's disturbed DEM, 2 workers, 600 compiled
#: trials, four campaigns each way: 187-200 runs/s with both, 165-186 with dask's defaults):
#: - no ``MALLOC_TRIM_THRESHOLD_`` in the workers' environment (dask sets 65536 to give freed
#:   memory back to the system; set explicitly, it also turns off glibc's adaptive mmap
#:   threshold, so every array above 128 KiB, e.g. a run's log, is mapped and zeroed anew:
#:   0.8-1.5 ms more per trial, measured in one process);
#: - no statistical profiler in the workers (it samples the running trial's stack every 10 ms
#:   for the dashboard's profile page).
#: A cluster started by hand (``dask worker``) keeps its own settings; the how-to page on
#: clusters gives the same two as a dask configuration file.
LOCAL_CLUSTER_CONFIG = {
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
    "distributed.worker.profile.enabled": False,
}


def max_workers() -> int:
    """The largest ``--workers`` accepted: :data:`MAX_WORKERS_PER_CORE` per core."""
    return MAX_WORKERS_PER_CORE * (os.cpu_count() or 1)


def check_workers(workers: int | None) -> None:
    """``--workers``: None (one per core) or 1..:func:`max_workers`."""
    if workers is not None and not 1 <= workers <= max_workers():
        raise ClusterError(f"--workers must be between 1 and {max_workers()} "
                           f"({MAX_WORKERS_PER_CORE} per core), got {workers}")


def check_address(address: str) -> str:
    """``--scheduler``: ``[tcp://|tls://]HOST:PORT`` with a port in 1..65535."""
    proto, sep, loc = address.rpartition("://")
    proto = proto if sep else "tcp"
    if proto == "inproc":  # a cluster in this process (processes=False): the API's, tests'
        return address
    host, colon, port = loc.rpartition(":")
    hint = "give the scheduler's address as tcp://HOST:PORT"
    if proto not in PROTOCOLS:
        raise ClusterError(f"--scheduler {address!r}: protocol {proto!r} is not one of "
                           f"{', '.join(PROTOCOLS)}; {hint}")
    if not colon or not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise ClusterError(f"--scheduler {address!r} is not HOST:PORT with a port in "
                           f"1..65535; {hint}")
    return f"{proto}://{loc}"


def _scheduler_file_address(path: str) -> str:
    try:
        address = json.loads(Path(path).read_text())["address"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ClusterError(f"--scheduler-file {path}: not a dask scheduler file "
                           f"({type(exc).__name__}: {exc}); `dask scheduler "
                           "--scheduler-file PATH` writes one") from None
    return check_address(str(address))


def _check_can_run_trials(client: Any) -> None:
    """Every worker imports the trial module (a worker without pin-dem fails here, once,
    on the client's console, not in its own log for every task)."""
    answers = client.run(exec, f"import {WORKER_MODULE}", {}, on_error="return")
    for worker, answer in sorted(answers.items()):
        if isinstance(answer, BaseException):
            raise ClusterError(f"worker {worker} cannot run trials ({type(answer).__name__}: "
                               f"{answer}): install pin-dem with the [dist] extra in every "
                               "worker's environment")


@contextmanager
def connect(scheduler: str | None = None, scheduler_file: str | None = None,
            workers: int | None = None, timeout: float = 30.0) -> Iterator[Any]:
    """A ``distributed.Client`` of a running scheduler (``scheduler`` address or
    ``scheduler_file``) or of a new LocalCluster of ``workers`` single-threaded processes,
    with at least one worker that can import pin-dem (waiting up to ``timeout`` [s])."""
    import dask
    from distributed import Client, LocalCluster

    if sum(x is not None for x in (scheduler, scheduler_file, workers)) > 1:
        raise ClusterError("give one of --scheduler, --scheduler-file and --workers")
    check_workers(workers)
    if not timeout > 0:
        raise ClusterError(f"--timeout must be > 0 s, got {timeout}")
    with ExitStack() as stack:
        if scheduler is not None or scheduler_file is not None:
            address = (check_address(scheduler) if scheduler is not None
                       else _scheduler_file_address(str(scheduler_file)))
            try:
                client = stack.enter_context(Client(address, timeout=timeout))
            except OSError as exc:  # refused, unresolvable, timed out
                raise ClusterError(f"cannot reach the dask scheduler at {address} within "
                                   f"{timeout:g} s ({type(exc).__name__}: {exc}); start one "
                                   "(dask scheduler) or check the address") from None
            try:
                client.wait_for_workers(1, timeout=timeout)
            except TimeoutError:
                raise ClusterError(f"no worker joined the dask scheduler at {address} "
                                   f"within {timeout:g} s; start one: dask worker {address} "
                                   "--nthreads 1") from None
        else:
            try:
                with dask.config.set(LOCAL_CLUSTER_CONFIG):  # read as the workers start
                    cluster = stack.enter_context(LocalCluster(
                        n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                        processes=True, dashboard_address="127.0.0.1:0", host="127.0.0.1"))
            except OSError as exc:
                raise ClusterError(f"cannot start a LocalCluster ({type(exc).__name__}: "
                                   f"{exc})") from None
            client = stack.enter_context(Client(cluster))
        _check_can_run_trials(client)
        yield client
