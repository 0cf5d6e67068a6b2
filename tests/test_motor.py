"""Motor dynamics (qsmc/motor.py): the step response of the lag, the rate limit, the loop wiring, and why
MuJoCo's own actuator filter is not used (it lags ctrl = ω², not ω; docs/model.md)."""

from __future__ import annotations

from pathlib import Path

import math

import mujoco
import numpy as np
import pytest

from qsmc import scenario, sim
from qsmc.plant import INTEGRATORS, VehicleParams, build_model, build_spec
from qsmc.motor import MotorLag

ROOT = Path(__file__).resolve().parent.parent

P = VehicleParams()
DT = 0.001


def step_response(tau: float, integrator: str, w0: float, w1: float, n: int = 300) -> tuple[np.ndarray, np.ndarray]:
    """Fly MuJoCo with a step in ω_cmd through MotorLag; ω read back from what MuJoCo applied (sqrt(ctrl force))."""
    model = build_model(P, DT, integrator)
    data = mujoco.MjData(model)
    motor = MotorLag(tau, DT, omega0=w0)
    ts, ws = [], []
    for _ in range(n):
        data.ctrl[:] = [w * w for w in motor.step([w1] * 4)]
        mujoco.mj_forward(model, data)
        ts.append(data.time)
        ws.append(math.sqrt(data.actuator_force[0]))  # the actuator's force is its ctrl (ω²): gain 1
        mujoco.mj_step(model, data)
    return np.array(ts), np.array(ws)


@pytest.mark.parametrize("integrator", sorted(INTEGRATORS))
@pytest.mark.parametrize("tau", [1.0 / 30.0, 0.02, 0.072])
@pytest.mark.parametrize("w0, w1", [(0.0, 800.0), (600.0, 800.0), (800.0, 600.0)])
def test_the_lag_reaches_63_percent_at_tau(integrator: str, tau: float, w0: float, w1: float) -> None:
    """After a step in ω_cmd, ω is at 1 - 1/e = 63.2 % of the step at t = τ, within 1 %, at 1 kHz."""
    t, w = step_response(tau, integrator, w0, w1)
    frac = (np.interp(tau, t, w) - w0) / (w1 - w0)
    assert abs(frac - (1.0 - math.exp(-1.0))) < 0.01 * (1.0 - math.exp(-1.0)), frac
    exact = w0 + (w1 - w0) * (1.0 - np.exp(-t / tau))  # and every sample is the continuous response
    assert np.max(np.abs(w - exact)) < 1e-9 * w1


def test_mujocos_filter_lags_omega_squared_and_misses_the_criterion() -> None:
    """dyntype filterexact on ctrl = ω² reaches sqrt(0.632) = 79.5 % of a step from rest in ω: not a lag on ω."""
    spec = build_spec(P, DT, "euler")
    for i in range(1, 5):
        act = spec.actuator(f"rotor{i}")
        act.dyntype = mujoco.mjtDyn.mjDYN_FILTEREXACT
        act.dynprm[0] = 1.0 / 30.0
    model = spec.compile()
    data = mujoco.MjData(model)
    data.ctrl[:] = 800.0**2
    ts, ws = [], []
    for _ in range(100):
        ts.append(data.time)
        ws.append(math.sqrt(data.act[0]))
        mujoco.mj_step(model, data)
    frac = np.interp(1.0 / 30.0, ts, ws) / 800.0
    assert abs(frac - math.sqrt(1.0 - math.exp(-1.0))) < 0.005
    assert abs(frac - 0.632) > 0.1  # far outside the 1 % of a lag on ω


def test_rate_limit_bounds_the_slope() -> None:
    m = MotorLag(0.02, DT, rate_max=5000.0)
    w = [m.step([1000.0] * 4)[0] for _ in range(400)]
    steps = np.diff(w)
    assert steps.max() <= 5000.0 * DT * (1 + 1e-12)
    assert steps[:50].min() == pytest.approx(5.0)  # rate-limited at first, then the lag takes over
    assert w[-1] == pytest.approx(1000.0, rel=1e-3)


def test_tau_zero_is_no_motor_and_keeps_the_paper_loop() -> None:
    s = sim.setup(scenario.load(ROOT / "scenarios" / "hexagon_fault.yaml"))
    assert s.motors is None and s.effects == ()
    with pytest.raises(ValueError):
        MotorLag(0.0, DT)


def test_the_loop_applies_the_lag_to_the_commanded_speeds() -> None:
    """In a flight, omega_act[k+1] = cmd[k] + (omega_act[k] - cmd[k]) e^{-dt/τ} exactly, before the fault."""
    tau = 1.0 / 30.0
    sc = scenario.load(ROOT / "scenarios" / "hexagon_fault.yaml", ["duration=3", f"vehicle.motor_tau={tau!r}"])
    log = sim.simulate(sim.setup(sc))
    cmd, act = log.omega_cmd[: log.n], log.omega_act[: log.n]
    assert np.all(act[0] == 0.0)
    a = math.exp(-DT / tau)
    np.testing.assert_array_equal(act[1:], cmd[:-1] + (act[:-1] - cmd[:-1]) * a)
    assert log.crash_time is None
