"""Errors of a campaign (no dask or pyarrow import: the CLI names a missing extra with them)."""

from __future__ import annotations

from pathlib import Path

from pin_dem.errors import PinDemError


class CampaignError(PinDemError):
    """A campaign directory, table, size or cluster that cannot be used as asked."""


class CampaignLockedError(CampaignError):
    """Another process holds the campaign directory's lock (one writer per directory)."""

    def __init__(self, out: Path, pid: int | None) -> None:
        self.out = Path(out)
        self.pid = pid
        who = f"pid {pid}" if pid is not None else "another process"
        super().__init__(f"{out} is in use by {who} (one campaign writes to a directory at a "
                         "time); wait for it to finish or stop it, or use another --out")


class ClusterError(CampaignError):
    """The dask scheduler cannot be reached, has no worker, or a worker cannot run trials."""


class DuplicateRowsError(CampaignError):
    """The table holds a (trial, controller) more than once; ``repair`` names the command
    that keeps one copy of each."""

    def __init__(self, table: Path, first: tuple[int, str], count: int, repair: str) -> None:
        self.table = Path(table)
        self.first = first
        self.count = count
        self.repair = repair
        super().__init__(f"{table} holds {count} duplicate rows (first: (trial, controller) "
                         f"{first}); keep one copy of each with: {repair}")


class CampaignIncomplete(CampaignError):
    """The run ended with pairs missing from the table (lost scheduler, tasks lost with their
    workers): not results; a rerun of the same command runs them."""

    def __init__(self, missing: int, total: int, cause: str, rerun: str) -> None:
        self.missing = missing
        self.total = total
        self.cause = cause
        self.rerun = rerun
        super().__init__(f"{missing} of {total} (trial, controller) pairs are missing "
                         f"({cause}); every finished row is kept, rerun to run the missing "
                         f"ones: {rerun}")
