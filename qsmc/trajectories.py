"""Reference trajectories with analytic position, velocity, acceleration and yaw ([Z25] eqs. 58-65).

World frame z-up: the paper's NED z_ref = -0.5 m is an altitude of +0.5 m, and its spiral
z_ref = -0.025 t is a climb at +0.025 m/s.

Trajectory kinds are registered (`register(Kind(...))`), as controllers are: each declares the keys
of its ``trajectory:`` block as a pydantic model (a `qsmc.config.TrajectoryConfig` subclass whose ``kind`` is
``Literal["<name>"]``, its keys with `qsmc.config.key`) and a factory from the validated block. The scenario schema, `from_config` and the docs table read the registry. A kind from outside
the package registers by calling `register`, or through the ``qsmc.trajectories`` entry point (a
module that registers, or a `Kind`); it then flies by name in the Python loop.

A class of this module that the compiled loop also flies declares `KERNEL_ID` (TRAJ_<NAME> in
qsmc/_kernel_layout.h), `KERNEL_PARAMS` (its fields in the order `_kernel.c` reads them, <NAME>_P_<field>;
only the last may be a sequence: its length, then its values) and `KERNEL_DERIVED` (fields the kernel knows
without reading them as parameters: a `yaw` is the yaw steps, yaw_n/yaw_off). docs/loop.md.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field
from typing import Callable, ClassVar, Protocol

from typing import Annotated, Literal

import annotated_types as at
from pydantic import ConfigDict

from .config import Float, Section, TrajectoryConfig, Vec2, Vec3, key

# (x, y, z, vx, vy, vz, ax, ay, az, yaw, yaw_rate)
Ref = tuple[float, float, float, float, float, float, float, float, float, float, float]
# A trajectory may also give its higher derivatives, `derivatives(t)` (controllers.base.ControlInputs.ref_higher):
# (jerk_x, jerk_y, jerk_z m/s^3, snap_x, snap_y, snap_z m/s^4, yaw_rate rad/s, yaw_acc rad/s^2)
Higher = tuple[float, float, float, float, float, float, float, float]
_FLAT = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

PAPER_YAW_STEPS: tuple[tuple[float, float], ...] = ((0.0, 0.0), (20.0, 0.5), (60.0, 0.0))  # eqs. 61, 65


class Trajectory(Protocol):
    def __call__(self, t: float) -> Ref: ...


class YawSteps:
    """Piecewise-constant yaw reference: ``steps`` is ((t_start, yaw_rad), ...) sorted by time."""

    __slots__ = ("times", "values")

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

    KERNEL_ID: ClassVar[int] = 0
    KERNEL_PARAMS: ClassVar[tuple[str, ...]] = ("speed", "altitude")
    KERNEL_DERIVED: ClassVar[tuple[str, ...]] = ("yaw",)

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

    def derivatives(self, t: float) -> Higher:
        """Jerk, snap, yaw rate and yaw acceleration: zero between the corners and yaw steps (straight legs at
        constant speed, piecewise-constant yaw; the corners and steps are jumps, not derivatives)."""
        return _FLAT


@dataclass
class Spiral:
    """Eqs. 62-65: x = r sin(w t), y = r cos(w t) - r, altitude = climb * t (r = 0.5 m, w = 0.5 rad/s)."""

    KERNEL_ID: ClassVar[int] = 1
    KERNEL_PARAMS: ClassVar[tuple[str, ...]] = ("radius", "omega", "climb_rate")
    KERNEL_DERIVED: ClassVar[tuple[str, ...]] = ("yaw",)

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

    def derivatives(self, t: float) -> Higher:
        """Jerk and snap of eqs. 62-64 (the climb is at constant rate); the yaw steps are piecewise constant."""
        r, w = self.radius, self.omega
        s, c = math.sin(w * t), math.cos(w * t)
        w3, w4 = r * w * w * w, r * w * w * w * w
        return (-w3 * c, w3 * s, 0.0, w4 * s, w4 * c, 0.0, 0.0, 0.0)


class Waypoints:
    """Piecewise-linear path through timed waypoints ((t, x, y, z, yaw), ...); held after the last."""

    KERNEL_ID = 2
    KERNEL_PARAMS = ("points",)
    KERNEL_DERIVED = ("times",)  # the points' first column
    __slots__ = ("times", "points")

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

    def derivatives(self, t: float) -> Higher:
        """Zero: straight legs at constant speed, yaw held per leg."""
        return _FLAT


# --------------------------------------------------------------------------- registry
ENTRY_POINT_GROUP = "qsmc.trajectories"


@dataclass(frozen=True)
class Kind:
    """A trajectory kind: its `trajectory:` block (a `TrajectoryConfig` subclass with ``kind: Literal[name]``, its
    keys with defaults and units) and how to build it from the validated block."""

    name: str
    model: type[TrajectoryConfig]
    factory: Callable[[TrajectoryConfig], Trajectory] = field(compare=False)
    doc: str = ""

    @property
    def fields(self) -> dict:
        """Its keys but ``kind``: {name: pydantic FieldInfo}."""
        return {k: f for k, f in self.model.model_fields.items() if k != "kind"}


_KINDS: dict[str, Kind] = {}
_plugins_loaded = [False]
_FAILED: dict[str, str] = {}  # entry-point name: why its plug-in did not load (said when the kind is asked for)


def register(kind: Kind, *, replace: bool = False) -> Kind:
    if not kind.name.isidentifier():
        raise ValueError(f"trajectory name {kind.name!r} must be an identifier")
    if kind.name in _KINDS and not replace and _KINDS[kind.name] is not kind:
        raise ValueError(f"trajectory kind {kind.name!r} is registered already")
    _KINDS[kind.name] = kind
    return kind


def unregister(name: str) -> None:
    _KINDS.pop(name, None)


def kinds() -> dict[str, Kind]:
    """Every registered kind: qsmc's own first, then plug-ins (entry points, loaded once)."""
    if not _plugins_loaded[0]:
        _plugins_loaded[0] = True
        from importlib.metadata import entry_points

        for ep in entry_points(group=ENTRY_POINT_GROUP):
            try:
                obj = ep.load()
            except Exception as e:  # a broken plug-in must not break qsmc, nor add a line to every message
                dist = ep.dist.name if getattr(ep, "dist", None) is not None else "?"
                _FAILED[ep.name] = (f"its plug-in (entry point {ep.name} = {ep.value} of distribution {dist!r}) "
                                    f"failed to load: {type(e).__name__}: {e}")
                continue
            if isinstance(obj, Kind) and obj.name not in _KINDS:
                register(obj)
    return dict(_KINDS)


