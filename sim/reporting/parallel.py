"""Write many run directories at once, over processes (``pin-dem paper``'s outputs).

Writing a run directory (CSV, URDFs, criterion (21), two figures in PNG and SVG) costs more
CPU than the compiled run itself, so the paper job first runs every closed loop (alone on the
machine, so that their ``us_per_control_period`` means what it says), then writes the
directories in worker processes. The workers are forked after the runs: they inherit the
:class:`~sim.loop.runlog.RunResult` objects in memory (nothing is pickled but the label going
in and the metrics coming out). Where ``fork`` is not available (Windows, macOS where forking a
process that holds system frameworks is unsafe) or one worker is asked for, the directories
are written one after the other in this process. Each directory is written exactly as
:func:`sim.reporting.outputs.write_run` writes it alone; a failure to write one is that run's
``failed`` status, never the others'.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any

from pin_dem.sim.loop.runlog import RunResult
from pin_dem.sim.reporting.outputs import write_run

#: (run, its directory, figure title) of the directories being written; set before the
#: workers are forked, read by them
_PENDING: dict[str, tuple[RunResult, Path, str | None]] = {}


def default_workers() -> int:
    """The processes to write with: the CPUs this process may use (at most 8)."""
    try:
        n = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        n = os.cpu_count() or 1
    return max(1, min(n, 8))


def can_fork() -> bool:
    """Whether worker processes can be forked safely here: Linux and the BSDs, and not from
    a daemonic process (a campaign's or a pool's worker may not have children)."""
    return ("fork" in multiprocessing.get_all_start_methods() and sys.platform != "darwin"
            and not multiprocessing.current_process().daemon)


def _write_one(label: str) -> dict[str, Any]:
    """Write one pending run directory; a failure comes back as the run's status."""
    res, out, title = _PENDING[label]
    try:
        return write_run(res, out, title)
    except Exception as exc:  # outputs of one run must not cost the others
        return {"status": "failed", "error": f"writing outputs: {type(exc).__name__}: {exc}"}


def _worker_init() -> None:
    # Ctrl-C goes to the whole process group: the parent decides (the directories being
    # written are finished, the rest cancelled), the workers do not die half-way
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def write_runs(items: Sequence[tuple[str, RunResult, Path, str | None]],
               workers: int | None = None,
               meanwhile: Callable[[], None] | None = None) -> dict[str, dict[str, Any]]:
    """Write the run directory of each ``(label, run, directory, title)``; return the metrics
    by label, in the order given. ``workers``: processes (default :func:`default_workers`;
    1 writes here, one after the other). ``meanwhile`` runs in this process while the workers
    write (the parent has nothing else to do). Ctrl-C lets the directories being written
    finish, cancels the rest and raises :class:`KeyboardInterrupt` with the metrics written
    so far as its ``done`` attribute (a dict by label)."""
    n = default_workers() if workers is None else max(1, int(workers))
    n = min(n, len(items))
    done: dict[str, dict[str, Any]] = {}
    if n <= 1 or not can_fork():
        if meanwhile is not None:
            meanwhile()
        try:
            for label, res, out, title in items:
                _PENDING[label] = (res, out, title)
                try:
                    done[label] = _write_one(label)
                finally:
                    _PENDING.pop(label, None)
        except KeyboardInterrupt as exc:
            exc.done = done  # type: ignore[attr-defined]
            raise
        return done
    _PENDING.clear()
    _PENDING.update({label: (res, out, title) for label, res, out, title in items})
    futures: dict[str, Future[dict[str, Any]]] = {}
    pool = ProcessPoolExecutor(max_workers=n, mp_context=multiprocessing.get_context("fork"),
                               initializer=_worker_init)
    try:
        for label, *_ in items:  # every worker is forked at the first submit
            futures[label] = pool.submit(_write_one, label)
        if meanwhile is not None:
            meanwhile()
        for label, fut in futures.items():
            try:
                done[label] = fut.result()
            except BrokenProcessPool:  # a worker died (killed, out of memory): write here
                done[label] = _write_one(label)
    except KeyboardInterrupt as exc:
        pool.shutdown(wait=True, cancel_futures=True)
        for label, fut in futures.items():
            if label not in done and fut.done() and not fut.cancelled() \
                    and fut.exception() is None:
                done[label] = fut.result()
        exc.done = done  # type: ignore[attr-defined]
        raise
    finally:
        pool.shutdown(wait=True)
        _PENDING.clear()
    return done
