"""Run a campaign on dask.distributed and stream its rows into the Parquet table.

Scheduling and placement are dask's. The (trial, controller) pairs are generated lazily and
kept in flight in a window of a few tasks per worker (``distributed.as_completed`` with
``add``; widened as workers join), so memory and the time to the first row do not depend on
``--trials``. On the compiled path a task runs a batch of consecutive pairs
(:mod:`.batch`: a compiled trial takes about what dask spends on a task), in the Python loop
one pair. Only a trial's own outcome is a row (the task catches the trial's exceptions,
see :mod:`.trial`).
A task that errs on the cluster (``KilledWorker``: its worker died more than
``distributed.scheduler.allowed-failures`` times, a comm error) is resubmitted, a batch as
one task per pair, up to :data:`RESUBMITS` times; a lost scheduler cancels every task: the
run stops, keeps every finished row and raises :class:`~.errors.CampaignIncomplete` naming
how many pairs are missing; a rerun of the same command runs them. Finished rows are
buffered and flushed as a Parquet part every ``flush_every`` rows or ``flush_seconds``; on
Ctrl-C or SIGTERM the buffer is flushed before the cluster is closed. One process writes a
directory at a time (:mod:`.lock`); nothing is created in it before the cluster is
reachable.
"""

from __future__ import annotations

import logging
import shlex
import sys
import time
from collections.abc import Iterator, Sequence
from contextlib import ExitStack
from pathlib import Path
from typing import Any

from pin_dem.sim.campaign.batch import batch_size, batches, compiled_campaign, run_batch, task_key
from pin_dem.sim.campaign.cluster import connect
from pin_dem.sim.campaign.errors import CampaignError, CampaignIncomplete
from pin_dem.sim.campaign.lock import DirLock, check_unlocked
from pin_dem.sim.campaign.spec import (
    BACKENDS,
    FLUSH_EVERY,
    MAX_TRIALS,
    CampaignSpec,
    check_record,
    prepare_dir,
    rerun_command,
)
from pin_dem.sim.campaign.table import clean_temp_files, done_keys, repair_duplicates, write_part
from pin_dem.sim.campaign.trial import chain_sizes, run_trial

__all__ = ["BACKENDS", "MAX_TRIALS", "CampaignSpec", "prepare_dir", "rerun_command",
           "run_campaign", "pending_pairs", "RESUBMITS", "WINDOW_PER_WORKER"]

#: tasks kept in flight per worker (enough to keep it busy, few enough to stay small)
WINDOW_PER_WORKER = 4
#: how often the window is widened to the workers that joined since [s]
WORKER_COUNT_SECONDS = 5.0
#: resubmissions of a task that erred on the cluster (not the trial: its worker, a comm)
RESUBMITS = 3


def pending_pairs(spec: CampaignSpec, done: set[tuple[int, str]]
                  ) -> Iterator[tuple[int, str]]:
    """The (trial, controller) pairs of ``spec`` not in ``done``, in order, lazily."""
    for t in range(spec.trials):
        for c in spec.controllers:
            if (t, c) not in done:
                yield t, c


