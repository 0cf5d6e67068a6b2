"""Fault detection and isolation of a rotor: which one is faulty, its effectiveness, and when the detector is sure.

From the measured state and the commanded rotor speeds only (the detector never sees the fault), by comparing the
thrust and the roll/pitch moments the body received with those the commands should have produced
(docs/active_ftc.md, "The detector"):

1. The wrench the body received, from the measured motion: with the filtered measured velocity v_f and body
   rates Ω_f (first-order low-pass, time constant τ_f) and their finite differences a_f, Ω̇_f,
       T_meas = m (Rᵀ (a_f + g e_z))_z ,     M_meas,xy = (J Ω̇_f + Ω_f × J Ω_f)_xy       (Newton-Euler, eqs. 1-2 of [Z25])
   (R from the measured attitude; nominal m, J, g), plus the vehicle's spinning-flight terms when the scenario
   configures them (rotor_effects.py: Ω × h of the rotors' momentum from the filtered commanded speeds, and the
   rotational drag K_d Ω): the detector knows the airframe, not the fault.
2. The wrench the commands should have produced: u = ω_cmd² through the nominal motor lag (τ_m) and the same
   low-pass (u_f), so that both sides carry the same delay; W_cmd = M_c u_f (eq. 56), its rows T, M_x, M_y.
3. The residual r = W_cmd − W_meas in (T, M_x, M_y) only. The yaw row is left out: it carries the rotor drag
   model (c_m, eq. 56's fourth row), the reaction to rotor acceleration and a yaw step's large command, and a
   quadrotor's one-rotor loss is isolable from the three other rows (no two columns of M_c's first three rows
   are parallel). Scaled to forces, r_s = (r_T, r_Mx / l, r_My / l), and per rotor i with b_i the column i of
   M_c's first three rows scaled alike, the single-fault weighted least-squares fit is
       δ_i = b_iᵀ W r_s / b_iᵀ W b_i ,   W = diag(λ, 1, 1)      (the ω² rotor i did not deliver, if it alone is faulty)
   with the thrust row's weight λ = `RotorFDI.thrust_weight` = 0.1, chosen against the noise: T_meas is the
   derivative of a measured velocity and carries [Z25] Table 4's mass error, so per unit of δ it is far noisier
   than the moments (docs/active_ftc.md, "The detector"). The rotor k whose fit leaves the least unexplained,
   min |r_s − δ_i b_i|_W, i.e. max δ_i |b_i|_W (with a loss, δ_k > 0), is the isolated one, its effectiveness
   ê_k = 1 − δ_k / max(u_f,k, u_hover): the missing ω² relative to the command, or to the hover ω² for a rotor
   commanded below hover (a rotor commanded near 0 tells nothing, and the nominal model's errors, e.g. [Z25]
   Table 4's 6 % in J, must not be divided by a small command). At or above hover this is the thrust fraction;
   a lost rotor at hover gives ≈ 0. Each other rotor j gets the fit of what rotor k leaves unexplained,
   δ_j − δ_k (b_jᵀ W b_k)/(b_jᵀ W b_j): ≈ 1 when one rotor explains the residual, lower when a second rotor
   is faulty too or the model is off.
4. Decision: rotor k is declared faulty when ê_k < `threshold` (a thrust fraction), continuously for
   `persistence` s with the same k, after `start` s (not on the ground: floor contact stops the body whatever
   the rotors do). The decision is latched (a detector that has fired stays fired); ê keeps being estimated.

Plain arithmetic only (no numpy on the flight path).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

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
    """The thrust-and-tilt-moment residual detector above. `update` once per control step; `values` for the log."""

    names = NAMES
    thrust_weight = 0.1  # lam: W = diag(lam, 1, 1) on (r_T, r_Mx / l, r_My / l); chosen against the noise (docs)

    def __init__(self, vehicle: VehicleParams, mc, dt: float, *, motor_tau: float = 0.0, filter_tau: float = 0.01,
                 threshold: float = 0.5, persistence: float = 0.005, start: float = 5.0, rotor_inertia: float = 0.0,
                 rotational_drag: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 spin: tuple[int, ...] = (1, -1, 1, -1)) -> None:
        self.m, self.g = vehicle.mass, vehicle.gravity
        self.jx, self.jy, self.jz = vehicle.inertia
        # M_c's first three rows (T, M_x, M_y per unit omega^2 of each rotor): the yaw row is not used
        self.mc3 = tuple(tuple(float(v) for v in row) for row in list(mc)[:3])
        ell = vehicle.arm_length  # m: the moments are compared as M / l (a force), like the thrust
        lam = self.thrust_weight  # the thrust row's weight against the moment rows' (docs/active_ftc.md)
        # per rotor i the column b_i = (T_i, M_x,i / l, M_y,i / l), and the single-fault weighted least-squares
        # fit of the scaled residual r = (r_T, r_Mx / l, r_My / l) with weights W = diag(lam, 1, 1):
        # delta_i = b_i' W r / b_i' W b_i = w_i . (r_T, r_Mx, r_My), in omega^2, w_i = (lam T_i, M_x,i / l^2,
        # M_y,i / l^2) / b_i' W b_i; the best fit, min |r - delta_i b_i|_W, is the largest delta_i |b_i|_W
        cols = [(self.mc3[0][i], self.mc3[1][i] / ell, self.mc3[2][i] / ell) for i in range(4)]
        nn = [lam * bt * bt + bx * bx + by * by for bt, bx, by in cols]
        self.w = tuple((lam * bt / n, bx / (ell * n), by / (ell * n)) for (bt, bx, by), n in zip(cols, nn))
        self.norm = tuple(math.sqrt(n) for n in nn)
        # cross[k][j] = b_j' W b_k / b_j' W b_j: the part of rotor j's fit that rotor k's deficit explains
        self.cross = tuple(tuple((lam * cols[k][0] * cols[j][0] + cols[k][1] * cols[j][1] + cols[k][2] * cols[j][2])
                                 / nn[j] for j in range(4)) for k in range(4))
        # the "+" layout: columns c_t (1, 0, -1), (1, 1, 0), (1, 0, 1), (1, -1, 0) in (T, M_x / l, M_y / l) with
        # L = l c_t: delta_i = P -+ X, Y with P = lam r_T / (c_t (1 + lam)), X = r_Mx / (L (1 + lam)),
        # Y = r_My / (L (1 + lam)); all norms equal; of the isolated rotor's delta, an adjacent rotor's fit holds
        # lam / (1 + lam), the opposite one's (lam - 1) / (lam + 1) (see update)
        (t0, t1, t2, t3), (x0, x1, x2, x3), (y0, y1, y2, y3) = self.mc3
        big = x1
        pattern = (t0 == t1 == t2 == t3 and x0 == 0.0 and x2 == 0.0 and x3 == -x1 and y1 == 0.0 and y3 == 0.0
                   and y0 == -y2 and y2 == big and big > 0.0)
        self.plus = (t0, big, lam / (t0 * (1.0 + lam)), 1.0 / (big * (1.0 + lam)), lam / (1.0 + lam),
                     (lam - 1.0) / (lam + 1.0)) if pattern else None
        self.dt = dt
        self.a_f = 1.0 - math.exp(-dt / filter_tau)  # low-pass gain per control step (exact for a held input)
        self.a_m = 1.0 - math.exp(-dt / motor_tau) if motor_tau > 0.0 else 1.0  # the nominal motor lag
        self.threshold, self.persistence, self.start = threshold, persistence, start
        self.u_hover = vehicle.hover_omega ** 2
        self.filter_tau, self.motor_tau = filter_tau, motor_tau
        # the vehicle's spinning-flight terms as configured (rotor_effects.py), in the moment model
        self.i_r, self.drag, self.sigma = rotor_inertia, tuple(rotational_drag), tuple(-float(v) for v in spin)
        self.has_drag = self.drag[0] != 0.0 or self.drag[1] != 0.0  # the yaw drag is in the yaw row only: not used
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
        # low-pass (for the rotors' momentum), the commanded speeds through the nominal motor lag (rad/s)
        self.state = [0.0] * 18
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
        v0x, v0y, v0z, w0x, w0y, w0z, f0, f1, f2, f3, h0, h1, h2, h3, m0, m1, m2, m3 = st
        a, am, lag, g, mass, jx, jy, jz, i_r, s0, s1, s2, s3, has_drag = self.k
        if lag:  # the speed each rotor had over the last step (motor.MotorLag: applied, then lag)
            n0, n1, n2, n3 = m0 + am * (c0 - m0), m1 + am * (c1 - m1), m2 + am * (c2 - m2), m3 + am * (c3 - m3)
        else:  # the ideal rotor: the command itself
            m0, m1, m2, m3 = n0, n1, n2, n3 = c0, c1, c2, c3
        if not self.primed:  # the filters start at the first measurement: no derivative kick
            self.primed = True
            st[:] = (vx, vy, vz, p, q, r, m0 * m0, m1 * m1, m2 * m2, m3 * m3, m0, m1, m2, m3, n0, n1, n2, n3)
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
        if i_r:  # the rotors' momentum h = I_r Σ σ_i ω_i e_z: + Ω × h (filtered like the rest; ḣ is about z only)
            h0 += a * (m0 - h0)
            h1 += a * (m1 - h1)
            h2 += a * (m2 - h2)
            h3 += a * (m3 - h3)
            h = i_r * (s0 * h0 + s1 * h1 + s2 * h2 + s3 * h3)
            mx += qf * h
            my -= pf * h
        if has_drag:
            kp_, kq_, _ = self.drag
            mx += kp_ * pf
            my += kq_ * qf
        st[:] = (v1x, v1y, v1z, pf, qf, rf, f0, f1, f2, f3, h0, h1, h2, h3, n0, n1, n2, n3)
        # the single-fault fits delta_i (omega^2 each rotor did not deliver) of the residual in T, M_x, M_y
        if self.plus:  # the "+" layout (see __init__): three products, four sums
            ct, cl, kt, km, ca, co = self.plus
            pp = kt * (ct * (f0 + f1 + f2 + f3) - thrust)
            xx = km * (cl * (f1 - f3) - mx)
            yy = km * (cl * (f2 - f0) - my)
            d0, d1, d2, d3 = pp - yy, pp + xx, pp + yy, pp - xx
            # the best fit: the largest delta (equal norms); the others keep their fit of what it leaves unexplained
            k, dk = 0, d0
            if d1 > dk:
                k, dk = 1, d1
            if d2 > dk:
                k, dk = 2, d2
            if d3 > dk:
                k, dk = 3, d3
            adj, opp = ca * dk, co * dk
            if k == 0:
                d1 -= adj
                d2 -= opp
                d3 -= adj
            elif k == 1:
                d0 -= adj
                d2 -= adj
                d3 -= opp
            elif k == 2:
                d0 -= opp
                d1 -= adj
                d3 -= adj
            else:
                d0 -= adj
                d1 -= opp
                d2 -= adj
        else:  # any layout: the fits from the weights w_i, the best by delta_i |b_i|, the rest by cross
            (t0, t1, t2, t3), (x0, x1, x2, x3), (y0, y1, y2, y3) = self.mc3
            rt = t0 * f0 + t1 * f1 + t2 * f2 + t3 * f3 - thrust
            rx = x0 * f0 + x1 * f1 + x2 * f2 + x3 * f3 - mx
            ry = y0 * f0 + y1 * f1 + y2 * f2 + y3 * f3 - my
            d = [wt * rt + wx * rx + wy * ry for wt, wx, wy in self.w]
            k = max(range(4), key=lambda i: d[i] * self.norm[i])
            dk, row = d[k], self.cross[k]
            d = [d[j] if j == k else d[j] - dk * row[j] for j in range(4)]
            d0, d1, d2, d3 = d
        # effectiveness: the missing omega^2 relative to the command, or to hover for a rotor commanded below hover
        # (a rotor commanded near 0 tells nothing, and the nominal model's errors must not be divided by it)
        uh = self.u_hover
        e0 = 1.0 - d0 / (f0 if f0 > uh else uh)
        e1 = 1.0 - d1 / (f1 if f1 > uh else uh)
        e2 = 1.0 - d2 / (f2 if f2 > uh else uh)
        e3 = 1.0 - d3 / (f3 if f3 > uh else uh)
        if not self.detected and t > self.start:
            el = (e0, e1, e2, e3)[k]
            if el < self.threshold:
                if self.candidate != k:
                    self.candidate, self.below_since = k, t
                elif t - self.below_since >= self.persistence:
                    self.detected, self.rotor, self.t_detect = True, k, t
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
