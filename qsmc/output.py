"""Output files, written atomically: the final name holds one complete, verified file, or what it held before.

Every file qsmc writes (the .rrd of `qsmc run` and `qsmc compare`, the tables, the figures, the report) goes
through `atomic`:

1. the bytes go to a new temporary file of a unique name in the target directory (``tempfile.mkstemp``:
   two processes writing the same output never share one);
2. the temporary file is flushed, fsynced and checked (its size, and whatever `verify` checks);
3. only then is it renamed over the final name (``os.replace``, atomic on POSIX) and the directory fsynced.

On any failure (a full disk, the directory removed meanwhile, an I/O error, an exception or Ctrl-C/SIGTERM
while writing) the temporary file is removed and nothing appears under the final name. Failures of the file
system are raised as `OutputError`, with a one-line message naming the file.
"""

from __future__ import annotations

import contextlib
import errno
import os
import signal
import tempfile
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import BinaryIO

TEMP_SUFFIX = ".partial"  # temporary files are .<name>.<random>.partial in the target directory


class OutputError(OSError):
    """An output file could not be written; nothing was left under its name. The message is one line."""


def check_target(path: str | os.PathLike, label: str | None = None, example: str | None = None) -> None:
    """Raise OutputError unless a file can be created at `path`, before any long work (a flight) is done.

    The directory must exist and a file must really be creatable in it (tried with a temporary file:
    os.access is wrong for root and for read-only mounts); `path` must not be a directory or a non-regular file.
    Messages start with `label` (default: the path); `example` is a file name to suggest for a directory.
    """
    p = Path(path)
    where = label or str(p)
    if p.is_dir():
        raise OutputError(f"{where}: is a directory; give a file name such as {example or p / 'name'}")
    if p.exists() and not p.is_file():  # os.replace would put a regular file in place of a device
        raise OutputError(f"{where}: exists and is not a regular file")
    parent = p.parent
    if not parent.is_dir():
        raise OutputError(f"{where}: {parent} is not a directory" if parent.exists() else
                          f"{where}: the directory {parent} does not exist")
    why = cannot_create_in(parent)
    if why:
        raise OutputError(f"{where}: cannot write in the directory {parent}: {why}")


