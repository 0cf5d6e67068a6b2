"""Flight metrics computed from a FlightLog, and scenario assertions checked against them."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .flightlog import FlightLog

RECOVERY_BAND = 0.1  # m: recovery_time is when the position error norm stays below this after the onset


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def window(log: FlightLog, after: float | None = None, before: float | None = None) -> np.ndarray:
    """Mask of the valid rows with after <= t < before."""
    t = log.t[: log.n]
    mask = np.ones(log.n, dtype=bool)
    if after is not None:
        mask &= t >= after
    if before is not None:
        mask &= t < before
    return mask


def attitude_error(log: FlightLog, after: float | None = None, before: float | None = None) -> np.ndarray:
    """(roll, pitch, yaw) minus the attitude loop's reference, wrapped to [-π, π), on the window."""
    mask = window(log, after, before)
    return _wrap(log.euler[: log.n][mask] - log.euler_ref[: log.n][mask])


class _Window:
    """The rows after <= t < before of one log, with the error arrays computed on first use and kept.

    Metrics evaluated on the same window share these arrays instead of recomputing them. With `whole`
    (the whole-flight window of the same log) the errors are sliced out of its arrays: the subtraction
    and the wrap are elementwise, so that gives the same bits as computing them on the window's rows.
    """

    def __init__(self, log: FlightLog, after: float | None = None, before: float | None = None,
                 whole: _Window | None = None) -> None:
        self.log = log
        self.mask = window(log, after, before)
        self.empty = not self.mask.any()
        self.full = after is None and before is None  # the mask is all True
        self.whole = whole

    def rows(self, series: np.ndarray) -> np.ndarray:
        """The valid rows of `series` inside the window: a C-ordered copy, as indexing with the mask gives."""
        if self.full:  # the same array as series[:n][mask], without the slower boolean gather
            return np.array(series[: self.log.n], order="C")
        return series[: self.log.n][self.mask]

    @cached_property
    def err(self) -> np.ndarray:
        """Position error pos - pos_ref, (k, 3)."""
        if self.whole is not None:
            return self.whole.err[self.mask]
        return self.rows(self.log.pos) - self.rows(self.log.pos_ref)

    @cached_property
    def norm(self) -> np.ndarray:
        """Norm of the position error, (k,)."""
        return np.sqrt((self.err**2).sum(axis=1))

    @cached_property
    def att(self) -> np.ndarray:
        """Attitude error as `attitude_error` gives it, (k, 3)."""
        if self.whole is not None:
            return self.whole.att[self.mask]
        return _wrap(self.rows(self.log.euler) - self.rows(self.log.euler_ref))


class Windows:
    """The metric windows of one log by (after, before), all slicing the whole flight's error arrays.

    Metrics asked through it share their arrays; the values are bit-identical to `metric`'s.
    """

    def __init__(self, log: FlightLog) -> None:
        self.log = log
        self.whole = _Window(log)
        self._by: dict[tuple[float | None, float | None], _Window] = {(None, None): self.whole}

    def get(self, after: float | None = None, before: float | None = None) -> _Window:
        key = (after, before)
        if key not in self._by:
            self._by[key] = _Window(self.log, after, before, whole=self.whole)
        return self._by[key]

    def metric(self, name: str, after: float | None = None, before: float | None = None) -> float:
        return _metric(self.log, name, self.get(after, before))


def metric(log: FlightLog, name: str, after: float | None = None, before: float | None = None) -> float:
    """One metric on the window after <= t < before (whole flight by default). NaN if the window is empty."""
    return _metric(log, name, _Window(log, after, before))


def _metric(log: FlightLog, name: str, w: _Window) -> float:
    """`metric` on the window `w` of `log`; computes only the arrays `name` needs."""
    n = log.n
    t = log.t[:n]
    mask = w.mask
    if name == "crash_time":
        return math.inf if log.crash_time is None else float(log.crash_time)
    if name == "recovery_time":
        return recovery_time(log)
    if w.empty:
        return math.nan
    if name == "rmse_pos":
        return float(np.sqrt(np.mean(w.norm**2)))
    if name == "max_pos_error":
        return float(w.norm.max())
    for i, ax in enumerate("xyz"):
        if name == f"rmse_{ax}":
            return float(np.sqrt(np.mean(w.err[:, i] ** 2)))
        if name == f"max_err_{ax}":
            return float(np.abs(w.err[:, i]).max())
    if name == "rmse_att":
        return float(np.sqrt(np.mean((w.att**2).sum(axis=1))))
    for i, ax in enumerate(("roll", "pitch", "yaw")):
        if name == f"rmse_{ax}":
            return float(np.sqrt(np.mean(w.att[:, i] ** 2)))
    if name == "max_att_error":
        return float(np.sqrt((w.att**2).sum(axis=1)).max())
    if name == "max_yaw_error":
        return float(np.abs(w.att[:, 2]).max())
    if name == "max_tilt":
        q = w.rows(log.quat)
        c = np.clip(1.0 - 2.0 * (q[:, 1] ** 2 + q[:, 2] ** 2), -1.0, 1.0)
        return float(np.arccos(c).max())
    if name == "peak_omega_cmd":
        return float(w.rows(log.omega_cmd).max())
    if name == "saturation_fraction":
        return float(w.rows(log.saturated).mean())
    if name == "control_effort":
        dt = float(np.median(np.diff(t))) if n > 1 else 0.0
        return float((w.rows(log.omega_act) ** 2).sum() * dt)
    if name == "chattering_index":
        m = w.rows(log.wrench_cmd)[:, 1:]
        span = float(t[mask][-1] - t[mask][0]) if mask.sum() > 1 else 0.0
        return float(np.abs(np.diff(m, axis=0)).sum() / span) if span > 0 else 0.0
    raise KeyError(name)


