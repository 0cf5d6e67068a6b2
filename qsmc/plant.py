"""The MuJoCo plant: MJCF loading, scenario overrides through `mujoco.MjSpec`, and the allocation M_c.

Paper: Zhang et al., Drones 2025, 9, 82 ([Z25]); M_c is eqs. 56-57, derived here from the compiled
model (site positions and actuator gears) so the allocation and the physics cannot disagree in sign.
"""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np

from . import resources
from .airframes import LAYOUTS
from .vehicle import VehicleParams

MODELS = resources.MODELS  # models/ of a checkout, or its copy in an installed wheel
SCENE_XML = MODELS / "scene.xml"  # the floor and light; includes the vehicle, quadrotor.xml
MODEL_XML = SCENE_XML  # what qsmc flies
HOVER_KEY = "hover"

BODY = "quadrotor"
ROTOR_DIRS = LAYOUTS["+"]  # "+" layout (the paper's), unit arm directions; airframes.LAYOUTS has "x" too
ROTOR_SPIN = (1, -1, 1, -1)  # sign of the reaction torque about body z (rotors 1, 3 spin clockwise)
INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}


def build_spec(p: VehicleParams, timestep: float = 0.001, integrator: str = "euler",
               xml_path: Path | str = MODEL_XML) -> mujoco.MjSpec:
    """Load the MJCF and apply `p`, the timestep and the integrator through MjSpec."""
    spec = mujoco.MjSpec.from_file(str(xml_path))
    body = spec.body(BODY)
    body.mass = p.mass
    body.inertia = list(p.inertia)
    d = p.arm_length
    for i, (cx, cy) in enumerate(LAYOUTS[p.layout], start=1):
        spec.site(f"rotor{i}").pos = [cx * d, cy * d, 0.0]
        spec.geom(f"arm{i}").fromto = [0.0, 0.0, 0.0, cx * d, cy * d, 0.0]
        spec.geom(f"prop{i}").pos = [cx * d, cy * d, 0.01]
        act = spec.actuator(f"rotor{i}")
        act.gear = [0.0, 0.0, p.c_t, 0.0, 0.0, ROTOR_SPIN[i - 1] * p.c_m]
        act.ctrlrange = [0.0, p.omega_max**2]
    spec.option.timestep = timestep
    spec.option.integrator = INTEGRATORS[integrator]
    spec.option.gravity = [0.0, 0.0, -p.gravity]
    hover = spec.key(HOVER_KEY)
    if hover is not None:  # the keyframe holds this vehicle's hover, whatever the overrides
        hover.ctrl = [p.mass * p.gravity / (4.0 * p.c_t)] * 4
    return spec


def build_model(p: VehicleParams, timestep: float = 0.001, integrator: str = "euler",
                xml_path: Path | str = MODEL_XML) -> mujoco.MjModel:
    return build_spec(p, timestep, integrator, xml_path).compile()


def allocation_matrix(model: mujoco.MjModel) -> np.ndarray:
    """M_c (eq. 57) from the compiled model: column i is the body wrench [T, Mx, My, Mz] per unit ctrl_i.

    The wrench is taken about the body's centre of mass in body axes, from each actuator's site
    position and orientation and its gear; this is what MuJoCo applies for a site transmission.
    """
    bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, BODY)
    com = model.body_ipos[bid]
    mc = np.zeros((4, model.nu))
    for a in range(model.nu):
        sid = model.actuator_trnid[a, 0]
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, model.site_quat[sid])
        gear = model.actuator_gear[a].tolist()
        force = _rotate(rot.tolist(), gear[:3])
        r = (model.site_pos[sid] - com).tolist()
        torque = [t + c for t, c in zip(_rotate(rot.tolist(), gear[3:]), _cross(r, force))]
        mc[:, a] = (force[2], torque[0], torque[1], torque[2])
    return mc


def _rotate(rot: list[float], v: list[float]) -> list[float]:
    """R v for R row-major (9 floats), in scalar floats: no BLAS (whose sums depend on the machine's kernel)."""
    return [rot[3 * i] * v[0] + rot[3 * i + 1] * v[1] + rot[3 * i + 2] * v[2] for i in range(3)]


