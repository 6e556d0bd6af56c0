"""Tidy tables: the sweep's rows and time histories as CSV, a cohort study's table as Parquet + CSV
(no rclpy).

Written with a header, floats at full precision (``repr``) and NaN as an empty cell, so that
:func:`read_csv` gives back the numbers written, bit for bit; text cells stay text.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np

from ..core.errors import DataError


def _fmt(v: Any) -> str:
    if isinstance(v, (float, np.floating)):
        return "" if not math.isfinite(v) else repr(float(v))
    return str(v)


def write_rows_csv(path, columns: Sequence[str], rows: Sequence[Mapping[str, Any]]) -> None:
    """CSV with a header; floats at full precision (repr), NaN as an empty cell."""
    import csv
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(columns)
        for r in rows:
            w.writerow([_fmt(r.get(c, math.nan)) for c in columns])


def write_history_csv(path, table: Mapping[str, np.ndarray]) -> None:
    """A table of columns {name: array (N,)} as CSV, one row per sample, columns in the
    mapping's order (a sweep's time history: studies.sweep.engine.history_columns)."""
    cols = list(table)
    n = len(next(iter(table.values())))
    rows = [{c: float(table[c][i]) for c in cols} for i in range(n)]
    write_rows_csv(path, cols, rows)


def read_csv(path) -> list[dict[str, Any]]:
    """Rows of a CSV written here: numbers as floats (empty = NaN), text kept."""
    import csv
    out = []
    with open(path, newline="") as fh:
        for r in csv.DictReader(fh):
            row = {}
            for k, v in r.items():
                if v == "":
                    row[k] = math.nan
                    continue
                try:
                    row[k] = float(v)
                except ValueError:
                    row[k] = v
            out.append(row)
    return out


def read_history(path) -> dict[str, np.ndarray]:
    """A history CSV as {column: array}."""
    rows = read_csv(path)
    if not rows:
        raise DataError(f"{path}: no rows")
    return {k: np.array([r[k] for r in rows], float) for k in rows[0]}


def _column_kinds(rows, columns) -> dict[str, str]:
    kinds = {}
    for c in columns:
        kinds[c] = "str" if any(isinstance(r.get(c), str) for r in rows) else "float"
    return kinds


def to_arrow(rows, columns):
    """The rows as a pyarrow Table: text columns as strings ('' when absent), the rest float64
    (NaN when absent)."""
    import pyarrow as pa
    kinds = _column_kinds(rows, columns)
    arrays = {}
    for c in columns:
        if kinds[c] == "str":
            arrays[c] = pa.array([("" if r.get(c) is None else str(r.get(c))) for r in rows],
                                 pa.string())
        else:
            vals = []
            for r in rows:
                v = r.get(c)
                vals.append(math.nan if v is None else float(v))
            arrays[c] = pa.array(vals, pa.float64())
    return pa.table(arrays)


def write_study_table(rows, columns, out) -> list:
    """``study.parquet`` and ``study.csv`` (same rows and columns; CSV floats at full precision)."""
    import pyarrow.parquet as pq
    from pathlib import Path
    out = Path(out)
    table = to_arrow(rows, columns)
    pq.write_table(table, out / "study.parquet")
    kinds = _column_kinds(rows, columns)
    norm = [{c: (r.get(c) if r.get(c) is not None else ("" if kinds[c] == "str" else math.nan))
             for c in columns} for r in rows]
    write_rows_csv(out / "study.csv", columns, norm)
    return [out / "study.parquet", out / "study.csv"]


__all__ = ["write_rows_csv", "write_history_csv", "read_csv", "read_history", "to_arrow",
           "write_study_table"]
