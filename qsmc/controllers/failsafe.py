"""Fault-tolerant control after the complete loss of one rotor: relaxed hover, and the active controller that
switches to it when the detector fires (docs/active_ftc.md).

`RelaxedHover` (registered as ``relaxed_hover``) flies Mueller & D'Andrea's relaxed hover (ICRA 2014, IJRR 2016):
yaw is given up, the body spins about a body-fixed primary axis n̄ and the three remaining rotors hold the
thrust along it, the two beside the lost rotor equal, the opposite one ρ times theirs (`relaxed_hover.solve` gives
n̄, ω̄ and the rotor speeds). Its attitude loop is Sun et al. 2021's reduced-attitude output, here with
model-based dynamic inversion (NDI) instead of their incremental (INDI) form:

    outer loop   a_des = a_ref − k_p e − k_d ė − k_i ∫e           (world; e the position error)
                 n_des = (a_des + g e_z) / |a_des + g e_z|          (tilt limited), f_Σ = m |a_des + g e_z| / h_3
    output       h = Rᵀ n_des (n_des in body axes),   y = (h_1 − n̄_1, h_2 − n̄_2),   ḣ = −Ω × h
                 ÿ_1 = ṙ h_2 + r ḣ_2 − q ḣ_3 − h_3 q̇,   ÿ_2 = p ḣ_3 − ṙ h_1 − r ḣ_1 + h_3 ṗ   (ṙ taken 0)
    inversion    ν = −k_att y − d_att ẏ;   solve ÿ = ν for (ṗ, q̇);
                 (τ_x, τ_y) = J (ṗ, q̇) + [Ω × (J Ω + h_r) + K_d Ω]_xy   (the controller's model of I_r and K_d)
    allocation   [f_Σ, τ_x, τ_y] = rows T, M_x, M_y of M_c on the three remaining rotors, solved exactly;
                 the yaw moment is whatever results (given up).
    recovery     (the transient after the switch) when that moment has τ_m = τ·m̂ > 0 about the lost rotor's axis m̂,
                 which the three rotors cannot give (only the opposite rotor acts there, with τ_m ≤ 0): no moment
                 about m̂, and the rate ω_k* = −J_x ω̇_m* / c about k̂ = e_z × m̂ instead (|ω_k*| ≤ gyro), tracked
                 with gain gyro_k; the coupling J_x ω̇_m = τ_m − c ω_k, c = (J_z − J_x) r + h_r, brakes ω_m.
                 Derived in docs/active_ftc.md ("Recovery of the transient"); not in the papers.

It commands rotor speeds (`OUTPUT = "rotor_speeds"`; the lost rotor 0). `ActiveFTC` (``ftc``) flies a nominal
controller (the proposed one) until the scenario's detector declares a rotor faulty, then `RelaxedHover` for that
rotor, holding the position it had at the decision.
"""

from __future__ import annotations

import collections
import math

from ..relaxed_hover import Equilibrium, solve
from ..vehicle import VehicleParams
from .base import ControlInputs, Meas
from .registry import Entry, Gain, block, get, register

ROTORS_PLUS = ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))  # plant.ROTOR_DIRS of the "+" layout
SPIN = (1, -1, 1, -1)  # plant.ROTOR_SPIN (imported by value: the controllers do not import the plant)

