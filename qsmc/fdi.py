"""Fault detection and isolation of a rotor: which one is faulty, its effectiveness, and when the detector is sure.

From the measured state and the commanded rotor speeds only (the detector never sees the fault), by inverting
the nominal rotor model (docs/active_ftc.md, "The detector"):

1. The wrench the body received, from the measured motion: with the filtered measured velocity v_f and body
   rates Ω_f (first-order low-pass, time constant τ_f) and their finite differences a_f, Ω̇_f,
       T_meas = m (Rᵀ (a_f + g e_z))_z ,     M_meas = J Ω̇_f + Ω_f × J Ω_f        (Newton-Euler, eqs. 1-2 of [Z25])
   (R from the measured attitude; nominal m, J, g), plus the vehicle's spinning-flight terms when the scenario
   configures them (rotor_effects.py: Ω × h + ḣ of the rotors' momentum from the filtered commanded speeds, and
   the rotational drag K_d Ω): the detector knows the airframe, not the fault.
2. The wrench the commands should have produced: u = ω_cmd² through the nominal motor lag (τ_m) and the same
   low-pass, so that both sides carry the same delay.
3. Per rotor, the ω² it delivered: ŵ = M_c⁻¹ [T_meas, M_meas] (eq. 56 inverted; M_c is square for a quadrotor),
   and its effectiveness ê_i = 1 − (u_f,i − ŵ_i) / max(u_f,i, u_hover): the missing ω² relative to the command,
   or to the hover ω² for a rotor commanded below hover (a rotor commanded near 0 tells nothing, and the
   nominal model's errors, e.g. [Z25] Table 4's 6 % in J, must not be divided by a small command). At or
   above hover this is the thrust fraction ŵ_i / u_f,i; a lost rotor at hover gives ≈ 0.
4. Decision: rotor i is declared faulty when ê_i < `threshold` and is the smallest, continuously for
   `persistence` s, after `start` s (not on the ground: floor contact stops the body whatever the rotors do).
   The decision is latched (a detector that has fired stays fired); ê keeps being estimated.

Plain arithmetic only (no numpy on the flight path).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

from .plant import inverse

if TYPE_CHECKING:
    from .config import DetectorConfig
    from .vehicle import VehicleParams

_cos, _sin = math.cos, math.sin
NAMES = ("fdi_e1", "fdi_e2", "fdi_e3", "fdi_e4", "fdi_rotor", "fdi_detected")  # logged beside the telemetry


class FaultEstimate(NamedTuple):
    """What the detector tells a controller (controllers.base.ControlInputs.fault)."""

    effectiveness: tuple[float, float, float, float]  # ê per rotor, thrust delivered / commanded (1 = healthy)
    rotor: int | None  # 0-based index of the rotor declared faulty (None: none yet)
    detected: bool  # the decision, latched
    t_detect: float | None  # s, the instant of the decision


_new = tuple.__new__  # _new(FaultEstimate, (...)): a FaultEstimate without the keyword handling (once per step)


class RotorFDI:
    """The thrust-residual detector above. `update` once per control step; `values` for the log."""

    names = NAMES

    def __init__(self, vehicle: VehicleParams, mc, dt: float, *, motor_tau: float = 0.0, filter_tau: float = 0.01,
                 threshold: float = 0.5, persistence: float = 0.005, start: float = 5.0, rotor_inertia: float = 0.0,
                 rotational_drag: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 spin: tuple[int, ...] = (1, -1, 1, -1)) -> None:
        self.m, self.g = vehicle.mass, vehicle.gravity
        self.jx, self.jy, self.jz = vehicle.inertia
        minv = inverse([[float(v) for v in row] for row in mc])
        self.minv = tuple(tuple(row) for row in minv)
        # the "+" layout's M_c⁻¹ has the pattern (a, 0, -g, d), (a, b, 0, -d), (a, 0, g, d), (a, -b, 0, -d): then
        # ŵ_i is a sum of the shared products a T, b M_x, g M_y, d M_z (a product by -c is minus the product by c,
        # and a term 0·M is exactly 0: the same floats as the full rows, a third of the work)
        (a0, b0, g0, d0), (a1, b1, g1, d1), (a2, b2, g2, d2), (a3, b3, g3, d3) = self.minv
        pattern = (a0 == a1 == a2 == a3 and b0 == 0.0 and b2 == 0.0 and b3 == -b1 and g1 == 0.0 and g3 == 0.0
                   and g0 == -g2 and d1 == -d0 and d2 == d0 and d3 == -d0)
        self.plus = (a0, b1, g2, d0) if pattern else None
        self.dt = dt
        self.a_f = 1.0 - math.exp(-dt / filter_tau)  # low-pass gain per control step (exact for a held input)
        self.a_m = 1.0 - math.exp(-dt / motor_tau) if motor_tau > 0.0 else 1.0  # the nominal motor lag
        self.threshold, self.persistence, self.start = threshold, persistence, start
        self.u_hover = vehicle.hover_omega ** 2
        self.filter_tau, self.motor_tau = filter_tau, motor_tau
        # the vehicle's spinning-flight terms as configured (rotor_effects.py), in the moment model
        self.i_r, self.drag, self.sigma = rotor_inertia, tuple(rotational_drag), tuple(-float(v) for v in spin)
        self.has_drag = any(v != 0.0 for v in self.drag)
        self.k = (self.a_f, self.a_m, motor_tau > 0.0, self.g, self.m, self.jx, self.jy, self.jz, self.i_r,
                  *self.sigma, self.has_drag)  # what `update` reads, in one tuple
        self.reset()

    @classmethod
    def from_config(cls, det: DetectorConfig, vehicle: VehicleParams, mc, dt: float, motor_tau: float,
                    rotor_inertia: float = 0.0, rotational_drag=(0.0, 0.0, 0.0)) -> RotorFDI | None:
        """The scenario's `detector` section (nominal vehicle, its M_c, the control period); None for kind none."""
        if det.kind == "none":
            return None
        return cls(vehicle, mc, dt, motor_tau=motor_tau, filter_tau=det.filter_tau, threshold=det.threshold,
                   persistence=det.persistence, start=det.start, rotor_inertia=rotor_inertia,
                   rotational_drag=rotational_drag)

    def reset(self) -> None:
        self.primed = False
        # the filters' state, one list (read and written once a step): the low-passed measured velocity (m/s) and
        # body rates (rad/s), the omega^2 the rotors applied through the low-pass, the rotor speeds through the
        # low-pass (for the rotors' momentum), the commanded speeds through the nominal motor lag (rad/s), h_prev
        self.state = [0.0] * 19
        self.rotor: int | None = None
        self.detected = False
        self.t_detect: float | None = None
        self.below_since: float | None = None
        self.candidate: int | None = None
        self.estimate = FaultEstimate((1.0, 1.0, 1.0, 1.0), None, False, None)
        self.values = (1.0, 1.0, 1.0, 1.0, 0.0, 0.0)

    def update(self, t: float, meas: tuple, omega_cmd, dt: float) -> FaultEstimate:
        """One control step: `meas` the measured state (controllers.base.Meas), `omega_cmd` the rotor speeds
        commanded at the previous step (applied since). Unrolled over the rotors, the state in one list and the
        constants in one tuple (the 1 kHz loop calls it: benchmarks/ftc_cost.py); the arithmetic is the module
        docstring's, term by term."""
        x, y, z, vx, vy, vz, roll, pitch, yaw, p, q, r = meas
        c0, c1, c2, c3 = omega_cmd
        st = self.state
        v0x, v0y, v0z, w0x, w0y, w0z, f0, f1, f2, f3, h0, h1, h2, h3, m0, m1, m2, m3, h_prev = st[:19]
        a, am, lag, g, mass, jx, jy, jz, i_r, s0, s1, s2, s3, has_drag = self.k
        if lag:  # the speed each rotor had over the last step (motor.MotorLag: applied, then lag)
            n0, n1, n2, n3 = m0 + am * (c0 - m0), m1 + am * (c1 - m1), m2 + am * (c2 - m2), m3 + am * (c3 - m3)
        else:  # the ideal rotor: the command itself
            m0, m1, m2, m3 = n0, n1, n2, n3 = c0, c1, c2, c3
        if not self.primed:  # the filters start at the first measurement: no derivative kick
            self.primed = True
            st[:19] = (vx, vy, vz, p, q, r, m0 * m0, m1 * m1, m2 * m2, m3 * m3, m0, m1, m2, m3, n0, n1, n2, n3,
                       i_r * (s0 * m0 + s1 * m1 + s2 * m2 + s3 * m3))
            return self.estimate
        v1x, v1y, v1z = v0x + a * (vx - v0x), v0y + a * (vy - v0y), v0z + a * (vz - v0z)
        pf, qf, rf = w0x + a * (p - w0x), w0y + a * (q - w0y), w0z + a * (r - w0z)
        f0 += a * (m0 * m0 - f0)
        f1 += a * (m1 * m1 - f1)
        f2 += a * (m2 * m2 - f2)
        f3 += a * (m3 * m3 - f3)
        inv = 1.0 / dt
        ax, ay, az = (v1x - v0x) * inv, (v1y - v0y) * inv, (v1z - v0z) * inv + g
        # body z axis in the world (third column of R of the measured ZYX attitude)
        cr, sr, cp, sp, cy, sy = _cos(roll), _sin(roll), _cos(pitch), _sin(pitch), _cos(yaw), _sin(yaw)
        thrust = mass * ((cy * sp * cr + sy * sr) * ax + (sy * sp * cr - cy * sr) * ay + cp * cr * az)
        mx = jx * (pf - w0x) * inv + (jz - jy) * qf * rf
        my = jy * (qf - w0y) * inv + (jx - jz) * pf * rf
        mz = jz * (rf - w0z) * inv + (jy - jx) * pf * qf
        if i_r:  # the rotors' momentum h = I_r Σ σ_i ω_i e_z: + Ω × h + ḣ (filtered like the rest)
            h0 += a * (m0 - h0)
            h1 += a * (m1 - h1)
            h2 += a * (m2 - h2)
            h3 += a * (m3 - h3)
            h = i_r * (s0 * h0 + s1 * h1 + s2 * h2 + s3 * h3)
            mx += qf * h
            my -= pf * h
            mz += (h - h_prev) * inv
            h_prev = h
        if has_drag:
            kp_, kq_, kr_ = self.drag
            mx += kp_ * pf
            my += kq_ * qf
            mz += kr_ * rf
        st[:19] = (v1x, v1y, v1z, pf, qf, rf, f0, f1, f2, f3, h0, h1, h2, h3, n0, n1, n2, n3, h_prev)
        # the missing omega^2 relative to the command, or to hover for a rotor commanded below hover: a rotor
        # commanded near 0 tells nothing, and the nominal model's errors (J, m) must not be divided by it
        uh = self.u_hover
        if self.plus:  # the "+" layout's M_c⁻¹ (see __init__): the same sums without the exact zeros, each product once
            a_, b_, g_, d_ = self.plus
            at, bm, gm, dm = a_ * thrust, b_ * mx, g_ * my, d_ * mz
            e0 = 1.0 - (f0 - (at - gm + dm)) / (f0 if f0 > uh else uh)
            e1 = 1.0 - (f1 - (at + bm - dm)) / (f1 if f1 > uh else uh)
            e2 = 1.0 - (f2 - (at + gm + dm)) / (f2 if f2 > uh else uh)
            e3 = 1.0 - (f3 - (at - bm - dm)) / (f3 if f3 > uh else uh)
        else:
            (a0, b0, g0, d0), (a1, b1, g1, d1), (a2, b2, g2, d2), (a3, b3, g3, d3) = self.minv
            e0 = 1.0 - (f0 - (a0 * thrust + b0 * mx + g0 * my + d0 * mz)) / (f0 if f0 > uh else uh)
            e1 = 1.0 - (f1 - (a1 * thrust + b1 * mx + g1 * my + d1 * mz)) / (f1 if f1 > uh else uh)
            e2 = 1.0 - (f2 - (a2 * thrust + b2 * mx + g2 * my + d2 * mz)) / (f2 if f2 > uh else uh)
            e3 = 1.0 - (f3 - (a3 * thrust + b3 * mx + g3 * my + d3 * mz)) / (f3 if f3 > uh else uh)
        if not self.detected and t > self.start:
            low, el = 0, e0
            if e1 < el:
                low, el = 1, e1
            if e2 < el:
                low, el = 2, e2
            if e3 < el:
                low, el = 3, e3
            if el < self.threshold:
                if self.candidate != low:
                    self.candidate, self.below_since = low, t
                elif t - self.below_since >= self.persistence:
                    self.detected, self.rotor, self.t_detect = True, low, t
            elif self.candidate is not None:
                self.candidate = self.below_since = None
        if e0 < 0.0:
            e0 = 0.0
        elif e0 > 1.5:
            e0 = 1.5
        if e1 < 0.0:
            e1 = 0.0
        elif e1 > 1.5:
            e1 = 1.5
        if e2 < 0.0:
            e2 = 0.0
        elif e2 > 1.5:
            e2 = 1.5
        if e3 < 0.0:
            e3 = 0.0
        elif e3 > 1.5:
            e3 = 1.5
        if self.detected:
            est = self.estimate = _new(FaultEstimate, ((e0, e1, e2, e3), self.rotor, True, self.t_detect))
            self.values = (e0, e1, e2, e3, self.rotor + 1.0, 1.0)
        else:
            est = self.estimate = _new(FaultEstimate, ((e0, e1, e2, e3), None, False, None))
            self.values = (e0, e1, e2, e3, 0.0, 0.0)
        return est

    @property
    def rotor_logged(self) -> float:
        return 0.0 if self.rotor is None else float(self.rotor + 1)
