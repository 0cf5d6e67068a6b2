"""``qsmc compare``: fly several controllers on one scenario and put the evidence side by side.

Every controller flies the same scenario (same seed, disturbances, faults, noise) in its own process.
The scenario's ``controller:`` block gives the gains of its own kind; the other kinds take
``compare.gains.<kind>`` (their documented defaults unless the scenario sets them). The result is one
metrics table (Markdown and CSV), one .rrd with every flight under ``/<kind>/``, PNG figures in the
manner of [Z25] Figs. 9-12, and the verdicts of the scenario's assertions: the per-flight
``assertions:`` on every flown controller they apply to (all, or the one ``controller:`` names), and
``compare.assertions``: claims on one controller's flight (below / above, or ``equals`` for
``crashed``) and comparisons (``controller``'s value below / above each listed controller's).

The windows, the recovery and the lost-control time are those of `metrics` (the scenario's
``metrics:`` section), as in ``qsmc run``. In a comparison, a flight that crashed before the end of
the window counts as +inf for that metric (it did not fly the window), except for ``crash_time``
(its crash time) and ``recovery_time`` (inf: not recovered); a claim on such a window fails.
Table cells whose window runs past the crash hold the value over the part flown, marked with †.
"""

from __future__ import annotations

import contextlib
import csv
import io
import math
import os
import weakref
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Iterator

import numpy as np

from . import engines, metrics, output, scenario
from .controllers import registry
from .flightlog import FlightLog
from .scenario import Scenario

if TYPE_CHECKING:
    from .config import ScenarioConfig

# (key, Markdown header, CSV unit); the window words are filled in by _headers
COLUMNS = (
    "rmse_pre", "max_pre", "rmse_post", "max_post", "rmse_att", "crash_time", "lost_time", "recovery_time",
    "control_effort", "chattering_index", "saturation_fraction",
)
EXTRA = ("rmse_roll_post", "rmse_pitch_post", "rmse_yaw_post", "rmse_roll_end", "rmse_pitch_end", "rmse_yaw_end",
         "mean_roll_end", "mean_pitch_end", "std_yaw_post", "rmse_yaw_meas_end", "att_ripple", "peak_omega_cmd")
COLOURS = ("#4c9be8", "#f28e2b", "#59c26a", "#e15759", "#b07aa1", "#edc948", "#76b7b2", "#ff9da7")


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


def _results(engine: engines.LocalEngine, items: list, task) -> list:
    """``task(item)`` for every item on the engine's workers, in the order of `items`; a task's exception is
    raised here, a worker that died twice on an item raises RuntimeError."""
    out: dict[int, object] = {}
    with contextlib.closing(engine.run(items, task=task)) as done:
        for item, result in done:
            if isinstance(result, BaseException):
                raise result
            if isinstance(result, dict) and "error" in result:  # engines.error_row: the worker died twice
                raise RuntimeError(result["error"])
            out[id(item)] = result
    return [out[id(item)] for item in items]


def fly_many(items: list[tuple[Scenario, str, int | None]], jobs: int,
             engine: engines.LocalEngine | None = None) -> list[Flight]:
    """`fly` for each (scenario, kind, keep_every), on `engine` (or `jobs` new worker processes, ended at the end;
    in this process if jobs is 1), in the order given."""
    if engine is None and (jobs <= 1 or len(items) <= 1):
        return [fly(*item) for item in items]
    if engine is not None:
        return _results(engine, items, _fly_task)
    with engines.LocalEngine(min(jobs, len(items))) as own:
        return _results(own, items, _fly_task)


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


# --------------------------------------------------------------------------- table
def _headers(c: Comparison) -> dict[str, str]:
    st = c.settings
    sp = metrics.spans(st)  # the window names of qsmc run's summary
    pre, post, track = sp["pre"].label, sp["post"].label, sp["tracking"].label
    return {
        "rmse_pre": f"RMSE ‖e_p‖ {pre} [m]", "max_pre": f"max ‖e_p‖ {pre} [m]",
        "rmse_post": f"RMSE ‖e_p‖ {post} [m]", "max_post": f"max ‖e_p‖ {post} [m]",
        "rmse_att": f"RMSE attitude {track} [rad]", "crash_time": "crashed",
        "lost_time": f"lost control (‖e_p‖ > {st.lost_band:g} m)",
        "recovery_time": f"recovery (‖e_p‖ < {st.recovery_band:g} m to the end, for ≥ {st.recovery_hold:g} s) [s]",
        "control_effort": "effort ∫Σω² dt [rad²/s]", "chattering_index": f"chattering {track} [N m/s]",
        "saturation_fraction": "saturated [%]",
    }