GAINS = {
    "failsafe_position": block(
        kp=Gain(2.0, "1/s^2", "position stiffness", ge=0.0, search=(0.2, 10.0), log=True),
        kd=Gain(2.0, "1/s", "position damping", ge=0.0, search=(0.2, 10.0), log=True),
        ki=Gain(0.3, "1/s^3", "position integral (the plant's unknown mass)", ge=0.0),
        max_tilt=Gain(0.35, "rad", "tilt limit of the commanded thrust direction", gt=0.0, lt=1.2),
        hold=Gain(1.0, "", "1: hold the position at the switch; 0: follow the trajectory", ge=0.0, le=1.0,
                  integer=True),

    ),
    "failsafe_attitude": block(
        kp=Gain(150.0, "1/s^2", "reduced-attitude stiffness", ge=0.0, search=(10.0, 1000.0), log=True),
        kd=Gain(20.0, "1/s", "reduced-attitude damping", ge=0.0, search=(2.0, 60.0), log=True),
        gyro=Gain(5.0, "rad/s", "recovery: the largest rate about the free axis used to brake the blocked one "
                  "through the gyroscopic coupling (0: off)", ge=0.0),
        gyro_k=Gain(40.0, "1/s", "recovery: rate-loop gain of that free-axis rate", ge=0.0),
    ),
    "failsafe_model": block(
        rho=Gain(0.5, "", "thrust of the rotor opposite the lost one / its neighbours' (M&D's design ratio)",
                 gt=0.0, lt=1.0),
        rotor_inertia=Gain(3.0e-6, "kg m^2", "the controller's model of I_r (vehicle.rotor_inertia)", ge=0.0),
        yaw_drag=Gain(1.2e-3, "N m s/rad", "the controller's model of k_r (vehicle.rotational_drag[2])", gt=0.0),
        tilt_drag=Gain(0.0, "N m s/rad", "the controller's model of k_p = k_q", ge=0.0),
        lost_rotor=Gain(0.0, "", "1-4: the rotor known lost; 0: the one the detector names", ge=0.0, le=4.0,
                        integer=True),
    ),
}


