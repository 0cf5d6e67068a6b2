"""metrics.summarize shares the error arrays between its metrics: the same bits as metric() (speed: benchmarks/)."""

from __future__ import annotations

import numpy as np
import pytest

from qsmc import metrics, scenario
from qsmc.flightlog import FlightLog


def synthetic_log(n: int, extra: int = 500, seed: int = 0) -> FlightLog:
    """A random flight of n valid rows, `extra` junk rows after them, laid out like sim._to_log's (Fortran)."""
    rng = np.random.default_rng(seed)
    log = FlightLog.allocate(n + extra, ("s",), n=n, fault_onset=0.4 * n * 1e-3)
    for name in log.SERIES:
        a = getattr(log, name)
        if name == "saturated":
            a[:] = rng.random(a.shape) < 0.2
        elif name != "t":
            setattr(log, name, np.asfortranarray(rng.standard_normal(a.shape) * 2.0))
    log.t[:] = np.arange(n + extra) * 1e-3
    log.t[n:] = rng.random(extra) * n * 1e-3  # junk rows inside every window: they must be ignored
    log.euler_ref[:n] += 3.0  # so that the wrap to [-pi, pi) matters
    return log


@pytest.mark.parametrize("after, before", [(None, None), (10.0, None), (None, 40.0), (45.0, None),
                                           (99.999, None), (1e6, None)])
def test_shared_window_gives_the_same_bits_as_metric(after, before):
    log = synthetic_log(100_000)
    whole = metrics._Window(log)
    for name in scenario.METRICS:
        shared = metrics._metric(log, name, metrics._Window(log, after, before, whole=whole))
        assert shared.hex() == metrics.metric(log, name, after, before).hex(), name
