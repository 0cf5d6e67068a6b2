"""The detector's metrics for assertions (`detection_time`, `isolated_rotor`; docs/scenarios.md): from the logged
decision, the same in batch and chunk by chunk, counted before a later crash, and clear when there is nothing to
measure."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from qsmc import compare, metrics, running, scenario, sim

ROOT = Path(__file__).resolve().parent.parent
LOSS = ROOT / "scenarios" / "total_rotor_loss.yaml"

uses_flights = pytest.mark.xdist_group("detector_metric_flights")


def _assertion(**kw) -> dict:
    a = {"after": None, "before": None, "below": None, "above": None, "equals": None, "controller": None}
    a.update(kw)
    return a


@pytest.fixture(scope="module")
def flights():
    def fly(*sets):
        return sim.simulate(sim.setup(scenario.load(LOSS, list(sets))))

    return {
        # proposed, detector on: rotor 2 lost at 40 s, decided, then a tilt crash
        "loss": fly("controller.kind=proposed", "duration=41"),
        "calm": fly("controller.kind=proposed", "duration=9", "faults.rotors=[]"),  # no fault: no decision
        "none": fly("controller.kind=proposed", "duration=9", "detector.kind=none"),
    }


@uses_flights
def test_the_decision_is_read_from_the_log(flights):
    log = flights["loss"]
    t, rotor = metrics.detection(log)
    names = log.telemetry_names
    det = log.telemetry[: log.n, names.index("fdi_detected")]
    first = int((det > 0.5).argmax())
    assert det[first] == 1.0 and (first == 0 or det[first - 1] == 0.0)
    assert t == log.t[first] and 40.0 < t < 40.05  # after the loss, within the delays of docs/active_ftc.md
    assert rotor == 2.0 == log.telemetry[first, names.index("fdi_rotor")]
    assert log.crash_time is not None and log.crash_time > t  # the passive controller still flips over
    assert metrics.detection(flights["calm"]) == (math.inf, 0.0)
    nan = metrics.detection(flights["none"])
    assert math.isnan(nan[0]) and math.isnan(nan[1])


@uses_flights
@pytest.mark.parametrize("kind", ["loss", "calm", "none"])
@pytest.mark.parametrize("chunk", [7, 997, 10**9])
def test_running_gives_the_batch_values(flights, kind, chunk):
    log = flights[kind]
    r = running.RunningMetrics([], log.fault_onset)
    for k in range(0, log.n, chunk):
        r.add(log.rows(k, k + chunk))
    r.finish(log.crash_time)
    for name in metrics.DETECTOR_METRICS:
        a, b = r.metric(name), metrics.metric(log, name)
        assert a == b or (math.isnan(a) and math.isnan(b)), (name, a, b)


@uses_flights
def test_a_decision_before_the_crash_counts_and_the_texts_say_what_was_measured(flights):
    log = flights["loss"]
    st = metrics.Settings.of(scenario.load(LOSS, ["duration=41"]).cfg)
    ok = metrics.evaluate(log, _assertion(metric="detection_time", above=40.0, below=40.05), st)
    assert ok.passed and ok.measured.startswith(f"{metrics.detection(log)[0]:.3f} s, +")
    assert ok.measured.endswith("ms from the fault onset")
    delay = metrics.evaluate(log, _assertion(metric="detection_delay", above=0.0, below=0.05), st)
    assert delay.passed and delay.value == metrics.detection(log)[0] - log.fault_onset
    assert delay.measured == f"{delay.value * 1e3:.0f} ms"
    early = dataclasses.replace(log, fault_onset=41.0)  # the same decision before a later fault: a false alarm
    said = metrics.evaluate(early, _assertion(metric="detection_delay", above=0.0), st)
    assert not said.passed and said.measured.endswith("(before the fault: a false alarm)")
    iso = metrics.evaluate(log, _assertion(metric="isolated_rotor", above=1.5, below=2.5), st)
    assert iso.passed and iso.measured == "rotor 2"
    wrong = metrics.evaluate(log, _assertion(metric="isolated_rotor", above=2.5, below=3.5), st)
    assert not wrong.passed
    late = metrics.evaluate(log, _assertion(metric="detection_time", below=40.005), st)
    assert not late.passed  # the bound is checked: 5 ms is sooner than this detector decides
    # a windowed metric over the same flight fails: its window runs past the crash
    assert not metrics.evaluate(log, _assertion(metric="rmse_pos", after=10.0, below=1e9), st).passed
    # qsmc compare's value: the decision, not the +inf of a window past the crash
    assert compare._windowed(log, "detection_time", None, None, st) == metrics.detection(log)[0]

    calm = metrics.evaluate(flights["calm"], _assertion(metric="detection_time", above=9.0), st)
    assert calm.passed and calm.measured == "the detector never decided"  # no false alarm
    none = metrics.evaluate(flights["none"], _assertion(metric="detection_time", above=9.0), st)
    assert not none.passed and none.measured == "no detector in this flight (detector.kind: none)"


@uses_flights
def test_a_sweep_row_carries_the_decision(flights):
    from qsmc import engines

    log = flights["loss"]
    row = engines.measure(log, scenario.load(LOSS, ["controller.kind=proposed", "duration=41"]).cfg) | {"wall_time": 1.0}
    t, rotor = metrics.detection(log)
    assert (row["detection_time"], row["detection_delay"], row["isolated_rotor"]) == (t, t - 40.0, rotor)
    assert engines.row_problem(row) is None
    old = {k: v for k, v in row.items() if k != "detection_delay"}  # a journal line of an older qsmc: flown again
    assert engines.row_problem(old) == "its row has no 'detection_delay'"
    none = engines.measure(flights["none"], scenario.load(LOSS, ["controller.kind=proposed", "duration=9",
                                                                 "detector.kind=none"]).cfg)
    assert all(math.isnan(none[k]) for k in metrics.DETECTOR_METRICS)


def test_the_assertion_keys_validate_and_a_misspelt_one_names_its_key(tmp_path):
    good = scenario.loads("assertions: [{metric: detection_time, above: 40.0, below: 40.02},"
                          " {metric: detection_delay, below: 0.02}, {metric: isolated_rotor, above: 1.5, below: 2.5}]",
                          "<t>")
    assert [a["metric"] for a in good.cfg["assertions"]] == list(metrics.DETECTOR_METRICS)
    with pytest.raises(scenario.ScenarioError) as e:
        scenario.loads("assertions:\n  - {metric: detection_tim, below: 1.0}\n", "bad.yaml")
    assert "bad.yaml:2" in str(e.value) and "metric" in str(e.value)