def recovery_time(log: FlightLog, band: float = RECOVERY_BAND) -> float:
    """Seconds after the fault onset until the position error stays below `band` (inf if never)."""
    if log.fault_onset is None:
        return math.nan
    n = log.n
    t = log.t[:n]
    post = t >= log.fault_onset
    if not post.any() or log.crash_time is not None:
        return math.inf
    norm = np.linalg.norm(log.pos[:n] - log.pos_ref[:n], axis=1)
    bad = np.nonzero(post & (norm >= band))[0]
    if bad.size == 0:
        return 0.0
    last = bad[-1]
    if last == n - 1:
        return math.inf
    return float(t[last + 1] - log.fault_onset)


@dataclass
class Summary:
    """The headline numbers of one flight, as `qsmc run` prints them."""

    rows: list[tuple[str, str, str, str]]  # (quantity, whole flight, before fault, after fault)
    crashed: bool
    crash_time: float | None
    crash_reason: str | None
    peak_omega_cmd: float


def summarize(log: FlightLog, windows: Windows | None = None) -> Summary:
    """The table `qsmc run` prints: each quantity on the whole flight, before and after the fault onset.

    `windows`: where the metrics come from; by default `Windows(log)` (batch, on the log in memory); a long
    flight gives its `running.RunningMetrics` (then `log` needs only the flight's crash and onset)."""
    onset = log.fault_onset
    windows = windows or Windows(log)  # the error arrays are computed once, on the whole flight, for the whole table
    def fmt(v: float) -> str:
        return "-" if math.isnan(v) else f"{v:.4f}"
    rows = []
    for label, name in (("RMSE x [m]", "rmse_x"), ("RMSE y [m]", "rmse_y"), ("RMSE z [m]", "rmse_z"),
                        ("RMSE |p| [m]", "rmse_pos"), ("max |e_x| [m]", "max_err_x"), ("max |e_y| [m]", "max_err_y"),
                        ("max |e_z| [m]", "max_err_z"), ("max |p| error [m]", "max_pos_error"),
                        ("RMSE attitude [rad]", "rmse_att")):
        whole = windows.metric(name)
        pre = windows.metric(name, before=onset) if onset is not None else math.nan
        post = windows.metric(name, after=onset) if onset is not None else math.nan
        rows.append((label, fmt(whole), fmt(pre), fmt(post)))
    return Summary(rows, log.crash_time is not None, log.crash_time, log.crash_reason,
                   windows.metric("peak_omega_cmd"))


@dataclass
class AssertionResult:
    text: str  # e.g. "max_pos_error[t >= 45 s] < 0.1"
    value: float
    passed: bool


def check_assertions(log: FlightLog, assertions: list[dict], windows: Windows | None = None) -> list[AssertionResult]:
    """Each assertion checked on `log` (metrics from `windows`, by default `Windows(log)`: see `summarize`)."""
    out = []
    windows = windows or Windows(log)  # assertions share the error arrays
    for a in assertions:
        window = []
        if a["after"] is not None:
            window.append(f"t >= {a['after']:g} s")
        if a["before"] is not None:
            window.append(f"t < {a['before']:g} s")
        w = f"[{', '.join(window)}]" if window else ""
        if a["metric"] == "crashed":
            crashed = log.crash_time is not None
            where = f" at t = {log.crash_time:.3f} s" if crashed else ""
            out.append(AssertionResult(f"crashed == {str(a['equals']).lower()} (crashed: {'yes' + where if crashed else 'no'})",
                                       float(crashed), crashed == a["equals"]))
            continue
        v = windows.metric(a["metric"], a["after"], a["before"])
        ok = not math.isnan(v)
        parts = []
        if a["below"] is not None:
            ok = ok and v < a["below"]
            parts.append(f"< {a['below']:g}")
        if a["above"] is not None:
            ok = ok and v > a["above"]
            parts.append(f"> {a['above']:g}")
        out.append(AssertionResult(f"{a['metric']}{w} {' and '.join(parts)}", v, ok))
    return out
