"""Where the closed loops put a flight's log rows: whole in memory, or in fixed-size chunks that are consumed while
the flight goes on (a long flight: memory flat in its duration, see docs/long_flights.md).

Both loops write rows of `width` doubles (flightlog.ROW_LAYOUT, then the telemetry). `Rows` gives the compiled
loop the buffer to write the next rows into (`start`, `filled`) and takes blocks from the Python loop (`append`);
either way each block of new rows goes, in order, to the `consume(block, k0)` callback (metrics accumulators, the
.rrd writer), in a worker thread when `threaded` (the compiled loop runs with the GIL released meanwhile).

`keep` says what is left at the end:
- "memory": the whole (n, width) array, as before: the kernel writes straight into it, blocks are views of it;
- "file": the rows are spilled, chunk by chunk, to a temporary file (`spill_dir`), and `finish` returns them as a
  read-only `np.memmap` (file-backed access for a flight too long for memory; the file is deleted when the last
  view of it goes);
- "none": nothing (a run that needs only its metrics and its .rrd).
"""

from __future__ import annotations

import os
import queue
import shutil
import tempfile
import threading
from collections.abc import Callable

import numpy as np

KEEPS = ("memory", "file", "none")
CHUNK_ROWS = 32_768  # rows per chunk of a streamed log (about 15 MB of rows at 57 doubles a row)


