"""The control-law building blocks: sig, sat, the sliding surfaces, and each law on a double integrator."""

import math

import pytest


from qsmc.laws.common import sat, sig
from qsmc.controllers.command_filter import CommandFilter, wrap_near
from qsmc.laws.stabatsmc import STABATSMCAxis
from qsmc.laws.statsmc import STATSMCAxis
from qsmc.laws.tsmc import TSMCAxis


def test_sig_is_signed_power():
    assert sig(-8.0, 1.0 / 3.0) == pytest.approx(-2.0)
    assert sig(4.0, 0.5) == pytest.approx(2.0)
    assert sig(0.0, 0.6) == 0.0
    assert sig(-0.0, 5 / 3) == 0.0
    assert sig(-2.0, 1.0) == -2.0
    # never a complex number or NaN for negative bases with fractional powers
    assert math.isfinite(sig(-1e-12, 0.2))


def test_sat_is_boundary_layer_sign():
    assert sat(0.5, 1.0) == 0.5
    assert sat(5.0, 1.0) == 1.0
    assert sat(-5.0, 1.0) == -1.0
    assert sat(3.0, 0.0) == 1 and sat(-3.0, 0.0) == -1 and sat(0.0, 0.0) == 0


def test_ntsm_surface_value():
    law = TSMCAxis(A=5, B=3, beta=0.05, k=0.0, eta=0.0, boundary=1.0)
    law.step(0.1, -0.2, 0.0)
    assert law.s == pytest.approx(0.1 + (-(0.2 ** (5 / 3))) / 0.05)


def test_ntsm_equivalent_control_cancels_e_dot():
    """With k = eta = 0 the law makes ṡ = 0 (eq. 23 with D = 0): s stays constant along the flow."""
    law = TSMCAxis(A=5, B=3, beta=0.5, k=0.0, eta=0.0, boundary=1.0)
    e, de, dt = 0.3, -0.4, 1e-5
    law.step(e, de, 0.0)
    s0 = law.s
    for _ in range(20000):
        u = law.step(e, de, 0.0)
        de += u * dt
        e += de * dt
    assert law.s == pytest.approx(s0, abs=2e-3)


def test_tsmc_converges_under_bounded_disturbance(double_integrator):
    law = TSMCAxis(A=5, B=3, beta=0.05, k=100.0, eta=150.0, boundary=2.0)
    e, de = double_integrator(lambda e, de, dt: law.step(e, de, 0.0))
    assert abs(e) < 0.01 and abs(de) < 0.05


def test_statsmc_converges_and_integral_rejects_constant_disturbance(double_integrator):
    law = STATSMCAxis(A=7, B=5, beta=0.5, K=3.0, eta=3.0, boundary=0.0, nu_max=5.0)
    e, de = double_integrator(lambda e, de, dt: law.step(e, de, 0.0, dt, False), T=30.0, dist=lambda t: 0.4)
    assert abs(e) < 0.01
    assert law.nu == pytest.approx(0.4, abs=0.1)  # the super-twisting integral carries the disturbance


def test_statsmc_antiwindup_holds_integral_and_clamps():
    law = STATSMCAxis(A=7, B=5, beta=0.5, K=1.0, eta=10.0, boundary=0.0, nu_max=2.0)
    for _ in range(1000):
        law.step(1.0, 0.0, 0.0, 1e-3, False)
    nu = law.nu
    assert nu > 0
    for _ in range(1000):
        law.step(1.0, 0.0, 0.0, 1e-3, True)  # saturated: growth of |nu| is held
    assert law.nu == nu
    for _ in range(10000):
        law.step(1.0, 0.0, 0.0, 1e-3, False)
    assert law.nu == 2.0


def _stabatsmc(**kw):
    p = dict(A=7, B=5, beta=0.05, K=5.0, K1=20.0, eta0=5.0, a=3.0, mu=0.05, beta0=3.0, delta0=2.0,
             eta_max=200.0, boundary=0.05, nu_max=500.0, J=1.45e-3)
    p.update(kw)
    return STABATSMCAxis(**p)


def test_stabatsmc_tracks_attitude_step_under_torque_disturbance():
    law = _stabatsmc()
    J = law.J
    phi, p, dt = 0.2, 0.0, 1e-3
    for k in range(int(10.0 / dt)):
        t = k * dt
        m = law.step(phi, p, 0.0, 0.0, dt, False)
        p += (m / J + 20.0 + 10.0 * math.sin(t)) * dt  # rad/s² disturbance, like a rotor fault
        phi += p * dt
    assert abs(phi) < 2e-3
    assert law.eta > law.delta0


def test_stabatsmc_adaptive_gain_floor_and_growth():
    law = _stabatsmc(eta0=1.0, delta0=2.0, beta0=3.0)
    law.step(0.0, 0.0, 0.0, 0.0, 0.1, False)  # eta <= delta0: grows at beta0
    assert law.eta == pytest.approx(1.3)
    law = _stabatsmc(eta0=5.0, mu=0.05)
    law.step(0.5, 0.0, 0.0, 0.0, 0.01, False)  # |s| > mu: grows with a|s|
    assert law.eta > 5.0
    law = _stabatsmc(eta0=5.0, mu=0.05)
    law.step(1e-4, 0.0, 0.0, 0.0, 0.01, False)  # |s| < mu: decays
    assert law.eta < 5.0


def test_command_filter_gives_consistent_derivatives():
    f = CommandFilter(omega_n=25.0, zeta=1.0)
    dt, xs, vs = 1e-3, [], []
    for k in range(2000):
        target = math.sin(k * dt)
        x, v, a = f.step(target, dt)
        xs.append(x)
        vs.append(v)
    fd = (xs[-1] - xs[-3]) / (2 * dt)
    assert vs[-2] == pytest.approx(fd, rel=1e-2)
    assert xs[-1] == pytest.approx(math.sin(1999 * dt), abs=0.1)


def test_wrap_near():
    assert wrap_near(3.1, -3.1) == pytest.approx(3.1 - 2 * math.pi)
    assert wrap_near(0.5, 0.0) == 0.5