class _Progress:
    def __init__(self, total: int, enabled: bool) -> None:
        self.total, self.enabled, self.done, self.failed = total, enabled, 0, 0
        self.t0 = time.perf_counter()
        self.last = 0.0

    def update(self, status: str, final: bool = False) -> None:
        self.done += 1
        self.failed += status not in ("ok",)
        now = time.perf_counter()
        if not self.enabled or (now - self.last < 0.5 and self.done < self.total):
            return
        self.last = now
        el = now - self.t0
        rate = self.done / el if el > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else float("inf")
        width = 30
        fill = int(width * self.done / max(self.total, 1))
        print(f"\r  [{'#' * fill}{'.' * (width - fill)}] {self.done}/{self.total} "
              f"{rate:5.2f} runs/s  eta {eta:6.1f} s  not ok {self.failed}", end="",
              file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.enabled and self.done:
            print("", file=sys.stderr)


def _raise_interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def _sigterm_as_interrupt() -> Any:
    """In the main thread: SIGTERM (a batch system's stop, ``kill``) stops the campaign as
    Ctrl-C does (flush, close). Returns the restorer of the previous handler."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return lambda: None
    old = signal.signal(signal.SIGTERM, _raise_interrupt)
    return lambda: signal.signal(signal.SIGTERM, old)


def _ignore_sigint() -> None:
    """Run on each LocalCluster worker: a terminal's Ctrl-C reaches the whole process group;
    the workers leave it to the driver, which flushes the table and closes the cluster."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _worker_threads(client: Any) -> int:
    """Worker threads on the scheduler now (0 when it cannot say)."""
    if client.status != "running":
        return 0
    try:
        return int(sum(client.nthreads().values()))
    except Exception:  # a lost scheduler: its futures say so
        return 0


def _quiet_client_log() -> Any:
    """Quiets ``distributed.batched`` for the run (when the scheduler dies mid-send, dask logs
    "Batched Comm Closed" at INFO with a traceback, before the campaign notices the loss and
    says it in one line); returns the restorer of its level and of ``distributed.client``'s."""
    logs = [logging.getLogger(name) for name in ("distributed.client", "distributed.batched")]
    levels = [log.level for log in logs]
    logs[1].setLevel(logging.WARNING)

    def restore() -> None:
        for log, level in zip(logs, levels, strict=True):
            log.setLevel(level)
    return restore


def _quiet_if_lost(info: dict[str, Any]) -> None:
    """After a lost scheduler, closing the client cancels its reconnection, which dask logs
    as a traceback; the campaign says what happened in one line instead."""
    if str(info.get("cause", "")).startswith("lost the dask scheduler"):
        logging.getLogger("distributed.client").setLevel(logging.CRITICAL)


def tidy(out: Path, repair: bool = False) -> None:
    """What the lock holder does first: remove stray part dot-files, quarantine unreadable
    parts (read with ``quarantine``), and with ``repair`` keep one copy of duplicate rows."""
    for p in clean_temp_files(out):
        print(f"pin-dem: removed the stray temporary file {p}", file=sys.stderr)
    done_keys(out, quarantine=True)
    if repair:
        n = repair_duplicates(out)
        print(f"repair: removed {n} duplicate rows from {out / 'table'}", file=sys.stderr)


def run_campaign(spec: CampaignSpec, out: Path, scheduler: str | None = None,
                 workers: int | None = None, flush_every: int = FLUSH_EVERY,
                 flush_seconds: float = 10.0, progress: bool = True,
                 command: Sequence[str] | None = None, scheduler_file: str | None = None,
                 timeout: float = 30.0, repair: bool = False,
                 summarize: bool = False) -> dict[str, Any]:
    """Run the missing (trial, controller) pairs of ``spec`` into ``out``.

    ``scheduler`` is a dask scheduler address (``tcp://host:port``) or ``scheduler_file`` its
    file; without them a LocalCluster of ``workers`` single-threaded worker processes
    (default: one per core). ``timeout`` [s] bounds the wait for the scheduler and its first
    worker. With ``summarize`` the summary is written too, under the same lock. Returns
    counts: already done, run now, rows written, tasks resubmitted, wall time [s] (cluster
    start-up included), each row's arrival time after the first submission [s] (the rows
    of a batch arrive together), pairs per task (``batch_size``). Raises
    :class:`CampaignIncomplete` when pairs are left missing.
    """
    spec.validate()
    if not flush_every >= 1:
        raise CampaignError(f"--flush-every must be >= 1, got {flush_every}")
    if not flush_seconds > 0:
        raise CampaignError(f"--flush-seconds must be > 0, got {flush_seconds}")
    out = Path(out)
    check_unlocked(out)  # read-only checks first: nothing is created before the cluster
    check_record(out, spec)
    n_links, _ = chain_sizes(spec.base)
    info: dict[str, Any] = {"already_done": 0, "to_run": 0, "written": 0,
                            "dropped_interrupted": 0, "resubmitted": 0, "wall_time_s": 0.0,
                            "workers": 0, "row_times_s": [], "max_in_flight": 0}
    t0 = time.perf_counter()
    with ExitStack() as stack:
        stack.callback(_sigterm_as_interrupt())
        stack.callback(_quiet_client_log())  # restored once the client is closed
        client = stack.enter_context(connect(scheduler, scheduler_file, workers, timeout))
        stack.callback(_quiet_if_lost, info)  # runs first: before the client closes
        if scheduler is None and scheduler_file is None:
            client.run(_ignore_sigint)  # Ctrl-C is the driver's: it flushes, then closes
        stack.enter_context(DirLock(out))
        tidy(out, repair)
        record = prepare_dir(out, spec, command or rerun_command(out, spec))
        where = (["--scheduler", scheduler] if scheduler is not None else
                 ["--scheduler-file", str(scheduler_file)] if scheduler_file is not None else
                 ["--workers", str(workers)] if workers is not None else [])
        rerun = shlex.join([*rerun_command(out, record), *where])
        done = done_keys(out)
        info["already_done"] = sum(t < spec.trials and c in spec.controllers for t, c in done)
        info["to_run"] = spec.trials * len(spec.controllers) - info["already_done"]
        info["workers"] = len(client.scheduler_info()["workers"])
        if progress:
            print(f"campaign {spec.base.name}: {spec.trials} trials x {len(spec.controllers)} "
                  f"controllers, {info['already_done']} rows in {out / 'table'}, "
                  f"{info['to_run']} to run", file=sys.stderr)
        cause = info["cause"] = _stream(client, spec, out, done, n_links, info, flush_every,
                                        flush_seconds, progress, t0) if info["to_run"] else ""
        missing = info["to_run"] - info["written"]
        if missing:
            raise CampaignIncomplete(missing, spec.trials * len(spec.controllers),
                                     cause or "runs interrupted", rerun)
        if summarize:
            from pin_dem.sim.campaign.summary import write_summary

            info["summary"] = write_summary(out, spec, record=record)
    return info


def _stream(client: Any, spec: CampaignSpec, out: Path, done: set[tuple[int, str]],
            n_links: int, info: dict[str, Any], flush_every: int, flush_seconds: float,
            progress: bool, t0: float) -> str:
    """Keep a window of tasks in flight until every pending pair has a row or the cluster
    fails; returns why pairs are left missing ("" when none is)."""
    from distributed import as_completed

    buffer: list[dict[str, Any]] = []
    seq = [0]
    last_flush = [time.perf_counter()]

    def flush() -> None:
        if buffer:
            write_part(out, buffer, seq[0])
            info["written"] += len(buffer)
            seq[0] += 1
            buffer.clear()
        last_flush[0] = time.perf_counter()

    window = max(2, WINDOW_PER_WORKER * max(info["workers"], 1))
    last_count = time.perf_counter()
    size = batch_size(compiled_campaign(spec), info["to_run"], window)
    info["batch_size"] = size
    pairs = batches(pending_pairs(spec, done), size, window)
    in_flight: dict[str, tuple[list[tuple[int, str]], int]] = {}
    ac = as_completed()
    lost_scheduler, last_error, given_up = False, "", 0
    address = client.scheduler.address
    campaign_id = spec.campaign_id  # a hash of the whole scenario: once, not per task

    def submit(batch: list[tuple[int, str]], attempt: int) -> None:
        key = task_key(campaign_id, batch, attempt)
        if len(batch) == 1:
            t, c = batch[0]
            fut = client.submit(run_trial, spec.base, spec.seed, t, c, spec.backend, n_links,
                                key=key)
        else:  # run_trial handed in: the batch's rows are the single tasks' rows
            fut = client.submit(run_batch, run_trial, spec.base, spec.seed, batch,
                                spec.backend, n_links, key=key)
        ac.add(fut)
        in_flight[key] = (batch, attempt)

    bar = _Progress(info["to_run"], progress)
    exhausted = False
    t_submit = time.perf_counter()
    try:
        while True:
            while not exhausted and not lost_scheduler and len(in_flight) < window:
                batch = next(pairs, None)
                if batch is None:
                    exhausted = True
                else:
                    submit(batch, 0)
            info["max_in_flight"] = max(info["max_in_flight"], len(in_flight))
            if time.perf_counter() - last_count >= WORKER_COUNT_SECONDS:
                last_count = time.perf_counter()  # workers that joined later widen it
                window = max(window, WINDOW_PER_WORKER * _worker_threads(client))
            if not in_flight:
                break
            arrived = ac.next_batch(block=False)
            if not arrived:
                time.sleep(0.02)
                if buffer and time.perf_counter() - last_flush[0] >= flush_seconds:
                    flush()
                continue
            for fut in arrived:
                pending, attempt = in_flight.pop(fut.key)
                rows, error = None, None
                if fut.status == "finished":
                    try:  # its result comes through the scheduler, which may be gone now
                        got = fut.result()
                        rows = got if isinstance(got, list) else [got]
                    except Exception as fetch_error:  # infrastructure, handled below
                        error = fetch_error
                if rows is not None:
                    now = time.perf_counter() - t_submit
                    for row in rows:
                        info["row_times_s"].append(now)
                        if row["status"] == "interrupted":  # a stopped run is not a result
                            info["dropped_interrupted"] += 1
                        else:
                            buffer.append(row)
                        bar.update(str(row["status"]))
                elif fut.status == "cancelled" or client.status != "running":
                    lost_scheduler = True  # the client cancels every task when it does
                else:  # erred on the cluster: a worker lost, a comm error
                    cluster_error = error if error is not None else fut.exception()
                    last_error = f"{type(cluster_error).__name__}: {cluster_error}"
                    if attempt < RESUBMITS and not lost_scheduler:
                        for pair in pending:  # a batch again as one task per pair
                            info["resubmitted"] += 1
                            submit([pair], attempt + 1)
                    else:
                        given_up += 1
                fut.release()
            if lost_scheduler:
                break
            if len(buffer) >= flush_every or \
                    (buffer and time.perf_counter() - last_flush[0] >= flush_seconds):
                flush()
    finally:  # Ctrl-C, SIGTERM, a lost scheduler or an error: keep every finished row
        flush()
        bar.close()
        info["wall_time_s"] = time.perf_counter() - t0
    if lost_scheduler:
        return f"lost the dask scheduler {address}"
    if given_up:
        return f"{given_up} tasks erred {RESUBMITS + 1} times on the cluster, last {last_error}"
    return ""
