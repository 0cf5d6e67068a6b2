"""What qsmc's commands exit with, and the one-line bad-input error; shared by every command.

| exit | meaning |
|---|---|
| 0 | flown; every assertion that applied held |
| 1 | flown; an assertion failed (or a sweep flight raised) |
| 2 | bad input: one line on stderr, nothing flown, nothing written |
| 3 | an output file could not be written (the metrics were printed first; nothing left under its name) |
| 5 | flown, but no assertion applied: nothing was checked, so CI must not go green |
| 130 | interrupted (Ctrl-C, SIGTERM): nothing left under the output names |
"""

from __future__ import annotations

import enum
from pathlib import Path


class Exit(enum.IntEnum):
    OK = 0
    FAILED = 1
    BAD_INPUT = 2
    OUTPUT = 3
    NO_ASSERTIONS = 5
    INTERRUPTED = 130


class BadInput(Exception):
    """A problem with what the user gave us; the message is one line."""


def output_dir(arg: str | None, default: Path) -> Path:
    """Resolve, create and check a command's output directory before any flying (`--out DIR`)."""
    from . import output

    path = Path(arg) if arg is not None else default
    if path.exists() and not path.is_dir():
        raise BadInput(f"--out {path}: exists and is not a directory")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise BadInput(f"{path}: cannot create the output directory: {e.strerror}") from None
    why = output.cannot_create_in(path)
    if why:
        raise BadInput(f"{path}: cannot write in the output directory: {why}")
    return path
