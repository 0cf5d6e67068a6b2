"""``qsmc compare``: fly several controllers on one scenario and put the evidence side by side.

Every controller flies the same scenario (same seed, disturbances, faults, noise) in its own process.
The scenario's ``controller:`` block gives the gains of its own kind; the other kinds take
``compare.gains.<kind>`` (their documented defaults unless the scenario sets them). The result is one
metrics table (Markdown and CSV, `compare_tables`), one .rrd with every flight under ``/<kind>/`` and PNG
figures in the manner of [Z25] Figs. 9-12 (`compare_figures`), and the verdicts of the scenario's assertions: the per-flight
``assertions:`` on every flown controller they apply to (all, or the one ``controller:`` names), and
``compare.assertions``: claims on one controller's flight (below / above, or ``equals`` for
``crashed``) and comparisons (``controller``'s value below / above each listed controller's).

The windows, the recovery and the lost-control time are those of `metrics` (the scenario's
``metrics:`` section), as in ``qsmc run``. In a comparison, a flight that crashed before the end of
the window counts as +inf for that metric (it did not fly the window), except for ``crash_time``
(its crash time) and ``recovery_time`` (inf: not recovered); a claim on such a window fails.
Table cells whose window runs past the crash hold the value over the part flown, marked with †.

This module flies and judges (`run`, `fly`, `table_row`, `check`); the tables and pictures are drawn in
`compare_tables` and `compare_figures`, whose names it re-exports.
"""

from __future__ import annotations

import math
import os
import weakref
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from . import engines, metrics, scenario
from .compare_figures import (  # noqa: F401  (compare.write_figures, compare.COLOURS, ... as before the split)
    COINCIDE, COLOURS, _FIGURES, _Chart, _charts, _coinciding, _draw, _envelope, _limits, write_figures, write_rrd,
)
from .compare_tables import (  # noqa: F401  (compare.COLUMNS, compare.table_markdown, ... as before the split)
    COLUMNS, EXTRA, _cell, _headers, table_csv, table_markdown, table_text, write_tables,
)
from .controllers import registry
from .flightlog import FlightLog
from .scenario import Scenario

if TYPE_CHECKING:
    from .config import ScenarioConfig


@dataclass
class Flight:
    """One controller's flight on the scenario, reduced to what the comparison needs."""

    kind: str
    log: FlightLog  # decimated to output.log_rate_hz, for the .rrd and the figures
    row: dict[str, float]  # COLUMNS + EXTRA, computed on the full-rate log
    truncated: frozenset[str]  # row keys whose window runs past the crash
    values: tuple[float, ...]  # this flight's value for each compare assertion (nan if not involved)
    assertions: list[metrics.AssertionResult]  # the scenario's per-flight assertions for this kind
    gains: dict  # the controller block it flew with
    wall: float  # s, simulation only
    claims: dict[int, metrics.AssertionResult] = field(default_factory=dict)  # compare claims on this flight, by index

    @property
    def crashed(self) -> bool:
        return self.log.crash_time is not None


@dataclass
class Comparison:
    scenario: Scenario
    flights: dict[str, Flight]
    results: list[tuple[str, metrics.AssertionResult]] = field(default_factory=list)  # (who, result)
    skipped: list[str] = field(default_factory=list)
    # the worker processes that flew, kept for write_figures to draw on; ended by close(), write_figures or GC
    engine: engines.LocalEngine | None = field(default=None, init=False, repr=False, compare=False)

    def close(self) -> None:
        """End the worker processes kept from `run` (if any)."""
        if self.engine is not None:
            self.engine.close()
            self.engine = None

    def __getstate__(self) -> dict:
        return {**self.__dict__, "engine": None}  # processes do not travel

    @property
    def cfg(self) -> dict:
        return self.scenario.cfg

    @property
    def onset(self) -> float:
        return self.cfg.faults.onset

    @property
    def has_fault(self) -> bool:
        return bool(self.cfg.faults.rotor_speed or self.cfg.faults.rotors)

    @property
    def passed(self) -> bool:
        """True only if at least one assertion applied and every one held: zero checks is not a pass."""
        return bool(self.results) and all(r.passed for _, r in self.results)

    @property
    def settings(self) -> metrics.Settings:
        return metrics.Settings.of(self.cfg)


