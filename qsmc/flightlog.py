"""Preallocated per-step buffers of one flight, filled by `sim.simulate` and read by logging and metrics.

`COLUMNS` declares every logged field's exported column names and unit, once: `FlightLog.to_arrow()`,
`.to_pandas()` and `qsmc export` read it. A new field of FlightLog needs one entry there
(tests/test_export.py fails for a field without one).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import NamedTuple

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
# With an effect beyond the paper on (sim.Setup.effects), these columns follow the telemetry in both loops:
EXTRA_LAYOUT: tuple[tuple[str, int], ...] = (
    ("wind", 3), ("rates", 3), ("pos_meas", 3), ("vel_meas", 3), ("rates_meas", 3), ("rotor_fault", 4),
    ("rotor_effectiveness", 4),
)
EXTRA_WIDTH = sum(w for _, w in EXTRA_LAYOUT)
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


class Column(NamedTuple):
    """Exported columns of one FlightLog field: `{name}_{part}_{unit}` per part (or `{name}_{unit}` for a 1-D field),
    without the unit suffix when `unit` is empty. `source` is the FlightLog field, or a derived series
    (see `FlightLog.series`)."""

    source: str
    name: str
    parts: tuple[str, ...]  # one per column of the field; () for a 1-D field
    unit: str  # as an identifier: m, m_per_s, rad, rad_per_s, N, N_m; "" for none
    first: int = 0  # the field's column of the first part


XYZ, RPY, ROTORS = ("x", "y", "z"), ("roll", "pitch", "yaw"), ("1", "2", "3", "4")
WRENCH_PARTS = ("T", "Mx", "My", "Mz")

COLUMNS: tuple[Column, ...] = (
    Column("t", "t", (), "s"),
    Column("pos", "pos", XYZ, "m"),
    Column("vel", "vel", XYZ, "m_per_s"),
    Column("quat", "quat", ("w", "x", "y", "z"), ""),
    Column("euler", "euler", RPY, "rad"),
    Column("euler_meas", "euler_meas", RPY, "rad"),
    Column("pos_ref", "pos_ref", XYZ, "m"),
    Column("euler_ref", "euler_ref", RPY, "rad"),
    Column("pos_err", "pos_err", XYZ, "m"),  # derived: pos - pos_ref
    Column("euler_err", "euler_err", RPY, "rad"),  # derived: euler - euler_ref wrapped to [-pi, pi)
    Column("omega_cmd", "omega_cmd", ROTORS, "rad_per_s"),
    Column("omega_act", "omega_act", ROTORS, "rad_per_s"),
    Column("wrench_cmd", "wrench_cmd", WRENCH_PARTS[:1], "N"),
    Column("wrench_cmd", "wrench_cmd", WRENCH_PARTS[1:], "N_m", first=1),
    Column("wrench_act", "wrench_act", WRENCH_PARTS[:1], "N"),
    Column("wrench_act", "wrench_act", WRENCH_PARTS[1:], "N_m", first=1),
    Column("saturated", "saturated", (), ""),
    Column("dist_force", "dist_force", XYZ, "N"),  # world frame
    Column("dist_torque", "dist_torque", XYZ, "N_m"),  # body frame
    Column("drag_force", "drag_force", XYZ, "N"),  # world frame, -c_f v
    # logged only while an effect beyond the paper is on (EXTRA_LAYOUT; FlightLog.OPTIONAL_SERIES): absent otherwise,
    # and the table's metadata qsmc.not_logged names them
    Column("wind", "wind", XYZ, "m_per_s"),  # world frame, mean + turbulence
    Column("rates", "rates", XYZ, "rad_per_s"),  # true body rates, body frame
    Column("pos_meas", "pos_meas", XYZ, "m"),  # what the controller measured
    Column("vel_meas", "vel_meas", XYZ, "m_per_s"),
    Column("rates_meas", "rates_meas", XYZ, "rad_per_s"),  # body frame
    Column("rotor_fault", "rotor_fault", ROTORS, ""),  # int: bits of the active fault kinds (rotor_faults.BIT)
    Column("rotor_effectiveness", "rotor_effectiveness", ROTORS, ""),  # thrust fraction 1 - k
    # telemetry: one column ctrl_<name> per controller internal, in the controller's own units (not declared)
)
DERIVED = frozenset({"pos_err", "euler_err"})
INT_FIELDS = ("rotor_fault",)  # logged as floats holding small integers: exported as int64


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
    crash_kind: str | None = None  # what ended it: ExitStatus's name in lower case (tilt, floor, ...)
    controller: str = "proposed"
    rotor_positions: np.ndarray = field(default_factory=lambda: np.zeros((4, 3)))  # body frame, m
    rotor_spin: tuple[int, ...] = (1, -1, 1, -1)  # sign of reaction torque about body z
    rotor_radius: float = 0.06  # m, for drawing only
    loop: str = "python"  # which closed loop flew it: "compiled" (qsmc/_kernel.c), "plant" (the compiled plant with
    # a Python controller: qsmc/plantloop.py; ftc, relaxed_hover, plug-ins) or "python" (qsmc/pyloop.py)
    loop_note: str = ""  # why the Python loop flew it, or why the controller is Python's on the compiled plant
    rows_flown: int = -1  # rows the flight logged (-1: n); more than n when the log was not kept (sim.simulate keep=)
    t_end: float = math.nan  # s, the time of the last row flown (also when the rows were not kept)
    # Only when an effect beyond the paper is on (EXTRA_LAYOUT; None otherwise):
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
            wrench_act=z(4), saturated=np.zeros(n_rows, dtype=bool), dist_force=z(3), dist_torque=z(3),
            drag_force=z(3),
            telemetry=z(len(telemetry_names)), telemetry_names=tuple(telemetry_names), **kw,
        )

    SERIES = ("t", "pos", "vel", "quat", "euler", "euler_meas", "pos_ref", "euler_ref", "omega_cmd",
              "omega_act", "wrench_cmd", "wrench_act", "saturated", "dist_force", "dist_torque", "drag_force",
              "telemetry")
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

    def rows(self, start: int, stop: int) -> "FlightLog":
        """A view of the valid rows start <= k < stop (a chunk of the flight)."""
        stop = min(stop, self.n)
        start = min(start, stop)
        kw = {k: getattr(self, k) for k in self.__dataclass_fields__}
        for k in self.SERIES + self.OPTIONAL_SERIES:
            if kw[k] is not None:
                kw[k] = kw[k][start:stop]
        kw["n"] = stop - start
        return FlightLog(**kw)

    def series(self, source: str) -> np.ndarray:
        """The valid rows of a field of `COLUMNS`, or of a derived series (pos_err, euler_err)."""
        n = self.n
        if source == "pos_err":
            return self.pos[:n] - self.pos_ref[:n]
        if source == "euler_err":
            d = self.euler[:n] - self.euler_ref[:n]
            return (d + np.pi) % (2.0 * np.pi) - np.pi
        return getattr(self, source)[:n]

    def column_names(self) -> list[str]:
        """The names of the columns of `to_arrow()`, in order."""
        return [name for name, _ in self._columns()]

    def not_logged(self) -> list[str]:
        """The optional fields (OPTIONAL_SERIES) this flight did not log: no effect beyond the paper was on."""
        return [k for k in self.OPTIONAL_SERIES if getattr(self, k) is None]

    def _columns(self):
        """(column name, 1-D valid rows) of every exported column, in the order of COLUMNS, then telemetry; an
        optional field the flight did not log has no columns."""
        for c in COLUMNS:
            if c.source in self.OPTIONAL_SERIES and getattr(self, c.source) is None:
                continue
            data = self.series(c.source)
            if c.source in INT_FIELDS:
                data = data.astype(np.int64)
            unit = f"_{c.unit}" if c.unit else ""
            if not c.parts:
                yield f"{c.name}{unit}", data
                continue
            for j, part in enumerate(c.parts):
                yield f"{c.name}_{part}{unit}", data[:, c.first + j]
        for j, name in enumerate(self.telemetry_names):
            yield f"ctrl_{name}", self.telemetry[:self.n, j]

    # Each field of FlightLog that is not a time series, with its metadata key (units in the key's suffix):
    META = {"controller": "qsmc.controller", "fault_onset": "qsmc.fault_onset_s", "crash_time": "qsmc.crash_time_s",
            "crash_reason": "qsmc.crash_reason", "crash_kind": "qsmc.crash_kind", "loop": "qsmc.loop",
            "loop_note": "qsmc.loop_note", "n": "qsmc.rows", "rows_flown": "qsmc.rows_flown", "t_end": "qsmc.t_end_s",
            "rotor_positions": "qsmc.rotor_positions_m", "rotor_spin": "qsmc.rotor_spin",
            "rotor_radius": "qsmc.rotor_radius_m", "telemetry_names": "qsmc.telemetry_names"}

    def metadata(self) -> dict[str, str]:
        """What is known of the flight besides its time series, as strings (Arrow schema metadata): every field in
        `META` (numbers as Python's repr, arrays as JSON lists, "" for None), and `qsmc.not_logged`, the optional
        series the flight did not log (comma-separated)."""
        import json

        def text(v) -> str:
            if v is None:
                return ""
            if isinstance(v, np.ndarray):
                return json.dumps(v.tolist())
            if isinstance(v, tuple):
                return json.dumps(list(v))
            return repr(float(v)) if isinstance(v, float) else str(v)

        meta = {key: text(getattr(self, name)) for name, key in self.META.items()}
        meta["qsmc.rows_flown"] = str(self.n if self.rows_flown < 0 else self.rows_flown)
        meta["qsmc.not_logged"] = ",".join(self.not_logged())
        return meta

    def to_arrow(self):
        """The valid rows as a pyarrow.Table, one column per component with a unit-suffixed name (see COLUMNS):
        float64 everywhere except the bool `saturated` and the int64 `rotor_fault_*` bits; every other field of the
        flight (controller, fault onset, crash, loop, geometry) in the schema metadata (`metadata`). Values are the
        logged ones, bit for bit. The optional series (wind, true body rates, measurements, rotor fault state and
        effectiveness) are there when the flight logged them (an effect beyond the paper was on)."""
        import pyarrow as pa

        names, arrays = [], []
        for name, data in self._columns():
            names.append(name)
            arrays.append(pa.array(np.ascontiguousarray(data)))
        return pa.Table.from_arrays(arrays, names=names, metadata=self.metadata())

    def to_pandas(self):
        """The valid rows as a pandas.DataFrame (columns as in `to_arrow()`); needs pandas (pip install pandas)."""
        try:
            import pandas  # noqa: F401
        except ImportError:
            raise ImportError("FlightLog.to_pandas() needs pandas, which is not installed (pip install pandas); "
                              "FlightLog.to_arrow() works without it") from None
        df = self.to_arrow().to_pandas()
        df.attrs.update(self.metadata())
        return df


def bytes_per_step(telemetry: int) -> int:
    """Memory per physics step while a flight log is built: its row (ROW_LAYOUT and the controller's
    `telemetry` values) and the FlightLog made from the rows."""
    log = FlightLog.allocate(1, ("",) * telemetry)
    return 8 * (ROW_WIDTH + telemetry) + sum(getattr(log, k).nbytes for k in FlightLog.SERIES)
