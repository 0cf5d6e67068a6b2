"""How much of a flight reaches the .rrd: the row budgets, the decimation they give a flight of n rows, and the
thinning that applies it.

A scalar series of more than `MAX_SERIES_ROWS` rows keeps, per bucket of consecutive rows, the rows holding the
bucket's minimum and maximum (`minmax_indices`, streamed chunk by chunk by `Series`); the drone's pose keeps every
k-th row up to `MAX_TRANSFORM_ROWS`, the 3D paths up to `MAX_PATH_POINTS` (`Thinned`). `plan` fixes these from the
number of rows before a flight flies, so that a flight streamed while it flies (rerun_log.RrdWriter) is cut the same
way and the file stays bounded however long the flight. No Rerun import here: sim plans a stream before Rerun is
loaded.
"""

from __future__ import annotations

import numpy as np

MAX_SERIES_ROWS = 10_000
MAX_TRANSFORM_ROWS = 20_000
MAX_PATH_POINTS = 5_000
PLOT_POINTS = 4_000  # rows of a flight the viewer's layout reads (its y ranges): every k-th (`thin_curve`)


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


def minmax_indices(y: np.ndarray, max_rows: int) -> np.ndarray:
    """Sorted sample indices: all if len(y) <= max_rows, else the first argmin and argmax (the first NaN, if any) of
    each bucket of `size` consecutive samples (the last bucket may be shorter), and the first and last samples."""
    n = len(y)
    if n <= max_rows:
        return np.arange(n)
    idx = bucket_minmax(y, bucket(n, max_rows))
    first, last = idx[0] != 0, idx[-1] != n - 1
    if first or last:
        idx = np.concatenate((np.zeros(int(first), np.int64), idx, np.full(int(last), n - 1, np.int64)))
    return idx


def bucket_minmax(y: np.ndarray, size: int) -> np.ndarray:
    """Sorted indices of the first argmin and argmax of each bucket of `size` consecutive samples (the last may be
    shorter; one index where both are the same)."""
    n = len(y)
    if size == 1:
        return np.arange(n)
    n_full = n // size
    n_blocks = -(-n // size)
    blocks = np.ascontiguousarray(y[:n_full * size]).reshape(n_full, size)
    i_min, i_max = np.empty(n_blocks, np.intp), np.empty(n_blocks, np.intp)
    blocks.argmin(axis=1, out=i_min[:n_full])
    blocks.argmax(axis=1, out=i_max[:n_full])
    if n_full < n_blocks:
        i_min[-1], i_max[-1] = np.argmin(y[n_full * size:]), np.argmax(y[n_full * size:])
    starts = np.arange(0, n, size)
    i_min += starts
    i_max += starts
    pairs = np.empty(2 * n_blocks, np.int64)  # per bucket: the earlier, then the later of the two
    np.minimum(i_min, i_max, out=pairs[0::2])
    np.maximum(i_min, i_max, out=pairs[1::2])
    keep = np.empty(2 * n_blocks, bool)
    keep[0::2] = True
    np.not_equal(pairs[1::2], pairs[0::2], out=keep[1::2])  # one sample only where both are the same
    return pairs[keep]


def thin_curve(t: np.ndarray, y: np.ndarray, points: int = PLOT_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """Every k-th sample of a curve, at most about `points` of them (what the layout's y ranges are read from)."""
    k = max(1, len(t) // points)
    return np.asarray(t[::k], dtype=np.float64), np.asarray(y[::k], dtype=np.float64)


class Series:
    """One scalar series being streamed: the min/max buckets of `minmax_indices`, cut at chunk edges."""

    def __init__(self, bucket: int) -> None:
        self.bucket = bucket
        self.sent = 0  # rows of the series already decimated
        self.tail: tuple[np.ndarray, np.ndarray] | None = None  # the rows of an unfinished bucket (ns, y)
        self.last: tuple[np.ndarray, np.ndarray] | None = None  # the last decimated row, if it was not kept

    def push(self, ns: np.ndarray, y: np.ndarray, final: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """The samples to send of the next rows (ns, y); `final`: these end the series."""
        if self.tail is not None:
            ns, y = np.concatenate((self.tail[0], ns)), np.concatenate((self.tail[1], y))
        n = len(y)
        m = n if final else n - n % self.bucket
        self.tail = (ns[m:].copy(), y[m:].copy()) if m < n else None
        if m == 0:
            if final and self.last is not None:  # the series' last row, kept as minmax_indices keeps it
                out, self.last = self.last, None
                return out
            return ns[:0], y[:0]
        idx = bucket_minmax(y[:m], self.bucket)
        if self.sent == 0 and idx[0] != 0:
            idx = np.concatenate(([0], idx))
        self.sent += m
        self.last = None
        if idx[-1] != m - 1:
            if final:
                idx = np.concatenate((idx, [m - 1]))
            else:
                self.last = (ns[m - 1:m].copy(), y[m - 1:m].copy())
        return ns[idx], y[idx]


class Thinned:
    """Every `stride`-th point of a polyline fed in chunks, and the last one."""

    def __init__(self, stride: int) -> None:
        self.stride, self.n = stride, 0
        self.kept: list[np.ndarray] = []
        self.last: np.ndarray | None = None

    def add(self, points: np.ndarray) -> None:
        first = -self.n % self.stride
        self.kept.append(np.asarray(points[first::self.stride], dtype=np.float64).copy())
        self.n += len(points)
        if len(points):
            self.last = np.array(points[-1], dtype=np.float64)

    def points(self) -> np.ndarray:
        pts = np.concatenate(self.kept) if self.kept else np.zeros((0, 3))
        if self.n and (self.n - 1) % self.stride != 0:
            pts = np.concatenate((pts, self.last[None, :]))
        return pts[np.all(np.isfinite(pts), axis=1)].astype(np.float32)
