"""The rows of a sweep on disk, safe against interruption: an append-only journal.

``rows.jsonl`` holds one JSON line per finished flight, ``{"key": ..., "row": {...}}``, written with one
``write`` and made durable with ``fsync`` before the next flight's row is counted as done. A kill at any
moment leaves every finished row; at worst the last line is torn, and it is dropped (and cut off) when
the journal is opened again. One process writes a journal at a time (an exclusive lock on it).
Floats are written by ``repr`` (JSON's own), so a row reads back bit for bit.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
from pathlib import Path


class JournalBusy(Exception):
    """Another process has the journal open for writing."""


def read(path: Path) -> dict[str, dict]:
    """key -> row of every complete line of the journal at `path` (the last line for a key wins)."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return {}
    return _parse(data)[0]


def _parse(data: bytes) -> tuple[dict[str, dict], int]:
    """The rows of `data`, and the length of its good prefix (up to the end of the last complete line)."""
    rows: dict[str, dict] = {}
    good = 0
    start = 0
    while True:
        end = data.find(b"\n", start)
        if end < 0:
            break
        line = data[start:end]
        try:
            entry = json.loads(line)
            rows[entry["key"]] = entry["row"]
        except (ValueError, KeyError, TypeError):
            pass  # a line torn and then appended to (not written by this module) is skipped
        start = good = end + 1
    return rows, good


class Journal:
    """The journal of one sweep's output directory, open for appending (and locked) while in use."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.fd: int | None = None
        self.rows: dict[str, dict] = {}

    def open(self) -> "Journal":
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_APPEND, 0o644)
        try:
            # a POSIX record lock, not flock: it belongs to this process alone, so forked workers do not
            # hold it on after this process is killed, and it goes the moment this process does
            fcntl.lockf(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except (BlockingIOError, PermissionError):
            os.close(fd)
            raise JournalBusy(f"{self.path}: another qsmc sweep is writing this output directory") from None
        try:
            data = b""
            while chunk := os.pread(fd, 1 << 20, len(data)):
                data += chunk
            self.rows, good = _parse(data)
            if good < len(data):  # a torn last line (killed mid-write): cut it off before appending
                os.ftruncate(fd, good)
                os.fsync(fd)
        except BaseException:
            os.close(fd)
            raise
        self.fd = fd
        return self

    def append(self, key: str, row: dict) -> None:
        line = (json.dumps({"key": key, "row": row}, separators=(",", ":"), allow_nan=True) + "\n").encode()
        n = os.write(self.fd, line)
        if n != len(line):  # a short write (disk full): cut it off so the journal stays whole
            with contextlib.suppress(OSError):
                os.ftruncate(self.fd, os.fstat(self.fd).st_size - n)
            raise OSError(28, "No space left on device (short write)")
        os.fsync(self.fd)
        self.rows[key] = row

    def close(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None

    def __enter__(self) -> "Journal":
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

