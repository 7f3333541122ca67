"""One writer per campaign directory: an advisory ``flock`` on ``DIR/.lock``.

The kernel releases the lock when its holder exits, however it exits (SIGKILL included), so a
lock file left by a dead process is simply taken over. The file holds the holder's pid, which
the refusal names.
"""

from __future__ import annotations

import os
from pathlib import Path
from types import TracebackType
from typing import IO

from pin_dem.sim.campaign.errors import CampaignError, CampaignLockedError

LOCK_NAME = ".lock"

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX
    fcntl = None  # type: ignore[assignment]


def _holder(path: Path) -> int | None:
    try:
        text = path.read_text().strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None


def check_unlocked(out: Path) -> None:
    """Raise :class:`CampaignLockedError` if a live process holds ``out``'s lock (creates
    nothing: used before the cluster starts)."""
    path = Path(out) / LOCK_NAME
    if fcntl is None or not path.is_file():
        return
    with open(path) as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise CampaignLockedError(out, _holder(path)) from None
        fcntl.flock(fh, fcntl.LOCK_UN)


class DirLock:
    """Hold ``DIR/.lock`` for the life of a ``with`` block (creates ``DIR``)."""

    def __init__(self, out: Path) -> None:
        self.out = Path(out)
        self.path = self.out / LOCK_NAME
        self._fh: IO[str] | None = None

    def __enter__(self) -> DirLock:
        if self.out.exists() and not self.out.is_dir():
            raise CampaignError(f"--out {self.out} is a file, not a directory")
        self.out.mkdir(parents=True, exist_ok=True)
        fh = open(self.path, "a+")  # noqa: SIM115 - held until __exit__
        if fcntl is not None:
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                fh.close()
                raise CampaignLockedError(self.out, _holder(self.path)) from None
        fh.seek(0)
        fh.truncate()
        fh.write(f"{os.getpid()}\n")
        fh.flush()
        self._fh = fh
        return self

    def __exit__(self, typ: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        fh, self._fh = self._fh, None
        if fh is not None:
            fh.close()  # closing releases the flock