def _cross(a: list[float], b: list[float]) -> list[float]:
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def inverse(m: list[list[float]]) -> list[list[float]]:
    """The inverse of a square matrix by Gauss-Jordan elimination with partial pivoting, in scalar floats in a fixed
    order: the same bits on every machine (numpy.linalg.inv goes through LAPACK, whose last bits depend on the BLAS
    kernel the CPU selects). Raises ValueError for a singular matrix."""
    n = len(m)
    a = [[float(v) for v in row] + [1.0 if i == j else 0.0 for j in range(n)] for i, row in enumerate(m)]
    for c in range(n):
        p = max(range(c, n), key=lambda r: abs(a[r][c]))
        if a[p][c] == 0.0:
            raise ValueError("the allocation matrix is singular")
        a[c], a[p] = a[p], a[c]
        piv = a[c][c]
        a[c] = [v / piv for v in a[c]]
        for r in range(n):
            if r != c and a[r][c] != 0.0:
                f = a[r][c]
                a[r] = [v - f * w for v, w in zip(a[r], a[c])]
    return [row[n:] for row in a]


def rotor_positions(model: mujoco.MjModel) -> np.ndarray:
    """(nu, 3) rotor site positions in the body frame, m."""
    return np.array([model.site_pos[model.actuator_trnid[a, 0]] for a in range(model.nu)])


class Allocator:
    """Maps a wrench command [T, Mx, My, Mz] to rotor ω² in [0, ω_max²] (eq. 56) with priorities.

    Priority under saturation: thrust first (clipped to [0, 4 C_T ω_max²]), then roll/pitch moments
    (scaled down together, keeping their direction, only if they do not fit around the thrust), and
    yaw is given up first (scaled down to what still fits). Non-finite commands give all rotors 0.
    """

    __slots__ = ("mc", "minv", "hi", "t_max")

    def __init__(self, mc: np.ndarray, omega_max: float) -> None:
        inv = inverse(np.asarray(mc).tolist())
        self.mc = tuple(tuple(float(v) for v in row) for row in mc)
        self.minv = tuple(tuple(float(v) for v in row) for row in inv)
        self.hi = omega_max**2
        self.t_max = float(sum(mc[0])) * self.hi

    @staticmethod
    def _fit(base: list[float], dirn: list[float], hi: float) -> float:
        """Largest a in [0, 1] with 0 <= base + a*dirn <= hi."""
        a = 1.0
        for b, v in zip(base, dirn):
            if v > 1e-12:
                c = (hi - b) / v
            elif v < -1e-12:
                c = -b / v
            else:
                continue
            if c < a:
                a = c
        return a if a > 0.0 else 0.0

    def allocate(self, thrust: float, mx: float, my: float, mz: float) -> tuple[list[float], bool]:
        """Return (ω² per rotor, saturated)."""
        if not (math.isfinite(thrust) and math.isfinite(mx) and math.isfinite(my) and math.isfinite(mz)):
            return [0.0, 0.0, 0.0, 0.0], True
        hi = self.hi
        sat = False
        if thrust < 0.0:
            thrust, sat = 0.0, True
        elif thrust > self.t_max:
            thrust, sat = self.t_max, True
        m = self.minv
        base = [r[0] * thrust for r in m]
        rp = [r[1] * mx + r[2] * my for r in m]
        a = self._fit(base, rp, hi)
        if a < 1.0:
            sat = True
            base = [b + a * v for b, v in zip(base, rp)]
        else:  # b + 1.0 * v == b + v exactly
            base = [b + v for b, v in zip(base, rp)]
        yaw = [r[3] * mz for r in m]
        a = self._fit(base, yaw, hi)
        if a < 1.0:
            sat = True
            u = [b + a * v for b, v in zip(base, yaw)]
        else:
            u = [b + v for b, v in zip(base, yaw)]
        return [0.0 if x < 0.0 else hi if x > hi else x for x in u], sat

    def wrench(self, u: list[float]) -> tuple[float, float, float, float]:
        """[T, Mx, My, Mz] produced by rotor ω² `u` (M_c @ u)."""
        u0, u1, u2, u3 = u
        (a0, a1, a2, a3), (b0, b1, b2, b3), (c0, c1, c2, c3), (d0, d1, d2, d3) = self.mc
        return (a0 * u0 + a1 * u1 + a2 * u2 + a3 * u3, b0 * u0 + b1 * u1 + b2 * u2 + b3 * u3,
                c0 * u0 + c1 * u1 + c2 * u2 + c3 * u3, d0 * u0 + d1 * u1 + d2 * u2 + d3 * u3)