def _cell(key: str, v: float, truncated: bool, has_fault: bool) -> str:
    dag = "†" if truncated else ""
    if key == "crash_time":
        return "no" if math.isinf(v) else f"t = {v:.2f} s"
    if key == "lost_time":
        return "no" if math.isinf(v) else f"t = {v:.2f} s"
    if key == "recovery_time":
        if not has_fault:
            return "–"
        return "not recovered" if math.isinf(v) else "0 (in band)" if v == 0.0 else f"{v:.2f}"
    if math.isnan(v):
        return "–"
    if key == "control_effort":
        return f"{v:.3e}{dag}"
    if key == "saturation_fraction":
        return f"{100.0 * v:.1f}{dag}"
    if key == "chattering_index":
        return f"{v:.3g}{dag}"
    return f"{v:.4f}{dag}" if abs(v) < 100 else f"{v:.4g}{dag}"


def table_markdown(c: Comparison) -> str:
    heads = _headers(c)
    lines = ["| controller | " + " | ".join(heads[k] for k in COLUMNS) + " |",
             "|---|" + "---:|" * len(COLUMNS)]
    for kind, f in c.flights.items():
        cells = [_cell(k, f.row[k], k in f.truncated, c.has_fault) for k in COLUMNS]
        lines.append(f"| {kind} | " + " | ".join(cells) + " |")
    notes = ["Controllers: " + "; ".join(f"{k} = {registry.get(k).title}" for k in c.flights) + "."]
    if any(f.truncated for f in c.flights.values()):
        notes.append("† over the part flown before the crash.")
    return "\n".join(lines) + "\n" + ("\n" + " ".join(notes) + "\n" if notes else "")


def table_csv(c: Comparison) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    keys = COLUMNS + EXTRA
    w.writerow(("controller", *keys, "crash_reason", "truncated"))
    for kind, f in c.flights.items():
        w.writerow((kind, *(repr(float(f.row[k])) for k in keys), f.log.crash_reason or "",
                    " ".join(sorted(f.truncated))))
    return buf.getvalue()


def table_text(c: Comparison) -> str:
    """The table for a terminal: one row per controller, columns aligned."""
    heads = _headers(c)
    short = {"rmse_pre": "RMSE pre", "max_pre": "max pre", "rmse_post": "RMSE post", "max_post": "max post",
             "rmse_att": "RMSE att", "crash_time": "crashed", "lost_time": "lost ctrl", "recovery_time": "recovery",
             "control_effort": "effort", "chattering_index": "chatter", "saturation_fraction": "sat %"}
    rows = [["controller", *(short[k] for k in COLUMNS)]]
    for kind, f in c.flights.items():
        rows.append([kind, *(_cell(k, f.row[k], k in f.truncated, c.has_fault) for k in COLUMNS)])
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    out = ["  ".join(v.ljust(widths[0]) if i == 0 else v.rjust(widths[i]) for i, v in enumerate(r)) for r in rows]
    legend = "\n".join(f"  {short[k]:<10} {heads[k]}" for k in COLUMNS if short[k] != heads[k])
    notes = "\n  † over the part flown before the crash" if any(f.truncated for f in c.flights.values()) else ""
    return "\n".join(out) + "\n\n" + legend + notes + "\n"


# --------------------------------------------------------------------------- outputs
def write_tables(c: Comparison, out_dir: Path) -> list[Path]:
    paths = []
    for name, text in (("table.md", f"# {c.scenario.name}: qsmc compare\n\n{table_markdown(c)}"),
                       ("table.csv", table_csv(c))):
        p = out_dir / name
        output.write_text(p, text)
        paths.append(p)
    return paths


