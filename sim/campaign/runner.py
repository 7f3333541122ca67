"""Run a campaign on dask.distributed and stream its rows into the Parquet table.

Scheduling, placement and the rescheduling of a lost worker's tasks are dask's: every
(trial, controller) is one task submitted once; when a worker dies the scheduler runs its
tasks elsewhere (up to ``distributed.scheduler.allowed-failures`` worker deaths per task, then
``KilledWorker``, which becomes a ``failed`` row). Nothing here retries or schedules.
Finished rows are buffered and flushed as a Parquet part every ``flush_every`` rows or
``flush_seconds``; on Ctrl-C (or SIGTERM) the buffer is flushed before the cluster is closed,
and a rerun of the same command runs only the (trial, controller) pairs missing from the
table.
"""

from __future__ import annotations

import hashlib
import json
import sys
import time
from collections.abc import Sequence
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..io import atomic_write_json, atomic_write_text
from ..scenario import Scenario, scenario_to_toml
from .sampling import CONTROLLERS, draw_trial
from .table import CampaignError, done_keys, write_part
from .trial import chain_sizes, run_trial

BACKENDS = ("python", "compiled", "compiled-c")


@dataclass(frozen=True)
class CampaignSpec:
    """What a campaign runs: the base scenario, trials 0..trials-1, controllers, seed."""

    base: Scenario
    trials: int
    controllers: tuple[str, ...]
    seed: int
    backend: str = "python"

    def validate(self) -> None:
        if self.trials < 1:
            raise CampaignError(f"--trials must be >= 1, got {self.trials}")
        if not self.controllers:
            raise CampaignError("--controllers: give at least one controller")
        unknown = [c for c in self.controllers if c not in CONTROLLERS]
        if unknown:
            raise CampaignError(f"--controllers: unknown {unknown[0]!r} (choose from "
                                f"{', '.join(CONTROLLERS)})")
        if len(set(self.controllers)) != len(self.controllers):
            raise CampaignError("--controllers: a controller is listed twice")
        if self.seed < 0:
            raise CampaignError(f"--seed must be >= 0, got {self.seed}")
        if self.backend not in BACKENDS:
            raise CampaignError(f"--backend must be one of {BACKENDS}, got {self.backend!r}")

    @property
    def identity(self) -> dict[str, Any]:
        """What rows of one campaign share (a rerun must match it to append)."""
        return {"scenario": self.base.to_dict(), "seed": self.seed, "backend": self.backend}

    @property
    def campaign_id(self) -> str:
        """A hash of :attr:`identity`, numbers as floats (1 and 1.0 are the same value)."""
        text = json.dumps(_as_floats(self.identity), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:10]


