"""Flight metrics computed from a FlightLog, and scenario assertions checked against them.

One place for what the metrics mean, used alike by ``qsmc run``'s summary, the scenario's assertions
and ``qsmc compare``: the `Settings` of a scenario's ``metrics:`` section, the named windows of
`spans` (whole flight, tracking, pre-fault, post-fault), `recovery` and `lost_time`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache, cached_property
from typing import TYPE_CHECKING

import numpy as np

from .config import DETECTOR_METRICS
from .flightlog import FlightLog

if TYPE_CHECKING:
    from .config import ScenarioConfig



@dataclass(frozen=True)
class Settings:
    """How a scenario's metrics are defined: its ``metrics:`` section, and where its windows end."""

    settle: float  # s: end of the take-off; the tracking and pre-fault windows start here
    recovery_band: float  # m: recovered when |e_p| stays below this ...
    recovery_hold: float  # s: ... from some time after the onset until the end, for at least this long
    lost_band: float  # m: "lost control" when |e_p| first exceeds this after settle
    onset: float = 40.0  # s: faults.onset, where pre-fault ends and post-fault starts
    has_fault: bool = True  # a rotor fault is injected (else the windows split at the onset without the names)
    duration: float | None = None  # s: the planned end; a window up to it runs past an earlier crash

    @classmethod
    def of(cls, cfg: ScenarioConfig) -> Settings:
        """The settings of a validated scenario's cfg (its `metrics` section, the fault onset, the duration)."""
        m, f = cfg.metrics, cfg.faults
        return cls(m.settle, m.recovery.band, m.recovery.hold, m.lost_band, f.onset, bool(f.rotor_speed or f.rotors),
                   cfg.duration)


@cache
def default_settings() -> Settings:
    """The settings of a scenario that sets nothing (the schema's defaults, so they live in one place)."""
    from . import scenario

    return Settings.of(scenario.loads("{}", "<defaults>").cfg)


@dataclass(frozen=True)
class Span:
    """A named metric window after <= t < before (None: open)."""

    key: str  # "whole", "tracking", "pre", "post"
    name: str  # "whole flight", "tracking", "pre-fault", "post-fault"
    after: float | None
    before: float | None
    range: str  # "t ≥ 10 s", "10–40 s", ""

    @property
    def label(self) -> str:
        """e.g. "pre-fault 10–40 s": how every table names it."""
        return f"{self.name} {self.range}".strip()


def spans(settings: Settings) -> dict[str, Span]:
    """The metric windows of a scenario, by key; every table and the README name them this way.

    whole: the whole flight; tracking: t ≥ settle (after the take-off); pre-fault: settle ≤ t < onset;
    post-fault: t ≥ onset. Without a fault the last two keep their times but not their names.
    """
    s, on = settings.settle, settings.onset
    pre, post = ("pre-fault", "post-fault") if settings.has_fault else ("before onset", "after onset")
    return {
        "whole": Span("whole", "whole flight", None, None, ""),
        "tracking": Span("tracking", "tracking", s, None, f"t ≥ {s:g} s"),
        "pre": Span("pre", pre, s, on, f"{s:g}–{on:g} s"),
        "post": Span("post", post, on, None, f"t ≥ {on:g} s"),
    }


def incomplete(log: FlightLog, before: float | None, settings: Settings | None = None) -> bool:
    """True if the flight crashed before the window ending at `before` (None: the planned end) was flown."""
    if log.crash_time is None:
        return False
    end = before if before is not None else (settings.duration if settings and settings.duration else math.inf)
    return log.crash_time < end


def crash_note(log: FlightLog) -> str:
    return f"crashed at t = {log.crash_time:.3f} s, window incomplete"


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

    def __init__(self, log: FlightLog, settings: Settings | None = None) -> None:
        self.log = log
        self.settings = settings
        self.whole = _Window(log)
        self._by: dict[tuple[float | None, float | None], _Window] = {(None, None): self.whole}

    def get(self, after: float | None = None, before: float | None = None) -> _Window:
        key = (after, before)
        if key not in self._by:
            self._by[key] = _Window(self.log, after, before, whole=self.whole)
        return self._by[key]

    def metric(self, name: str, after: float | None = None, before: float | None = None) -> float:
        return _metric(self.log, name, self.get(after, before), self.settings)

    def recovery(self) -> Recovery:
        return recovery(self.log, self.settings)


