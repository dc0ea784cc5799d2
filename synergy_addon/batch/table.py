"""``batch.csv`` (and ``batch.parquet`` when pyarrow is installed): a row per session, stage and DoF.

Columns (:data:`COLUMNS`): ``session``, ``stage``, ``dof``, ``r2``,
``r2_validation_median`` (median r^2 on left-out trials, empty where the
solve did not validate), ``vaf`` (fraction), ``n`` (synergies), ``seconds``
(the session's wall time), ``status`` (``ok`` or ``failed``) and ``error``
(the message of a failed session, which has one row). Floats are written
with ``repr`` so the CSV holds them exactly; an empty cell is a missing
value.
"""

from __future__ import annotations

import csv
import io
import math
import os
from pathlib import Path
from typing import Any

COLUMNS = ("session", "stage", "dof", "r2", "r2_validation_median", "vaf", "n", "seconds", "status", "error")
FLOAT_COLUMNS = ("r2", "r2_validation_median", "vaf", "seconds")


def _cell(value: Any) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return ""
    return repr(float(value)) if isinstance(value, float) else str(value)


def write_table(rows: list[dict[str, Any]], out_dir: str | os.PathLike) -> list[Path]:
    """Write ``batch.csv`` (and ``batch.parquet`` with pyarrow) into ``out_dir``, each atomically."""
    from ..outputs import write_bytes_atomic, write_text_atomic

    out = Path(out_dir)
    text = io.StringIO(newline="")
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(COLUMNS)
    for row in rows:
        writer.writerow([_cell(row.get(c)) for c in COLUMNS])
    write_text_atomic(out / "batch.csv", text.getvalue())
    written = [out / "batch.csv"]
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return written
    columns = {c: [_typed(r.get(c), c) for r in rows] for c in COLUMNS}
    types = {
        c: pa.float64() if c in FLOAT_COLUMNS else pa.int64() if c == "n" else pa.string() for c in COLUMNS
    }
    table = pa.table({c: pa.array(v, type=types[c]) for c, v in columns.items()})
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    write_bytes_atomic(out / "batch.parquet", sink.getvalue().to_pybytes())
    written.append(out / "batch.parquet")
    return written


def _typed(value: Any, column: str) -> Any:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return None
    if column in FLOAT_COLUMNS:
        return float(value)
    if column == "n":
        return int(value)
    return str(value)


def read_table(path: str | os.PathLike) -> list[dict[str, Any]]:
    """The rows of a ``batch.csv``: floats and ``n`` parsed, empty cells as NaN (floats) or None."""
    rows = []
    with Path(path).open(newline="", encoding="utf-8") as fh:
        for raw in csv.DictReader(fh):
            row: dict[str, Any] = dict(raw)
            for c in FLOAT_COLUMNS:
                row[c] = float(raw[c]) if raw.get(c) else math.nan
            row["n"] = int(raw["n"]) if raw.get("n") else None
            rows.append(row)
    return rows
