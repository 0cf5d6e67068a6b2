"""Spinning-flight physics (qsmc/rotor_effects.py, issue #24.1): each term from its own equation, the loop applies
them in the body frame, and the rotor drag agrees with RotorPy's."""

import math

import numpy as np
import pytest

from qsmc import scenario, sim
from qsmc.plant import ROTOR_SPIN
from qsmc.rotor_effects import RotorEffects

ROTORS = ((0.145, 0.0, 0.0), (0.0, 0.145, 0.0), (-0.145, 0.0, 0.0), (0.0, -0.145, 0.0))
DT = 0.001


def _effects(i_r=0.0, drag=(0.0, 0.0, 0.0), k_d=0.0, k_z=0.0):
    return RotorEffects(i_r, drag, k_d, k_z, ROTORS, ROTOR_SPIN, DT)


def test_gyroscopic_moment_is_minus_omega_cross_h():
    e = _effects(i_r=2e-5)
    omega = [700.0, 650.0, 720.0, 0.0]
    p, q, r = 1.3, -0.7, 20.0
    sigma = -np.array(ROTOR_SPIN, dtype=float)  # rotors 1, 3: reaction +z, so they spin about -z
    h = np.array([0.0, 0.0, 2e-5 * float(sigma @ np.array(omega))])
    got = e.wrench((0.0, 0.0, 0.0), p, q, r, omega, omega)  # omega_next = omega: no acceleration term
    assert np.allclose(got[3:], -np.cross([p, q, r], h), rtol=1e-12, atol=0) and got[:3] == (0.0, 0.0, 0.0)


def test_reaction_to_rotor_acceleration_is_minus_h_dot():
    e = _effects(i_r=2e-5)
    omega, nxt = [700.0, 650.0, 720.0, 600.0], [710.0, 640.0, 720.0, 630.0]
    got = e.wrench((0.0, 0.0, 0.0), 0.0, 0.0, 0.0, omega, nxt)
    sigma = -np.array(ROTOR_SPIN, dtype=float)
    h_dot = 2e-5 * float(sigma @ (np.array(nxt) - np.array(omega))) / DT
    assert got[:5] == (0.0,) * 5 and math.isclose(got[5], -h_dot, rel_tol=1e-12)


def test_rotational_drag_is_linear_in_the_rates():
    e = _effects(drag=(1e-4, 2e-4, 1.3e-3))
    got = e.wrench((0.0, 0.0, 0.0), 2.0, -3.0, 20.0, [700.0] * 4, None)
    assert got == pytest.approx((0.0, 0.0, 0.0, -2e-4, 6e-4, -1.3e-3 * 20.0), rel=1e-15, abs=0)


def test_rotor_drag_is_rotorpy_h_force_at_each_hub():
    k_d, k_z = 1.19e-4, 2.32e-4  # RotorPy's Hummingbird values
    e = _effects(k_d=k_d, k_z=k_z)
    rng = np.random.default_rng(3)
    for _ in range(20):
        vb, rates, omega = rng.normal(size=3) * 3, rng.normal(size=3) * 5, rng.uniform(0, 1200, 4)
        f, tau = np.zeros(3), np.zeros(3)
        for r_i, w in zip(np.array(ROTORS), omega):
            h_i = -w * np.diag([k_d, k_d, k_z]) @ (vb + np.cross(rates, r_i))
            f, tau = f + h_i, tau + np.cross(r_i, h_i)
        got = e.wrench(tuple(vb), *rates, list(omega), None)
        assert np.allclose(got[:3], f, rtol=1e-12, atol=1e-15) and np.allclose(got[3:], tau, rtol=1e-12, atol=1e-15)


