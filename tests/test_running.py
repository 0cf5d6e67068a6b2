"""running.RunningMetrics: the metrics of a flight fed chunk by chunk agree with the batch metrics."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from qsmc import metrics, running, scenario, sim

ROOT = Path(__file__).resolve().parent.parent

WINDOWS = [(None, None), (None, 40.0), (40.0, None), (45.0, None), (10.0, 40.0), (10.0, None), (1e6, None)]


def agree(a: float, b: float) -> bool:
    if math.isnan(b) or math.isinf(b):
        return a == b or (math.isnan(a) and math.isnan(b))
    return abs(a - b) <= 1e-12 * abs(b) + 1e-300


def running_of(log, chunk: int, windows=WINDOWS) -> running.RunningMetrics:
    r = running.RunningMetrics(windows, log.fault_onset)
    for k in range(0, log.n, chunk):
        r.add(log.rows(k, k + chunk))
    r.finish(log.crash_time)
    return r


@pytest.fixture(scope="module")
def flights():
    out = {}
    crash = "disturbance.torque.x={window: {start: 42.0, end: 42.3, value: 5.0}}"  # flips it: a tilt crash
    for kind in ("proposed", "crash"):  # a crash: a window past it, recovery inf
        sc = scenario.load(ROOT / "scenarios/hexagon_fault.yaml", ["duration=44"] + [crash] * (kind == "crash"))
        out[kind] = sim.simulate(sim.setup(sc))
    assert out["crash"].crash_time is not None
    return out


@pytest.mark.parametrize("kind", ["proposed", "crash"])
@pytest.mark.parametrize("chunk", [997, 4096, 10**9])
def test_running_metrics_agree_with_the_batch_ones(flights, kind, chunk):
    log = flights[kind]
    r = running_of(log, chunk)
    bad = {}
    for after, before in WINDOWS:
        for name in scenario.METRICS:
            a, b = r.metric(name, after, before), metrics.metric(log, name, after, before)
            if not agree(a, b):
                bad[(name, after, before)] = (a, b)
    assert not bad


def test_recovery_when_the_error_leaves_the_band_at_a_chunk_edge(synthetic_log):
    log = synthetic_log(20_000, extra=0)
    for band in (0.5, 3.0, 5.0, 100.0):
        for hold in (0.0, 1.0, 100.0):
            st = dataclasses.replace(metrics.default_settings(), recovery_band=band, recovery_hold=hold)
            batch = metrics.recovery(log, st)
            for chunk in (1, 7, 1000, 20_000):
                r = running.RunningMetrics([], log.fault_onset, st)
                for k in range(0, log.n, chunk):
                    r.add(log.rows(k, k + chunk))
                r.finish(None)
                assert r.recovery() == batch, (band, hold, chunk)


def test_summary_and_assertions_from_running_metrics(flights):
    log = flights["proposed"]
    sc = scenario.load(ROOT / "scenarios/hexagon_fault.yaml", ["duration=44"])
    asserts = [a for a in sc.cfg["assertions"] if metrics.applies(a, "proposed")]
    st = metrics.Settings.of(sc.cfg)
    r = running.RunningMetrics(running.windows_of(st, asserts), log.fault_onset, st)
    for k in range(0, log.n, 1234):
        r.add(log.rows(k, k + 1234))
    r.finish(log.crash_time)
    assert metrics.summarize(log, st, r).rows == metrics.summarize(log, st).rows
    assert metrics.summarize(log, st, r).recovery == metrics.summarize(log, st).recovery
    got, want = metrics.check_assertions(log, asserts, st, r), metrics.check_assertions(log, asserts, st)
    assert [(a.text, a.passed) for a in got] == [(a.text, a.passed) for a in want]
    assert all(agree(a.value, b.value) for a, b in zip(got, want))


def test_an_undeclared_window_is_refused(flights):
    r = running_of(flights["proposed"], 5000, [(None, None)])
    with pytest.raises(KeyError, match="not declared"):
        r.metric("rmse_pos", after=3.0)