# --------------------------------------------------------------------------- flying
def _windowed(log: FlightLog, name: str, after: float | None, before: float | None,
              settings: metrics.Settings | None = None, windows: metrics.Windows | None = None) -> float:
    """A metric for comparisons: +inf if the flight crashed before the end of the window."""
    if name == "crash_time":
        return math.inf if log.crash_time is None else float(log.crash_time)
    if name == "recovery_time":
        return metrics.recovery_time(log, settings)
    if name in metrics.DETECTOR_METRICS:  # a decision before a crash counts
        return metrics.metric(log, name)
    if metrics.incomplete(log, before, settings):
        return math.inf
    return (windows or metrics.Windows(log, settings)).metric(name, after, before)


def table_row(log: FlightLog, cfg: ScenarioConfig,
              windows: metrics.Windows | None = None) -> tuple[dict[str, float], frozenset[str]]:
    """The metrics of one flight for the comparison table (full-rate log)."""
    with np.errstate(over="ignore", invalid="ignore"):  # a diverged flight's values are inf or nan: no warning
        return _table_row(log, cfg, windows)


def _table_row(log: FlightLog, cfg: ScenarioConfig,
               windows: metrics.Windows | None) -> tuple[dict[str, float], frozenset[str]]:
    st = metrics.Settings.of(cfg)
    sp = metrics.spans(st)  # the named windows, as qsmc run's summary has them
    pre, post, track = sp["pre"], sp["post"], sp["tracking"]
    settle, onset, end = st.settle, st.onset, cfg.duration
    crash = log.crash_time
    win = windows or metrics.Windows(log, st)
    m = win.metric
    row = {
        "rmse_pre": m("rmse_pos", pre.after, pre.before), "max_pre": m("max_pos_error", pre.after, pre.before),
        "rmse_post": m("rmse_pos", post.after), "max_post": m("max_pos_error", post.after),
        "rmse_att": m("rmse_att", track.after),
        "crash_time": math.inf if crash is None else float(crash),
        "lost_time": metrics.lost_time(log, st, win.whole.norm),
        "recovery_time": metrics.recovery_time(log, st) if st.has_fault else math.nan,
        "control_effort": m("control_effort"), "chattering_index": m("chattering_index", track.after),
        "saturation_fraction": m("saturation_fraction"),
    }
    late = max(onset, end - 10.0)  # the last 10 s of the flight (after the fault)
    post = win.get(onset + 5.0).att  # as metrics.attitude_error(log, onset + 5.0)
    tail = win.get(late).att
    rms = lambda a: float(np.sqrt(np.mean(a**2))) if a.size else math.nan  # noqa: E731
    mean = lambda a: float(np.mean(a)) if a.size else math.nan  # noqa: E731
    for i, ax in enumerate(("roll", "pitch", "yaw")):
        row[f"rmse_{ax}_post"] = rms(post[:, i])
        row[f"rmse_{ax}_end"] = rms(tail[:, i])
    row["mean_roll_end"], row["mean_pitch_end"] = mean(tail[:, 0]), mean(tail[:, 1])
    row["std_yaw_post"] = float(np.std(post[:, 2])) if len(post) else math.nan
    sel = log.t[: log.n] >= late  # the yaw error the controller sees (measured, noisy) over the last 10 s
    d = log.euler_meas[: log.n][sel][:, 2] - log.euler_ref[: log.n][sel][:, 2]
    row["rmse_yaw_meas_end"] = rms((d + np.pi) % (2.0 * np.pi) - np.pi)
    # attitude ripple: RMS of roll and pitch minus their 0.1 s moving average (content above ~5 Hz,
    # what the eye calls chattering in a plot of the angles, [Z25] Figs. 7, 11)
    sel = log.t[: log.n] >= settle
    rp = log.euler[: log.n][sel][:, :2]
    dt = float(np.median(np.diff(log.t[: log.n]))) if log.n > 1 else 0.0
    w = max(3, int(round(0.1 / dt))) if dt > 0 else 0
    if w and len(rp) > 4 * w:
        kernel = np.ones(w) / w
        smooth = np.stack([np.convolve(rp[:, i], kernel, mode="same") for i in range(2)], axis=1)
        row["att_ripple"] = rms((rp - smooth)[w:-w])
    else:
        row["att_ripple"] = math.nan
    row["peak_omega_cmd"] = m("peak_omega_cmd")
    truncated = set()
    if crash is not None:
        truncated = {"rmse_post", "max_post", "rmse_att", "control_effort", "chattering_index",
                     "saturation_fraction", "att_ripple"}
        if crash < onset:
            truncated |= {"rmse_pre", "max_pre"}
    return row, frozenset(truncated)


