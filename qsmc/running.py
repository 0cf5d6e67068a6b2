"""Flight metrics accumulated chunk by chunk: `metrics.metric` for a flight whose log is never whole in memory.

A long flight (docs/long_flights.md) streams its log in chunks of consecutive rows. Its metric windows
(the summary's whole flight, before and after the fault onset, and each assertion's `after`/`before`) are known
before it flies, so `RunningMetrics` keeps, per window, the sums, maxima and counts each metric of
`metrics._metric` needs, and gives the same definitions at the end. Maxima, minima and counts are exact;
means are sums of per-chunk numpy sums added with `math.fsum`, so they agree with the batch values of
`metrics.metric` on the same flight to about 1e-15 relative (tests/test_running.py checks 1e-12 on real
flights split into odd chunks). Flights that fit in memory keep the batch metrics, bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from . import metrics
from .flightlog import FlightLog

Window = tuple[float | None, float | None]  # (after, before): after <= t < before


def _max(a: float, b: float) -> float:
    """The larger, NaN if either is (as numpy's max over both chunks would give)."""
    return float(np.maximum(a, b))


class _Stats:
    """The sums, maxima and counts of some consecutive rows of one chunk (all of them, or a window's)."""

    def __init__(self, c: _Chunk, m: np.ndarray | None) -> None:
        pick = (lambda a: a) if m is None else (lambda a: a[m])  # noqa: E731
        t = pick(c.t)
        err, norm, att = pick(c.err), pick(c.norm), pick(c.att)
        self.n = len(t)
        self.t_first, self.t_last = float(t[0]), float(t[-1])
        sums = {"norm2": float(np.sum(norm**2))}
        mx = {"norm": float(norm.max())}
        e2 = err**2
        for i, ax in enumerate("xyz"):
            sums[f"{ax}2"] = float(np.sum(e2[:, i]))
            mx[ax] = float(np.abs(err[:, i]).max())
        att2 = att**2
        sums["att2"] = float(np.sum(att2.sum(axis=1)))
        for i, ang in enumerate(("roll", "pitch", "yaw")):
            sums[f"{ang}2"] = float(np.sum(att2[:, i]))
        mx["att"] = float(np.sqrt(att2.sum(axis=1)).max())
        mx["yaw"] = float(np.abs(att[:, 2]).max())
        q = pick(c.log.quat)
        cos = np.clip(1.0 - 2.0 * (q[:, 1] ** 2 + q[:, 2] ** 2), -1.0, 1.0)
        mx["tilt"] = float(np.arccos(cos).max())
        mx["omega_cmd"] = float(pick(c.log.omega_cmd).max())
        sums["sat"] = float(np.count_nonzero(pick(c.log.saturated)))
        sums["effort"] = float((pick(c.log.omega_act) ** 2).sum())
        moments = pick(c.log.wrench_cmd)[:, 1:]
        sums["chatter"] = float(np.abs(np.diff(moments, axis=0)).sum())
        self.first_moment, self.last_moment = moments[0].copy(), moments[-1].copy()
        self.sums, self.max = sums, mx


class _WindowSums:
    """Everything `metrics._metric` needs of one window, for the rows seen so far."""

    def __init__(self, after: float | None, before: float | None) -> None:
        self.after, self.before = after, before
        self.n = 0
        self.sums: dict[str, list[float]] = {k: [] for k in (
            "norm2", "x2", "y2", "z2", "att2", "roll2", "pitch2", "yaw2", "sat", "effort", "chatter")}
        self.max = dict.fromkeys(("norm", "x", "y", "z", "att", "yaw", "tilt", "omega_cmd"), -math.inf)
        self.t_first = self.t_last = math.nan
        self.last_moment: np.ndarray | None = None  # wrench_cmd[1:] of the window's last row (for the diff)

    def add(self, c: _Chunk) -> None:
        t = c.t
        if self.after is None and self.before is None:
            st = c.whole()
        else:  # most chunks lie wholly inside or outside a window: then no rows are gathered
            lo = self.after is None or t[0] >= self.after
            hi = self.before is None or t[-1] < self.before
            if lo and hi:  # t increases: every row is inside
                st = c.whole()
            else:
                m = np.ones(len(t), dtype=bool)
                if self.after is not None:
                    m &= t >= self.after
                if self.before is not None:
                    m &= t < self.before
                if not m.any():
                    return
                st = _Stats(c, m)
        for k, v in st.sums.items():
            self.sums[k].append(v)
        for k, v in st.max.items():
            self.max[k] = _max(self.max[k], v)
        if self.last_moment is not None:  # the step from the window's previous row to this chunk's first
            self.sums["chatter"].append(float(np.abs(st.first_moment - self.last_moment).sum()))
        self.last_moment = st.last_moment
        if self.n == 0:
            self.t_first = st.t_first
        self.t_last = st.t_last
        self.n += st.n

    def total(self, key: str) -> float:
        return math.fsum(self.sums[key])


class _Chunk:
    """The error arrays of one chunk, computed once for every window (as metrics._Window does)."""

    def __init__(self, log: FlightLog) -> None:
        n = log.n
        self.log = log
        self.t = log.t[:n]
        self.err = log.pos[:n] - log.pos_ref[:n]
        self.norm = np.sqrt((self.err**2).sum(axis=1))
        self.att = metrics._wrap(log.euler[:n] - log.euler_ref[:n])
        self._whole: _Stats | None = None

    def whole(self) -> _Stats:
        """The stats of all its rows, computed once for every window that holds the whole chunk."""
        if self._whole is None:
            self._whole = _Stats(self, None)
        return self._whole


class RunningMetrics:
    """`metrics.metric(log, name, after, before)` for the windows given up front, fed chunk by chunk.

    Feed consecutive chunks (FlightLogs of consecutive rows, each with its own `n`) with `add`, then call
    `finish` with the flight's end; `metric` answers for the windows given to the constructor (and any metric
    that needs no window). It has the interface of `metrics.Windows`, so `metrics.summarize` and
    `metrics.check_assertions` take it in place of the batch windows.
    """

    def __init__(self, windows: Iterable[Window], fault_onset: float | None,
                 settings: metrics.Settings | None = None) -> None:
        self._windows: dict[Window, _WindowSums] = {}
        for w in [(None, None), *windows]:
            if w not in self._windows:
                self._windows[w] = _WindowSums(*w)
        self.settings = settings or metrics.default_settings()
        self.fault_onset, self.band = fault_onset, self.settings.recovery_band
        self.n = 0
        self._dt_counts: dict[float, int] = {}  # the time steps between rows, for the median of control_effort
        self._t_prev: float | None = None
        self._last_bad = -1  # the last row after the onset whose error is not below `band`
        self._t_after_bad = math.nan  # t of the row after it
        self._post = False  # a row at or after the onset was seen
        self._t_post = math.nan  # t of the first such row
        self.crash_time: float | None = None
        self.finished = False
        self._detection = (math.nan, math.nan)  # metrics.detection's (t, rotor), found in the first chunk with it

    def add(self, log: FlightLog) -> None:
        if log.n == 0:
            return
        c = _Chunk(log)
        for w in self._windows.values():
            w.add(c)
        t = c.t
        steps = np.diff(t) if self._t_prev is None else np.diff(np.concatenate(([self._t_prev], t)))
        for v, k in zip(*np.unique(steps, return_counts=True)):
            self._dt_counts[float(v)] = self._dt_counts.get(float(v), 0) + int(k)
        if self.fault_onset is not None:
            post = t >= self.fault_onset
            if self._last_bad == self.n - 1 and self._last_bad >= 0:  # the row after the previous chunk's last
                self._t_after_bad = float(t[0])
            bad = np.nonzero(post & ~(c.norm < self.band))[0]
            if bad.size:
                last = int(bad[-1])
                self._last_bad = self.n + last
                self._t_after_bad = float(t[last + 1]) if last + 1 < len(t) else math.nan
            if not self._post and post.any():
                self._post, self._t_post = True, float(t[np.argmax(post)])
        if math.isnan(self._detection[0]) or math.isinf(self._detection[0]):
            found = metrics.detection(log)  # nan without a detector; inf until the decision's chunk
            if not math.isnan(found[0]):
                self._detection = found
        self._t_prev = float(t[-1])
        self.n += len(t)

    def finish(self, crash_time: float | None) -> None:
        self.crash_time = crash_time
        self.finished = True

    def _dt(self) -> float:
        """np.median(np.diff(t)) of the whole flight, from the counts of each distinct time step."""
        total = sum(self._dt_counts.values())
        if total == 0:
            return 0.0
        values = sorted(self._dt_counts)
        wanted = [(total - 1) // 2, total // 2]  # the middle one, or the two middle ones
        found, seen = [], 0
        for v in values:
            seen += self._dt_counts[v]
            while wanted and wanted[0] < seen:
                found.append(v)
                wanted.pop(0)
        return found[0] if found[0] == found[1] else (found[0] + found[1]) / 2.0

    def recovery(self) -> metrics.Recovery:
        """metrics.recovery of the flight (its band and hold from the settings)."""
        band, hold = self.band, self.settings.recovery_hold
        if self.fault_onset is None:
            return metrics.Recovery(math.nan, "no fault", "")
        if self.crash_time is not None:
            return metrics.Recovery(math.inf, "crashed", f"at t = {self.crash_time:.3f} s")
        if not self._post:
            return metrics.Recovery(math.inf, "not recovered", "the flight ends before the fault")
        bad = self._last_bad >= 0
        if bad and self._last_bad == self.n - 1:
            return metrics.Recovery(math.inf, "not recovered", f"‖e_p‖ ≥ {band:g} m at the end")
        end = float(self._t_prev)
        start = self._t_after_bad if bad else self._t_post
        if end - start < hold:
            return metrics.Recovery(math.inf, "not recovered", f"‖e_p‖ < {band:g} m only for the last "
                                    f"{end - start:.2f} s, less than the {hold:g} s hold")
        return metrics.Recovery(start - self.fault_onset if bad else 0.0, "recovered",
                                f"‖e_p‖ < {band:g} m from then to the end, {end - start:.1f} s" if bad else
                                f"‖e_p‖ < {band:g} m throughout, {end - start:.1f} s")

    def recovery_time(self) -> float:
        return self.recovery().time

    def metric(self, name: str, after: float | None = None, before: float | None = None) -> float:
        if name == "crash_time":
            return math.inf if self.crash_time is None else float(self.crash_time)
        if name == "recovery_time":
            return self.recovery_time()
        if name in metrics.DETECTOR_METRICS:
            return metrics.detector_metric(name, self._detection, self.fault_onset)
        w = self._windows.get((after, before))
        if w is None:
            raise KeyError(f"window after={after} before={before} was not declared before the flight")
        if w.n == 0:
            return math.nan
        n, mx = w.n, w.max
        rms = lambda key: math.sqrt(w.total(key) / n)  # noqa: E731
        if name == "rmse_pos":
            return rms("norm2")
        if name == "max_pos_error":
            return mx["norm"]
        for ax in "xyz":
            if name == f"rmse_{ax}":
                return rms(f"{ax}2")
            if name == f"max_err_{ax}":
                return mx[ax]
        if name == "rmse_att":
            return rms("att2")
        for ang in ("roll", "pitch", "yaw"):
            if name == f"rmse_{ang}":
                return rms(f"{ang}2")
        simple = {"max_att_error": "att", "max_yaw_error": "yaw", "max_tilt": "tilt", "peak_omega_cmd": "omega_cmd"}
        if name in simple:
            return mx[simple[name]]
        if name == "saturation_fraction":
            return w.total("sat") / n
        if name == "control_effort":
            return w.total("effort") * (self._dt() if self.n > 1 else 0.0)
        if name == "chattering_index":
            span = w.t_last - w.t_first if n > 1 else 0.0
            return w.total("chatter") / span if span > 0 else 0.0
        raise KeyError(name)


def windows_of(settings: metrics.Settings, assertions: Iterable[dict]) -> list[Window]:
    """The windows a run evaluates, known before it flies: the summary's (`metrics.spans`) and the assertions'."""
    out: list[Window] = [(w.after, w.before) for w in metrics.spans(settings).values()]
    out += [(a["after"], a["before"]) for a in assertions if a["metric"] not in ("crashed", *metrics.DETECTOR_METRICS)]
    return out