def metric(log: FlightLog, name: str, after: float | None = None, before: float | None = None,
           settings: Settings | None = None) -> float:
    """One metric on the window after <= t < before (whole flight by default). NaN if the window is empty.

    recovery_time ignores the window (it starts at the fault onset) and takes the band and hold of `settings`.
    """
    return _metric(log, name, _Window(log, after, before), settings)


def _metric(log: FlightLog, name: str, w: _Window, settings: Settings | None = None) -> float:
    """`metric` on the window `w` of `log`; computes only the arrays `name` needs.

    A diverged flight's values overflow to inf (or nan for inf - inf): that is the metric's value, so
    NumPy is told not to warn about it.
    """
    with np.errstate(over="ignore", invalid="ignore"):
        return _metric_of(log, name, w, settings)


def detector_metric(name: str, decision: tuple[float, float], onset: float | None) -> float:
    """One of DETECTOR_METRICS from the (t, rotor) of `detection`: detection_delay is t - onset (negative: a false
    alarm before the fault; nan without a fault or a detector; inf if it never decided)."""
    if name == "detection_delay":
        return decision[0] - onset if onset is not None else math.nan
    return decision[0] if name == "detection_time" else decision[1]


def detection(log: FlightLog) -> tuple[float, float]:
    """The detector's decision (qsmc/fdi.py, latched): (t, rotor), t in s and the rotor it declared faulty
    (1-4) in its first row; (inf, 0) if it never decided; (nan, nan) if the flight had no detector."""
    names = log.telemetry_names
    if "fdi_detected" not in names:
        return math.nan, math.nan
    hit = np.flatnonzero(log.telemetry[: log.n, names.index("fdi_detected")] > 0.5)
    if not hit.size:
        return math.inf, 0.0
    i = int(hit[0])
    return float(log.t[i]), float(log.telemetry[i, names.index("fdi_rotor")])


def _detection_text(log: FlightLog, name: str, v: float) -> str:
    if math.isnan(v):
        return "no detector in this flight (detector.kind: none)"
    if (name != "isolated_rotor" and math.isinf(v)) or (name == "isolated_rotor" and v == 0):
        return "the detector never decided"
    if name == "isolated_rotor":
        return f"rotor {v:g}"
    if name == "detection_delay":
        return f"{v * 1e3:.0f} ms" + (" (before the fault: a false alarm)" if v < 0 else "")
    on = log.fault_onset
    return f"{v:.3f} s" + ("" if on is None else f", {(v - on) * 1e3:+.0f} ms from the fault onset")


def _metric_of(log: FlightLog, name: str, w: _Window, settings: Settings | None) -> float:
    n = log.n
    t = log.t[:n]
    mask = w.mask
    if name == "crash_time":
        return math.inf if log.crash_time is None else float(log.crash_time)
    if name in DETECTOR_METRICS:  # the whole flight's: the decision is latched
        return detector_metric(name, detection(log), log.fault_onset)
    if name == "recovery_time":
        return recovery_time(log, settings)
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


@dataclass(frozen=True)
class Recovery:
    """Whether and when the position error came back into the band after the fault onset, to stay."""

    time: float  # s after the onset; inf if not recovered, nan if there is no fault
    status: str  # "recovered", "not recovered", "crashed", "no fault"
    detail: str  # why, in words

    def __str__(self) -> str:
        if self.status == "recovered":
            return f"{self.time:.2f} s after the onset ({self.detail})"
        return self.status if not self.detail else f"{self.status} ({self.detail})"


