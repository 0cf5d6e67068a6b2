"""Relaxed hover after the complete loss of one rotor (issue #24.4-5): the equilibrium from the equations of
Mueller & D'Andrea with this vehicle's parameters, and the flown steady state against it within 2 %."""

import math

import numpy as np
import pytest

from qsmc import kernel, relaxed_hover, scenario, sim
from qsmc.plant import ROTOR_SPIN, rotor_positions

SC = """
duration: 12
initial: {{position: [0, 0, 1]}}
vehicle: {{motor_tau: 0.0333333333333333, rotor_inertia: {ir}, rotational_drag: [0, 0, 1.2e-3]}}
trajectory: {{kind: waypoints, waypoints: [{{t: 0, pos: [0, 0, 1]}}]}}
faults: {{onset: 0.0, rotors: [{{rotor: {rotor}, kind: total_loss}}]}}
controller: {{kind: relaxed_hover, failsafe_model: {{lost_rotor: {rotor}, rho: {rho}, rotor_inertia: {ir}}}}}
"""
IR = 3.0e-6  # kg m^2: the estimate; 1.1e-5 is the Bebop 2 propeller's in TU Braunschweig's LADAC parameters (docs/model.md)


def _sc(rotor, rho, ir=IR):
    return scenario.loads(SC.format(rotor=rotor, rho=rho, ir=ir), "rh.yaml")


def _plant_equilibrium(s, lost, rho, ir=IR):
    v = s.plant
    return relaxed_hover.solve(lost, rho, mass=v.mass, gravity=v.gravity, inertia=v.inertia,
                               rotors=tuple(map(tuple, rotor_positions(s.model))), spin_dirs=ROTOR_SPIN, c_t=v.c_t,
                               c_m=v.c_m, rotor_inertia=ir, rotational_drag=(0.0, 0.0, 1.2e-3))


def test_the_equilibrium_solves_its_equations():
    s = sim.setup(_sc(2, 0.5))
    for lost in range(4):
        eq = _plant_equilibrium(s, lost, 0.5)
        assert eq.thrusts[lost] == 0.0 and math.isclose(eq.thrusts[(lost + 2) % 4], 0.5 * eq.thrusts[(lost + 1) % 4])
        assert math.isclose(sum(eq.thrusts) * eq.axis[2], s.plant.mass * s.plant.gravity, rel_tol=1e-12)
        rotors = tuple(map(tuple, rotor_positions(s.model)))
        a = rotors[lost]
        x = (eq.thrusts[(lost + 1) % 4], (eq.axis[0] * a[0] + eq.axis[1] * a[1]) / math.hypot(a[0], a[1]), eq.spin)
        res = relaxed_hover.residual(x, lost, 0.5, mass=s.plant.mass, gravity=s.plant.gravity,
                                     inertia=s.plant.inertia, rotors=rotors, spin_dirs=ROTOR_SPIN, c_t=s.plant.c_t,
                                     c_m=s.plant.c_m, rotor_inertia=IR, rotational_drag=(0.0, 0.0, 1.2e-3))
        assert max(abs(r) for r in res) < 1e-9  # all four, the one along the arm by symmetry
    eq1, eq2 = _plant_equilibrium(s, 0, 0.5), _plant_equilibrium(s, 1, 0.5)
    assert math.isclose(eq1.spin, -eq2.spin, rel_tol=1e-9) and math.isclose(eq1.tilt, eq2.tilt, rel_tol=1e-9)
    with pytest.raises(ValueError, match="yaw drag"):
        relaxed_hover.solve(1, 0.5, mass=0.41, gravity=9.78, inertia=(1.45e-3, 1.45e-3, 2.52e-3), rotors=rotors,
                            spin_dirs=ROTOR_SPIN, c_t=1.9e-6, c_m=1.92e-8)


@pytest.mark.parametrize("rotor,rho,ir", [(2, 0.5, IR), (1, 0.5, IR), (3, 0.4, IR), (2, 0.5, 1.1e-5)])
def test_flown_relaxed_hover_agrees_with_the_closed_form_within_2_percent(rotor, rho, ir):
    s = sim.setup(_sc(rotor, rho, ir))
    log = sim.simulate(s)
    assert log.crash_time is None and log.loop == "plant"  # the terms in C, relaxed hover's update in Python
    eq = _plant_equilibrium(s, rotor - 1, rho, ir)
    late = log.t > 8.0  # steady: the spin-up is over within 5 s
    rates = log.rates[late]
    spin = float(np.mean(rates @ np.array(eq.axis)))
    q = log.quat[late]
    tilt = float(np.mean(np.arccos(np.clip(1.0 - 2.0 * (q[:, 1] ** 2 + q[:, 2] ** 2), -1.0, 1.0))))
    speeds = log.omega_act[late].mean(axis=0)
    assert abs(spin / eq.spin - 1.0) < 0.02, (spin, eq.spin)
    assert abs(tilt / eq.tilt - 1.0) < 0.02, (tilt, eq.tilt)
    for i in range(4):
        if i == rotor - 1:
            assert speeds[i] == 0.0
        else:
            assert abs(speeds[i] / eq.speeds[i] - 1.0) < 0.02, (i, speeds[i], eq.speeds[i])
    # and it stays where it was: the hover point within 0.1 m once the spin is up
    assert np.linalg.norm(log.pos[late] - [0.0, 0.0, 1.0], axis=1).max() < 0.1


def test_the_failsafe_flies_python_only():
    with pytest.raises(kernel.Unsupported, match="extended interface|spinning-flight"):
        sim.simulate(sim.setup(_sc(2, 0.5)), loop="compiled")


def test_the_recovery_brakes_the_blocked_axis_through_the_gyroscopic_coupling():
    """Right after rotor 3's loss the body pitches at −4 rad/s about m̂ = y, where the three rotors can only push
    it further (rotor 1 alone acts there, τ_y = −c_T d ω_1² ≤ 0). The failsafe puts no moment about m̂ (rotor 1 off)
    and rolls instead, τ_x > 0, so that the coupling −c ω_k / J_x (c = h > 0 here, ω_k = −p) brakes q
    (docs/active_ftc.md, "Recovery of the transient"). Main's NDI asked τ_y > 0, lost it in the clip, and its τ_x was
    the gyroscopic compensation q h < 0."""
    from qsmc.controllers.base import ControlInputs

    s = sim.setup(_sc(3, 0.5))
    ctrl, v = s.controller, s.nominal
    ctrl.omega = [0.0, 1100.0, 0.0, 1100.0]  # the last command: the rotors beside the lost one near full speed
    inputs = ControlInputs()
    meas = (0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -4.0, 0.0)  # level, at the hover point, q = −4 rad/s
    inputs.rates = meas[9:12]
    omega = ctrl.update(12.0, meas, (0.0, 0.0, 1.0) + (0.0,) * 9, 0.001, inputs)
    u = [w * w for w in omega]
    tau_x = v.c_t * v.arm_length * (u[1] - u[3])
    assert omega[2] == 0.0 and omega[0] == 0.0  # rotor 3 lost, rotor 1 (the only one acting about m̂) off
    assert tau_x > 0.1, tau_x  # N m: a roll whose coupling brakes the pitch rate (main: q h = −0.026 N m)
