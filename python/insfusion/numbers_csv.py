"""CSV files of numbers (DESIGN.md §5: a header line of column names, then one row of numbers
per line; an empty cell or NaN means "not given"), read and written through polars: a multithreaded
parser with exact float parsing and a writer with shortest round-trip formatting.

Only the well-formed case goes through polars. `read_numbers` returns None for anything it
cannot vouch for (a short or long row, a blank line, a cell that is not a number), so that the
caller re-reads line by line and names the first bad cell (dataset.read_csv_columns)."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def read_numbers(path: Path, text: str, n_columns: int) -> np.ndarray | None:
    """The rows below the header of the CSV file at path (whose text is `text`) as an
    (rows, n_columns) float64 array, empty cells as NaN; None unless every line holds exactly
    n_columns cells of numbers."""
    import polars as pl

    start = text.find("\n") + 1     # where the rows begin (counted in place: no copy of the text)
    if start == 0 or start == len(text):
        return np.empty((0, n_columns))
    rows = text.count("\n", start) + (0 if text.endswith("\n") else 1)
    if text.count(",", start) != rows * (n_columns - 1) or text.find('"', start) >= 0:
        return None   # a short or long row, or a blank line (polars would fill it with nulls)
    try:
        frame = pl.read_csv(path, has_header=False, skip_rows=1,
                            schema={f"c{k}": pl.Float64 for k in range(n_columns)})
    except (pl.exceptions.PolarsError, ValueError, OSError):
        return None
    data = frame.to_numpy()
    return data if data.shape == (rows, n_columns) else None


def write_numbers(path: str | Path, names: list[str], parts: list[np.ndarray]) -> Path:
    """Write a headed CSV whose columns, named by `names` in order, are those of `parts` (each
    (rows,) or (rows, k)): floats in their shortest round-trip form, integer arrays as integers."""
    import polars as pl

    columns = [c for part in parts for c in np.asarray(part).reshape(len(part), -1).T]
    if len(columns) != len(names):
        raise ValueError(f"{path}: {len(names)} column names for {len(columns)} columns")
    path = Path(path)
    pl.DataFrame({name: values.astype(np.int64 if values.dtype.kind in "iub" else float)
                  for name, values in zip(names, columns)}).write_csv(path)
    return path
