"""What acts on the plant besides the controller: rotor-speed faults, disturbance forces, sensor noise.

Time profiles are structured YAML terms, never code: a number (constant), or a mapping with exactly
one of ``constant``, ``sine``, ``window``, ``sum`` (see docs/scenarios.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


class Profile:
    """f(t) built from structured terms; evaluation is plain float arithmetic."""

    __slots__ = ()

    def __call__(self, t: float) -> float:  # pragma: no cover - interface
        raise NotImplementedError


class Constant(Profile):
    __slots__ = ("value",)

    def __init__(self, value: float) -> None:
        self.value = float(value)

    def __call__(self, t: float) -> float:
        return self.value


class Sine(Profile):
    """amplitude * sin(omega * t + phase) + offset; omega in rad/s."""

    __slots__ = ("amplitude", "omega", "phase", "offset")

    def __init__(self, amplitude: float, omega: float, phase: float = 0.0, offset: float = 0.0) -> None:
        self.amplitude, self.omega, self.phase, self.offset = float(amplitude), float(omega), float(phase), float(offset)

    def __call__(self, t: float) -> float:
        return self.amplitude * math.sin(self.omega * t + self.phase) + self.offset


class Window(Profile):
    """``value(t)`` for start <= t < end, else 0 (a step when end is infinite)."""

    __slots__ = ("start", "end", "value")

    def __init__(self, start: float, end: float, value: Profile) -> None:
        self.start, self.end, self.value = float(start), float(end), value

    def __call__(self, t: float) -> float:
        return self.value(t) if self.start <= t < self.end else 0.0


class Sum(Profile):
    __slots__ = ("terms",)

    def __init__(self, terms: list[Profile]) -> None:
        self.terms = tuple(terms)

    def __call__(self, t: float) -> float:
        total = 0.0
        for f in self.terms:
            total += f(t)
        return total


def profile_from_config(cfg: object) -> Profile:
    """Build a Profile from a validated profile term (see scenario schema)."""
    if isinstance(cfg, (int, float)):
        return Constant(cfg)
    assert isinstance(cfg, dict) and len(cfg) == 1, cfg
    (kind, arg), = cfg.items()
    if kind == "constant":
        return Constant(arg)
    if kind == "sine":
        omega = arg["omega"] if arg.get("omega") is not None else 2.0 * math.pi * arg["frequency_hz"]
        return Sine(arg["amplitude"], omega, arg.get("phase", 0.0), arg.get("offset", 0.0))
    if kind == "window":
        return Window(arg["start"], arg.get("end", math.inf), profile_from_config(arg["value"]))
    if kind == "sum":
        return Sum([profile_from_config(c) for c in arg])
    raise ValueError(f"unknown profile term {kind!r}")


def _is_zero(p: Profile) -> bool:
    return isinstance(p, Constant) and p.value == 0.0


@dataclass
class RotorFaults:
    """[Z25] Table 5: ω_actual = clip(ω_cmd + Δω_i(t), 0, ω_max) for t > onset. The controller never sees Δω."""

    onset: float  # s; faults act for t > onset
    delta: tuple[Profile, Profile, Profile, Profile]  # rad/s per rotor
    omega_max: float  # rad/s

    def apply(self, t: float, omega_cmd: list[float]) -> list[float]:
        hi = self.omega_max
        if t <= self.onset:
            return [hi if w > hi else w for w in omega_cmd]
        out = []
        for w, d in zip(omega_cmd, self.delta):
            w = w + d(t)
            out.append(0.0 if w < 0.0 else hi if w > hi else w)
        return out


@dataclass
class Disturbance:
    """[Z25] Table 3: external force in the world frame (N) and torque in the body frame (N m)."""

    force: tuple[Profile, Profile, Profile]
    torque: tuple[Profile, Profile, Profile]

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


class AttitudeNoise:
    """[Z25] Case 3: noise added to the roll, pitch and yaw the controller measures (rad).

    Each channel is Gaussian(mean, variance) from a seeded generator plus a deterministic profile,
    active for t >= start. Samples are drawn up front, one per control step, so runs are reproducible.
    """

    __slots__ = ("samples", "profile", "start")

    def __init__(self, mean: tuple[float, float, float], variance: tuple[float, float, float],
                 profile: tuple[Profile, Profile, Profile], start: float, n_steps: int, seed: int) -> None:
        rng = np.random.default_rng(seed)
        std = np.sqrt(np.asarray(variance, dtype=float))
        draws = rng.standard_normal((n_steps, 3)) * std + np.asarray(mean, dtype=float)
        self.samples = draws.tolist()
        self.profile = profile
        self.start = float(start)

    def __call__(self, k: int, t: float) -> tuple[float, float, float]:
        if t < self.start:
            return (0.0, 0.0, 0.0)
        g = self.samples[k]
        p = self.profile
        return (g[0] + p[0](t), g[1] + p[1](t), g[2] + p[2](t))
