"""pyarrow without pandas until something uses pandas.

pyarrow imports pandas, when it is installed, the first time it converts any numpy array (`pa.array` asks whether the
array is a pandas object): about 47 MB resident and 0.3 s here, in every process that writes an .rrd (Rerun builds
its columns with `pa.array`), although no qsmc array is a pandas object. `hold_back()` makes that first question with
pandas unimportable, so that pyarrow notes it absent, and watches for pandas being imported later (by
`FlightLog.to_pandas`, a notebook, a plug-in): pyarrow is then told, as if it had found pandas at first, so pandas
objects convert exactly as they would have. Nothing else changes: pyarrow's numpy conversions do not read pandas.
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import sys
import threading

_lock = threading.Lock()
_done = False


class _Unimportable(importlib.abc.MetaPathFinder):
    """pandas cannot be imported while pyarrow first looks for it (only in the thread that asks)."""

    def __init__(self) -> None:
        self.thread = threading.get_ident()

    def find_spec(self, name, path=None, target=None):
        if name == "pandas" and threading.get_ident() == self.thread:
            raise ModuleNotFoundError("pandas held back while pyarrow first looks for it (qsmc.arrow_pandas)",
                                      name=name)
        return None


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

        guard = _Unimportable()
        sys.meta_path.insert(0, guard)
        try:
            pa.array(np.zeros(0))
        finally:
            sys.meta_path.remove(guard)
        if "pandas" not in sys.modules:
            sys.meta_path.insert(0, _Watch())
