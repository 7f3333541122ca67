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
                cluster = stack.enter_context(LocalCluster(
                    n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                    processes=True, dashboard_address="127.0.0.1:0", host="127.0.0.1"))
            except OSError as exc:
                raise ClusterError(f"cannot start a LocalCluster ({type(exc).__name__}: "
                                   f"{exc})") from None
            client = stack.enter_context(Client(cluster))
        _check_can_run_trials(client)
        yield client
