"""pyarrow without pandas until something uses pandas; Ray's workers without pyarrow.

pyarrow imports pandas, when it is installed, the first time it converts any numpy array (`pa.array` asks whether the
array is a pandas object): about 47 MB resident and 0.3 s here, in every process that writes an .rrd (Rerun builds
its columns with `pa.array`), although no qsmc array is a pandas object. `hold_back()` makes that first question with
pandas unimportable, so that pyarrow notes it absent, and watches for pandas being imported later (by
`FlightLog.to_pandas`, a notebook, a plug-in): pyarrow is then told, as if it had found pandas at first, so pandas
objects convert exactly as they would have. Nothing else changes: pyarrow's numpy conversions do not read pandas.

Ray's workers import pyarrow (about 30 MB resident) when they build their serialization context, to register
reducers for pyarrow tables, which no qsmc task sends; without pyarrow Ray skips them. `ray_worker_setup` (Ray's
``worker_process_setup_hook``, set by `engines.RayEngine`) builds that context with pyarrow held back; a worker that
later writes an .rrd imports pyarrow then.
"""

from __future__ import annotations

import contextlib
import importlib.abc
import importlib.machinery
import sys
import threading

_lock = threading.Lock()
_done = False


class _Unimportable(importlib.abc.MetaPathFinder):
    """Module `name` cannot be imported (only in the thread that made this)."""

    def __init__(self, name: str) -> None:
        self.name, self.thread = name, threading.get_ident()

    def find_spec(self, name, path=None, target=None):
        if name == self.name and threading.get_ident() == self.thread:
            raise ModuleNotFoundError(f"{name} held back for a moment (qsmc.arrow_pandas)", name=name)
        return None


@contextlib.contextmanager
def _without(name: str):
    """`name` unimportable in this thread inside the block (if it is not imported already)."""
    guard = _Unimportable(name)
    sys.meta_path.insert(0, guard)
    try:
        yield
    finally:
        sys.meta_path.remove(guard)


class _Loader(importlib.abc.Loader):
    """pandas' own loader, then pyarrow told that pandas is there."""

    def __init__(self, loader) -> None:
        self.loader = loader

    def create_module(self, spec):
        return self.loader.create_module(spec)

    def exec_module(self, module) -> None:
        self.loader.exec_module(module)
        import pyarrow.lib

        pyarrow.lib._pandas_api.pd  # noqa: B018 (pyarrow imports it again, finds it and keeps its API)


class _Watch(importlib.abc.MetaPathFinder):
    """The first import of pandas, whoever makes it, goes through `_Loader`."""

    def find_spec(self, name, path=None, target=None):
        if name != "pandas":
            return None
        sys.meta_path.remove(self)
        spec = importlib.machinery.PathFinder.find_spec(name, path)
        if spec is not None and spec.loader is not None:
            spec.loader = _Loader(spec.loader)
        return spec


def hold_back() -> None:
    """pyarrow's first numpy conversion made without pandas (see the module docstring); once per process, and not
    at all where pandas is imported already."""
    global _done
    with _lock:
        if _done:
            return
        _done = True
        if "pandas" in sys.modules:
            return
        import numpy as np
        import pyarrow as pa

        with _without("pandas"):
            pa.array(np.zeros(0))
        if "pandas" not in sys.modules:
            sys.meta_path.insert(0, _Watch())


def ray_worker_setup() -> None:
    """Ray's ``worker_process_setup_hook`` for qsmc's tasks: the worker's serialization context made now, before its
    first task, without pyarrow (see the module docstring)."""
    from ray._private import worker

    with _without("pyarrow"):
        worker.global_worker.get_serialization_context()
