"""CSV files of numbers (DESIGN.md §5: a header line of column names, then one row of numbers
per line; an empty cell or NaN means "not given"), read and written through polars: a multithreaded
parser with exact float parsing and a writer with shortest round-trip formatting.

The same reader serves headerless tables split by another single character (the KF-GINS text
files, io/kfgins.py). Only the well-formed case goes through polars. `read_numbers` returns None
for anything it cannot vouch for (a short or long row, a blank line, an empty cell, a cell that is
not a number), so that the caller re-reads line by line: dataset.read_csv_columns then names the
first bad cell, or reads the empty cells as NaN."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def read_numbers(source: Path | bytes, n_columns: int, *, separator: str = ",",
                 header: bool = True) -> np.ndarray | None:
    """The rows of `source` (a file, or its bytes) below its header line if `header`, read by
    polars as an (rows, n_columns) float64 array; None unless every line holds exactly n_columns
    numbers split by one `separator` each. Polars refuses a long row, a quote (no quoting: a
    quoted number is not a number here) and a cell that is not a number, and leaves a blank line,
    a short row and an empty cell null: so no counting of lines and separators beforehand."""
    import polars as pl

    try:
        frame = pl.read_csv(source, has_header=False, skip_rows=1 if header else 0, separator=separator,
                            quote_char=None, schema={f"c{k}": pl.Float64 for k in range(n_columns)})
    except (pl.exceptions.PolarsError, ValueError, OSError):
        return None
    if any(frame.null_count().row(0)):
        return None
    return frame.to_numpy()


def write_numbers(path: str | Path, names: list[str], parts: list[np.ndarray]) -> Path:
    """Write a headed CSV whose columns, named by `names` in order, are those of `parts` (each
    (rows,) or (rows, k)): floats in their shortest round-trip form, integer arrays as integers."""
    import polars as pl

    def as_written(part) -> np.ndarray:   # the part's columns as contiguous rows, float64 or int64
        a = np.asarray(part)
        a = a.reshape(a.shape[0], int(np.prod(a.shape[1:])))   # (rows, k), also for no rows
        return np.ascontiguousarray(a.T, dtype=np.int64 if a.dtype.kind in "iub" else np.float64)

    columns = [c for part in parts for c in as_written(part)]
    if len(columns) != len(names):
        raise ValueError(f"{path}: {len(names)} column names for {len(columns)} columns")
    path = Path(path)
    pl.DataFrame(dict(zip(names, columns))).write_csv(path)
    return path
