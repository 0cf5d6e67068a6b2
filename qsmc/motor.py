"""Motor dynamics: each rotor's speed follows its command through a first-order lag.

    dω/dt = (ω_cmd − ω) / τ,    optionally |dω/dt| <= rate_max

integrated exactly over each physics step for a command held over the step (zero-order hold):
``ω(t + dt) = ω_cmd + (ω(t) − ω_cmd) · exp(−dt/τ)``, so the samples are the continuous response at
the step times, for any timestep and any MuJoCo integrator. The speed applied over the step
[t, t + dt] is ω(t) (the state at its start: causal). τ = 0 is the paper's ideal rotor: the loop then
has no motor at all (`sim.setup` builds none). Why a lag on ω and not MuJoCo's actuator filter
(which would lag ctrl = ω²): docs/model.md, "Motor dynamics".
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .config import VehicleConfig


class MotorLag:
    """First-order lag of the four rotor speeds (rad/s), with an optional rate limit (rad/s²)."""

    __slots__ = ("tau", "rate_max", "dt", "decay", "max_step", "omega")

    def __init__(self, tau: float, dt: float, rate_max: float | None = None, omega0: float = 0.0) -> None:
        if not tau > 0.0:
            raise ValueError("MotorLag needs tau > 0 (tau = 0 is the ideal rotor: no MotorLag)")
        self.tau, self.dt, self.rate_max = float(tau), float(dt), rate_max
        self.decay = math.exp(-self.dt / self.tau)  # exact ZOH discretisation
        self.max_step = math.inf if rate_max is None else float(rate_max) * self.dt
        self.omega = [float(omega0)] * 4  # rad/s, the rotor speeds now

    @classmethod
    def from_config(cls, vehicle: VehicleConfig, dt: float, omega0: float = 0.0) -> MotorLag | None:
        """The motors of a scenario's `vehicle` section (motor_tau, motor_rate_max) at physics step `dt` (s),
        starting at `omega0` rad/s; None for the ideal rotor (motor_tau = 0): the loop then has no motor."""
        if not vehicle.motor_tau > 0.0:
            return None
        return cls(vehicle.motor_tau, dt, vehicle.motor_rate_max, omega0)

    def step(self, omega_cmd: list[float]) -> list[float]:
        """Return the speeds applied over this step (the state now), then advance the state by dt."""
        now = self.omega
        a, lim = self.decay, self.max_step
        nxt = []
        for w, c in zip(now, omega_cmd):
            v = c + (w - c) * a
            if lim != math.inf:
                d = v - w
                if d > lim:
                    v = w + lim
                elif d < -lim:
                    v = w - lim
            nxt.append(v)
        self.omega = nxt
        return now

    def set(self, i: int, omega: float) -> None:
        """Force rotor i's speed (a stuck or lost rotor): it spins up from there once released."""
        self.omega[i] = omega
