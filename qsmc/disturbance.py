"""[Z25] Table 3: the prescribed external force (world frame) and torque (body frame) on the vehicle."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from .profiles import Profile, _is_zero, profile_from_config

if TYPE_CHECKING:
    from .config import DisturbanceConfig


@dataclass
class Disturbance:
    """[Z25] Table 3: external force in the world frame (N) and torque in the body frame (N m)."""

    force: tuple[Profile, Profile, Profile]
    torque: tuple[Profile, Profile, Profile]

    @classmethod
    def from_config(cls, d: DisturbanceConfig) -> Disturbance:
        """The `disturbance` section of a scenario."""
        return cls(tuple(profile_from_config(p) for p in (d.force.x, d.force.y, d.force.z)),
                   tuple(profile_from_config(p) for p in (d.torque.x, d.torque.y, d.torque.z)))

    @property
    def has_torque(self) -> bool:
        """Some torque profile is not the constant 0 (the loop then rotates it to the world frame)."""
        return any(not _is_zero(p) for p in self.torque)

    @property
    def has_force(self) -> bool:
        """Anything acts at all (force or torque): else the loop skips evaluating the profiles."""
        return self.has_torque or any(not _is_zero(p) for p in self.force)

    def __call__(self, t: float) -> tuple[float, float, float, float, float, float]:
        f, m = self.force, self.torque
        return (f[0](t), f[1](t), f[2](t), m[0](t), m[1](t), m[2](t))
