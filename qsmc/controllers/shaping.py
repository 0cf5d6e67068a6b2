"""Position-loop output -> thrust and smooth attitude references, shared by every controller.

Every controller in qsmc has the cascade of [Z25] Fig. 2: its position loop produces a desired
acceleration (a_x, a_y, a_z) and this module turns it into the thrust and the attitude references
the attitude loop tracks, so the controllers differ only in their control laws:

  T      = m sqrt(a_x² + a_y² + (a_z + g)²)                        (eq. 39)
  θ_ref  = atan((cos ψ a_x + sin ψ a_y) / (a_z + g))
  φ_ref  = atan(cos θ_ref (sin ψ a_x − cos ψ a_y) / (a_z + g))     (roll sign corrected for z-up ZYX)

with a_z + g kept >= ``min_lift`` and the horizontal command scaled to a tilt of at most
``max_tilt`` (either limit is reported, for the position loop's anti-windup). The references pass
through the critically damped `CommandFilter`, whose states are the smooth reference and its exact
first and second derivatives. See docs/controllers.md, "Thrust and attitude references".
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Mapping

from .command_filter import CommandFilter, wrap_near
from .registry import Gain, block

if TYPE_CHECKING:
    from ..config import ShapingConfig

# Shared by every controller (the `shaping:` block of each); qsmc's choices, docs/controllers.md.
SHAPING = block(
    max_tilt=Gain(0.6, "rad", "limit on the thrust-vector tilt", gt=0.0, lt=1.5),
    min_lift=Gain(1.0, "m/s^2", "lower bound on a_z + g", gt=0.0),
    omega_n=Gain(25.0, "rad/s", "command filter natural frequency", gt=0.0, search=(5.0, 80.0), log=True),
    zeta=Gain(1.0, "", "command filter damping ratio", gt=0.0),
)


class AttitudeReference:
    """Eq. 39 with limits, and the command filters of roll, pitch and yaw."""

    __slots__ = ("m", "g", "tan_tilt", "min_lift", "f_roll", "f_pitch", "f_yaw")

    def __init__(self, mass: float, gravity: float, shaping: ShapingConfig | Mapping[str, float],
                 yaw0: float = 0.0) -> None:
        """`shaping`: a controller's `shaping` section (`ShapingConfig`), or a mapping of some of its keys
        (the others take SHAPING's defaults)."""
        unknown = set(shaping) - set(SHAPING)
        if unknown:
            raise TypeError(f"unknown shaping keys: {', '.join(sorted(unknown))}")
        sh = {k: shaping.get(k, g.default) for k, g in SHAPING.items()}
        self.m, self.g = mass, gravity
        self.tan_tilt = math.tan(sh["max_tilt"])
        self.min_lift = sh["min_lift"]
        wn, zeta = sh["omega_n"], sh["zeta"]
        self.f_roll = CommandFilter(wn, zeta)
        self.f_pitch = CommandFilter(wn, zeta)
        self.f_yaw = CommandFilter(wn, zeta, yaw0)

    def step(self, a_x: float, a_y: float, a_z: float, yaw_ref: float, dt: float) -> tuple:
        """(thrust, limited, φ_c, φ̇_c, φ̈_c, θ_c, θ̇_c, θ̈_c, ψ_c, ψ̇_c, ψ̈_c) for this control step."""
        lift = a_z + self.g
        limited = False
        if lift < self.min_lift:
            lift, limited = self.min_lift, True
        h = math.sqrt(a_x * a_x + a_y * a_y)  # not math.hypot: CPython's own algorithm, which C cannot mirror
        h_max = lift * self.tan_tilt
        if h > h_max:
            a_x, a_y, limited = a_x * h_max / h, a_y * h_max / h, True

        fy = self.f_yaw
        psi_ref = wrap_near(yaw_ref, fy.x)
        cp, sp = math.cos(psi_ref), math.sin(psi_ref)
        theta_ref = math.atan((cp * a_x + sp * a_y) / lift)
        phi_ref = math.atan(math.cos(theta_ref) * (sp * a_x - cp * a_y) / lift)
        thrust = self.m * math.sqrt(a_x * a_x + a_y * a_y + lift * lift)

        phc, dphc, ddphc = self.f_roll.step(phi_ref, dt)
        thc, dthc, ddthc = self.f_pitch.step(theta_ref, dt)
        psc, dpsc, ddpsc = fy.step(psi_ref, dt)
        return thrust, limited, phc, dphc, ddphc, thc, dthc, ddthc, psc, dpsc, ddpsc


def gyro_ratios(inertia: tuple[float, float, float]) -> tuple[float, float, float]:
    """(J_yy − J_zz)/J_xx, (J_zz − J_xx)/J_yy, (J_xx − J_yy)/J_zz: the Euler-equation coupling of eq. 2."""
    jx, jy, jz = inertia
    return (jy - jz) / jx, (jz - jx) / jy, (jx - jy) / jz
