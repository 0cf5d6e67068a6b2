"""Preallocated per-step buffers of one flight, filled by `sim.simulate` and read by logging and metrics."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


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
    # Only when an effect beyond the paper is on (sim.EXTRA_FIELDS; None otherwise):
    wind: np.ndarray | None = None  # (N,3) m/s, world frame, mean + turbulence
    rates: np.ndarray | None = None  # (N,3) rad/s, true body rates
    pos_meas: np.ndarray | None = None  # (N,3) m, what the controller measured (pos is the truth)
    vel_meas: np.ndarray | None = None  # (N,3) m/s
    rates_meas: np.ndarray | None = None  # (N,3) rad/s, body rates measured
    rotor_fault: np.ndarray | None = None  # (N,4) bits of the active fault kinds (rotor_faults.BIT)
    rotor_effectiveness: np.ndarray | None = None  # (N,4) thrust fraction (1 - k) per rotor

    @classmethod
    def allocate(cls, n_rows: int, telemetry_names: tuple[str, ...], **kw) -> "FlightLog":
        z = lambda *s: np.zeros((n_rows, *s))  # noqa: E731
        return cls(
            t=np.zeros(n_rows), pos=z(3), vel=z(3), quat=z(4), euler=z(3), euler_meas=z(3),
            pos_ref=z(3), euler_ref=z(3), omega_cmd=z(4), omega_act=z(4), wrench_cmd=z(4),
            wrench_act=z(4), saturated=np.zeros(n_rows, dtype=bool),
            telemetry=z(len(telemetry_names)), telemetry_names=tuple(telemetry_names), **kw,
        )

    SERIES = ("t", "pos", "vel", "quat", "euler", "euler_meas", "pos_ref", "euler_ref", "omega_cmd",
              "omega_act", "wrench_cmd", "wrench_act", "saturated", "telemetry")
    OPTIONAL_SERIES = ("wind", "rates", "pos_meas", "vel_meas", "rates_meas", "rotor_fault", "rotor_effectiveness")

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
        for k in self.SERIES + self.OPTIONAL_SERIES:
            if kw[k] is not None:
                kw[k] = kw[k][:n][idx] if every > 1 else kw[k][:n]
        kw["n"] = len(idx)
        return FlightLog(**kw)
