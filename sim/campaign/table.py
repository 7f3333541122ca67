"""The campaign table: Parquet part files, one per flushed batch, under ``DIR/table/``.

Each part is written to a dot-file and renamed (readers and pyarrow's dataset discovery skip
dot-files), so an interrupted campaign leaves only whole parts. Reading concatenates the parts
with schema promotion (a column missing from a part, or all-null in it, reads as null).
The writer of a directory (it holds the lock, :mod:`.lock`) also tidies it: it removes stray
dot-files of parts never renamed, moves a part it cannot read to ``table/bad/`` (its pairs are
then missing and run again) and, asked to, removes duplicate rows.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from pin_dem.sim.campaign.errors import CampaignError
from pin_dem.sim.campaign.trial import STRING_COLUMNS

TABLE_DIR = "table"
BAD_DIR = "bad"

__all__ = ["CampaignError", "write_part", "part_files", "read_table", "done_keys",
           "duplicate_keys", "clean_temp_files", "repair_duplicates"]


def _schema(rows: Sequence[dict[str, Any]]) -> pa.Schema:
    names: list[str] = []
    for row in rows:
        names.extend(k for k in row if k not in names)
    fields = []
    for name in names:
        values = [r[name] for r in rows if name in r and r[name] is not None]
        if name in STRING_COLUMNS or any(isinstance(v, str) for v in values):
            typ: pa.DataType = pa.string()
        elif name in ("trial", "seed", "sim_seed", "samples"):
            typ = pa.int64()
        elif values and all(isinstance(v, bool) for v in values):
            typ = pa.bool_()
        else:
            typ = pa.float64()
        fields.append(pa.field(name, typ))
    return pa.schema(fields)


def write_part(folder: Path, rows: Sequence[dict[str, Any]], seq: int) -> Path | None:
    """Write ``rows`` as one part file (atomically); return its path."""
    if not rows:
        return None
    folder = Path(folder) / TABLE_DIR
    folder.mkdir(parents=True, exist_ok=True)
    schema = _schema(rows)
    columns = {f.name: [r.get(f.name) for r in rows] for f in schema}
    for f in schema:
        if f.type == pa.int64():
            columns[f.name] = [None if v is None else int(v) for v in columns[f.name]]
    table = pa.table(columns, schema=schema)
    stem = f"part-{time.strftime('%Y%m%dT%H%M%S')}-{os.getpid()}-{seq:05d}"
    path, k = folder / f"{stem}.parquet", 0
    while path.exists():  # a rerun in the same second and process restarts seq: never overwrite
        k += 1
        path = folder / f"{stem}-{k}.parquet"
    name = path.name
    tmp = folder / f".{name}.tmp"
    pq.write_table(table, tmp)
    os.replace(tmp, path)
    return path


def part_files(folder: Path) -> list[Path]:
    """The finished part files of a campaign directory, oldest first."""
    d = Path(folder) / TABLE_DIR
    return sorted(d.glob("part-*.parquet")) if d.is_dir() else []


def _read_part(path: Path) -> pa.Table:
    t = pq.read_table(path)
    missing = [c for c in ("trial", "controller") if c not in t.column_names]
    if missing:
        raise pa.ArrowInvalid(f"no column {missing[0]!r}")
    return t


def read_table(folder: Path, quarantine: bool = False) -> pa.Table:
    """Every row of a campaign directory (empty table when none).

    A part that cannot be read raises :class:`CampaignError` naming it, or, with
    ``quarantine`` (the directory's writer), is moved to ``table/bad/`` with a one-line
    warning on stderr and skipped: its pairs are missing and a rerun runs them.
    """
    tables = []
    for p in part_files(folder):
        try:
            tables.append(_read_part(p))
        except (pa.ArrowException, OSError) as exc:
            why = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
            if not quarantine:
                raise CampaignError(f"part {p} is unreadable ({why}); rerun the campaign "
                                    "command: it moves the part to table/bad/ and runs its "
                                    "pairs again") from exc
            bad = p.parent / BAD_DIR
            bad.mkdir(exist_ok=True)
            os.replace(p, bad / p.name)
            print(f"pin-dem: warning: moved the unreadable part {p.name} ({why}) to {bad}; "
                  "its pairs run again", file=sys.stderr)
    if not tables:
        return pa.table({"trial": pa.array([], pa.int64()),
                         "controller": pa.array([], pa.string())})
    return pa.concat_tables(tables, promote_options="default")


def clean_temp_files(folder: Path) -> list[Path]:
    """Remove the dot-files of parts that were never renamed (a writer killed mid-write);
    only the directory's lock holder calls this. Returns what it removed."""
    d = Path(folder) / TABLE_DIR
    stray = sorted(d.glob(".part-*.tmp")) if d.is_dir() else []
    for p in stray:
        p.unlink(missing_ok=True)
    return stray


def repair_duplicates(folder: Path) -> int:
    """Keep the oldest copy of each (trial, controller): every part holding a later copy is
    rewritten without it (the new part is in place before the old one is removed, so a crash
    leaves duplicates again, never a loss). Returns the number of rows removed."""
    seen: set[tuple[int, str]] = set()
    removed = 0
    for n, p in enumerate(part_files(folder)):
        t = _read_part(p)
        keys = list(zip(t.column("trial").to_pylist(), t.column("controller").to_pylist(),
                        strict=True))
        keep = []
        for i, k in enumerate(keys):
            if k not in seen:
                keep.append(i)
                seen.add(k)
        if len(keep) == len(keys):
            continue
        removed += len(keys) - len(keep)
        if keep:
            name = f"part-{time.strftime('%Y%m%dT%H%M%S')}-{os.getpid()}-r{n:05d}.parquet"
            tmp = p.parent / f".{name}.tmp"
            pq.write_table(t.take(keep), tmp)
            os.replace(tmp, p.parent / name)
        p.unlink()
    return removed


def rows_of(table: pa.Table) -> list[dict[str, Any]]:
    """The table as a list of row dicts."""
    return table.to_pylist()


def done_keys(folder: Path, quarantine: bool = False) -> set[tuple[int, str]]:
    """(trial, controller) pairs already in the table."""
    t = read_table(folder, quarantine)
    return set(zip(t.column("trial").to_pylist(), t.column("controller").to_pylist(),
                   strict=True))


def duplicate_keys(keys: Iterable[tuple[int, str]]) -> list[tuple[int, str]]:
    """Keys present more than once."""
    seen: set[tuple[int, str]] = set()
    dup = []
    for k in keys:
        if k in seen:
            dup.append(k)
        seen.add(k)
    return dup
