"""Fault detection and isolation (qsmc/fdi.py, issue #24.3): which rotor, its effectiveness, when it is sure."""

import numpy as np
import pytest

from qsmc import kernel, scenario, sim
from qsmc.fdi import FaultEstimate

HOVER = """
duration: {duration}
initial: {{position: [0, 0, 0.5]}}
trajectory: {{kind: waypoints, waypoints: [{{t: 0, pos: [0, 0, 0.5]}}]}}
detector: {{kind: thrust_residual, start: 1.0}}
faults: {{onset: 3.0, rotors: [{faults}]}}
"""


def _fdi(log):
    i = log.telemetry_names.index("fdi_e1")
    return log.telemetry[:, i:i + 4], log.telemetry[:, i + 4], log.telemetry[:, i + 5]


@pytest.mark.parametrize("rotor", [1, 3])
def test_a_total_loss_is_detected_and_isolated_within_0_1_s(rotor):
    sc = scenario.loads(HOVER.format(duration=3.3, faults=f"{{rotor: {rotor}, kind: total_loss}}"), "loss.yaml")
    log = sim.run(sc, None).log
    e, which, detected = _fdi(log)
    assert not detected[log.t <= 3.0].any()  # no false alarm before
    k = int(np.argmax(detected > 0))
    assert detected[k] and which[k] == rotor and 3.0 < log.t[k] < 3.1
    assert e[k, rotor - 1] < 0.3 and (np.delete(e[k], rotor - 1) > 0.7).all()


def test_the_effectiveness_of_a_partial_loss_is_estimated():
    sc = scenario.loads(HOVER.format(duration=6.0, faults="{rotor: 2, kind: loss_of_effectiveness, k: 0.4}"), "loe.yaml")
    log = sim.run(sc, None).log
    assert log.crash_time is None
    e, which, detected = _fdi(log)
    late = log.t > 5.0
    assert abs(e[late, 1].mean() - 0.6) < 0.03 and (abs(e[late][:, [0, 2, 3]].mean(axis=0) - 1.0) < 0.03).all()
    assert not detected.any()  # 0.6 is above the threshold of 0.5: estimated, not declared


def test_no_fault_no_alarm_with_the_shipped_noise():
    sc = scenario.load("scenarios/rotor_loss_lag_wind.yaml", ["duration=30", "detector.kind=thrust_residual"])
    log = sim.run(sc, None).log
    e, which, detected = _fdi(log)
    assert not detected.any() and log.loop == "compiled"  # the detector in C (kernel.py)


def test_a_controller_that_asks_gets_the_estimate():
    seen = []

    class Watch:
        name, telemetry_names, INPUTS = "watch", (), ("fault",)

        def __init__(self):
            from qsmc.controllers import make
            self.inner = make(scenario.loads("duration: 1", "x.yaml").cfg.controller, sim.VehicleParams())
            self.telemetry, self.euler_ref = [], (0.0, 0.0, 0.0)

        def update(self, t, meas, ref, dt, inputs):
            seen.append(inputs.fault)
            return self.inner.update(t, meas, ref, dt)

        def applied(self, wrench, saturated):
            self.inner.applied(wrench, saturated)

    sc = scenario.loads(HOVER.format(duration=3.2, faults="{rotor: 4, kind: total_loss}"), "loss.yaml")
    log = sim.run(sc, None, controller=Watch()).log
    assert all(isinstance(f, FaultEstimate) for f in seen) and seen[-1].detected and seen[-1].rotor == 3
    assert 3.0 < seen[-1].t_detect < 3.1 and log.telemetry_names[-6:] == ("fdi_e1", "fdi_e2", "fdi_e3", "fdi_e4",
                                                                          "fdi_rotor", "fdi_detected")
    # without a detector the controller is told None
    seen.clear()
    sim.run(scenario.loads("duration: 0.1", "x.yaml"), None, controller=Watch())
    assert seen and all(f is None for f in seen)


def test_the_compiled_loop_flies_the_detector():
    sc = scenario.loads(HOVER.format(duration=3.3, faults="{rotor: 4, kind: total_loss}"), "loss.yaml")
    a, b = sim.simulate(sim.setup(sc), loop="compiled"), sim.simulate(sim.setup(sc), loop="python")
    assert a.telemetry_names == b.telemetry_names and a.telemetry[: a.n].tobytes() == b.telemetry[: b.n].tobytes()
    assert _fdi(a)[2].any() and kernel.unavailable() is None


def test_the_rrd_shows_the_estimate_against_the_truth_and_the_decision(tmp_path):
    from qsmc import export

    from .test_output import assert_verified

    sc = scenario.loads(HOVER.format(duration=3.3, faults="{rotor: 3, kind: total_loss}"), "loss.yaml")
    path = tmp_path / "loss.rrd"
    sim.run(sc, str(path))
    assert_verified(path)
    cols = export.rrd_table(path).column_names
    for i in range(1, 5):
        assert f"fdi_estimate_{i}" in cols and f"fdi_true_{i}" in cols
    assert "fdi_decision" in cols
    table = export.rrd_table(path).to_pandas()
    true3 = table["fdi_true_3"].dropna()
    assert true3.iloc[0] == 1.0 and true3.iloc[-1] == 0.0  # the total loss shows as a thrust fraction of 0
