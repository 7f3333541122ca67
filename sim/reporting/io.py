"""Atomic file writes: a temporary file in the target folder, then ``os.replace``.

Files get the usual mode of a new file (0666 minus the umask, i.e. 0644 by default), not the
0600 of a temporary file. JSON is strict (RFC 8259): non-finite numbers (NaN, +-inf) are
written as ``null``. :func:`check_output_file` and :func:`check_output_dir` validate an output
path before any work is done, so that a bad path costs nothing and destroys nothing.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from pin_dem.errors import PinDemError


class OutputPathError(PinDemError, OSError):
    """An output path that cannot be written (exists as the wrong kind, under a file, in a
    read-only folder)."""

    def __init__(self, path: str, reason: str) -> None:
        self.path = path
        self.reason = reason
        super().__init__(f"output '{path}': {reason}")


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _writable_folder(folder: Path, path: Path) -> None:
    """The nearest existing ancestor of ``folder`` must be a writable directory."""
    probe = folder
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        raise OutputPathError(str(path), f"'{probe}' is a file, not a directory")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise OutputPathError(str(path), f"directory '{probe}' is not writable")


def _not_empty(path: str | Path, what: str) -> None:
    if str(path) == "":
        raise OutputPathError("", f"is empty; give a {what}")


def check_output_file(path: str | Path) -> Path:
    """Validate a file to be written: not a directory, in a (creatable) writable folder."""
    _not_empty(path, "file name")
    p = Path(path)
    if p.is_dir():
        raise OutputPathError(str(path), "is a directory; give a file name")
    if p.exists() and not os.access(p, os.W_OK):
        raise OutputPathError(str(path), "exists and is not writable")
    _writable_folder(p.parent, p)
    return p


def check_output_dir(path: str | Path) -> Path:
    """Validate an output directory: an existing directory or creatable, and writable."""
    _not_empty(path, "folder")
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise OutputPathError(str(path), "exists and is a file; give a directory")
    _writable_folder(p, p)
    return p


#: the files that make a folder a run directory (sim.reporting.outputs writes them)
RUN_FILES = ("run.json", "config.json", "trajectory.csv", "metrics.json")


def check_run_dir(path: str | Path) -> Path:
    """Validate a run directory to be written: as :func:`check_output_dir`, and if it exists it
    is empty or an earlier run's folder (a run replaces it as a whole: a folder holding
    anything else, such as ``results`` or ``.``, is refused)."""
    p = check_output_dir(path)
    if p.is_dir() and any(p.iterdir()) and not any((p / f).is_file() for f in RUN_FILES):
        raise OutputPathError(str(path), "is a folder that holds no run (no config.json); a "
                              "run replaces its folder as a whole: give a new or empty folder, "
                              "or an earlier run's")
    return p


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (readers never see a partial file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_text(path: Path, text: str) -> None:
    """Write text (UTF-8) atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))


def strict_json(obj: Any) -> Any:
    """``obj`` with NumPy scalars/arrays as Python data and non-finite floats as None."""
    if isinstance(obj, dict):
        return {str(k): strict_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [strict_json(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return strict_json(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        value = float(obj)
        return value if math.isfinite(value) else None
    return obj


def atomic_write_json(path: Path, obj: Any) -> None:
    """Write strict JSON (indented, keys sorted; NaN and infinities as null) atomically."""
    text = json.dumps(strict_json(obj), indent=2, sort_keys=True, allow_nan=False,
                      default=float)
    atomic_write_text(path, text + "\n")
