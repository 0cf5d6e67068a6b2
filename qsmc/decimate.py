"""How much of a flight reaches the .rrd: the row budgets and the decimation they give a flight of n rows.

A scalar series of more than `MAX_SERIES_ROWS` rows keeps, per bucket of consecutive rows, the rows holding the
bucket's minimum and maximum (rerun_log._minmax_indices); the drone's pose keeps every k-th row up to
`MAX_TRANSFORM_ROWS`, the 3D paths up to `MAX_PATH_POINTS`. `plan` fixes these from the number of rows before a
flight flies, so that a flight streamed while it flies (rerun_log.RrdWriter) is cut the same way and the file
stays bounded however long the flight. No Rerun import here: sim plans a stream before Rerun is loaded.
"""

from __future__ import annotations

MAX_SERIES_ROWS = 10_000
MAX_TRANSFORM_ROWS = 20_000
MAX_PATH_POINTS = 5_000


def bucket(n: int, max_rows: int | None = None) -> int:
    """Rows per min/max bucket of a series of n rows: 1 (every row) up to max_rows, else ceil(2 n / max_rows)."""
    max_rows = MAX_SERIES_ROWS if max_rows is None else max_rows
    return 1 if n <= max_rows else -(-2 * n // max_rows)


def stride(n: int, max_rows: int) -> int:
    """Every k-th of n rows so that at most max_rows (+ the last) remain."""
    return max(1, -(-n // max_rows))


def plan(n: int) -> tuple[int, int, int]:
    """(series bucket, pose stride, path stride) of a flight of n rows."""
    return bucket(n), stride(n, MAX_TRANSFORM_ROWS), stride(n, MAX_PATH_POINTS)