def fly(sc: Scenario, kind: str, keep_every: int | None = None) -> Flight:
    """Fly `kind` on `sc` and reduce the flight (runs in a worker process under `run`).

    The returned log keeps every `keep_every`-th row (default: the scenario's output.log_rate_hz).
    """
    from . import sim

    fsc = scenario.for_controller(sc, kind)
    cfg = fsc.cfg
    flown = sim.run(fsc, None)  # the one way to fly: the flight and its own assertions, as `qsmc run` does
    log, wall, own = flown.log, flown.wall_time, flown.assertions
    st = metrics.Settings.of(cfg)
    windows = metrics.Windows(log, st)
    row, truncated = table_row(log, cfg, windows)
    comparisons = cfg.compare.assertions
    values = tuple(_windowed(log, a["metric"], a["after"], a["before"], st, windows)
                   if _is_comparison(a) and kind in (a["controller"], *a["less_than"], *a["greater_than"])
                   else math.nan for a in comparisons)
    claims = {i: metrics.evaluate(log, a, st, windows, text=f"{a['metric']}{_window_text(a)}: {kind} {_bound(a)}")
              for i, a in enumerate(comparisons) if not _is_comparison(a) and a["controller"] == kind}
    every = keep_every or max(1, round(1.0 / (cfg.output.log_rate_hz * cfg.sim.timestep)))
    return Flight(kind, log.decimated(every), row, truncated, values, own,
                  dict(cfg.controller), wall, claims)


def _is_comparison(a: dict) -> bool:
    """A compare assertion between controllers (less_than / greater_than), not a claim on one flight."""
    return bool(a["less_than"] or a["greater_than"])


def _bound(a: dict) -> str:
    if a["metric"] == "crashed":
        return f"== {str(a['equals']).lower()}"
    return " and ".join(([f"< {a['below']:g}"] if a["below"] is not None else []) +
                        ([f"> {a['above']:g}"] if a["above"] is not None else []))


def default_jobs() -> int:
    return max(1, min(4, os.cpu_count() or 1))


# --------------------------------------------------------------------------- worker processes
def _fly_task(item: tuple[Scenario, str, int | None]) -> Flight:
    """`fly` in a worker of the engine (engines.LocalEngine.run's `task`)."""
    sc, kind, keep_every = item
    return fly(sc, kind, keep_every)


def fly_many(items: list[tuple[Scenario, str, int | None]], jobs: int,
             engine: engines.LocalEngine | None = None) -> list[Flight]:
    """`fly` for each (scenario, kind, keep_every), on `engine` (or `jobs` new worker processes, ended at the end;
    in this process if jobs is 1), in the order given."""
    if engine is None and (jobs <= 1 or len(items) <= 1):
        return [fly(*item) for item in items]
    if engine is not None:
        return engine.results(items, _fly_task)
    with engines.LocalEngine(min(jobs, len(items))) as own:
        return own.results(items, _fly_task)