def write_rrd(c: Comparison, path: Path, name: str | None = None) -> Path:
    """Every flight of `c` in one .rrd, each under /<kind>/; `name` is the recording's (default
    "<scenario>_compare")."""
    from . import rerun_log, sim

    cfg = {k: v for k, v in c.cfg.items() if k not in ("controller", "compare")}
    params = sim.flat_params(cfg)
    for kind, f in c.flights.items():
        params.update(sim.flat_params(f.gains, f"{kind}."))
    with np.errstate(over="ignore", invalid="ignore"):  # a diverged flight's huge values go in as ±inf (float32)
        rerun_log.write_rrd(str(path), {k: f.log for k, f in c.flights.items()},
                            scenario_name=name or f"{c.scenario.name}_compare", scenario_text=c.scenario.text,
                            params=params, lost={k: f.row["lost_time"] for k, f in c.flights.items()})
    return path


def _limits(series: list[np.ndarray], pad: float = 0.08) -> tuple[float, float] | None:
    vals = np.concatenate([np.asarray(s, dtype=float).ravel() for s in series]) if series else np.zeros(0)
    vals = vals[np.isfinite(vals)]
    if not vals.size:
        return None
    lo, hi = float(vals.min()), float(vals.max())
    span = max(hi - lo, 1e-3)
    return lo - pad * span, hi + pad * span