def recovery(log: FlightLog, settings: Settings | None = None) -> Recovery:
    """Recovery after the fault onset: the first time t_r >= onset from which |e_p| < band until the end.

    Recovered (time t_r - onset) only if that last stretch in the band lasts at least `recovery_hold`:
    a flight that ends inside the hold, that ends out of the band, or that crashed, is not recovered.
    """
    st = settings or default_settings()
    band, hold = st.recovery_band, st.recovery_hold
    if log.fault_onset is None:
        return Recovery(math.nan, "no fault", "")
    if log.crash_time is not None:
        return Recovery(math.inf, "crashed", f"at t = {log.crash_time:.3f} s")
    n = log.n
    t = log.t[:n]
    post = t >= log.fault_onset
    if not post.any():
        return Recovery(math.inf, "not recovered", "the flight ends before the fault")
    with np.errstate(over="ignore", invalid="ignore"):
        norm = np.sqrt(((log.pos[:n] - log.pos_ref[:n]) ** 2).sum(axis=1))
    bad = np.nonzero(post & ~(norm < band))[0]
    end = float(t[-1])
    if bad.size and bad[-1] == n - 1:
        return Recovery(math.inf, "not recovered", f"‖e_p‖ ≥ {band:g} m at the end")
    start = float(t[bad[-1] + 1]) if bad.size else float(t[post][0])
    if end - start < hold:
        return Recovery(math.inf, "not recovered", f"‖e_p‖ < {band:g} m only for the last {end - start:.2f} s, "
                        f"less than the {hold:g} s hold")
    return Recovery(start - log.fault_onset if bad.size else 0.0, "recovered",
                    f"‖e_p‖ < {band:g} m from then to the end, {end - start:.1f} s" if bad.size else
                    f"‖e_p‖ < {band:g} m throughout, {end - start:.1f} s")


def recovery_time(log: FlightLog, settings: Settings | None = None) -> float:
    """Seconds after the fault onset until |e_p| stays in the band (see `recovery`); inf if not, nan if no fault."""
    return recovery(log, settings).time


def recovered_time(log: FlightLog, settings: Settings | None = None) -> float:
    """The time (s, not after the onset) from which the flight stays in the recovery band (`recovery`); inf if it
    did not recover, nan without a fault."""
    r = recovery(log, settings)
    return r.time if log.fault_onset is None or not math.isfinite(r.time) else log.fault_onset + r.time


def lost_time(log: FlightLog, settings: Settings | None = None, norm: np.ndarray | None = None) -> float:
    """First t >= settle at which |e_p| > lost_band, or the crash; inf if never (`norm`: |e_p| if known)."""
    st = settings or default_settings()
    n = log.n
    t = log.t[:n]
    if norm is None:
        with np.errstate(over="ignore", invalid="ignore"):
            norm = np.sqrt(((log.pos[:n] - log.pos_ref[:n]) ** 2).sum(axis=1))
    bad = np.nonzero((t >= st.settle) & ~(norm <= st.lost_band))[0]
    first = float(t[bad[0]]) if bad.size else math.inf
    return min(first, math.inf if log.crash_time is None else float(log.crash_time))


SUMMARY_ROWS = (("RMSE x [m]", "rmse_x"), ("RMSE y [m]", "rmse_y"), ("RMSE z [m]", "rmse_z"),
                ("RMSE |p| [m]", "rmse_pos"), ("max |e_x| [m]", "max_err_x"), ("max |e_y| [m]", "max_err_y"),
                ("max |e_z| [m]", "max_err_z"), ("max |p| error [m]", "max_pos_error"),
                ("RMSE attitude [rad]", "rmse_att"))


@dataclass
class Summary:
    """The headline numbers of one flight, as `qsmc run` prints them."""

    windows: list[Span]  # the columns: whole flight, tracking, pre-fault, post-fault
    rows: list[tuple[str, ...]]  # (quantity, one cell per window); "crashed" if the window was not reached
    incomplete: list[str]  # keys of the windows that run past the crash (their cells are marked †)
    crashed: bool
    crash_time: float | None
    crash_reason: str | None
    peak_omega_cmd: float
    recovery: Recovery
    settings: Settings


