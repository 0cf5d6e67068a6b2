"""The controller interface beyond the wrench (controllers.base, issue #22.7 / #24.2): per-rotor commands, an own
allocator, the attitude as a quaternion and rotation matrix, the reference's higher derivatives, the fault estimate."""

import math

import numpy as np
import pytest

from qsmc import kernel, scenario, sim
from qsmc.controllers.base import ControlInputs, rotation_of

HOVER = """
duration: 4.0
trajectory: {kind: waypoints, waypoints: [{t: 0.0, pos: [0.0, 0.0, 0.5]}]}
"""
SPIRAL = """
duration: 2.0
trajectory: {kind: spiral}
"""
M, G, J, JZ, CT, CM, D = 0.41, 9.78, 1.45e-3, 2.52e-3, 1.9e-6, 1.92e-8, 0.145


def _wrench(meas, ref):
    x, y, z, vx, vy, vz, roll, pitch, yaw, p, q, r = meas
    thrust = M * (G - 4.0 * (z - ref[2]) - 3.0 * vz)
    return thrust, J * (-60.0 * roll - 12.0 * p), J * (-60.0 * pitch - 12.0 * q), JZ * (-20.0 * yaw - 8.0 * r)


def _mix(thrust, mx, my, mz):
    """Rotor thrusts (N) of a wrench for the '+' layout (rotor 1 +x, 2 +y, 3 -x, 4 -y; spins +, -, +, -)."""
    k = CM / CT
    f = [thrust / 4 - my / (2 * D) + mz / (4 * k), thrust / 4 + mx / (2 * D) - mz / (4 * k),
         thrust / 4 + my / (2 * D) + mz / (4 * k), thrust / 4 - mx / (2 * D) - mz / (4 * k)]
    return f


class Thrusts:
    """Hover by per-rotor thrusts, reading the new inputs."""

    name = "thrusts"
    OUTPUT = "rotor_thrusts"
    INPUTS = ("attitude", "reference")
    telemetry_names = ()

    def __init__(self):
        self.telemetry, self.euler_ref, self.seen = [], (0.0, 0.0, 0.0), []

    def update(self, t, meas, ref, dt, inputs):
        assert isinstance(inputs, ControlInputs)
        self.seen.append((t, inputs.quat, inputs.rotation, inputs.rates, inputs.ref_higher, inputs.fault))
        self.last = _mix(*_wrench(meas, ref))
        return tuple(self.last)

    def applied(self, wrench, saturated):
        pass


class Speeds(Thrusts):
    name = "speeds"
    OUTPUT = "rotor_speeds"
    INPUTS = ()

    def update(self, t, meas, ref, dt):
        self.last = [math.sqrt(max(f, 0.0) / CT) for f in _mix(*_wrench(meas, ref))]
        return tuple(self.last)


def test_per_rotor_thrusts_fly_and_see_the_attitude():
    ctrl = Thrusts()
    log = sim.run(scenario.loads(HOVER, "hover.yaml"), None, controller=ctrl).log
    assert log.crash_time is None and abs(log.pos[-1, 2] - 0.5) < 0.05
    assert log.loop == "plant" and "extended interface" in log.loop_note
    # the thrusts are sent as omega^2 = f / C_T: the logged command is their square root
    assert np.allclose(log.omega_cmd[-1] ** 2 * CT, ctrl.last, rtol=1e-12)
    # the quaternion is the true one here (no noise), and the rotation matrix is its matrix
    for k in (0, 1000, 3999):
        t, quat, rot, rates, higher, fault = ctrl.seen[k]
        assert quat == tuple(log.quat[k]) and higher == (0.0,) * 8 and fault is None
        w, x, y, z = quat
        roll, pitch, yaw = log.euler[k]
        cr, sr, cp, sp, cy, sy = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch), math.cos(yaw), \
            math.sin(yaw)
        zyx = (cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr, sy * cp, sy * sp * sr + cy * cr,
               sy * sp * cr - cy * sr, -sp, cp * sr, cp * cr)
        assert np.allclose(rot, zyx, atol=1e-12)
    assert abs(ctrl.seen[0][0]) == 0.0


def test_per_rotor_speeds_fly_and_are_sent_as_they_are():
    ctrl = Speeds()
    log = sim.run(scenario.loads(HOVER, "hover.yaml"), None, controller=ctrl).log
    assert log.crash_time is None and abs(log.pos[-1, 2] - 0.5) < 0.05
    assert tuple(log.omega_cmd[-1]) == tuple(min(w, 1200.0) for w in ctrl.last)
    # the logged wrench command is the nominal wrench of those speeds (M_c omega^2)
    assert math.isclose(log.wrench_cmd[-1, 0], CT * float(np.sum(log.omega_cmd[-1] ** 2)), rel_tol=1e-12)


def test_the_compiled_loop_refuses_an_extended_controller_and_says_why():
    with pytest.raises(kernel.Unsupported, match="extended interface"):
        sim.simulate(sim.setup(scenario.loads(HOVER, "hover.yaml"), Speeds()), loop="compiled")


def test_the_spiral_gives_its_jerk_and_snap():
    ctrl = Thrusts()
    sim.run(scenario.loads(SPIRAL, "spiral.yaml"), None, controller=ctrl)
    traj = sim.setup(scenario.loads(SPIRAL, "spiral.yaml")).trajectory
    h = 1e-4
    for t, *_rest in ctrl.seen[::400]:
        higher = _rest[3]
        acc = lambda s: np.array(traj(s)[6:9])  # noqa: E731
        jerk = (acc(t + h) - acc(t - h)) / (2 * h)
        snap = (acc(t + h) - 2 * acc(t) + acc(t - h)) / h**2
        assert np.allclose(higher[:3], jerk, atol=1e-6) and np.allclose(higher[3:6], snap, atol=1e-4)


def test_an_own_allocator_is_used():
    calls = []

    class Own(Speeds):
        OUTPUT = "wrench"

        def update(self, t, meas, ref, dt):
            return _wrench(meas, ref)

        def make_allocator(self, default):
            class Wrapped:
                def allocate(self, *w):
                    calls.append(w)
                    return default.allocate(*w)

                def wrench(self, u):
                    return default.wrench(u)
            return Wrapped()

    log = sim.run(scenario.loads(HOVER, "hover.yaml"), None, controller=Own()).log
    assert len(calls) == log.n and log.crash_time is None and "extended interface" in log.loop_note


def test_an_unknown_output_is_bad_input():
    class Bad(Speeds):
        OUTPUT = "volts"
    with pytest.raises(scenario.ScenarioError, match="OUTPUT 'volts'"):
        sim.setup(scenario.loads(HOVER, "hover.yaml"), Bad())


def test_rotation_of_is_orthonormal():
    q = np.array([0.3, -0.2, 0.5, 0.4])
    q /= np.linalg.norm(q)
    r = np.array(rotation_of(*q)).reshape(3, 3)
    assert np.allclose(r @ r.T, np.eye(3), atol=1e-12) and math.isclose(np.linalg.det(r), 1.0, abs_tol=1e-12)
