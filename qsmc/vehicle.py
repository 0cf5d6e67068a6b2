"""The vehicle's physical parameters: the one place their paper defaults are written.

The scenario schema (`vehicle:` keys), the MJCF overrides in `model` and the controllers all take
their defaults from `VehicleParams`; models/quadrotor.xml carries the same values so that it flies
on its own in MuJoCo's viewer, and tests/test_plant.py checks the two agree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .config import ModelErrorConfig, VehicleConfig


@dataclass(frozen=True)
class VehicleParams:
    """Physical parameters of the quadrotor, in SI units ([Z25] Table 1 unless noted)."""

    mass: float = 0.41  # kg
    inertia: tuple[float, float, float] = (1.45e-3, 1.45e-3, 2.52e-3)  # kg m^2, diagonal
    arm_length: float = 0.145  # m, rotor to centre of mass
    c_t: float = 1.9e-6  # N s^2, thrust = c_t * omega^2
    c_m: float = 1.92e-8  # N m s^2, reaction torque = c_m * omega^2 ([S21]; Table 1 prints 1.5e-3)
    c_f: float = 5.6e-4  # N s/m, translational drag f = -c_f * v (eq. 7)
    omega_max: float = 1200.0  # rad/s ([S21])
    gravity: float = 9.78  # m/s^2
    layout: str = "+"  # rotor layout, a key of airframes.LAYOUTS; M_c follows from the compiled model

    @classmethod
    def from_config(cls, vehicle: VehicleConfig, model_error: ModelErrorConfig | None = None) -> VehicleParams:
        """The nominal vehicle of a scenario's `vehicle` section (what the controller is told); with the
        `model_error` section, the true plant of [Z25] Table 4 (`with_error`)."""
        given = {f.name: vehicle[f.name] for f in fields(cls)}
        nominal = cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in given.items()})
        return nominal if model_error is None else nominal.with_error(model_error.mass, tuple(model_error.inertia))

    @property
    def hover_omega(self) -> float:
        """Rotor speed (rad/s) at which four rotors carry the weight."""
        return math.sqrt(self.mass * self.gravity / (4.0 * self.c_t))

    @property
    def max_thrust(self) -> float:
        return 4.0 * self.c_t * self.omega_max**2

    def with_error(self, d_mass: float, d_inertia: tuple[float, float, float]) -> "VehicleParams":
        """The true plant of [Z25] Table 4: nominal values plus the model errors."""
        return replace(
            self, mass=self.mass + d_mass, inertia=tuple(j + dj for j, dj in zip(self.inertia, d_inertia))
        )
