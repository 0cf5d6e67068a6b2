"""``qsmc compare``'s pictures: PNG figures in the manner of [Z25] Figs. 8-12 (position, attitude and their errors
over time, the 3-D path) and the .rrd with every flight under its own entity path.

The figures are drawn from plain data (`_Chart`, a few thousand points a line), so that the workers of an
`engines.LocalEngine` draw them in parallel; flights that lost control are drawn but do not set the axis
limits, and a line another flight's would hide is drawn again on top, dashed, and named."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Iterator

import numpy as np

from . import engines, output

if TYPE_CHECKING:
    from .compare import Comparison, Flight

COLOURS = ("#4c9be8", "#f28e2b", "#59c26a", "#e15759", "#b07aa1", "#edc948", "#76b7b2", "#ff9da7")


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
                            params=params, lost={k: f.row["lost_time"] for k, f in c.flights.items()},
                            recovered={k: f.log.fault_onset + f.row["recovery_time"] for k, f in c.flights.items()
                                       if f.log.fault_onset is not None and math.isfinite(f.row["recovery_time"])})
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
            drawn = engine.results(list(charts), _draw)
        else:
            drawn = [_draw(ch) for ch in charts]
    finally:
        c.close()
    if not all(drawn):
        print("qsmc compare: matplotlib is not installed (pip install 'qsmc[plots]'); skipping the figures")
        return []
    return [out_dir / f"{prefix}{name}.png" for name in [f[0] for f in _FIGURES] + ["trajectory_3d"]]
