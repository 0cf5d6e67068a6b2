"""A user's own controller plugs into the loop through the Controller protocol alone."""

import math

from qsmc import scenario, sim
from qsmc.controllers import Controller


class HoverPD:
    """A plain PD hover controller: what a user might write in ten lines."""

    name = "mine"
    telemetry_names = ("e_z",)

    def __init__(self, mass: float = 0.41, g: float = 9.78, roll_gain: float = -60.0) -> None:
        self.m, self.g, self.roll_gain = mass, g, roll_gain
        self.telemetry = [0.0]
        self.euler_ref = (0.0, 0.0, 0.0)
        self.applied_calls = 0

    def update(self, t, meas, ref, dt):
        x, y, z, vx, vy, vz, roll, pitch, yaw, p, q, r = meas
        e_z = z - ref[2]
        self.telemetry[0] = e_z
        cmd_thrust = self.m * (self.g - 4.0 * e_z - 3.0 * vz)
        j = 1.45e-3
        cmd_mx = j * (self.roll_gain * roll - 12.0 * p)
        cmd_my = j * (-60.0 * pitch - 12.0 * q)
        cmd_mz = 2.52e-3 * (-20.0 * yaw - 8.0 * r)
        self.last_thrust = cmd_thrust
        return cmd_thrust, cmd_mx, cmd_my, cmd_mz

    def applied(self, wrench, saturated):
        self.applied_calls += 1
        assert math.isclose(wrench[0], self.last_thrust, rel_tol=1e-9) or saturated


HOVER = """
duration: 8.0
trajectory: {kind: waypoints, waypoints: [{t: 0.0, pos: [0.0, 0.0, 0.5]}]}
assertions:
  - {metric: crashed, equals: false}
  - {metric: max_pos_error, after: 5.0, below: 0.05}       # m: it holds the hover
  - {metric: rmse_pos, after: 5.0, below: 0.01, controller: proposed}   # not for a user's controller
"""


def test_user_controller_flies_and_is_logged(tmp_path):
    ctrl = HoverPD()
    assert isinstance(ctrl, Controller)
    sc = scenario.loads(HOVER, "hover.yaml")
    out = tmp_path / "mine.rrd"
    result = sim.run(sc, str(out), controller=ctrl)
    assert result.log.controller == "mine"
    # the assertions without controller: apply to a user's controller too; the proposed controller's does not
    assert [a.text for a in result.assertions] == ["crashed == false (crashed: no)", "max_pos_error[t >= 5 s] < 0.05"]
    assert result.applied == 2 and [a["metric"] for a in result.skipped] == ["rmse_pos"]
    assert result.passed and result.status == "passed"
    assert math.isclose(result.log.pos[-1, 2], 0.5, abs_tol=0.02)
    assert result.log.telemetry_names == ("e_z",)
    assert out.exists() and out.stat().st_size > 0
    assert ctrl.applied_calls == result.log.n  # the allocator reports back every control step


def test_a_crashing_user_controller_fails_its_assertions():
    gust = HOVER + "disturbance: {torque: {x: {window: {start: 1.0, end: 1.1, value: 1e-4}}}}\n"  # a nudge in roll
    assert sim.run(scenario.loads(gust, "hover.yaml"), None, controller=HoverPD()).passed  # the stable one holds
    result = sim.run(scenario.loads(gust, "hover.yaml"), None, controller=HoverPD(roll_gain=+60.0))  # unstable roll
    assert result.log.crash_time is not None
    assert not result.passed and result.status == "failed"
    crashed, bound = result.assertions
    assert not crashed.passed and "crashed: yes" in crashed.text
    assert not bound.passed and "window incomplete" in bound.measured  # the window runs past the crash


def test_no_assertion_applied_is_not_a_pass():
    sc = scenario.loads(HOVER.split("assertions:")[0] + "assertions: [{metric: crashed, equals: false, "
                        "controller: tsmc}]\n", "hover.yaml")
    result = sim.run(sc, None, controller=HoverPD())
    assert result.applied == 0 and result.status == "unchecked" and not result.passed
    assert [a["controller"] for a in result.skipped] == ["tsmc"]