def summarize(log: FlightLog, settings: Settings | None = None, windows: Windows | None = None) -> Summary:
    """The table `qsmc run` prints: each quantity on each named window (`spans`).

    `windows`: where the metrics come from; by default `Windows(log, settings)` (batch, on the log in memory); a
    long flight gives its `running.RunningMetrics` (then `log` needs only the flight's crash and onset)."""
    st = settings or default_settings()
    windows = windows or Windows(log, st)  # the error arrays are computed once, on the whole flight, for the whole table
    cols = list(spans(st).values())
    late = [w.key for w in cols if incomplete(log, w.before, st)]

    def cell(name: str, w: Span) -> str:
        v = windows.metric(name, w.after, w.before)
        if math.isnan(v):
            return "crashed" if w.key in late else "-"
        return f"{v:.4f}" + ("†" if w.key in late else "")

    rows = [(label, *(cell(name, w) for w in cols)) for label, name in SUMMARY_ROWS]
    return Summary(cols, rows, late, log.crash_time is not None, log.crash_time, log.crash_reason,
                   windows.metric("peak_omega_cmd"), windows.recovery(), st)


@dataclass
class AssertionResult:
    text: str  # e.g. "max_pos_error[t >= 45 s] < 0.1"
    value: float
    passed: bool
    measured: str = ""  # what was measured, in words: "0.1234", "not recovered (...)", "crashed at t = ..."


def applies(a: dict, controller: str) -> bool:
    """Does a per-flight assertion apply to a flight of `controller` (a kind, or a user's controller's name)?

    Without ``controller:`` (or with ``any``) it applies to whatever flies; with a kind, only to that kind.
    """
    return a["controller"] in (None, "any", controller)


def window_text(a: dict) -> str:
    window = []
    if a["after"] is not None:
        window.append(f"t >= {a['after']:g} s")
    if a["before"] is not None:
        window.append(f"t < {a['before']:g} s")
    return f"[{', '.join(window)}]" if window else ""


def _num(v: float) -> str:
    return f"{v:.4g}"


def evaluate(log: FlightLog, a: dict, settings: Settings | None = None, windows: Windows | None = None,
             text: str | None = None) -> AssertionResult:
    """Check one assertion with a bound (below / above, or equals for crashed) on the flight of `log`.

    A window that runs past a crash fails: the metric was not measured on the whole window.
    """
    st = settings or default_settings()
    windows = windows or Windows(log, st)
    crashed = log.crash_time is not None
    if a["metric"] == "crashed":
        where = f" at t = {log.crash_time:.3f} s" if crashed else ""
        said = "yes" + where if crashed else "no"
        return AssertionResult(text or f"crashed == {str(a['equals']).lower()} (crashed: {said})", float(crashed),
                               crashed == a["equals"], said)
    parts = []
    if a["below"] is not None:
        parts.append(f"< {a['below']:g}")
    if a["above"] is not None:
        parts.append(f"> {a['above']:g}")
    text = text or f"{a['metric']}{window_text(a)} {' and '.join(parts)}"
    name = a["metric"]
    if name == "recovery_time":
        r = windows.recovery()
        v, measured = r.time, str(r)
    elif name in DETECTOR_METRICS:  # a decision before a crash counts: the flight up to it was flown
        v = windows.metric(name)
        measured = _detection_text(log, name, v)
    else:
        v = windows.metric(name, a["after"], a["before"])
        measured = "no data in the window (it starts after the flight ends)" if math.isnan(v) else _num(v)
        if name != "crash_time" and incomplete(log, a["before"], st):
            over = "" if math.isnan(v) else f"; {_num(v)} over the part flown"
            return AssertionResult(text, v, False, f"{crash_note(log)}{over}")
    ok = not math.isnan(v)
    if a["below"] is not None:
        ok = ok and v < a["below"]
    if a["above"] is not None:
        ok = ok and v > a["above"]
    return AssertionResult(text, v, ok, measured)


def check_assertions(log: FlightLog, assertions: list[dict], settings: Settings | None = None,
                     windows: Windows | None = None) -> list[AssertionResult]:
    """Check `assertions` (already chosen with `applies`) on the flight of `log` (metrics from `windows`, by
    default `Windows(log, settings)`: see `summarize`)."""
    st = settings or default_settings()
    windows = windows or Windows(log, st)  # assertions share the error arrays
    return [evaluate(log, a, st, windows) for a in assertions]
