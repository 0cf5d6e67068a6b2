"""Scenario key `initial`: a flight can start anywhere, in the air, moving and tilted."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from qsmc import kernel, metrics, scenario, sim

ROOT = Path(__file__).resolve().parent.parent
CASE0 = ROOT / "scenarios" / "case0_hexagon_nofault.yaml"
HOVER = ["trajectory.kind=waypoints", "trajectory.waypoints=[{t: 0, pos: [0, 0, 1]}]"]  # waypoints have their own yaw (0)


def _fly(overrides, loop="auto"):
    return sim.simulate(sim.setup(scenario.load(CASE0, overrides)), loop=loop)


def test_euler_quaternion_round_trip():
    rng = np.random.default_rng(1)
    for _ in range(200):
        r, p, y = rng.uniform(-3.1, 3.1), rng.uniform(-1.5, 1.5), rng.uniform(-3.1, 3.1)
        got = sim.quat_to_euler(*sim.euler_to_quat(r, p, y))
        assert np.allclose(got, (r, p, y), atol=1e-12)


def test_the_default_is_at_rest_on_the_floor():
    log = _fly(["duration=0.01"])
    assert np.all(log.pos[0] == 0.0) and np.all(log.vel[0] == 0.0) and tuple(log.quat[0]) == (1.0, 0.0, 0.0, 0.0)


def test_a_flight_starts_from_hover_in_the_air():
    log = _fly(["duration=3", "initial.position=[0, 0, 1]", *HOVER])
    assert tuple(log.pos[0]) == (0.0, 0.0, 1.0)
    assert log.crash_time is None
    assert metrics.metric(log, "max_pos_error") < 0.02  # starts on the reference, stays there


def test_the_initial_state_reaches_the_plant_exactly():
    att, rates, vel = (0.2, -0.1, 0.7), (0.5, -0.3, 0.1), (1.0, -0.5, 0.2)
    log = _fly(["duration=0.002", "initial.position=[1, 2, 3]", f"initial.velocity={list(vel)}",
                f"initial.attitude={list(att)}", f"initial.rates={list(rates)}"])
    assert tuple(log.pos[0]) == (1.0, 2.0, 3.0) and tuple(log.vel[0]) == vel
    assert np.allclose(log.euler[0], att, atol=1e-15)


def test_a_drone_thrown_at_the_floor_crashes_there():
    """Airborne from t = 0: the floor is a crash, though it never rose 5 cm above its start."""
    log = _fly(["duration=5", "initial.position=[0, 0, 0.3]", "initial.velocity=[0, 0, -6]"])
    assert log.crash_time is not None and log.crash_time < 0.1
    assert "floor" in log.crash_reason


@pytest.mark.skipif(kernel.unavailable() is not None, reason=str(kernel.unavailable()))
def test_both_loops_fly_a_tumbling_start_the_same():
    ov = ["duration=4", "initial.position=[0.3, -0.2, 1.5]", "initial.velocity=[0.5, 0, 0.3]",
          "initial.attitude=[0.4, -0.3, 1.0]", "initial.rates=[2, -1, 0.5]"]
    a, b = _fly(ov, "python"), _fly(ov, "compiled")
    assert b.loop == "compiled" and a.n == b.n
    for name in ("t", "pos", "vel", "quat", "omega_cmd", "wrench_cmd", "telemetry"):
        assert getattr(a, name)[: a.n].tobytes() == getattr(b, name)[: b.n].tobytes(), name
    assert a.crash_time is None and math.isfinite(metrics.metric(a, "rmse_pos"))


@pytest.mark.parametrize("override, message", [
    ("initial.position=[0, 0, -1]", "below the floor"),
    ("initial.attitude=[0, 1.6, 0]", "pitch must lie in"),
    ("initial.rates=[1, 2]", "expected a list of 3 numbers"),
])
def test_bad_initial_states_are_one_line_errors(override, message):
    with pytest.raises(scenario.ScenarioError, match=message):
        scenario.load(CASE0, [override])