class Rows:
    """The rows of one flight of at most `n_steps` steps (see the module docstring)."""

    def __init__(self, n_steps: int, width: int, *, keep: str = "memory", chunk: int = CHUNK_ROWS,
                 consume: Callable[[np.ndarray, int], None] | None = None, threaded: bool = False,
                 spill_dir: str | None = None, taper: int | None = None) -> None:
        if keep not in KEEPS:
            raise ValueError(f"keep must be one of {KEEPS}, not {keep!r}")
        self.n_steps, self.width, self.keep, self.chunk = n_steps, width, keep, max(1, chunk)
        # the compiled loop's blocks shrink towards the flight's end, by halves down to `taper` rows (a multiple of
        # it each): a consumer pays a fixed cost per block, so big blocks are cheapest, but whatever the last block
        # holds is consumed after the loop has ended
        self.taper = None if taper is None else max(1, min(taper, self.chunk))
        self._consume = consume
        self._emitted = 0  # rows handed to `consume` so far
        self.t_end = 0.0  # t (column 0) of the last row handed over
        self._file = None
        if keep == "file":
            self._file = tempfile.NamedTemporaryFile(prefix="qsmc-log-", suffix=".rows", dir=spill_dir, delete=False)
        self._all = np.empty((n_steps, width)) if keep == "memory" else None
        self._free: queue.Queue = queue.Queue()  # chunk buffers not in use (two: one filling, one being consumed)
        self._buffers = 0
        self._threaded = threaded  # the compiled loop's rows are consumed in a worker thread (see `start`)
        self._worker: _Worker | None = None
        self._buf, self._k0 = None, 0

    # ---- the compiled loop: it writes into buffers
    def start(self) -> tuple[np.ndarray, int, int]:
        """(buffer, k0, k_stop): write rows k0 <= k < k_stop into buffer[k - k0]; then call `filled(k_stop)`.

        From here on, with `threaded`, the rows are consumed in a worker thread."""
        if self._threaded and self._worker is None:
            self._worker = _Worker()
        return self._next(0)

    def filled(self, k: int) -> tuple[np.ndarray, int, int]:
        """Rows up to k are written: they go to `consume`; returns where the next rows go, as `start` does."""
        self._emit(k)
        return self._next(k)

    def _stop(self, k: int) -> int:
        """Where the block from row k ends: `chunk` rows on, or near the end (`taper`) half of what is left."""
        size, left = self.chunk, self.n_steps - k
        if self.taper is not None and left < 2 * size:
            size = max(self.taper, left // 2 // self.taper * self.taper)
        return min(self.n_steps, k + size)

    def _next(self, k: int) -> tuple[np.ndarray, int, int]:
        if self._all is not None:
            return self._all, 0, self._stop(k)
        if self._buf is not None and k < self._k0 + len(self._buf):
            return self._buf, self._k0, min(self._k0 + len(self._buf), self._stop(k))
        if self._free.empty() and self._buffers < (2 if self._worker is not None else 1):
            self._buffers += 1
            self._free.put(np.empty((min(self.chunk, max(self.n_steps, 1)), self.width)))
        self._buf, self._k0 = self._free.get(), k  # waits until the consumer gave one back
        return self._buf, k, min(k + len(self._buf), self._stop(k))

    def _emit(self, k: int) -> None:
        """Hand rows [emitted, k) over."""
        start = self._emitted
        if k <= start:
            return
        if self._all is not None:
            block, done = self._all[start:k], None
        else:
            block = self._buf[start - self._k0:k - self._k0]
            full = k == self._k0 + len(self._buf)
            done, buf = (self._free.put, self._buf) if full else (None, None)
            if full:
                self._buf = None
        self._emitted = k
        self.t_end = float(block[-1, 0])
        job = _Job(self, block, start, (lambda: done(buf)) if done is not None else None)
        if self._worker is not None:
            self._worker.submit(job)
        else:
            job()

    @property
    def emitted(self) -> int:
        """Rows handed over so far."""
        return self._emitted

    # ---- the Python loop: it hands over blocks it made
    def append(self, block: np.ndarray) -> None:
        """The next rows, as a (k, width) array the caller no longer touches."""
        k0, k = self._emitted, self._emitted + len(block)
        if k == k0:
            return
        if self._all is not None:
            self._all[k0:k] = block
            self._emit(k)
            return
        self._emitted = k
        self.t_end = float(block[-1, 0])
        job = _Job(self, block, k0, None)
        if self._worker is not None:
            self._worker.submit(job)
        else:
            job()

    def finish(self, n: int) -> np.ndarray | None:
        """The flight flew n rows: the last block goes to `consume`; returns what `keep` kept."""
        if self._all is not None or self._buf is not None:
            self._emit(n)
        if self._worker is not None:
            self._worker.close()
        if self.keep == "memory":
            return self._all[:n]
        if self.keep == "file":
            self._file.close()
            path = self._file.name
            if n == 0:
                os.remove(path)
                return np.zeros((0, self.width))
            rows = np.memmap(path, dtype=np.float64, mode="r", shape=(n, self.width))
            os.remove(path)  # the mapping keeps the data until the last view of it goes (POSIX)
            return rows
        return None

    def abort(self) -> None:
        """Stop (an exception in the flight): the worker drops what is queued; the spill file is removed."""
        if self._worker is not None:
            self._worker.close(abort=True)
        if self._file is not None:
            self._file.close()
            try:
                os.remove(self._file.name)
            except FileNotFoundError:
                pass

    def _process(self, block: np.ndarray, k0: int) -> None:
        if self._file is not None:
            self._file.write(np.ascontiguousarray(block).data)
        if self._consume is not None:
            self._consume(block, k0)


class _Job:
    def __init__(self, rows: Rows, block: np.ndarray, k0: int, done: Callable[[], None] | None) -> None:
        self.rows, self.block, self.k0, self.done = rows, block, k0, done

    def __call__(self) -> None:
        try:
            self.rows._process(self.block, self.k0)
        finally:
            if self.done is not None:
                self.done()


class _Worker:
    """One thread running jobs in order; the first exception is re-raised to the submitter (next submit or close)."""

    def __init__(self) -> None:
        self._q: queue.Queue = queue.Queue()
        self._error: BaseException | None = None
        self._abort = False
        self._thread = threading.Thread(target=self._run, name="qsmc-log-consumer", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while True:
            job = self._q.get()
            if job is None:
                return
            if self._error is not None or self._abort:
                if job.done is not None:
                    job.done()
                continue
            try:
                job()
            except BaseException as e:  # noqa: BLE001 (re-raised in the flight's thread)
                self._error = e

    def submit(self, job: _Job) -> None:
        self._raise()
        self._q.put(job)

    def close(self, abort: bool = False) -> None:
        self._abort = self._abort or abort
        if self._thread.is_alive():
            self._q.put(None)
            self._thread.join()
        if not abort:
            self._raise()

    def _raise(self) -> None:
        if self._error is not None:
            e, self._error = self._error, None
            self._abort = True
            raise e


def spill_check(n_steps: int, width: int, spill_dir: str | None) -> str | None:
    """Why the rows of n_steps steps cannot be spilled to `spill_dir` (not enough free space), or None."""
    directory = spill_dir or tempfile.gettempdir()
    need = n_steps * width * 8
    try:
        free = shutil.disk_usage(directory).free
    except OSError as e:
        return f"{directory}: {e.strerror or e}"
    if need > free:
        return f"the file-backed log needs {need / 1e9:.3g} GB in {directory}, which has {free / 1e9:.3g} GB free"
    return None