def test_rotor_drag_agrees_with_rotorpy():
    """RotorPy's own compute_body_wrench, aero on minus aero off, on qsmc's vehicle (+ layout, its spins)."""
    import rotorpy.vehicles.multirotor as multirotor  # the test extra installs it
    k_d, k_z = 1.19e-4, 2.32e-4
    params = {"mass": 0.41, "Ixx": 1.45e-3, "Iyy": 1.45e-3, "Izz": 2.52e-3, "Ixy": 0.0, "Ixz": 0.0, "Iyz": 0.0,
              "num_rotors": 4, "rotor_radius": 0.1,
              "rotor_pos": {f"r{i + 1}": np.array(r) for i, r in enumerate(ROTORS)},
              "rotor_directions": np.array(ROTOR_SPIN), "rI": np.zeros(3),
              "c_Dx": 0.0, "c_Dy": 0.0, "c_Dz": 0.0, "k_eta": 1.9e-6, "k_m": 1.92e-8, "k_d": k_d, "k_z": k_z,
              "k_h": 0.0, "k_flap": 0.0, "tau_m": 1 / 30, "rotor_speed_min": 0, "rotor_speed_max": 1200,
              "motor_noise_std": 0.0, "k_w": 1, "k_v": 10, "kp_att": 544, "kd_att": 46.64}
    on = multirotor.Multirotor(params, aero=True)
    off = multirotor.Multirotor(params, aero=False)
    e = _effects(k_d=k_d, k_z=k_z)
    rng = np.random.default_rng(4)
    for _ in range(10):
        vb, rates, omega = rng.normal(size=3) * 3, rng.normal(size=3) * 5, rng.uniform(300, 1200, 4)
        f_on, m_on = on.compute_body_wrench(rates, omega, vb)
        f_off, m_off = off.compute_body_wrench(rates, omega, vb)
        got = e.wrench(tuple(vb), *rates, list(omega), None)
        assert np.allclose(got[:3], f_on - f_off, rtol=1e-9, atol=1e-12)
        assert np.allclose(got[3:], m_on - m_off, rtol=1e-9, atol=1e-12)
    # and RotorPy's thrust and reaction torque are qsmc's M_c (the same vehicle in both)
    from qsmc.plant import allocation_matrix, build_model
    from qsmc.vehicle import VehicleParams

    mc = allocation_matrix(build_model(VehicleParams()))
    f_off, m_off = off.compute_body_wrench(np.zeros(3), omega, np.zeros(3))
    assert np.allclose(mc @ omega**2, [f_off[2], *m_off], rtol=1e-9)


class Idle:
    """Rotors off: the body falls and turns under the terms alone."""

    name, telemetry_names, OUTPUT = "idle", (), "rotor_speeds"

    def __init__(self):
        self.telemetry, self.euler_ref = [], (0.0, 0.0, 0.0)

    def update(self, t, meas, ref, dt):
        return (0.0, 0.0, 0.0, 0.0)

    def applied(self, wrench, saturated):
        pass


FALL = """
duration: 1.0
sim: {{integrator: rk4}}   # MuJoCo's Euler step grows a free body's precessing rates by 3 % a second here
initial: {{position: [0, 0, 50], attitude: [0.4, -0.3, 1.0], rates: [3.0, -2.0, 15.0]}}
vehicle: {{c_f: 0.0, rotational_drag: [{kp}, {kq}, {kr}]}}
trajectory: {{kind: waypoints, waypoints: [{{t: 0, pos: [0, 0, 50]}}]}}
"""


def test_rotational_drag_in_the_loop_acts_in_body_axes():
    """Torque-free but for the drag, a body with J_x = J_y and k_p = k_q: r decays as exp(-k_r t / J_z) and the
    transverse rate magnitude as exp(-k_p t / J_x) (the gyroscopic coupling only turns it)."""
    kp, kr = 2e-4, 1.3e-3
    log = sim.run(scenario.loads(FALL.format(kp=kp, kq=kp, kr=kr), "fall.yaml"), None, controller=Idle()).log
    assert log.crash_time is None and log.loop == "plant"  # the terms in C, the Idle controller in Python
    t = log.t[-1] + DT  # the rates logged in row k are the state at t_k; the last state is one step later
    j_x, j_z = 1.45e-3 + 0.0, 2.52e-3
    r_end, pq_end = log.rates[-1, 2], math.hypot(*log.rates[-1, :2])
    assert math.isclose(r_end, 15.0 * math.exp(-kr * log.t[-1] / j_z), rel_tol=2e-3)
    assert math.isclose(pq_end, math.hypot(3.0, 2.0) * math.exp(-kp * log.t[-1] / j_x), rel_tol=2e-3)
    assert t > 0.99
    # without the term (a negligible one, so that the rates are logged) the rates keep their size
    free = sim.run(scenario.loads(FALL.format(kp=1e-15, kq=1e-15, kr=1e-15), "fall.yaml"), None, controller=Idle()).log
    assert math.isclose(free.rates[-1, 2], 15.0, rel_tol=1e-9)
    assert math.isclose(math.hypot(*free.rates[-1, :2]), math.hypot(3.0, 2.0), rel_tol=1e-6)


def test_rotor_inertia_needs_motor_dynamics():
    with pytest.raises(scenario.ScenarioError, match="vehicle.rotor_inertia.*motor_tau"):
        scenario.loads("vehicle: {rotor_inertia: 2.0e-5}", "x.yaml")
    assert sim.setup(scenario.loads("duration: 1", "x.yaml")).rotor_effects is None  # off by default
