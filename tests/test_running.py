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


uses_flights = pytest.mark.xdist_group("running_flights")  # its tests in one pytest-xdist worker: flown once


@pytest.fixture(scope="module")
def flights():
    out = {}
    crash = "disturbance.torque.x={window: {start: 42.0, end: 42.3, value: 5.0}}"  # flips it: a tilt crash
    for kind in ("proposed", "crash"):  # a crash: a window past it, recovery inf
        sc = scenario.load(ROOT / "scenarios/hexagon_fault.yaml", ["duration=44"] + [crash] * (kind == "crash"))
        out[kind] = sim.simulate(sim.setup(sc))
    assert out["crash"].crash_time is not None
    return out


@uses_flights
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


BANDS, HOLDS = (0.5, 3.0, 5.0, 100.0), (0.0, 1.0, 100.0)
CHUNKS = (1, 7, 333, 1000, 2_000)  # 1: every row is a chunk edge; 2 000: the whole log


def recovery_log(synthetic_log, exit_row: int | None):
    """2 000 random rows, fault onset at row 800 (0.8 s): with `exit_row`, the error is 1 km (outside every band)
    on the row before it and 1 mm (inside every band) from it to the end, so that it leaves the band there."""
    import numpy as np

    log = synthetic_log(2_000, extra=0)
    if exit_row is not None:
        log.pos[exit_row - 1] = log.pos_ref[exit_row - 1] + 1e3
        log.pos[exit_row:] = log.pos_ref[exit_row:] + 1e-3 * np.sign(log.pos[exit_row:])
    return log


# (exit_row, bands): in the random log the error leaves the bands wherever the draws put it; row 903 starts a
# chunk of 7 (the last row out of the band ends the previous one) and leaves 1.097 s for the 1 s hold; row 1000
# starts a chunk of 1 000 (and the one out of it, 999, starts a chunk of 333) and leaves 0.999 s, less than it.
# The set rows are outside or inside every band alike: two bands cover them.
RECOVERY_CASES = {"random": (None, BANDS), "exit_903": (903, (0.5, 100.0)), "exit_1000": (1000, (0.5, 100.0))}


@pytest.mark.slow
@pytest.mark.parametrize("case", RECOVERY_CASES)
def test_recovery_when_the_error_leaves_the_band_at_a_chunk_edge(synthetic_log, case):
    exit_row, bands = RECOVERY_CASES[case]
    log = recovery_log(synthetic_log, exit_row)
    for band in bands:
        for hold in HOLDS:
            st = dataclasses.replace(metrics.default_settings(), recovery_band=band, recovery_hold=hold)
            batch = metrics.recovery(log, st)
            for chunk in CHUNKS:
                r = running.RunningMetrics([], log.fault_onset, st)
                for k in range(0, log.n, chunk):
                    r.add(log.rows(k, k + chunk))
                r.finish(None)
                assert r.recovery() == batch, (band, hold, chunk)


def test_the_recovery_cases_reach_every_outcome(synthetic_log):
    """The chunk-edge cases above end in each of metrics.recovery's outcomes for a flight that does not crash,
    recovered after leaving the band with the hold met among them: the running recovery meets every one."""
    outcomes = ("at the end", "less than the", "from then to the end", "throughout")
    seen: dict[str, list] = {o: [] for o in outcomes}
    for case, (exit_row, bands) in RECOVERY_CASES.items():
        log = recovery_log(synthetic_log, exit_row)
        for band in bands:
            for hold in HOLDS:
                st = dataclasses.replace(metrics.default_settings(), recovery_band=band, recovery_hold=hold)
                rec = metrics.recovery(log, st)
                seen[next(o for o in outcomes if o in rec.detail)].append((case, band, hold, rec.time))
    assert all(seen.values()), seen
    assert ("exit_903", 0.5, 1.0, pytest.approx(0.103)) in seen["from then to the end"]
    assert ("exit_1000", 100.0, 1.0, math.inf) in seen["less than the"]


@uses_flights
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


@uses_flights
def test_an_undeclared_window_is_refused(flights):
    r = running_of(flights["proposed"], 5000, [(None, None)])
    with pytest.raises(KeyError, match="not declared"):
        r.metric("rmse_pos", after=3.0)