class RelaxedHover:
    """Relaxed hover on three rotors (module docstring). Gains: `GAINS` (units there)."""

    name = "relaxed_hover"
    OUTPUT = "rotor_speeds"
    INPUTS = ("attitude", "fault")
    telemetry_names = ("rh_active", "rh_lost", "rh_spin", "rh_tilt", "rh_y1", "rh_y2")

    def __init__(self, vehicle: VehicleParams, position: dict, attitude: dict, model: dict, yaw0: float = 0.0) -> None:
        if vehicle.layout != "+":
            raise ValueError("relaxed_hover is derived for the '+' layout (vehicle.layout: '+')")
        self.v = vehicle
        self.m, self.g = vehicle.mass, vehicle.gravity
        self.jx, self.jy, self.jz = vehicle.inertia
        self.d, self.c_t = vehicle.arm_length, vehicle.c_t
        self.w_max = vehicle.omega_max
        self.pos, self.att, self.model = dict(position), dict(attitude), dict(model)
        self.rotors = tuple((cx * self.d, cy * self.d, 0.0) for cx, cy in ROTORS_PLUS)
        self.lost = int(self.model["lost_rotor"]) - 1 if self.model["lost_rotor"] else None
        self._blocked = self._blocked_axis(self.lost) if self.lost is not None else None
        self._eq: dict[int, Equilibrium] = {}
        self.hold_point = None  # world position held (gains hold = 1), set at the first step in charge
        self.integral = [0.0, 0.0, 0.0]
        self.window = None  # the spin-period moving average of position and velocity
        self.telemetry = [0.0] * len(self.telemetry_names)
        self.euler_ref = (0.0, 0.0, yaw0)
        self.omega = [0.0] * 4

    def equilibrium(self, lost: int) -> Equilibrium:
        """The relaxed hover this controller aims at with `lost` (0-based) gone, from its model of the vehicle."""
        if lost not in self._eq:
            v = self.v
            self._eq[lost] = solve(lost, self.model["rho"], mass=v.mass, gravity=v.gravity, inertia=v.inertia,
                                   rotors=self.rotors, spin_dirs=SPIN, c_t=v.c_t, c_m=v.c_m,
                                   rotor_inertia=self.model["rotor_inertia"],
                                   rotational_drag=(self.model["tilt_drag"], self.model["tilt_drag"],
                                                    self.model["yaw_drag"]))
        return self._eq[lost]

    def _blocked_axis(self, lost: int) -> tuple[float, float]:
        """m̂ (body x, y): the axis of the lost rotor's moment r × f e_z; on it the other three give only ≤ 0."""
        lx, ly, _ = self.rotors[lost]
        nrm = math.hypot(lx, ly)
        return (ly / nrm, -lx / nrm)

    def engage(self, lost: int, hold_point: tuple[float, float, float] | None) -> None:
        """Take over for rotor `lost` (0-based); hold `hold_point` (world, m) if the gains say hold."""
        self.lost = lost
        self._blocked = self._blocked_axis(lost)
        self.hold_point = hold_point
        self.integral = [0.0, 0.0, 0.0]
        self.window = None
        self.equilibrium(lost)

    def update(self, t: float, meas: Meas, ref: tuple[float, ...], dt: float, inputs: ControlInputs):
        x, y, z, vx, vy, vz, roll, pitch, yaw, p, q, r = meas
        self.euler_ref = (roll, pitch, yaw)  # no attitude reference: yaw is given up
        if self.lost is None:  # not told which rotor: the detector's, once it has decided
            f = inputs.fault
            if f is None or not f.detected:
                self.telemetry[:] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
                w = math.sqrt(self.m * self.g / (4.0 * self.c_t))  # hover on four until told
                return (w, w, w, w)
            self.engage(f.rotor, (x, y, z) if self.pos["hold"] else None)
        lost = self.lost
        eq = self.equilibrium(lost)
        if self.hold_point is None and self.pos["hold"]:
            self.hold_point = (x, y, z)
        # outer loop: the commanded thrust direction n_des (world) and its size
        if self.pos["hold"]:
            rx, ry, rz = self.hold_point
            rvx = rvy = rvz = rax = ray = raz = 0.0
        else:
            rx, ry, rz, rvx, rvy, rvz, rax, ray, raz = ref[:9]
        kp, kd, ki = self.pos["kp"], self.pos["kd"], self.pos["ki"]
        # the position and velocity fed back are averaged over one spin period at the equilibrium spin: in relaxed
        # hover the centre of mass circles at the spin rate (the tilted thrust turns with the body), which a position
        # loop would turn into a constant body-axis bias of the axis; a moving average has its zero exactly there
        buf = self.window
        if buf is None:
            n = max(1, round(2.0 * math.pi / abs(eq.spin) / dt))
            buf = self.window = [collections.deque([(x, y, z, vx, vy, vz)] * n), [x * n, y * n, z * n, vx * n,
                                                                                    vy * n, vz * n], n]
        ring, sums, n = buf
        old = ring.popleft()
        new = (x, y, z, vx, vy, vz)
        ring.append(new)
        for i in range(6):
            sums[i] += new[i] - old[i]
        x, y, z, vx, vy, vz = (v / n for v in sums)
        ex, ey, ez = x - rx, y - ry, z - rz
        it = self.integral
        it[0] += ex * dt
        it[1] += ey * dt
        it[2] += ez * dt
        ax = rax - kp * ex - kd * (vx - rvx) - ki * it[0]
        ay = ray - kp * ey - kd * (vy - rvy) - ki * it[1]
        az = raz - kp * ez - kd * (vz - rvz) - ki * it[2] + self.g
        az = max(az, 0.3 * self.g)
        lim = math.tan(self.pos["max_tilt"])
        horiz = math.sqrt(ax * ax + ay * ay)
        if horiz > lim * az:
            ax, ay = ax * lim * az / horiz, ay * lim * az / horiz
        size = math.sqrt(ax * ax + ay * ay + az * az)
        nw = (ax / size, ay / size, az / size)
        # reduced attitude: n_des in body axes against the primary axis
        R = inputs.rotation
        h1 = R[0] * nw[0] + R[3] * nw[1] + R[6] * nw[2]
        h2 = R[1] * nw[0] + R[4] * nw[1] + R[7] * nw[2]
        h3 = R[2] * nw[0] + R[5] * nw[1] + R[8] * nw[2]
        h3c = max(h3, 0.3)
        # the target axis follows the spin up: upright at rest (where only the rotors beside the lost one can
        # hold the attitude), the primary axis at the equilibrium spin (where the gyroscopic moment holds the tilt)
        spin = p * eq.axis[0] + q * eq.axis[1] + r * eq.axis[2]
        lam = spin / eq.spin
        lam = 0.0 if lam < 0.0 else 1.0 if lam > 1.0 else lam
        t1, t2, t3 = lam * eq.axis[0], lam * eq.axis[1], 1.0 + lam * (eq.axis[2] - 1.0)
        tn = math.sqrt(t1 * t1 + t2 * t2 + t3 * t3)
        n1, n2 = t1 / tn, t2 / tn
        hd1, hd2, hd3 = r * h2 - q * h3, p * h3 - r * h1, q * h1 - p * h2  # ḣ = −Ω × h
        y1, y2 = h1 - n1, h2 - n2
        k, c = self.att["kp"], self.att["kd"]
        nu1, nu2 = -k * y1 - c * hd1, -k * y2 - c * hd2
        qd = (r * hd2 - q * hd3 - nu1) / h3c
        pd = (nu2 - p * hd3 + r * hd1) / h3c
        # moments: J ω̇ + Ω × (J Ω + h_r) + K_d Ω (the controller's model of the spinning-flight terms)
        w = self.omega
        i_r = self.model["rotor_inertia"]
        hr = i_r * (-SPIN[0] * w[0] - SPIN[1] * w[1] - SPIN[2] * w[2] - SPIN[3] * w[3])
        jx, jy, jz = self.jx, self.jy, self.jz
        kt = self.model["tilt_drag"]
        tx = jx * pd + q * (jz * r + hr) - r * jy * q + kt * p
        ty = jy * qd + r * jx * p - p * (jz * r + hr) + kt * q
        gmax = self.att["gyro"]
        if gmax > 0.0:  # the recovery (docs/active_ftc.md, "Recovery of the transient"; J_xx = J_yy taken)
            mx_, my_ = self._blocked
            if tx * mx_ + ty * my_ > 0.0:  # about m̂ the others give only ≤ 0: ask the gyroscopic coupling instead
                cg = (jz - jx) * r + hr  # jx ω̇_m = τ_m − c ω_k,  ω_k = k̂·Ω,  k̂ = e_z × m̂ = (−m_y, m_x)
                if abs(cg) > 1e-4:
                    wk_des = -jx * (pd * mx_ + qd * my_) / cg  # the rate about k̂ whose coupling gives ω̇_m asked
                    wk_des = gmax if wk_des > gmax else -gmax if wk_des < -gmax else wk_des
                    wk_d = -pd * my_ + qd * mx_ + self.att["gyro_k"] * (wk_des - (-my_ * p + mx_ * q))
                    pd, qd = -my_ * wk_d, mx_ * wk_d
                    tx = jx * pd + q * (jz * r + hr) - r * jy * q + kt * p
                    ty = jy * qd + r * jx * p - p * (jz * r + hr) + kt * q
                tk = -my_ * tx + mx_ * ty  # τ_m = 0 (the opposite rotor off): the coupling acts about m̂
                tx, ty = -my_ * tk, mx_ * tk
        thrust = self.m * size / h3c
        # allocation on the three remaining rotors: rows T, Mx, My of M_c ('+' layout)
        cols = [i for i in range(4) if i != lost]
        a = [[self.c_t] * 3, [self.c_t * self.rotors[i][1] for i in cols], [-self.c_t * self.rotors[i][0] for i in cols]]
        u = _solve3(a, [thrust, tx, ty])
        hi = self.w_max * self.w_max
        omega = [0.0] * 4
        for j, i in enumerate(cols):
            v = u[j]
            omega[i] = math.sqrt(0.0 if v < 0.0 else hi if v > hi else v)
        self.omega = omega
        tilt = math.acos(max(-1.0, min(1.0, R[8])))
        self.telemetry[:] = (1.0, float(lost + 1), spin, tilt, y1, y2)
        return tuple(omega)

    def applied(self, wrench, saturated: bool) -> None:
        """The allocation is exact or clipped per rotor; the position integral is not held back."""


