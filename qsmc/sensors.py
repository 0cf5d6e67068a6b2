"""Sensors: what the controller measures, as opposed to the true state.

The controller's measurement is the state vector (x, y, z, vx, vy, vz, roll, pitch, yaw, p, q, r):
position and velocity in the world frame, ZYX Euler angles, body rates in the body frame (MuJoCo's
free-joint angular velocity). Each of the four groups has, per axis,

    measured = true + bias + b_rw(t) + σ n(t)

with n white Gaussian (one draw per control step), and b_rw an optional random-walk bias
(b_rw(t_{j+1}) = b_rw(t_j) + σ_rw sqrt(dt_ctrl) n'_j, from 0; σ_rw in units per sqrt(s)). All draws are
made up front from seeded generators (streams of their own, apart from the paper's attitude noise
and the wind) and summed into one (n_control_steps, 12) table, so both loops only add a row.
An optional delay of d control steps hands the controller the measurement taken d steps earlier
(the first measurement until then). The log holds both the measurements and the truth.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Mapping

import numpy as np

from .profiles import Profile, profile_from_config

if TYPE_CHECKING:
    from .config import AttitudeNoiseConfig, SensorsConfig

GROUPS = ("position", "velocity", "attitude", "body_rates")  # 3 axes each, in the controller's order
SEED_STREAM = 11


class Sensors:
    """The noise table of every control step and the delay (see the module docstring)."""

    __slots__ = ("table", "delay")

    def __init__(self, cfg: SensorsConfig | Mapping, n_control: int, dt_ctrl: float, seed: int) -> None:
        """`cfg`: a scenario's `sensors` section (or a mapping of the same keys)."""
        table = np.empty((n_control, 12))
        part = np.empty((n_control, 3))  # one group's columns, summed contiguously: bias + white + random walk
        draw = np.empty((n_control, 3))
        for g, name in enumerate(GROUPS):
            c = cfg[name]
            part[...] = np.asarray(c["bias"], dtype=float)
            # a generator per group and kind, drawn in time order: a shorter flight sees a prefix of the same noise
            if c["std"]:
                np.random.default_rng((seed, SEED_STREAM, g, 0)).standard_normal(out=draw)
                draw *= c["std"]
                part += draw
            if c["random_walk"]:
                np.random.default_rng((seed, SEED_STREAM, g, 1)).standard_normal(out=draw)
                draw *= c["random_walk"] * math.sqrt(dt_ctrl)
                draw[0] = 0.0
                part += np.cumsum(draw, axis=0, out=draw)
            table[:, 3 * g:3 * g + 3] = part
        self.table = table  # C-contiguous: the Python loop reads it as lists (table.tolist()), the C as is
        self.delay = int(cfg["delay_steps"])

    @classmethod
    def from_config(cls, sensors: SensorsConfig, n_control: int, dt_ctrl: float, seed: int) -> Sensors | None:
        """The sensor model of a scenario's `sensors` section for n_control control steps of `dt_ctrl` s; None
        when the section adds nothing (`any_on`): the controller then measures the true state."""
        return cls(sensors, n_control, dt_ctrl, seed) if any_on(sensors) else None

    def __call__(self, j: int) -> list[float]:
        """The noise of control step j (12 values)."""
        return self.table[j].tolist()


def any_on(cfg: SensorsConfig | Mapping) -> bool:
    """Does the ``sensors:`` block add anything (else the loop has no sensor model at all)?"""
    return bool(cfg["delay_steps"]) or any(
        cfg[g]["std"] or cfg[g]["random_walk"] or any(cfg[g]["bias"]) for g in GROUPS)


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

    @classmethod
    def from_config(cls, noise: AttitudeNoiseConfig, n_control: int, seed: int) -> AttitudeNoise | None:
        """The noise of a scenario's `noise` section, drawn for n_control control steps; None when every axis
        has zero mean, zero variance and the constant-0 profile (the loop then adds nothing)."""
        axes = (noise.roll, noise.pitch, noise.yaw)
        if not any(a.mean or a.variance or a.profile != 0.0 for a in axes):
            return None
        return cls(tuple(a.mean for a in axes), tuple(a.variance for a in axes),
                   tuple(profile_from_config(a.profile) for a in axes), noise.start, n_control, seed)

    def __call__(self, k: int, t: float) -> tuple[float, float, float]:
        if t < self.start:
            return (0.0, 0.0, 0.0)
        g = self.samples[k]
        p = self.profile
        return (g[0] + p[0](t), g[1] + p[1](t), g[2] + p[2](t))
