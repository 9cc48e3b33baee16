"""The subject table on disk: one Parquet part per finished subject as it completes, and subjects.parquet.

Every finished subject is written at once to ``subjects/subject-<index>.parquet`` (a temporary file
renamed into place, so a part is whole or absent: Ctrl-C, a crash or a killed client keep every
finished subject). A part that exists is never written again, so a subject computed twice (a task
rerun after its worker died after finishing it) is kept once. ``subjects.parquet`` is all parts
in one table, sorted by subject (the paper's subject, -1, first).
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from finger_tap.population.subject import SubjectRecord

PARTS = "subjects"
TABLE = "subjects.parquet"

_TYPES = {"subject": pa.int64(), "role": pa.string(), "censored": pa.string(), "saturating_muscle": pa.string(),
          "tracking_lower_bound": pa.bool_(), "probe_frequencies": pa.list_(pa.float64()),
          "probe_max_u": pa.list_(pa.float64()), "solves": pa.int64(), "simulations": pa.int64(),
          "worker": pa.string(), "error": pa.string()}


def schema(parameters: Sequence[str]) -> pa.Schema:
    """Columns: subject, role, one float64 per parameter (its value, in its unit), then the record's fields."""
    fields = [pa.field("subject", pa.int64()), pa.field("role", pa.string())]
    fields += [pa.field(name, pa.float64()) for name in parameters]
    fields += [pa.field(f.name, _TYPES.get(f.name, pa.float64())) for f in dataclasses.fields(SubjectRecord)
               if f.name not in ("subject", "role", "values")]
    return pa.schema(fields)


def _row(record: SubjectRecord, parameters: Sequence[str]) -> dict:
    row = {f.name: getattr(record, f.name) for f in dataclasses.fields(SubjectRecord) if f.name != "values"}
    row.update({name: record.values[name] for name in parameters})
    row["probe_frequencies"], row["probe_max_u"] = list(record.probe_frequencies), list(record.probe_max_u)
    return row


def to_table(records: Sequence[SubjectRecord], parameters: Sequence[str]) -> pa.Table:
    """The records as an Arrow table of :func:`schema`, sorted by subject."""
    rows = [_row(r, parameters) for r in sorted(records, key=lambda r: r.subject)]
    return pa.Table.from_pylist(rows, schema=schema(parameters))


def part_path(out: Path, subject: int) -> Path:
    return out / PARTS / (f"subject-{subject:06d}.parquet" if subject >= 0 else "subject-paper.parquet")


def write_part(out: Path, record: SubjectRecord, parameters: Sequence[str]) -> bool:
    """Write one finished subject's part; False (and nothing written) if that subject is already on disk."""
    path = part_path(out, record.subject)
    if path.exists():
        return False
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    pq.write_table(to_table([record], parameters), tmp)
    os.replace(tmp, path)
    return True


def finished_subjects(out: Path) -> set[int]:
    """The subjects whose parts are on disk."""
    folder = out / PARTS
    if not folder.is_dir():
        return set()
    return {-1 if p.stem == "subject-paper" else int(p.stem.split("-")[1]) for p in folder.glob("subject-*.parquet")}


def read_parts(out: Path, parameters: Sequence[str]) -> pa.Table:
    """Every part on disk, in one table sorted by subject."""
    paths = sorted((out / PARTS).glob("subject-*.parquet"))
    tables = [_conformed(pq.read_table(p), schema(parameters)) for p in paths]
    table = pa.concat_tables(tables) if tables else schema(parameters).empty_table()
    return table.sort_by("subject")


def _conformed(table: pa.Table, target: pa.Schema) -> pa.Table:
    """A part in the columns of ``target``: a column it lacks (written before that column existed, e.g.
    cpu_seconds, by a run now resumed) is null."""
    columns = [table.column(f.name).cast(f.type) if f.name in table.column_names else pa.nulls(len(table), f.type)
               for f in target]
    return pa.Table.from_arrays(columns, schema=target)


def write_table(out: Path, table: pa.Table) -> Path:
    """subjects.parquet, atomically."""
    path = out / TABLE
    tmp = path.with_name(f".{TABLE}.tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, path)
    return path
