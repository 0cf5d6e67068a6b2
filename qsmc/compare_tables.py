"""``qsmc compare``'s tables: the metrics of each flight as Markdown (table.md, the report's tables), CSV
(table.csv, every row key) and a terminal table, with the window words and units of `metrics.spans`.

A cell whose window runs past the crash holds the value over the part flown, marked with †."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import TYPE_CHECKING

from . import metrics, output
from .controllers import registry

if TYPE_CHECKING:
    from .compare import Comparison

# (key, Markdown header, CSV unit); the window words are filled in by _headers
COLUMNS = (
    "rmse_pre", "max_pre", "rmse_post", "max_post", "rmse_att", "crash_time", "lost_time", "recovery_time",
    "control_effort", "chattering_index", "saturation_fraction",
)
EXTRA = ("rmse_roll_post", "rmse_pitch_post", "rmse_yaw_post", "rmse_roll_end", "rmse_pitch_end", "rmse_yaw_end",
         "mean_roll_end", "mean_pitch_end", "std_yaw_post", "rmse_yaw_meas_end", "att_ripple", "peak_omega_cmd")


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


def write_tables(c: Comparison, out_dir: Path) -> list[Path]:
    paths = []
    for name, text in (("table.md", f"# {c.scenario.name}: qsmc compare\n\n{table_markdown(c)}"),
                       ("table.csv", table_csv(c))):
        p = out_dir / name
        output.write_text(p, text)
        paths.append(p)
    return paths