def plugin_failure(name: str) -> str | None:
    """Why the trajectory plug-in whose entry point is `name` did not load, or None."""
    kinds()
    return _FAILED.get(name)


def from_config(cfg: TrajectoryConfig) -> Trajectory:
    """Build a trajectory from the validated ``trajectory:`` section of a scenario, by its registered kind."""
    kind = kinds().get(cfg.kind)
    if kind is None:
        raise ValueError(f"unknown trajectory kind {cfg.kind!r}")
    return kind.factory(cfg)


def _yaw(cfg: HexagonConfig | SpiralConfig) -> YawSteps:
    return YawSteps(tuple((float(a), float(b)) for a, b in cfg.yaw_steps))


def _hexagon(c: HexagonConfig) -> Hexagon:
    return Hexagon(speed=c.speed, altitude=c.altitude, yaw=_yaw(c))


def _spiral(c: SpiralConfig) -> Spiral:
    return Spiral(radius=c.radius, omega=c.omega, climb_rate=c.climb_rate, yaw=_yaw(c))


def _waypoints(c: WaypointsConfig) -> Waypoints:
    return Waypoints([(w.t, *w.pos, w.yaw) for w in c.waypoints])


class WaypointConfig(Section):
    t: Float = key(..., unit="s", ge=0.0)
    pos: Vec3 = key()
    yaw: Float = key(0.0, unit="rad")


YawSteps_ = Annotated[tuple[Vec2, ...], at.MinLen(1)]


class HexagonConfig(TrajectoryConfig):
    """kind `hexagon`, [Z25] eqs. 58-61"""

    model_config = ConfigDict(extra="forbid")

    kind: Literal["hexagon"] = key("hexagon")
    speed: Float = key(0.05, unit="m/s", gt=0.0)
    altitude: Float = key(0.5, unit="m")
    yaw_steps: YawSteps_ = key(PAPER_YAW_STEPS)


class SpiralConfig(TrajectoryConfig):
    """kind `spiral`, [Z25] eqs. 62-65"""

    model_config = ConfigDict(extra="forbid")

    kind: Literal["spiral"] = key("spiral")
    radius: Float = key(0.5, unit="m", gt=0.0)
    omega: Float = key(0.5, unit="rad/s", gt=0.0)
    climb_rate: Float = key(0.025, unit="m/s")
    yaw_steps: YawSteps_ = key(PAPER_YAW_STEPS)


class WaypointsConfig(TrajectoryConfig):
    """kind `waypoints`, timed waypoints, piecewise linear (each waypoint has its own yaw)"""

    REFUSED: ClassVar[dict[str, str]] = {"yaw_steps": "not used by waypoints, which set their own yaw: give each waypoint a yaw (rad) instead"}
    model_config = ConfigDict(extra="forbid")

    kind: Literal["waypoints"] = key("waypoints")
    waypoints: Annotated[tuple[WaypointConfig, ...], at.MinLen(1)] = key()


register(Kind("hexagon", HexagonConfig, _hexagon, "[Z25] eqs. 58-61"))
register(Kind("spiral", SpiralConfig, _spiral, "[Z25] eqs. 62-65"))
register(Kind("waypoints", WaypointsConfig, _waypoints, "timed waypoints, piecewise linear"))