class ActiveFTC:
    """A nominal controller until the detector fires, then `RelaxedHover` for the rotor it names."""

    OUTPUT = "rotor_speeds"
    INPUTS = ("attitude", "fault")

    def __init__(self, nominal, failsafe: RelaxedHover, name: str = "ftc") -> None:
        self.name = name
        self.nominal, self.failsafe = nominal, failsafe
        self.telemetry_names = ("ftc_mode",) + tuple(failsafe.telemetry_names)
        self.telemetry = [0.0] * len(self.telemetry_names)
        self.euler_ref = nominal.euler_ref
        self.alloc = None
        self.switched_at: float | None = None

    def make_allocator(self, default):
        """The nominal controller's wrench goes through the vehicle's own allocator, kept here."""
        self.alloc = default
        return default

    def update(self, t: float, meas: Meas, ref: tuple[float, ...], dt: float, inputs: ControlInputs):
        f = inputs.fault
        if self.switched_at is None and f is not None and f.detected:
            self.switched_at = t
            self.failsafe.engage(f.rotor, tuple(meas[0:3]) if self.failsafe.pos["hold"] else None)
        if self.switched_at is None:
            wrench = self.nominal.update(t, meas, ref, dt)
            u, sat = self.alloc.allocate(*wrench)
            self.nominal.applied(self.alloc.wrench(u), sat)
            self.euler_ref = self.nominal.euler_ref
            self.telemetry[0] = 0.0
            return tuple(math.sqrt(v) for v in u)
        out = self.failsafe.update(t, meas, ref, dt, inputs)
        self.euler_ref = self.failsafe.euler_ref
        self.telemetry[0] = 1.0
        self.telemetry[1:] = self.failsafe.telemetry
        return out

    def applied(self, wrench, saturated: bool) -> None:
        """The nominal controller was told by `update` (its own allocation); the failsafe needs nothing."""


