"""The campaign table: Parquet part files, one per flushed batch, under ``DIR/table/``.

Each part is written to a dot-file and renamed (readers and pyarrow's dataset discovery skip
dot-files), so an interrupted campaign leaves only whole parts. Reading concatenates the parts
with schema promotion (a column missing from a part, or all-null in it, reads as null).
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from pin_dem.errors import PinDemError

from .trial import STRING_COLUMNS

TABLE_DIR = "table"


class CampaignError(PinDemError):
    """A campaign directory or table that cannot be used as asked."""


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
    name = f"part-{time.strftime('%Y%m%dT%H%M%S')}-{os.getpid()}-{seq:05d}.parquet"
    path = folder / name
    tmp = folder / f".{name}.tmp"
    pq.write_table(table, tmp)
    os.replace(tmp, path)
    return path


def part_files(folder: Path) -> list[Path]:
    """The finished part files of a campaign directory, oldest first."""
    d = Path(folder) / TABLE_DIR
    return sorted(d.glob("part-*.parquet")) if d.is_dir() else []


def read_table(folder: Path) -> pa.Table:
    """Every row of a campaign directory (empty table when none)."""
    parts = part_files(folder)
    if not parts:
        return pa.table({"trial": pa.array([], pa.int64()),
                         "controller": pa.array([], pa.string())})
    tables = [pq.read_table(p) for p in parts]
    return pa.concat_tables(tables, promote_options="default")


def rows_of(table: pa.Table) -> list[dict[str, Any]]:
    """The table as a list of row dicts."""
    return table.to_pylist()


def done_keys(folder: Path) -> set[tuple[int, str]]:
    """(trial, controller) pairs already in the table."""
    t = read_table(folder)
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