def _kinds(sc: Scenario, kinds: list[str] | None) -> list[str]:
    kinds = list(kinds if kinds is not None else sc.cfg.compare.controllers)
    for k in kinds:
        if k not in registry.names():
            raise ValueError(f"unknown controller kind {k!r}; expected one of {', '.join(registry.names())}")
    if len(set(kinds)) != len(kinds):
        raise ValueError(f"a controller is listed twice: {', '.join(kinds)}")
    return kinds


def run(sc: Scenario, kinds: list[str] | None = None, jobs: int | None = None,
        engine: engines.LocalEngine | None = None, keep_every: int | None = None) -> Comparison:
    """Fly every controller of `kinds` (default: compare.controllers) on `sc`, `jobs` processes at a time.

    The flights are independent and deterministic, so the result does not depend on `jobs`. With more than
    one process they fly on an `engines.LocalEngine` (the worker pool and signal policy of every command),
    which the Comparison keeps for `write_figures`; it ends the workers, as do `Comparison.close` and
    dropping the Comparison. With `engine` they fly on that one (its owner ends it; the Comparison keeps
    none). `keep_every`: as `fly`'s (e.g. a large number when only the rows are wanted).
    """
    kinds = _kinds(sc, kinds)
    jobs = default_jobs() if jobs is None else jobs
    items = [(sc, k, keep_every) for k in kinds]
    if engine is not None:
        flown = fly_many(items, jobs, engine)
        engine = None  # not ours to keep
    elif jobs <= 1 or len(kinds) == 1:
        flown = [fly(*item) for item in items]
    else:
        engine = engines.LocalEngine(min(jobs, len(kinds)))
        try:
            flown = fly_many(items, jobs, engine)
        except BaseException:
            engine.close()
            raise
    comparison = Comparison(sc, {f.kind: f for f in flown})
    if engine is not None:
        comparison.engine = engine
        weakref.finalize(comparison, engine.close)
    check(comparison)
    return comparison


# --------------------------------------------------------------------------- assertions
_window_text = metrics.window_text


def _num(v: float, f: Flight, metric: str = "") -> str:
    if math.isnan(v):
        return "nan"
    if math.isinf(v) and metric == "recovery_time":
        return "crashed" if f.crashed else "not recovered"
    if math.isinf(v) and f.crashed:
        return f"crashed at t = {f.log.crash_time:.2f} s, window incomplete"
    return "inf" if math.isinf(v) else f"{v:.4g}"


def check(c: Comparison) -> None:
    """Fill c.results with every per-flight and comparison verdict, c.skipped with what could not run."""
    c.results, c.skipped = [], []
    for kind, f in c.flights.items():
        c.results.extend((kind, r) for r in f.assertions)
    for a in c.cfg.assertions:
        if a["controller"] not in c.flights and a["controller"] not in (None, "any"):
            c.skipped.append(f"{a['controller']}: {a['metric']}{_window_text(a)} (not flown)")
    for i, a in enumerate(c.cfg.compare.assertions):
        who = a["controller"]
        name = f"{a['metric']}{_window_text(a)}"
        if not _is_comparison(a):  # a claim on one flight, evaluated where it flew
            if who in c.flights:
                r = c.flights[who].claims[i]
                c.results.append(("compare", replace(r, text=f"{r.text}  ({who}: {r.measured})")))
            else:
                c.skipped.append(f"{name}: {who} {_bound(a)} ({who} not flown)")
            continue
        for op, others in (("<", a["less_than"]), (">", a["greater_than"])):
            for other in others:
                if who not in c.flights or other not in c.flights:
                    missing = who if who not in c.flights else other
                    c.skipped.append(f"{name}: {who} {op} {other} ({missing} not flown)")
                    continue
                fw, fo = c.flights[who], c.flights[other]
                v, w = fw.values[i], fo.values[i]
                ok = not (math.isnan(v) or math.isnan(w)) and (v < w if op == "<" else v > w)
                nv, nw = _num(v, fw, a["metric"]), _num(w, fo, a["metric"])
                text = f"{name}: {who} {op} {other}  ({who} {nv}, {other} {nw})"
                c.results.append(("compare", metrics.AssertionResult(text, v, ok, f"{nv} vs {nw}")))
