"""Preallocated per-step buffers of one flight, filled by `sim.simulate` and read by logging and metrics."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

# The logged row of one step, in order: (FlightLog field, width). Both closed loops write it (sim._python_loop in
# this order, qsmc/_kernel.c by the column offsets generated from it into qsmc/_kernel_layout.h) and sim._to_log
# decodes it; the controller's telemetry follows. A width of 1 is a (N,) series, else (N, width).
ROW_LAYOUT: tuple[tuple[str, int], ...] = (
    ("t", 1), ("pos", 3), ("vel", 3), ("quat", 4), ("euler", 3), ("euler_meas", 3), ("pos_ref", 3), ("euler_ref", 3),
    ("omega_cmd", 4), ("omega_act", 4), ("wrench_cmd", 4), ("saturated", 1),
    ("dist_force", 3), ("dist_torque", 3), ("drag_force", 3),
)
ROW_WIDTH = sum(w for _, w in ROW_LAYOUT)  # floats per logged step before the controller's telemetry
BOOL_FIELDS = ("saturated",)  # logged as 0.0 / 1.0


class ExitStatus(enum.Enum):
    """How a flight ended (as RotorPy's ExitStatus): the same codes in both loops (qsmc/_kernel_layout.h).

    Each member has its code (`value`), its `reason` for FlightLog.crash_reason, and `after_step`: found after
    mj_step, so that step's row is in the log.
    """

    def __new__(cls, code: int, reason: str, after_step: bool) -> "ExitStatus":
        member = object.__new__(cls)
        member._value_ = code
        member.reason, member.after_step = reason, after_step
        return member

    COMPLETE = (0, "", False)
    NONFINITE = (1, "non-finite state (simulation diverged)", False)
    NUMERIC = (2, "numerical failure in the control loop", False)  # + ": " + a NumericError's text
    MUJOCO = (3, "MuJoCo found the simulation unstable", True)  # + ": " + MuJoCo's warning
    FLOOR = (4, "hit the floor", True)
    TILT = (5, "tilt over 80 degrees", True)


class NumericError(enum.Enum):
    """A numerical failure in the control loop, by kind: the same text from both loops, on every platform."""

    def __new__(cls, code: int, text: str) -> "NumericError":
        member = object.__new__(cls)
        member._value_ = code
        member.text = text
        return member

    OVERFLOW = (1, "overflow")  # a float result out of range (float ** in sig); Python: OverflowError
    DOMAIN = (2, "domain error")  # math.sin / math.cos of an infinity; Python: ValueError
    NONFINITE_INT = (3, "non-finite to integer")  # round() of an infinity or NaN; Python: OverflowError, ValueError
    ZERO_DIVISION = (4, "division by zero")  # Python: ZeroDivisionError

    @classmethod
    def of(cls, e: BaseException) -> "NumericError | None":
        """The kind of an exception the Python loop caught; None for one of a user's own (kept as its text)."""
        if isinstance(e, ZeroDivisionError):
            return cls.ZERO_DIVISION
        if isinstance(e, (OverflowError, ValueError)) and str(e).startswith("cannot convert float"):
            return cls.NONFINITE_INT  # CPython's own words for int(inf), int(nan), round() alike
        if isinstance(e, OverflowError):
            return cls.OVERFLOW
        if isinstance(e, ValueError) and str(e) == "math domain error":
            return cls.DOMAIN
        return None


@dataclass
class FlightLog:
    """Time series of one flight at the logging rate. Row k is valid for k < n.

    Frames: world z-up (m), body x forward / y left / z up, ZYX Euler angles (roll, pitch, yaw) in rad.
    """

    t: np.ndarray  # (N,) s
    pos: np.ndarray  # (N,3) m, true
    vel: np.ndarray  # (N,3) m/s, true
    quat: np.ndarray  # (N,4) w,x,y,z, true body-to-world
    euler: np.ndarray  # (N,3) rad, true
    euler_meas: np.ndarray  # (N,3) rad, what the controller measured
    pos_ref: np.ndarray  # (N,3) m
    euler_ref: np.ndarray  # (N,3) rad, attitude reference given to the attitude loop
    omega_cmd: np.ndarray  # (N,4) rad/s, commanded rotor speeds
    omega_act: np.ndarray  # (N,4) rad/s, actual rotor speeds after faults and clipping
    wrench_cmd: np.ndarray  # (N,4) [T N, Mx, My, Mz N*m] asked by the controller
    wrench_act: np.ndarray  # (N,4) produced by the actual rotor speeds (M_c @ omega_act^2)
    saturated: np.ndarray  # (N,) bool, allocator had to give something up
    dist_force: np.ndarray  # (N,3) N, world frame: the scenario's disturbance force applied in the step
    dist_torque: np.ndarray  # (N,3) N m, body frame: the scenario's disturbance torque applied in the step
    drag_force: np.ndarray  # (N,3) N, world frame: the translational drag -c_f v applied in the step (eq. 7)
    telemetry: np.ndarray  # (N,K) controller internals (sliding variables, adaptive gains, ...)
    telemetry_names: tuple[str, ...]
    n: int = 0
    fault_onset: float | None = None
    crash_time: float | None = None
    crash_reason: str | None = None
    controller: str = "proposed"
    rotor_positions: np.ndarray = field(default_factory=lambda: np.zeros((4, 3)))  # body frame, m
    rotor_spin: tuple[int, ...] = (1, -1, 1, -1)  # sign of reaction torque about body z
    rotor_radius: float = 0.06  # m, for drawing only
    loop: str = "python"  # which closed loop flew it: "compiled" (qsmc/_kernel.c) or "python"
    loop_note: str = ""  # why the Python loop flew it

    @classmethod
    def allocate(cls, n_rows: int, telemetry_names: tuple[str, ...], **kw) -> "FlightLog":
        z = lambda *s: np.zeros((n_rows, *s))  # noqa: E731
        return cls(
            t=np.zeros(n_rows), pos=z(3), vel=z(3), quat=z(4), euler=z(3), euler_meas=z(3),
            pos_ref=z(3), euler_ref=z(3), omega_cmd=z(4), omega_act=z(4), wrench_cmd=z(4),
            wrench_act=z(4), saturated=np.zeros(n_rows, dtype=bool), dist_force=z(3), dist_torque=z(3),
            drag_force=z(3),
            telemetry=z(len(telemetry_names)), telemetry_names=tuple(telemetry_names), **kw,
        )

    SERIES = ("t", "pos", "vel", "quat", "euler", "euler_meas", "pos_ref", "euler_ref", "omega_cmd",
              "omega_act", "wrench_cmd", "wrench_act", "saturated", "dist_force", "dist_torque", "drag_force",
              "telemetry")

    def trimmed(self) -> "FlightLog":
        """A view with only the valid rows."""
        return self.decimated(1)

    def decimated(self, every: int) -> "FlightLog":
        """A view with every `every`-th valid row; the last valid row is always kept (it may be the crash)."""
        n = self.n
        idx = np.arange(0, n, every)
        if n and idx[-1] != n - 1:
            idx = np.append(idx, n - 1)
        kw = {k: getattr(self, k) for k in self.__dataclass_fields__}
        for k in self.SERIES:
            kw[k] = kw[k][:n][idx] if every > 1 else kw[k][:n]
        kw["n"] = len(idx)
        return FlightLog(**kw)