def cannot_create_in(directory: str | os.PathLike) -> str | None:
    """Why no file can be created in `directory`, or None if one can (tried for real with a temporary file)."""
    try:
        fd, tmp = tempfile.mkstemp(dir=directory, prefix=".qsmc-write-test-")
    except OSError as e:
        return e.strerror or str(e)
    os.close(fd)
    os.unlink(tmp)
    return None


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """SIGINT and SIGTERM wait for the end of the block (their handlers run then): the rename or the removal
    of the temporary file is not cut in half. Python-level, as Python runs handlers in the main thread
    whichever thread the signal reached (blocking it in one thread would not do)."""
    if threading.current_thread() is not threading.main_thread():  # signal.signal works only there
        yield
        return
    pending: list[int] = []
    old = {s: signal.signal(s, lambda signum, frame: pending.append(signum)) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
        if pending:
            handler = old[pending[0]]
            if callable(handler):
                handler(pending[0], None)  # e.g. KeyboardInterrupt, now
            elif handler == signal.SIG_DFL:
                signal.raise_signal(pending[0])


def signals_held() -> contextlib.AbstractContextManager[None]:
    """SIGINT and SIGTERM wait for the end of the block (e.g. while a set of outputs is written: `qsmc sweep`)."""
    return _signals_held()


def _fsync_dir(directory: str) -> None:
    fd = os.open(directory, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    try:
        os.fsync(fd)
    except OSError as e:  # some file systems cannot fsync a directory; the rename itself has been done
        if e.errno not in (errno.EINVAL, errno.ENOTSUP, errno.EBADF):
            raise
    finally:
        os.close(fd)


def _message(path: str, e: OSError) -> str:
    directory = os.path.dirname(path) or "."
    if not os.path.isdir(directory):  # e.g. removed while the flight was flown
        return f"{path}: cannot write the file: the directory {directory} does not exist (any more)"
    return f"{path}: cannot write the file: {e.strerror or e}"


@contextlib.contextmanager
def atomic(path: str | os.PathLike, verify: Callable[[str], None] | None = None) -> Iterator[BinaryIO]:
    """A binary file to write `path` through: published under `path` only if the block completes.

    `verify(temp_path)` runs after the fsync and may raise OutputError (or ValueError) if the file is
    not complete; then nothing is published. OSError from writing become OutputError.
    """
    path = os.fspath(path)
    directory = os.path.dirname(path) or "."
    try:
        fd, tmp = tempfile.mkstemp(dir=directory, prefix=f".{os.path.basename(path)}.", suffix=TEMP_SUFFIX)
    except OSError as e:
        raise OutputError(_message(path, e)) from None
    f = os.fdopen(fd, "wb")
    published = False
    try:
        try:
            yield f
            f.flush()
            os.fsync(f.fileno())
            size, written = os.fstat(f.fileno()).st_size, f.tell()
            f.close()
        except OSError as e:
            raise OutputError(_message(path, e)) from None
        if size != written:
            raise OutputError(f"{path}: cannot write the file: {size} bytes on disk, {written} written")
        if verify is not None:
            try:
                verify(tmp)
            except ValueError as e:
                raise OutputError(f"{path}: the written file is incomplete: {e}") from None
            except OutputError:
                raise
            except OSError as e:  # e.g. the temporary file removed meanwhile (its directory deleted mid-flight)
                raise OutputError(_message(path, e)) from None
        with _signals_held():
            try:
                os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes it 0600; a plain open() would not
                os.replace(tmp, path)
            except OSError as e:
                raise OutputError(_message(path, e)) from None
            published = True
            try:
                _fsync_dir(directory)
            except OSError as e:  # the complete file is under its name, but its rename may not survive a crash
                raise OutputError(f"{path}: written, but its directory could not be synced: {e.strerror or e}") \
                    from None
    finally:
        with _signals_held():
            if not f.closed:  # a write or flush failed: closing flushes again, and fails again
                with contextlib.suppress(OSError):
                    f.close()
            if not published:
                with contextlib.suppress(FileNotFoundError):
                    os.remove(tmp)


SYNC_EVERY = 4 << 20  # bytes `pipe_into` copies between two syncs of the file


@contextlib.contextmanager
def pipe_into(f: BinaryIO) -> Iterator[str]:
    """A file name for a writer that only takes names (Rerun's file sink): /dev/fd/N of a pipe, whose bytes a
    thread copies into `f`, syncing it to disk every `SYNC_EVERY` bytes. The writer must close the name before the
    block ends. The first error writing `f` is raised at the end of the block; what comes after it is read and
    dropped, so the writer never blocks."""
    r, w = os.pipe()
    errors: list[BaseException] = []
    sync = getattr(os, "fdatasync", os.fsync)

    def pump() -> None:
        unsynced = 0
        try:
            while chunk := os.read(r, 1 << 20):
                if not errors:
                    try:
                        f.write(chunk)
                        unsynced += len(chunk)
                        if unsynced >= SYNC_EVERY:  # to disk while the writer writes: the fsync at the end
                            f.flush()  # (`atomic`, before the rename) is then left the last few MB
                            sync(f.fileno())
                            unsynced = 0
                    except BaseException as e:  # noqa: BLE001 (re-raised in the caller's thread)
                        errors.append(e)
        finally:
            os.close(r)

    thread = threading.Thread(target=pump, name="qsmc-output-pipe", daemon=True)
    thread.start()
    try:
        yield f"/dev/fd/{w}"
    finally:
        os.close(w)
        thread.join()
    if errors:
        raise errors[0]


def _umask() -> int:
    return _UMASK


def _read_umask() -> int:
    mask = os.umask(0o022)  # no other way to read it; done once, at import
    os.umask(mask)
    return mask


_UMASK = _read_umask()


def write_bytes(path: str | os.PathLike, data: bytes, verify: Callable[[str], None] | None = None) -> None:
    """Write `data` to `path` atomically (see `atomic`)."""
    with atomic(path, verify) as f:
        f.write(data)


def write_text(path: str | os.PathLike, text: str) -> None:
    """Write `text` (UTF-8) to `path` atomically (see `atomic`)."""
    write_bytes(path, text.encode("utf-8"))


def update_between(path: str | os.PathLike, begin: str, end: str, body: str) -> bool:
    """Replace what stands between the markers `begin` and `end` of a generated doc with `body`, atomically;
    True if the file changed (the generated tables of docs/scenarios.md and docs/controllers.md)."""
    text = Path(path).read_text(encoding="utf-8")
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    new = f"{head}{begin}\n{body}{end}{tail}"
    if new != text:
        write_text(path, new)
    return new != text
