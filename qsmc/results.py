"""What a sweep's rows say: the rows as Parquet and CSV, a summary per controller and axis value (success
rate with a 95 % Wilson interval, median and 90th percentile of each metric), the sweep's assertions on
that summary, and envelope figures.

A flight succeeds when it neither crashed nor lost control (its position error never exceeded the
scenario's ``metrics.lost_band`` after ``metrics.settle``). A flight whose row is an error counts as
not successful. Quantiles are empirical (the smallest value with at least the fraction q of the flights
at or below it; no interpolation, so "inf" - never recovered - is a possible median), over the flights
without an error, NaN values left out.
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass
from typing import Any

from .stats import Z95, quantile, wilson  # noqa: F401 - the shared definitions (qsmc.stats)
from .stats import fmt as _fmt
from .sweep import Sweep, yaml_text


# --------------------------------------------------------------------------- rows
def table(sw: Sweep, flights: list, rows: dict[str, dict]) -> list[dict]:
    """One dict per flight that has a row, in sweep order: where it sits, then its row."""
    out = []
    for f in flights:
        row = rows.get(f.spec.key)
        if row is None:
            continue
        r = {"index": f.index, "key": f.spec.key, "controller": f.controller, "seed": f.seed}
        r.update(f.point)
        r.update(row)
        r["overrides"] = json.dumps(f.overrides)
        out.append(r)
    return out


def columns(sw: Sweep) -> list[str]:
    from . import engines

    return ["index", "key", "controller", "seed", *(a.path for a in sw.axes), "success", "crashed", "lost",
            "crash_kind", "crash_reason", *engines.metric_names(), "loop", "error", "wall_time", "overrides"]


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (list, dict)):
        return yaml_text(v)
    return str(v)


def rows_csv(sw: Sweep, rows: list[dict]) -> bytes:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    cols = columns(sw)
    w.writerow(cols)
    for r in rows:
        w.writerow([_cell(r.get(c)) for c in cols])
    return buf.getvalue().encode()


def rows_parquet(sw: Sweep, rows: list[dict]) -> bytes:
    import pyarrow as pa
    import pyarrow.parquet as pq

    arrays = {}
    for c in columns(sw):
        vals = [r.get(c) for r in rows]
        try:
            arrays[c] = pa.array(vals)
        except (pa.ArrowInvalid, pa.ArrowTypeError):  # mixed types (e.g. an axis of profiles): YAML text
            arrays[c] = pa.array([None if v is None else yaml_text(v) for v in vals], pa.string())
    t = pa.table(arrays)
    t = t.replace_schema_metadata({"qsmc.sweep": sw.name, "qsmc.scenario": str(sw.base_path)})
    sink = pa.BufferOutputStream()
    pq.write_table(t, sink)
    return sink.getvalue().to_pybytes()


# --------------------------------------------------------------------------- summary
@dataclass
class Group:
    controller: str
    axis: str  # "all", an axis path, or "seed"
    value: str  # the value (YAML text), a bin "[lo, hi)", or "all"
    rows: list[dict]

    @property
    def n(self) -> int:
        return len(self.rows)

    def count(self, field: str) -> int:
        return sum(1 for r in self.rows if r[field])

    @property
    def errors(self) -> int:
        return sum(1 for r in self.rows if r["error"])

    def stat(self, stat: str, metric: str | None = None) -> float:
        n = self.n
        if stat in ("median", "p90"):
            ok = [r[metric] for r in self.rows if not r["error"]]
            return quantile(ok, 0.5 if stat == "median" else 0.9)
        if n == 0:
            return math.nan
        k = self.count("success")
        if stat == "success_rate":
            return k / n
        if stat == "failure_rate":
            return 1.0 - k / n
        if stat == "success_low":
            return wilson(k, n)[0]
        if stat == "success_high":
            return wilson(k, n)[1]
        if stat == "crash_rate":
            return self.count("crashed") / n
        if stat == "lost_rate":
            return self.count("lost") / n
        raise KeyError(stat)


def _bins(axis, bins: int) -> list[tuple[float, float]] | None:
    vals = [v for v in axis.values if isinstance(v, (int, float)) and not isinstance(v, bool)]
    if len(vals) != len(axis.values) or len(set(vals)) <= bins:
        return None  # not numeric, or no more distinct values than bins: one group per value
    lo, hi = min(vals), max(vals)
    w = (hi - lo) / bins
    return [(lo + i * w, lo + (i + 1) * w if i < bins - 1 else hi) for i in range(bins)]


def groups(sw: Sweep, rows: list[dict]) -> list[Group]:
    """Per controller: all its flights, then one group per value of each axis (random ones in bins)."""
    out = []
    by_kind = {k: [r for r in rows if r["controller"] == k] for k in sw.controllers}
    axes = list(sw.axes)
    for kind, rs in by_kind.items():
        out.append(Group(kind, "all", "all", rs))
        for a in axes:
            bins = _bins(a, sw.cfg["summary"]["bins"]) if a.kind == "random" else None
            if bins:
                for i, (lo, hi) in enumerate(bins):
                    last = i == len(bins) - 1
                    sel = [r for r in rs if lo <= r[a.path] < hi or (last and r[a.path] == hi)]
                    if sel:
                        out.append(Group(kind, a.path, f"[{lo:.4g}, {hi:.4g}{']' if last else ')'}", sel))
            else:
                for v in dict.fromkeys(yaml_text(x) for x in a.values):
                    out.append(Group(kind, a.path, v, [r for r in rs if yaml_text(r[a.path]) == v]))
        if len(sw.seeds) > 1:
            for s in sw.seeds:
                out.append(Group(kind, "seed", str(s), [r for r in rs if r["seed"] == s]))
    return out


def summary_markdown(sw: Sweep, gs: list[Group], flown: int, total: int) -> str:
    metrics = sw.cfg["summary"]["metrics"]
    head = ["controller", "axis", "value", "flights", "success", "95 % CI", "crashed", "lost control", "errors"]
    for m in metrics:
        head += [f"{m} median", f"{m} p90"]
    lines = [f"# Sweep {sw.name}: summary", ""]
    if sw.cfg["description"]:
        lines += [sw.cfg["description"], ""]
    lines += [f"Base scenario `{sw.base_path.name}`; {total} flights ({flown} with rows); controllers "
              f"{', '.join(sw.controllers)}; seeds {', '.join(map(str, sw.seeds))}. Success: no crash and the "
              "position error within metrics.lost_band after metrics.settle. CI: 95 % Wilson interval. "
              "Quantiles: empirical, over flights without error.", ""]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * 3 + "---:|" * (len(head) - 3)]
    for g in gs:
        lo, hi = wilson(g.count("success"), g.n)
        cells = [g.controller, "**all**" if g.axis == "all" else f"`{g.axis}`", g.value, str(g.n),
                 _fmt(g.stat("success_rate")), f"{_fmt(lo)}–{_fmt(hi)}", str(g.count("crashed")),
                 str(g.count("lost")), str(g.errors)]
        for m in metrics:
            cells += [_fmt(g.stat("median", m)), _fmt(g.stat("p90", m))]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def summary_csv(sw: Sweep, gs: list[Group]) -> bytes:
    from . import engines

    names = engines.metric_names()
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["controller", "axis", "value", "flights", "successes", "success_rate", "ci95_low", "ci95_high",
                "crashed", "lost", "errors", *(f"{m}_{q}" for m in names for q in ("median", "p90"))])
    for g in gs:
        lo, hi = wilson(g.count("success"), g.n)
        w.writerow([g.controller, g.axis, g.value, g.n, g.count("success"), repr(g.stat("success_rate")),
                    repr(lo), repr(hi), g.count("crashed"), g.count("lost"), g.errors,
                    *(repr(g.stat(q, m)) for m in names for q in ("median", "p90"))])
    return buf.getvalue().encode()


# --------------------------------------------------------------------------- assertions
@dataclass
class Verdict:
    text: str
    passed: bool


def check(sw: Sweep, rows: list[dict]) -> list[Verdict]:
    out = []
    for a in sw.cfg["assertions"]:
        kinds = sw.controllers if a["controller"] == "each" else [a["controller"]]
        for kind in kinds:
            sel = [r for r in rows if r["controller"] == kind]
            where = []
            for key, v in a["where"].items():
                axis_vals = next(ax.values for ax in sw.axes if ax.path == key)
                wanted = v if isinstance(v, list) and not isinstance(axis_vals[0], list) else [v]
                texts = {yaml_text(x) for x in wanted}
                sel = [r for r in sel if yaml_text(r[key]) in texts]
                where.append(f"{key} in {{{', '.join(sorted(texts))}}}" if len(texts) > 1 else f"{key} = {next(iter(texts))}")
            g = Group(kind, "", "", sel)
            value = g.stat(a["stat"], a["metric"])
            name = a["stat"] + (f"({a['metric']})" if a["metric"] else "")
            bound, op = (a["at_least"], ">=") if a["at_least"] is not None else (a["at_most"], "<=")
            ok = not math.isnan(value) and (value >= bound if op == ">=" else value <= bound)
            counted = {"crash_rate": ("crashed", g.count("crashed")), "lost_rate": ("lost control", g.count("lost")),
                       "failure_rate": ("failed", g.n - g.count("success"))}.get(a["stat"], ("succeeded", g.count("success")))
            extra = f"; {counted[1]}/{g.n} {counted[0]}" if a["stat"] not in ("median", "p90") else f"; {g.n} flights"
            scope = f"[{', '.join(where)}]" if where else ""
            out.append(Verdict(f"{kind}: {name}{scope} = {_fmt(value)} {op} {bound:g}{extra}", ok))
    return out


# --------------------------------------------------------------------------- figures
def _varies(axis) -> bool:
    return len({yaml_text(v) for v in axis.values}) > 1


def default_figures(sw: Sweep) -> list[dict]:
    """A heat map of the first two grid axes that take more than one value, and a line figure of each;
    an axis with a single value says nothing on a figure and is left out."""
    grid = [a for a in sw.grid_axes if _varies(a)]
    figs = []
    if len(grid) >= 2:
        figs.append({"x": grid[0].path, "y": grid[1].path, "stat": "failure_rate"})
    for a in grid[:2]:
        figs.append({"x": a.path, "y": None, "stat": "failure_rate"})
    return figs


def _label(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    return yaml_text(v)


def axis_label(path: str) -> str:
    """What a figure's axis says for the key path `path`: the schema's name of the key and its unit, then the
    path itself (e.g. "rotor speed offset [rad/s]" over "faults.rotor_speed[0].delta")."""
    from .scenario import ScenarioError, _parse_set, schema_at

    try:
        spec, _ = schema_at(_parse_set(f"{path}=")[0], path)
    except ScenarioError:
        return path
    unit = getattr(spec, "unit", "") or getattr(getattr(spec, "elem", None), "unit", "")
    doc = (getattr(spec, "doc", "") or "").strip()
    name = doc if doc and len(doc) <= 40 else path.rsplit(".", 1)[-1].replace("_", " ")
    return f"{name}{f' [{unit}]' if unit else ''}\n{path}"


def _scale(values: list) -> tuple[list[float], list[float], list[str], bool]:
    """Where the distinct `values` of an axis go on a figure: numbers on a true scale (unevenly spaced values
    stay uneven), anything else one slot each in the given order. (positions by value, cell edges in
    ascending order, tick labels by value, numeric)."""
    distinct = list(dict.fromkeys(yaml_text(v) for v in values))
    firsts = {}
    for v in values:
        firsts.setdefault(yaml_text(v), v)
    vals = [firsts[t] for t in distinct]
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in vals)
    if numeric:
        pos = [float(v) for v in vals]
    else:
        pos = [float(i) for i in range(len(vals))]
    srt = sorted(pos)
    if len(srt) == 1:
        edges = [srt[0] - 0.5, srt[0] + 0.5]
    else:
        mids = [(x + y) / 2 for x, y in zip(srt, srt[1:])]
        edges = [srt[0] - (mids[0] - srt[0])] + mids + [srt[-1] + (srt[-1] - mids[-1])]
    return pos, edges, [_label(v) for v in vals], numeric


def figure_name(spec: dict) -> str:
    safe = lambda p: "".join(c if c.isalnum() else "_" for c in p).strip("_")  # noqa: E731
    return f"envelope_{spec['stat']}_{safe(spec['x'])}" + (f"_x_{safe(spec['y'])}" if spec["y"] else "") + ".png"


def draw(sw: Sweep, rows: list[dict], spec: dict) -> bytes | None:
    """One envelope figure (`figure`) as PNG bytes; None without matplotlib."""
    try:
        fig = figure(sw, rows, spec)
    except ImportError:
        return None
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def figure(sw: Sweep, rows: list[dict], spec: dict):
    """One envelope figure (a matplotlib Figure): a heat map per controller (x × y), or rate against x with
    95 % Wilson intervals, one line per controller. Numeric axis values sit on a true scale; the axes are
    named by the schema's names and units. ImportError without matplotlib."""
    from matplotlib.figure import Figure

    axes = {a.path: a for a in sw.axes}
    xs = list(dict.fromkeys(yaml_text(v) for v in axes[spec["x"]].values))
    xpos, xedges, xlabels, xnum = _scale(axes[spec["x"]].values)
    stat = spec["stat"]
    title = {"failure_rate": "failure rate (crash or lost control)", "crash_rate": "crash rate",
             "lost_rate": "lost-control rate", "success_rate": "success rate"}[stat]
    kinds = sw.controllers
    by = lambda kind, key, val: [r for r in rows if r["controller"] == kind and yaml_text(r[key]) == val]  # noqa: E731

    def ticks(ax, which: str, pos: list[float], labels: list[str], numeric: bool, size: int) -> None:
        if numeric and len(pos) > 15:  # many numbers: matplotlib's own ticks on the true scale
            return
        getattr(ax, f"set_{which}ticks")(pos, labels, fontsize=size, **({"rotation": 60} if which == "x" else {}))

    if spec["y"]:
        import numpy as np

        ys = list(dict.fromkeys(yaml_text(v) for v in axes[spec["y"]].values))
        ypos, yedges, ylabels, ynum = _scale(axes[spec["y"]].values)
        xorder, yorder = sorted(range(len(xs)), key=xpos.__getitem__), sorted(range(len(ys)), key=ypos.__getitem__)
        fig = Figure(figsize=(3.2 * len(kinds) + 1.5, 0.45 * len(ys) + 2.6), dpi=100, layout="constrained")
        subs = fig.subplots(1, len(kinds), sharey=True, squeeze=False)[0]
        im = None
        for ax, kind in zip(subs, kinds):
            m = np.full((len(ys), len(xs)), np.nan)  # rows and columns in ascending position
            for jj, j in enumerate(yorder):
                for ii, i in enumerate(xorder):
                    cell = [r for r in by(kind, spec["x"], xs[i]) if yaml_text(r[spec["y"]]) == ys[j]]
                    m[jj, ii] = Group(kind, "", "", cell).stat(stat)
                    if cell:
                        v = m[jj, ii]
                        ax.text(xpos[i], ypos[j], f"{v:.0f}" if v in (0.0, 1.0) else f"{v:.2f}", ha="center",
                                va="center", fontsize=7, color="black")
            cmap = "RdYlGn" if stat == "success_rate" else "RdYlGn_r"
            im = ax.pcolormesh(xedges, yedges, m, vmin=0.0, vmax=1.0, cmap=cmap)
            ticks(ax, "x", xpos, xlabels, xnum, 7)
            ticks(ax, "y", ypos, ylabels, ynum, 7)
            ax.set_title(kind, fontsize=10)
            ax.set_xlabel(axis_label(spec["x"]), fontsize=8)
        subs[0].set_ylabel(axis_label(spec["y"]), fontsize=8)
        fig.colorbar(im, ax=list(subs), shrink=0.9, label=title)
        fig.suptitle(f"{sw.name}: {title}, over {len(sw.seeds)} seed{'s' if len(sw.seeds) > 1 else ''} per cell",
                     fontsize=10)
    else:
        from .compare import COLOURS

        fig = Figure(figsize=(8, 4.5), dpi=100, layout="constrained")
        ax = fig.add_subplot()
        span = (max(xpos) - min(xpos)) or 1.0
        order = sorted(range(len(xs)), key=xpos.__getitem__)
        for c, kind in enumerate(kinds):
            vals, lo, hi = [], [], []
            for i in order:
                g = Group(kind, "", "", by(kind, spec["x"], xs[i]))
                v = g.stat(stat)
                k = {"success_rate": g.count("success"), "failure_rate": g.n - g.count("success"),
                     "crash_rate": g.count("crashed"), "lost_rate": g.count("lost")}[stat]
                a, b = wilson(k, g.n)
                vals.append(v)
                # the interval holds the rate; rounding can put a bound a hair beyond it (k = 0 or k = n)
                lo.append(max(0.0, v - a) if g.n else math.nan)
                hi.append(max(0.0, b - v) if g.n else math.nan)
            off = (c - (len(kinds) - 1) / 2) * 0.008 * span * (1 if xnum else 10)
            ax.errorbar([xpos[i] + off for i in order], vals, yerr=[lo, hi], marker="o", ms=4, capsize=3,
                        lw=1.2, color=COLOURS[c % len(COLOURS)], label=kind)
        ticks(ax, "x", xpos, xlabels, xnum, 8)
        ax.set_ylim(-0.05, 1.05)
        ax.set_xlabel(axis_label(spec["x"]))
        ax.set_ylabel(title)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        ax.set_title(f"{sw.name}: {title}\nbars: 95 % Wilson interval; pooled over the other axes and the seeds",
                     fontsize=9)
    return fig


def worst(rows: list[dict], kind: str, k: int, by: str) -> list[dict]:
    """The k worst flights of `kind`: crashes (earliest first), then lost control, then the largest `by`."""
    def badness(r: dict) -> tuple:
        v = r[by]
        v = -math.inf if math.isnan(v) else v
        return (0 if r["crashed"] else 1 if r["lost"] else 2, r["crash_time"] if r["crashed"] else 0.0, -v, r["index"])

    cand = [r for r in rows if r["controller"] == kind and not r["error"]]
    return sorted(cand, key=badness)[:k]


def worst_text(r: dict) -> str:
    state = (f"crashed at {r['crash_time']:.2f} s ({r['crash_kind']})" if r["crashed"] else
             f"lost control at {r['lost_time']:.2f} s" if r["lost"] else "flew")
    return state