def _solve3(a, b):
    def det(m):
        return (m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
                + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]))
    dd = det(a)
    out = []
    for j in range(3):
        m = [row[:] for row in a]
        for i in range(3):
            m[i][j] = b[i]
        out.append(det(m) / dd)
    return out


def _relaxed(v, g, yaw0=0.0):
    return RelaxedHover(v, g["failsafe_position"], g["failsafe_attitude"], g["failsafe_model"], yaw0)


RELAXED = register(Entry(
    name="relaxed_hover", title="relaxed hover on three rotors (Mueller & D'Andrea 2014/2016; NDI)",
    factory=_relaxed, gains=GAINS, flags=frozenset({"failsafe"}),
    doc="flies relaxed hover from the start, for a rotor known lost (failsafe_model.lost_rotor) or the detector's",
))


def active_entry(nominal: str = "proposed", name: str | None = None) -> Entry:
    """An `Entry` for the active FTC controller that flies the registered controller `nominal` until the detector
    fires (`register(active_entry("tsmc"))` makes ``ftc_tsmc``)."""
    base = get(nominal)

    def factory(v, g, yaw0=0.0):
        return ActiveFTC(base.factory(v, {k: g[k] for k in base.gains}, yaw0), _relaxed(v, g, yaw0),
                         name or f"ftc_{nominal}")

    return Entry(name=name or f"ftc_{nominal}", title=f"active FTC: {nominal} until the detector fires, then relaxed "
                 "hover", factory=factory, gains={**base.gains, **GAINS}, flags=frozenset({"active"}),
                 integral_surface=base.integral_surface,
                 doc=f"{nominal} with the detector (detector:) switching to relaxed hover on a rotor loss")


FTC = register(active_entry("proposed", "ftc"))
