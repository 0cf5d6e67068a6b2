"""Trajectories (continuity, derivatives) and the plant-side terms (faults, profiles, noise)."""

import math

import numpy as np
import pytest

from qsmc.profiles import Constant, Sine, profile_from_config
from qsmc.rotor_faults import RotorFaults
from qsmc.sensors import AttitudeNoise
from qsmc.trajectories import Hexagon, Spiral, Waypoints, YawSteps

HEX_VERTICES = [(0, 0.5, 0.5), (20, 1.5, 0.5), (30, 2.0, 1.0), (40, 1.5, 1.5), (60, 0.5, 1.5), (70, 0.0, 1.0), (80, 0.5, 0.5)]


@pytest.mark.parametrize("t,x,y", HEX_VERTICES)
def test_hexagon_passes_through_its_vertices_continuously(t, x, y):
    h = Hexagon()
    for tt in (t - 1e-9, t) if t > 0 else (t,):
        r = h(tt)
        assert r[0] == pytest.approx(x, abs=1e-6) and r[1] == pytest.approx(y, abs=1e-6)
        assert r[2] == 0.5


def test_hexagon_yaw_reference_eq61():
    h = Hexagon()
    assert h(19.99)[9] == 0.0 and h(20.0)[9] == 0.5 and h(59.99)[9] == 0.5 and h(60.0)[9] == 0.0


@pytest.mark.parametrize("traj", [Hexagon(), Spiral(), Waypoints([(0, 0, 0, 0, 0), (5, 1, 2, 3, 0), (9, -1, 0, 1, 0.3)])])
def test_velocity_and_acceleration_are_the_derivatives(traj):
    h = 1e-5
    for t in np.linspace(0.3, 79.7, 157):
        if any(abs(t - b) < 1e-3 for b in (5, 9, 20, 30, 40, 60, 70)):
            continue
        rm, r0, rp = traj(t - h), traj(t), traj(t + h)
        for i in range(3):
            assert (rp[i] - rm[i]) / (2 * h) == pytest.approx(r0[3 + i], abs=1e-6)
            assert (rp[3 + i] - rm[3 + i]) / (2 * h) == pytest.approx(r0[6 + i], abs=1e-5)


def test_spiral_eq62_65_in_z_up():
    s = Spiral()
    r = s(4.0)
    assert r[0] == pytest.approx(0.5 * math.sin(2.0))
    assert r[1] == pytest.approx(0.5 * math.cos(2.0) - 0.5)
    assert r[2] == pytest.approx(0.1)  # climbs at 0.025 m/s
    assert s(0.0)[:3] == (0.0, 0.0, 0.0)


def test_waypoints_hold_before_and_after():
    w = Waypoints([(1, 1, 1, 1, 0.2), (2, 2, 2, 2, 0.4)])
    assert w(0.0)[:6] == (1, 1, 1, 0, 0, 0)
    assert w(5.0)[:3] == (2, 2, 2) and w(5.0)[9] == 0.4
    with pytest.raises(ValueError):
        Waypoints([(1, 0, 0, 0, 0), (1, 1, 1, 1, 0)])


def test_yaw_steps():
    y = YawSteps(((0, 0.0), (1, 1.0)))
    assert y(-1) == 0.0 and y(0.5) == 0.0 and y(1.0) == 1.0


TABLE5 = RotorFaults(40.0, (profile_from_config({"sum": [{"sine": {"amplitude": -100, "omega": 1, "phase": 0, "offset": 0}}, -100]}),
                            Constant(-100), Sine(-200, 0.5), Constant(0)), 1200.0)


def test_faults_act_only_after_onset():
    cmd = [700.0, 700.0, 700.0, 700.0]
    assert TABLE5.apply(40.0, cmd) == cmd
    t = 40.001
    out = TABLE5.apply(t, cmd)
    assert out[0] == pytest.approx(700 - (100 * math.sin(t) + 100))
    assert out[1] == pytest.approx(600.0)
    assert out[2] == pytest.approx(700 - 200 * math.sin(0.5 * t))
    assert out[3] == 700.0


def test_faults_clip_to_zero_and_omega_max():
    assert TABLE5.apply(41.0, [50.0, 50.0, 1190.0, 1300.0])[:2] == [0.0, 0.0]
    t = 15 * math.pi  # 47.1 s, sin(0.5 t) = -1: rotor 3 gains 200 rad/s
    assert TABLE5.apply(t, [700.0, 700.0, 1190.0, 1300.0])[2:] == [1200.0, 1200.0]
    assert TABLE5.apply(10.0, [1300.0] * 4) == [1200.0] * 4


def test_profiles():
    f = profile_from_config({"window": {"start": 1.0, "end": 2.0, "value": {"sine": {"amplitude": 2.0, "omega": None,
                                                                                    "frequency_hz": 1.0, "phase": 0.0, "offset": 0.0}}}})
    assert f(0.5) == 0.0 and f(2.0) == 0.0
    assert f(1.25) == pytest.approx(2.0 * math.sin(2 * math.pi * 1.25))
    assert profile_from_config(3)(123.0) == 3.0


def test_noise_is_seeded_and_has_the_case3_statistics():
    a = AttitudeNoise((0.1, 0.1, 0.0), (0.01, 0.01, 0.0), (Constant(0), Constant(0), Sine(0.1, 1.0)), 0.0, 20000, seed=7)
    b = AttitudeNoise((0.1, 0.1, 0.0), (0.01, 0.01, 0.0), (Constant(0), Constant(0), Sine(0.1, 1.0)), 0.0, 20000, seed=7)
    assert a.samples == b.samples
    rolls = np.array([a(k, 0.0)[0] for k in range(20000)])
    assert rolls.mean() == pytest.approx(0.1, abs=0.005)
    assert rolls.var() == pytest.approx(0.01, rel=0.05)
    assert a(5, 1.0)[2] == pytest.approx(0.1 * math.sin(1.0))
