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


@pytest.mark.parametrize("path, extra", [
    ("scenarios/rotor_loss_lag_wind.yaml", []),  # noise on every measured state, wind, lag (its fault is at 40 s)
    ("scenarios/hexagon_noise.yaml", []),  # the paper's attitude noise
    ("scenarios/total_rotor_loss.yaml", ["faults.rotors=[]", "wind.mean=[3, 0, 0]", "wind.turbulence.intensity=moderate"]),
])
def test_no_fault_no_alarm_with_the_shipped_noise(path, extra):
    """No alarm, and the estimate never crosses the threshold (not saved by the persistence): with the thrust row at
    full weight (lam = 1) the full sensor noise put a healthy rotor at 0 for 2 % of the flight (docs/active_ftc.md)."""
    sc = scenario.load(path, ["duration=30", "detector.kind=thrust_residual", "controller.kind=proposed", *extra])
    log = sim.run(sc, None).log
    e, _, detected = _fdi(log)
    assert not detected.any() and log.loop == "compiled"  # the detector in C (kernel.py)
    assert e[log.t > sc.cfg.detector.start].min() > sc.cfg.detector.threshold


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


# --------------------------------------------------------------------------- the estimate from its equations
# A rigid body under the nominal model (Newton-Euler, eqs. 1-2 of [Z25]) driven by hover commands of which one rotor
# delivers the fraction `eff`, plus an extra yaw moment (what a yaw step, the rotors' drag model or their momentum
# leave in the yaw channel): the detector's residual in T, M_x, M_y must name the rotor whatever the yaw moment is.

def _synthetic(rotor, eff, yaw_moment=0.0, steps=40, plus=True):
    """Feed a RotorFDI (ideal motor, 2 ms filter, decision from t = 0) the measured state of such a flight; return it
    and the estimates. Integrated with 20 sub-steps a control step (rates, ZYX Euler angles, world velocity)."""
    import math

    from qsmc.fdi import RotorFDI

    s = sim.setup(scenario.loads("duration: 0.1", "x.yaml"))
    veh, mc = s.nominal, s.allocator.mc
    det = RotorFDI(veh, mc, 0.001, filter_tau=0.002, persistence=0.002, start=0.0)
    if not plus:
        det.plus = None  # the general rows
    w = veh.hover_omega
    cmd = (w, w, w, w)
    u = [w * w] * 4
    u[rotor - 1] *= eff
    wrench = [sum(mc[i][j] * u[j] for j in range(4)) for i in range(4)]
    wrench[3] += yaw_moment
    jx, jy, jz = veh.inertia
    p = q = r = roll = pitch = yaw = 0.0
    vel = [0.0, 0.0, 0.0]
    est = []
    for k in range(steps + 1):
        meas = (0.0, 0.0, 1.0, *vel, roll, pitch, yaw, p, q, r)
        est.append(det.update(k * 0.001, meas, cmd, 0.001))
        h = 0.001 / 20
        for _ in range(20):
            dp = (wrench[1] - (jz - jy) * q * r) / jx
            dq = (wrench[2] - (jx - jz) * p * r) / jy
            dr = (wrench[3] - (jy - jx) * p * q) / jz
            cr, sr, cp, tp = math.cos(roll), math.sin(roll), math.cos(pitch), math.tan(pitch)
            droll, dpitch, dyaw = p + (q * sr + r * cr) * tp, q * cr - r * sr, (q * sr + r * cr) / cp
            sp, cy, sy = math.sin(pitch), math.cos(yaw), math.sin(yaw)
            ez = (cy * sp * cr + sy * sr, sy * sp * cr - cy * sr, cp * cr)  # body z in the world
            acc = [wrench[0] / veh.mass * e for e in ez]
            acc[2] -= veh.gravity
            p, q, r = p + h * dp, q + h * dq, r + h * dr
            roll, pitch, yaw = roll + h * droll, pitch + h * dpitch, yaw + h * dyaw
            vel = [v + h * a for v, a in zip(vel, acc)]
    return det, est


@pytest.mark.parametrize("yaw_moment", [0.0, 0.03, -0.03])  # N m: three times one rotor's reaction torque at hover
@pytest.mark.parametrize("rotor", [1, 2, 3, 4])
def test_a_rotor_lost_alone_is_isolated_from_thrust_and_tilt_moments_whatever_the_yaw_moment(rotor, yaw_moment):
    det, est = _synthetic(rotor, 0.0, yaw_moment)
    assert det.detected and det.rotor == rotor - 1 and det.t_detect < 0.015
    e = est[-1].effectiveness
    assert e[rotor - 1] < 0.05  # the lost rotor: no thrust
    assert all(abs(v - 1.0) < 0.05 for i, v in enumerate(e) if i != rotor - 1)  # the others explain no deficit


@pytest.mark.parametrize("rotor", [1, 4])
def test_a_partial_loss_gives_its_effectiveness_and_stays_below_the_decision(rotor):
    det, est = _synthetic(rotor, 0.6, 0.02)
    e = est[-1].effectiveness
    assert abs(e[rotor - 1] - 0.6) < 0.02 and all(abs(v - 1.0) < 0.02 for i, v in enumerate(e) if i != rotor - 1)
    assert not det.detected  # 0.6 is above the threshold of 0.5: estimated, not declared


def test_a_healthy_vehicle_with_a_yaw_moment_residual_shows_no_loss():
    det, est = _synthetic(1, 1.0, 0.05)
    assert not det.detected and all(abs(v - 1.0) < 0.02 for v in est[-1].effectiveness)


def test_the_plus_layout_rows_are_the_general_least_squares():
    _, a = _synthetic(2, 0.3, 0.02, plus=True)
    _, b = _synthetic(2, 0.3, 0.02, plus=False)
    assert all(abs(x - y) < 1e-9 for ea, eb in zip(a, b) for x, y in zip(ea.effectiveness, eb.effectiveness))


def test_a_loss_at_the_hexagons_yaw_step_is_isolated():
    """Rotor 2 lost at 20 s, the instant of the hexagon's 0.5 rad yaw step (sweeps/total_rotor_loss.yaml): the
    proposed controller commands it near 0 for the step, and the yaw channel's residual named rotor 1 or 3
    (round 7)."""
    sc = scenario.load("scenarios/total_rotor_loss.yaml", ["controller.kind=proposed", "duration=20.2",
                                                            "faults.onset=20.0", "wind.mean=[3, 0, 0]"])
    log = sim.run(sc, None).log
    _, which, detected = _fdi(log)
    k = int(np.argmax(detected > 0))
    assert detected[k] and which[k] == 2 and 20.0 < log.t[k] < 20.05