def _as_floats(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _as_floats(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_as_floats(v) for v in obj]
    if isinstance(obj, int) and not isinstance(obj, bool):
        return float(obj)
    return obj


def prepare_dir(out: Path, spec: CampaignSpec, command: Sequence[str]) -> None:
    """Write (or check, on a rerun) ``scenario.toml``, ``campaign.json`` and ``command.txt``."""
    out.mkdir(parents=True, exist_ok=True)
    meta_path = out / "campaign.json"
    if meta_path.is_file():
        old = json.loads(meta_path.read_text())
        if old.get("campaign_id") != spec.campaign_id:
            raise CampaignError(f"{out} holds a campaign of another scenario, seed or backend "
                                f"(id {old.get('campaign_id')}, this one {spec.campaign_id}); "
                                "use another --out")
    atomic_write_text(out / "scenario.toml", scenario_to_toml(
        spec.base, header=f"base scenario of the Monte Carlo campaign in {out}"))
    cmd = " ".join(command)
    rerun = " ".join(rerun_command(out, spec))
    atomic_write_json(meta_path, {"campaign_id": spec.campaign_id, "seed": spec.seed,
                                  "trials": spec.trials, "controllers": list(spec.controllers),
                                  "backend": spec.backend, "command": cmd, "rerun": rerun,
                                  "scenario": spec.base.name})
    atomic_write_text(out / "command.txt", f"# as given\n{cmd}\n# rerun or resume from this "
                      f"directory (same draws, runs only the missing rows)\n{rerun}\n")


def rerun_command(out: Path, spec: CampaignSpec) -> list[str]:
    """The command that reruns (resumes) the campaign from its own directory."""
    return ["pin-dem", "montecarlo", str(out / "scenario.toml"), "--trials", str(spec.trials),
            "--controllers", ",".join(spec.controllers), "--seed", str(spec.seed),
            "--backend", spec.backend, "--out", str(out)]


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


def _dask_failure_row(spec: CampaignSpec, trial: int, controller: str, n_links: int,
                      exc: BaseException) -> dict[str, Any]:
    draw = draw_trial(spec.base.montecarlo, spec.seed, trial, n_links, len(spec.base.initial.q))
    msg = f"{type(exc).__name__}: {exc}"
    return {"trial": trial, "controller": controller, "seed": spec.seed,
            "backend": spec.backend, "worker": "", **draw.columns(), "status": "failed",
            "reason": f"dask: {msg}", "error": msg}


def run_campaign(spec: CampaignSpec, out: Path, scheduler: str | None = None,
                 workers: int | None = None, flush_every: int = 20,
                 flush_seconds: float = 10.0, progress: bool = True,
                 command: Sequence[str] | None = None) -> dict[str, Any]:
    """Run the missing (trial, controller) pairs of ``spec`` into ``out``.

    ``scheduler`` is a dask scheduler address (``tcp://host:port``); without it a
    LocalCluster of ``workers`` single-threaded worker processes (default: one per core).
    Returns counts: already done, run now, rows written, wall time [s] (cluster start-up
    included), and each row's arrival time after the submission [s].
    """
    from distributed import Client, LocalCluster, as_completed

    spec.validate()
    out = Path(out)
    prepare_dir(out, spec, command or rerun_command(out, spec))
    n_links, _ = chain_sizes(spec.base)
    done = done_keys(out)
    todo = [(t, c) for t in range(spec.trials) for c in spec.controllers if (t, c) not in done]
    info: dict[str, Any] = {"already_done": len([k for k in done if k[0] < spec.trials
                                                 and k[1] in spec.controllers]),
                            "to_run": len(todo), "written": 0, "dropped_interrupted": 0,
                            "wall_time_s": 0.0, "workers": 0, "row_times_s": []}
    if progress:
        print(f"campaign {spec.base.name}: {spec.trials} trials x {len(spec.controllers)} "
              f"controllers, {info['already_done']} rows in {out / 'table'}, "
              f"{len(todo)} to run", file=sys.stderr)
    if not todo:
        return info
    t0 = time.perf_counter()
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

    bar = _Progress(len(todo), progress)
    with ExitStack() as stack:
        stack.callback(_sigterm_as_interrupt())
        try:
            if scheduler:
                client = stack.enter_context(Client(scheduler))
            else:
                cluster = stack.enter_context(LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True,
                    dashboard_address="127.0.0.1:0", host="127.0.0.1"))
                client = stack.enter_context(Client(cluster))
                client.run(_ignore_sigint)  # Ctrl-C is the driver's: it flushes, then closes
            info["workers"] = len(client.scheduler_info()["workers"])
            futures = {}
            for t, c in todo:
                key = f"pin-dem-mc-{spec.campaign_id}-{t:06d}-{c}"
                fut = client.submit(run_trial, spec.base, spec.seed, t, c, spec.backend,
                                    n_links, key=key)
                futures[fut.key] = (fut, t, c)
            t_submit = time.perf_counter()
            for fut in as_completed([f for f, _, _ in futures.values()]):
                _, t, c = futures.pop(fut.key)
                if fut.status == "finished":
                    row = fut.result()
                else:
                    row = _dask_failure_row(spec, t, c, n_links, fut.exception())
                fut.release()
                info["row_times_s"].append(time.perf_counter() - t_submit)
                bar.update(str(row["status"]))
                if row["status"] == "interrupted":  # a stopped run is not a result: rerun it
                    info["dropped_interrupted"] += 1
                    continue
                buffer.append(row)
                if len(buffer) >= flush_every or \
                        time.perf_counter() - last_flush[0] >= flush_seconds:
                    flush()
        finally:  # Ctrl-C or an error: keep every finished row
            flush()
            bar.close()
            info["wall_time_s"] = time.perf_counter() - t0
    return info
