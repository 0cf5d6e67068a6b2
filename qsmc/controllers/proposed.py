"""STATSMC-STABATSMC, the controller proposed by [Z25].

Position loop: STATSMC on x and y (eqs. 35-36), TSMC on z (eqs. 20-21), and the thrust and
attitude references of eq. 39 with its roll sign corrected for z-up ZYX angles:
  T = m sqrt(a_x² + a_y² + (a_z + g)²)
  θ_ref = atan((cos ψ a_x + sin ψ a_y) / (a_z + g))
  φ_ref = atan(cos θ_ref (sin ψ a_x - cos ψ a_y) / (a_z + g))
The horizontal command is limited to a tilt of ``max_tilt`` and a_z + g to at least ``min_lift``
(`reference.AttitudeReference`, shared with the baselines).
Attitude loop: STABATSMC (eqs. 41-55) per axis, fed through a command filter.
"""

from __future__ import annotations

from ..model import VehicleParams
from .cascade import Cascade
from .stabatsmc import STABATSMCAxis
from .statsmc import STATSMCAxis
from .tsmc import TSMCAxis


class Proposed(Cascade):
    """STATSMC (x, y) + TSMC (z) position loop and STABATSMC attitude loop."""

    name = "proposed"
    LAWS = (STATSMCAxis, STATSMCAxis, TSMCAxis, STABATSMCAxis, STABATSMCAxis, STABATSMCAxis)  # Cascade.AXES
    TELEMETRY = {"s_x": "px.s", "s_y": "py.s", "s_z": "pz.s", "nu_x": "px.nu", "nu_y": "py.nu",
                 "s_roll": "ax.s", "s_pitch": "ay.s", "s_yaw": "az.s", "nu_roll": "ax.nu", "nu_pitch": "ay.nu",
                 "nu_yaw": "az.nu", "eta_roll": "ax.eta", "eta_pitch": "ay.eta", "eta_yaw": "az.eta"}

    def __init__(self, vehicle: VehicleParams, xy: dict, z: dict, attitude: dict, shaping: dict,
                 yaw0: float = 0.0) -> None:
        super().__init__(vehicle, shaping, yaw0)
        self.px = STATSMCAxis(**xy)
        self.py = STATSMCAxis(**xy)
        self.pz = TSMCAxis(**z)
        att = {k: v for k, v in attitude.items() if k != "c"}  # Table 2's c is unused (docs/controllers.md)
        self.ax = STABATSMCAxis(J=self.jx, **att)
        self.ay = STABATSMCAxis(J=self.jy, **att)
        self.az = STABATSMCAxis(J=self.jz, **att)

    def position(self, ex, dex, ddx, ey, dey, ddy, ez, dez, ddz, dt):  # z is TSMC: no integral to hold
        hold = self.hold_pos
        return (self.px.step(ex, dex, ddx, dt, hold), self.py.step(ey, dey, ddy, dt, hold),
                self.pz.step(ez, dez, ddz))
