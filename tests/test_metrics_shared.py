"""metrics.summarize shares the error arrays between its metrics: the same bits as metric() (speed: benchmarks/)."""

from __future__ import annotations

import pytest

from qsmc import metrics, scenario


@pytest.mark.parametrize("after, before", [(None, None), (10.0, None), (None, 40.0), (45.0, None),
                                           (99.999, None), (1e6, None)])
def test_shared_window_gives_the_same_bits_as_metric(after, before, synthetic_log):
    log = synthetic_log(100_000)
    whole = metrics._Window(log)
    for name in scenario.METRICS:
        shared = metrics._metric(log, name, metrics._Window(log, after, before, whole=whole))
        assert shared.hex() == metrics.metric(log, name, after, before).hex(), name
