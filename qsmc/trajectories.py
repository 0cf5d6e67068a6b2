"""Reference trajectories with analytic position, velocity, acceleration and yaw ([Z25] eqs. 58-65).

World frame z-up: the paper's NED z_ref = -0.5 m is an altitude of +0.5 m, and its spiral
z_ref = -0.025 t is a climb at +0.025 m/s.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import Protocol

# (x, y, z, vx, vy, vz, ax, ay, az, yaw, yaw_rate)
Ref = tuple[float, float, float, float, float, float, float, float, float, float, float]

PAPER_YAW_STEPS: tuple[tuple[float, float], ...] = ((0.0, 0.0), (20.0, 0.5), (60.0, 0.0))  # eqs. 61, 65


class Trajectory(Protocol):
    def __call__(self, t: float) -> Ref: ...


class YawSteps:
    """Piecewise-constant yaw reference: ``steps`` is ((t_start, yaw_rad), ...) sorted by time."""

    def __init__(self, steps: tuple[tuple[float, float], ...] = PAPER_YAW_STEPS) -> None:
        self.times = [s[0] for s in steps]
        self.values = [s[1] for s in steps]

    def __call__(self, t: float) -> float:
        i = bisect.bisect_right(self.times, t) - 1
        return self.values[i] if i >= 0 else self.values[0]


@dataclass
class Hexagon:
    """Eqs. 58-61 with the time offsets the print lost, so the path is continuous.

    x = 0.5 + v t (t < 30), 2 - v (t - 30) (t < 70), v (t - 70); y = 0.5 (t < 20),
    0.5 + v (t - 20) (t < 40), 1.5 (t < 60), 1.5 - v (t - 60); v = 0.05 m/s; altitude 0.5 m.
    Vertices (0.5,0.5) (1.5,0.5) (2,1) (1.5,1.5) (0.5,1.5) (0,1). Corners have zero acceleration
    almost everywhere: the velocity jumps, as in the paper.
    """

    speed: float = 0.05  # m/s
    altitude: float = 0.5  # m
    yaw: YawSteps = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        if self.yaw is None:
            self.yaw = YawSteps()

    def __call__(self, t: float) -> Ref:
        v = self.speed
        if t < 30.0:
            x, vx = 0.5 + v * t, v
        elif t < 70.0:
            x, vx = 2.0 - v * (t - 30.0), -v
        else:
            x, vx = v * (t - 70.0), v
        if t < 20.0:
            y, vy = 0.5, 0.0
        elif t < 40.0:
            y, vy = 0.5 + v * (t - 20.0), v
        elif t < 60.0:
            y, vy = 1.5, 0.0
        else:
            y, vy = 1.5 - v * (t - 60.0), -v
        return (x, y, self.altitude, vx, vy, 0.0, 0.0, 0.0, 0.0, self.yaw(t), 0.0)


@dataclass
class Spiral:
    """Eqs. 62-65: x = r sin(w t), y = r cos(w t) - r, altitude = climb * t (r = 0.5 m, w = 0.5 rad/s)."""

    radius: float = 0.5  # m
    omega: float = 0.5  # rad/s
    climb_rate: float = 0.025  # m/s
    yaw: YawSteps = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        if self.yaw is None:
            self.yaw = YawSteps()

    def __call__(self, t: float) -> Ref:
        r, w = self.radius, self.omega
        s, c = math.sin(w * t), math.cos(w * t)
        return (r * s, r * c - r, self.climb_rate * t,
                r * w * c, -r * w * s, self.climb_rate,
                -r * w * w * s, -r * w * w * c, 0.0, self.yaw(t), 0.0)


class Waypoints:
    """Piecewise-linear path through timed waypoints ((t, x, y, z, yaw), ...); held after the last."""

    def __init__(self, points: list[tuple[float, float, float, float, float]]) -> None:
        if len(points) < 1:
            raise ValueError("need at least one waypoint")
        self.times = [p[0] for p in points]
        if any(b <= a for a, b in zip(self.times, self.times[1:])):
            raise ValueError("waypoint times must be strictly increasing")
        self.points = points

    def __call__(self, t: float) -> Ref:
        pts = self.points
        i = bisect.bisect_right(self.times, t) - 1
        if i < 0:
            _, x, y, z, yaw = pts[0]
            return (x, y, z, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, yaw, 0.0)
        if i >= len(pts) - 1:
            _, x, y, z, yaw = pts[-1]
            return (x, y, z, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, yaw, 0.0)
        t0, x0, y0, z0, _ = pts[i]
        t1, x1, y1, z1, _ = pts[i + 1]
        h = t1 - t0
        vx, vy, vz = (x1 - x0) / h, (y1 - y0) / h, (z1 - z0) / h
        dt = t - t0
        return (x0 + vx * dt, y0 + vy * dt, z0 + vz * dt, vx, vy, vz, 0.0, 0.0, 0.0, pts[i][4], 0.0)


def from_config(cfg: dict) -> Trajectory:
    """Build a trajectory from the validated ``trajectory:`` block of a scenario."""
    kind = cfg["kind"]
    if kind == "waypoints":  # each waypoint has its own yaw; the schema refuses yaw_steps here
        return Waypoints([(w["t"], *w["pos"], w["yaw"]) for w in cfg["waypoints"]])
    yaw = YawSteps(tuple((float(a), float(b)) for a, b in cfg["yaw_steps"]))
    if kind == "hexagon":
        return Hexagon(speed=cfg["speed"], altitude=cfg["altitude"], yaw=yaw)
    if kind == "spiral":
        return Spiral(radius=cfg["radius"], omega=cfg["omega"], climb_rate=cfg["climb_rate"], yaw=yaw)
    raise ValueError(f"unknown trajectory kind {kind!r}")