def _envelope(t: np.ndarray, y: np.ndarray, points: int = 1500) -> tuple[np.ndarray, np.ndarray]:
    """At most ~2 `points` samples per column: the min and max of each block, so chattering stays visible."""
    n = len(t)
    k = n // points
    if k < 2:
        return t, y
    m = (n // k) * k
    cols = y.shape[1]
    blocks = np.ascontiguousarray(y[:m].T).reshape(cols, m // k, k)  # reduced along contiguous rows: fast
    env = np.stack([blocks.min(axis=2).T, blocks.max(axis=2).T], axis=1).reshape(-1, cols)
    tb = t[:m].reshape(m // k, k)
    te = np.stack([tb[:, 0], tb[:, -1]], axis=1).reshape(-1)
    return np.concatenate([te, t[m:]]), np.concatenate([env, y[m:]])


@dataclass
class _Chart:
    """One PNG of write_figures as plain data (a few thousand points a line), so a worker process can draw it."""

    path: str
    title: str
    labels: tuple[str, ...]  # y label of each panel; x, y, z of the 3-D path
    lines: list[list[tuple[tuple, dict]]]  # per panel, in drawing order: (Axes.plot arguments, keywords)
    limits: list[tuple[float, float] | None]  # y limits per panel; x, y, z limits of the 3-D path
    fault: float | None = None
    three_d: bool = False
    notes: list[str] = field(default_factory=list)  # per panel, a line written on it ("" for none)


COINCIDE = 0.005  # share of a panel's y span under which two flights' lines are drawn and named as one over another


def _coinciding(lines: list[tuple[tuple, dict]], kinds: list[str], span: float, unit: str = "") -> tuple[list, str]:
    """Lines of flights that another flight's line, drawn later, would hide (within COINCIDE of the panel's span at
    every sample) are drawn again on top, dashed, and the panel says so."""
    series = {k: (a, kw) for (a, kw), k in zip(lines, kinds) if k}
    pairs, extra = [], []
    names = [k for k in kinds if k]
    for i, early in enumerate(names):
        for late in names[i + 1:]:
            (ta, ya), (tb, yb) = series[early][0], series[late][0]
            if len(ya) == len(yb) and len(ya) and np.array_equal(ta, tb):
                d = np.abs(np.asarray(ya, float) - np.asarray(yb, float))
                if np.all(np.isfinite(d)) and d.max() <= COINCIDE * span:
                    pairs.append((early, late, float(d.max())))
                    break
    for early, late, _ in pairs:
        args, kw = series[early]
        extra.append((args, {**kw, "ls": (0, (4, 3)), "label": None, "zorder": 3}))
    note = "; ".join(f"{e} (dashed) lies under {lt} (max difference {d:.2g}{unit})" for e, lt, d in pairs)
    return lines + extra, note


_FIGURES = (
    ("position", "pos", ("x [m]", "y [m]", "z [m]"), "Position"),
    ("position_error", "pos_err", ("e_x [m]", "e_y [m]", "e_z [m]"), "Position error"),
    ("attitude", "att", ("roll [deg]", "pitch [deg]", "yaw [deg]"), "Attitude"),
    ("attitude_error", "att_err", ("e_roll [deg]", "e_pitch [deg]", "e_yaw [deg]"), "Attitude error"),
)


def _charts(c: Comparison, out_dir: Path, prefix: str) -> Iterator[_Chart]:
    """What write_figures draws, computed from the logs of `c`, one chart at a time.

    Flights that lost control are drawn but do not set the axis limits (they would squash the others);
    their legend entry says so.
    """
    settle = c.settings.settle
    fault = c.onset if c.has_fault else None
    flights = list(c.flights.values())
    kept = [f for f in flights if math.isinf(f.row["lost_time"])] or flights
    colour = {f.kind: COLOURS[i % len(COLOURS)] for i, f in enumerate(flights)}

    def label(f: Flight) -> str:
        extra = []
        if f.crashed:
            extra.append(f"crashed at {f.log.crash_time:.1f} s")
        elif not math.isinf(f.row["lost_time"]):
            extra.append(f"lost control at {f.row['lost_time']:.1f} s")
        if f not in kept:
            extra.append("off scale")
        return f"{f.kind}" + (f" ({', '.join(extra)})" if extra else "")

    def series(f: Flight, what: str) -> tuple[np.ndarray, np.ndarray]:
        log = f.log
        if what == "pos":
            return _envelope(log.t, log.pos)
        if what == "pos_err":
            return _envelope(log.t, log.pos - log.pos_ref)
        if what == "att":
            return _envelope(log.t, np.degrees(log.euler))
        d = log.euler - log.euler_ref
        return _envelope(log.t, np.degrees((d + np.pi) % (2.0 * np.pi) - np.pi))

    def path(name: str) -> str:
        return os.path.abspath(out_dir / f"{prefix}{name}.png")  # a worker may run in another directory

    ref = flights[0].log
    ref_env = _envelope(ref.t, ref.pos_ref)
    for fname, what, ylabels, heading in _FIGURES:
        drawn = {f.kind: series(f, what) for f in flights}
        refs = {f.kind: _envelope(f.log.t, np.degrees(f.log.euler_ref)) for f in flights} if what == "att" else {}
        panels, limits, notes = [], [], []
        for i in range(len(ylabels)):
            lines, limit_data, kinds = [], [], []
            if what == "pos":
                lines.append(((ref_env[0], ref_env[1][:, i]), dict(color="black", lw=1.0, ls="--", label="reference")))
                limit_data.append(ref.pos_ref[:, i])
                kinds.append("")
            for f in flights:
                t, y = drawn[f.kind]
                lines.append(((t, y[:, i]), dict(color=colour[f.kind], lw=1.0, label=label(f))))
                kinds.append(f.kind)
                if what == "att":
                    rt, ry = refs[f.kind]
                    lines.append(((rt, ry[:, i]), dict(color=colour[f.kind], lw=0.7, ls=":")))
                    kinds.append("")
                if f.crashed and len(t):
                    lines.append((([t[-1]], [y[-1, i]]), dict(marker="x", color=colour[f.kind], ms=8, mew=2)))
                    kinds.append("")
                if f in kept:
                    sel = t >= (settle if what in ("pos_err", "att_err") else 0.0)
                    limit_data.append(y[sel, i])
            lim = _limits(limit_data)
            unit = ylabels[i].partition("[")[2].rstrip("]")
            lines, note = _coinciding(lines, kinds, (lim[1] - lim[0]) if lim else 0.0, f" {unit}" if unit else "")
            panels.append(lines)
            limits.append(lim)
            notes.append(note)
        title = f"{heading}: {c.scenario.name}" + ("  (dotted: each controller's reference)" if what == "att" else "")
        yield _Chart(path(fname), title, ylabels, panels, limits, fault, notes=notes)

    stride = max(1, len(ref.t) // 3000)  # a 3-D line needs no more points than a PNG can show
    lines = [((ref.pos_ref[::stride, 0], ref.pos_ref[::stride, 1], ref.pos_ref[::stride, 2]),
              dict(color="black", ls="--", lw=1.0, label="reference"))]
    pts = np.concatenate([ref.pos_ref] + [f.log.pos for f in kept])
    lims = [_limits([pts[:, k]]) for k in range(3)]
    for f in flights:
        p3 = np.array(f.log.pos[::stride], dtype=float)
        if f not in kept:  # 3-D axes do not clip: hide what is off scale
            out = np.zeros(len(p3), dtype=bool)
            for k, lim in enumerate(lims):
                if lim is not None:
                    out |= (p3[:, k] < lim[0]) | (p3[:, k] > lim[1])
            p3[out] = np.nan
        lines.append(((p3[:, 0], p3[:, 1], p3[:, 2]), dict(color=colour[f.kind], lw=1.0, label=label(f))))
    yield _Chart(path("trajectory_3d"), f"3-D path: {c.scenario.name}", ("x [m]", "y [m]", "z [m]"), [lines], lims,
                 three_d=True)


def _draw(chart: _Chart) -> bool:
    """Draw `chart` to its PNG; False if matplotlib is not installed."""
    try:
        from matplotlib.figure import Figure
    except ImportError:
        return False
    if chart.three_d:
        fig = Figure(figsize=(7.5, 6.5), dpi=90, layout="constrained")
        ax = fig.add_subplot(projection="3d")
        for args, kw in chart.lines[0]:
            ax.plot(*args, **kw)
        for setter, lim in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), chart.limits):
            if lim is not None:
                setter(*lim)
        ax.set_xlabel(chart.labels[0])
        ax.set_ylabel(chart.labels[1])
        ax.set_zlabel(chart.labels[2])
        ax.set_title(chart.title, fontsize=10)
        ax.legend(fontsize=8, loc="upper left")
    else:
        fig = Figure(figsize=(10, 7.5), dpi=90, layout="constrained")
        axes = fig.subplots(len(chart.lines), 1, sharex=True)
        for i, ax in enumerate(axes):
            for args, kw in chart.lines[i]:
                ax.plot(*args, **kw)
            if chart.limits[i] is not None:
                ax.set_ylim(*chart.limits[i])
            if chart.fault is not None:
                ax.axvline(chart.fault, color="#ff9900", ls="--", lw=1.2, label="fault onset" if i == 0 else None)
            ax.set_ylabel(chart.labels[i])
            ax.grid(True, alpha=0.3)
            if i < len(chart.notes) and chart.notes[i]:
                ax.text(0.01, 0.03, chart.notes[i], transform=ax.transAxes, fontsize=7.5, va="bottom",
                        bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="0.7", alpha=0.85))
        axes[-1].set_xlabel("t [s]")
        axes[0].set_title(chart.title, fontsize=10)
        axes[0].legend(fontsize=8, ncol=3, loc="best")
    with output.atomic(chart.path) as f:  # in a worker process: an OutputError comes back to write_figures
        fig.savefig(f, format="png")
    return True


def write_figures(c: Comparison, out_dir: Path, prefix: str = "",
                  engine: engines.LocalEngine | None = None) -> list[Path]:
    """Figures like [Z25] Figs. 9-12 (and a 3-D path like Fig. 8); [] and a note if matplotlib is missing.

    Drawn on `engine`'s workers, else on those `run` kept (which end here), else in this process.
    """
    charts = _charts(c, out_dir, prefix)
    engine = engine or c.engine
    try:
        if engine is not None:  # each chart to whichever worker is free
            drawn = _results(engine, list(charts), _draw)
        else:
            drawn = [_draw(ch) for ch in charts]
    finally:
        c.close()
    if not all(drawn):
        print("qsmc compare: matplotlib is not installed (pip install 'qsmc[plots]'); skipping the figures")
        return []
    return [out_dir / f"{prefix}{name}.png" for name in [f[0] for f in _FIGURES] + ["trajectory_3d"]]
