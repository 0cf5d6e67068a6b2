"""The controller interface the simulator drives, and the math shared by the laws.

A controller maps (time, measured state, reference) to a body wrench command
``(cmd_thrust N, cmd_mx, cmd_my, cmd_mz N m)``; the simulator allocates it to rotors (eq. 56).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from ..laws.common import sat, sig  # noqa: F401  (controllers.sat / .sig, as before)

# Measured state: (x, y, z, vx, vy, vz, roll, pitch, yaw, p, q, r), world z-up, ZYX Euler, body rates.
Meas = tuple[float, float, float, float, float, float, float, float, float, float, float, float]
Wrench = tuple[float, float, float, float]


@runtime_checkable
class Controller(Protocol):
    """What `sim.simulate` needs from a controller. Gains are fixed at construction."""

    name: str
    telemetry_names: tuple[str, ...]
    telemetry: list[float]  # values for telemetry_names after the last update
    euler_ref: tuple[float, float, float]  # attitude reference used by the last update, rad

    def update(self, t: float, meas: Meas, ref: tuple[float, ...], dt: float) -> Wrench:
        """Return (cmd_thrust, cmd_mx, cmd_my, cmd_mz) for this control step of length dt."""

    def applied(self, wrench: Wrench, saturated: bool) -> None:
        """The wrench the allocator could realise from the last command (for anti-windup)."""
