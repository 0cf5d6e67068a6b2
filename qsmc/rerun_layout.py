"""The viewer's layout of a recording: the plot tabs over the flights' entities, their y ranges and legends, the
fault-onset, lost-control and crash lines on every plot, and the blueprint (docs/viewer.md says what it shows and
why). It reads each flight as `rerun_flight.FlightStream.plotted` thins it; the entities it arranges are
`rerun_flight`'s.
"""

from __future__ import annotations

import dataclasses
import inspect
import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from qsmc import decimate
from qsmc.flightlog import FlightLog
from qsmc.rerun_flight import (ANGLES, AXES, CRASH_COLOUR, LOST_COLOUR, TIMELINE, crash_text, lost_at, marker,
                               onset_in_flight, recovered_at)

# Rerun < 0.45 keeps the time panel's play state in the blueprint: "following" opens a file at its end. From 0.45 on
# it is the viewer's own (rerun.Viewer.set_time, for a live viewer), and a file opens at its start.
_FOLLOWING = {"play_state": "following"} if "play_state" in inspect.signature(rrb.TimePanel.__init__).parameters else {}

TAKEOFF_SKIP = 5.0  # s: the y ranges of the plots are set by the data after this (at most a quarter of the flight)
LEGEND_MARGIN = 0.25  # the time axes run this share of the flight past its end: the legends sit there, on no data
PLOTS_HEIGHT, LEGEND_ROW = 700.0, 24.0  # points for a tab's plots at 1400x800, and for one legend entry


def legend_fits(entries: int, plots_in_tab: int) -> bool:
    """Whether a legend of `entries` lines fits the height of one of `plots_in_tab` stacked plots at 1400x800 (less
    a title and the time labels); else it is hidden (hovering a line names it)."""
    return 0 < entries <= int((PLOTS_HEIGHT / plots_in_tab - 50.0) // LEGEND_ROW)


@dataclass
class Plot:
    """One time-series view: its entity paths, the plotted values (time s, value) that set its y range, the
    number of series its legend lists, and the flights whose fault onset, loss of control and crash it marks."""

    title: str
    paths: list[str]
    curves: list[tuple[np.ndarray, np.ndarray]]
    entries: int
    flights: list[str] = dataclasses.field(default_factory=list)
    y: tuple[float, float] | None = None  # its y range, once `log_markers` has set it (else from the curves)

    def y_range(self, t_range: tuple[float, float]) -> tuple[float, float] | None:
        if self.y is None:
            self.y = y_range_of(self, t_range)
        return self.y


def _slug(title: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "_", title).strip("_").lower()


def log_markers(rec: rr.RecordingStream, tabs: list[tuple[str, list[Plot]]], logs: dict[str, FlightLog],
                spans: dict[str, tuple[float, float]], t_range: tuple[float, float],
                lost: dict[str, float] | None = None) -> None:
    """On every time-series plot, a vertical line at the fault onset (one a plot: the flights share the scenario's
    onset), one where each of its flights lost control without crashing then (`lost`, by flight: metrics.lost_time)
    and one at each crash, labelled with its time, spanning the plot's y range. Each is an entity of its own under
    /{flight}/markers/, added to the plot's contents and legend. (A recovery after the loss is said by the phase
    lane, the 3-D view's title, the drone's label and the events: a fifth legend entry hides the reference's.)"""
    lost = lost or {}
    for _, plots in tabs:
        for p in plots:
            lo, hi = p.y_range(t_range) or _data_range(p)
            slug = _slug(p.title)
            onset = next((n for n in p.flights if n in logs and onset_in_flight(logs[n], *spans[n])), None)
            if onset is not None:
                path = f"{onset}/markers/{slug}/fault_onset"
                marker(rec, path, logs[onset].fault_onset, lo, hi, f"fault onset {logs[onset].fault_onset:.2f} s")
                p.paths.append(path)
                p.entries += 1
            for n in p.flights:  # the legend's room is a quarter of the flight: short labels (the reason: see title)
                t_lost = lost_at(logs[n], lost.get(n)) if n in logs else None
                if t_lost is not None:
                    path = f"{n}/markers/{slug}/lost_control"
                    label = f"lost control at {t_lost:.2f} s" if len(logs) == 1 else f"{n} lost control {t_lost:.2f} s"
                    marker(rec, path, t_lost, lo, hi, label, LOST_COLOUR, 2.0)
                    p.paths.append(path)
                    p.entries += 1
                if n in logs and logs[n].crash_time is not None:
                    path = f"{n}/markers/{slug}/crash"
                    label = f"crashed at {logs[n].crash_time:.2f} s" if len(logs) == 1 else \
                        f"{n} crashed {logs[n].crash_time:.2f} s"
                    marker(rec, path, logs[n].crash_time, lo, hi, label, CRASH_COLOUR, 2.0)
                    p.paths.append(path)
                    p.entries += 1


def _data_range(p: Plot) -> tuple[float, float]:
    vals = [y[np.isfinite(y)] for _, y in p.curves]
    vals = np.concatenate(vals) if vals else np.zeros(0)
    return (float(vals.min()), float(vals.max())) if vals.size and vals.min() < vals.max() else (-1.0, 1.0)


def _after_takeoff(t: np.ndarray, t_range: tuple[float, float]) -> np.ndarray:
    skip = min(TAKEOFF_SKIP, 0.25 * (t_range[1] - t_range[0]))
    return t >= t_range[0] + skip


def y_range_of(plot: Plot, t_range: tuple[float, float]) -> tuple[float, float] | None:
    """The 0.1-99.9 % quantiles of what the plot shows after take-off, padded by 8 %: neither the take-off transient,
    a crash's divergence nor a one-sample spike sets the scale (double-click in the viewer shows everything)."""
    vals = [y[_after_takeoff(t, t_range)] for t, y in plot.curves]
    vals = np.concatenate(vals) if vals else np.zeros(0)
    vals = vals[np.isfinite(vals)]
    if not vals.size:
        return None
    lo, hi = (float(v) for v in np.quantile(vals, [0.001, 0.999]))
    span = max(hi - lo, 1e-3, 0.05 * max(abs(lo), abs(hi)))
    mid = 0.5 * (lo + hi)
    lo, hi = min(lo, mid - 0.5 * span), max(hi, mid + 0.5 * span)
    return lo - 0.08 * span, hi + 0.08 * span


def plot_tabs(logs: dict[str, FlightLog]) -> list[tuple[str | tuple[str, str], list[Plot]]]:
    """The plot tabs, each a column of plots over the same time axis: position and attitude (flights overlaid),
    then the actuation of each flight (in a compare, one tab "actuation" holding a tab per flight: a tab bar of
    one tab per flight would overflow the plot column, and the viewer hides the tabs that do not fit). A tab's
    name is a string, or (group, name) for a tab inside the group's tab."""
    names = list(logs)
    first = names[0]
    single = len(names) == 1
    deg = np.rad2deg

    def cv(log: FlightLog, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return decimate.thin_curve(log.t, y)

    err = {n: log.pos - log.pos_ref for n, log in logs.items()}
    norm = {n: np.linalg.norm(e, axis=1) for n, e in err.items()}
    position = [Plot(f"position {ax} [m]", [*(f"{n}/position/{ax}" for n in names), f"{first}/position_ref/{ax}"],
                      [cv(log, log.pos[:, k]) for log in logs.values()] + [cv(logs[first], logs[first].pos_ref[:, k])],
                      len(names) + 1, names) for k, ax in enumerate(AXES)]
    error = Plot("position error norm [m]", [f"{n}/position_error/norm" for n in names],
                  [cv(logs[n], norm[n]) for n in names], len(names), names)
    if single:
        position.append(error)
    if single:  # each angle with its reference (grey), and the errors
        log = logs[first]
        attitude = [Plot(f"{ang} [deg]", [f"{first}/attitude/{ang}", f"{first}/attitude_ref/{ang}"],
                          [cv(log, deg(log.euler[:, k])), cv(log, deg(log.euler_ref[:, k]))], 2, names)
                    for k, ang in enumerate(ANGLES)]
        att_err = deg((log.euler - log.euler_ref + np.pi) % (2 * np.pi) - np.pi)
        attitude.append(Plot("attitude error [deg]", [f"{first}/attitude_error/**"],
                              [cv(log, att_err[:, k]) for k in range(3)], 3, names))
    else:  # the flights overlaid; each flight's own reference and errors are in its actuation tab
        attitude = [Plot(f"{ang} [deg]", [f"{n}/attitude/{ang}" for n in names],
                          [cv(log, deg(log.euler[:, k])) for log in logs.values()], len(names), names)
                    for k, ang in enumerate(ANGLES)]
    tabs: list[tuple[str | tuple[str, str], list[Plot]]] = [("position", position), ("attitude", attitude)]
    if not single:  # a legend of 4 flights and the reference needs a third of the height at 1400x800
        tabs.insert(1, ("position error", [error]))
    for n, log in logs.items():
        rotors = log.omega_act.shape[1]
        plots = [
            Plot(f"{n} thrust [N]  (pale: commanded)", [f"{n}/wrench/act/T", f"{n}/wrench/cmd/T"],
                  [cv(log, log.wrench_act[:, 0]), cv(log, log.wrench_cmd[:, 0])], 2, [n]),
            Plot(f"{n} rotor speeds [rad/s]  (pale: commanded)", [f"{n}/rotors/**"],
                  [cv(log, log.omega_act[:, i]) for i in range(rotors)] +
                  [cv(log, log.omega_cmd[:, i]) for i in range(rotors)], 2 * rotors, [n]),
            Plot(f"{n} moments [N m]  (pale: commanded)",
                  [f"{n}/wrench/{k}/{m}" for m in ("Mx", "My", "Mz") for k in ("act", "cmd")],
                  [cv(log, getattr(log, f"wrench_{k}")[:, j]) for j in (1, 2, 3) for k in ("act", "cmd")], 6, [n]),
        ]
        if not single:
            att_err = deg((log.euler - log.euler_ref + np.pi) % (2 * np.pi) - np.pi)
            plots.append(Plot(f"{n} attitude error [deg]", [f"{n}/attitude_error/**"],
                               [cv(log, att_err[:, k]) for k in range(3)], 3, [n]))
        plots.append(Plot(f"{n} controller internals", [f"{n}/controller/**"],
                           [cv(log, log.telemetry[:, k]) for k in range(len(log.telemetry_names))],
                           len(log.telemetry_names), [n]))
        tabs.append(("actuation" if single else ("actuation", n), plots))
        if log.rotor_fault is not None and "fdi_e1" in log.telemetry_names:
            j = log.telemetry_names.index("fdi_e1")
            true = np.where(np.asarray(log.rotor_fault, dtype=np.int64) & 8, 0.0, log.rotor_effectiveness)
            tabs.append(("detector" if single else ("detector", n), [Plot(
                f"{n} thrust fraction per rotor: detector's estimate (pale: true)", [f"{n}/fdi/**"],
                [cv(log, log.telemetry[:, j + i]) for i in range(4)] + [cv(log, true[:, i]) for i in range(4)], 8,
                [n])]))
    log = logs[first]  # the scenario's disturbance is the same in every flight (the drag is each flight's own)
    forces = [(f"{first}/disturbance/{kind}/{ax}", getattr(log, field)[:, k])
              for kind, field in (("force", "dist_force"), ("drag", "drag_force")) for k, ax in enumerate(AXES)]
    torques = [(f"{first}/disturbance/torque/{ax}", log.dist_torque[:, k]) for k, ax in enumerate(AXES)]
    disturbance = [Plot(title, [p for p, _ in kept], [cv(log, y) for _, y in kept], len(kept), [first])
                   for title, series in ((f"{first} disturbance and drag force, world [N]", forces),
                                         (f"{first} disturbance torque, body [N m]", torques))
                   if (kept := [(p, y) for p, y in series if np.any(y != 0.0)])]  # as logged: 0 throughout is not
    if disturbance:
        tabs.append(("disturbance", disturbance))
    return tabs


# A tab's width in the tab bar at 1400x800 (measured on the viewer's screenshots: an icon and padding, then the
# name), and the width the plot column (3/5 of the window) has for a bar of tabs.
TAB_PX, TAB_CHAR_PX, TAB_BAR_PX = 34.0, 6.6, 790.0


def tab_bar_width(names: Sequence[str]) -> float:
    """The estimated width of a tab bar of `names` at 1400x800 (px)."""
    return sum(TAB_PX + TAB_CHAR_PX * len(n) for n in names)


def fit_tab_names(names: Sequence[str], width: float = TAB_BAR_PX) -> list[str]:
    """`names` shortened (their ends cut, '…' in their place) until the tab bar fits `width`: the viewer hides the
    tabs that do not fit. The plots inside still carry each flight's full name."""
    names = list(names)
    longest = max((len(n) for n in names), default=0)
    while tab_bar_width(names) > width and longest > 4:
        longest -= 1
        names = [n if len(n) <= longest else n[:longest - 1] + "…" for n in names]
    return names


def blueprint(logs: dict[str, FlightLog], t_range: tuple[float, float], end: np.ndarray,
               tabs: list[tuple[str | tuple[str, str], list[Plot]]] | None = None,
               open_tab: str | None = None, lost: dict[str, float] | None = None,
               recovered: dict[str, float] | None = None) -> rrb.Blueprint:
    """On the left the 3D world, the status lanes of every flight, and the chase view, scenario, parameters and
    events; on the right, tabs of plots stacked over one time axis (wide enough for its labels to read in 10 s
    steps).

    A plot's y range comes from its data after take-off; its time axis runs a quarter of the flight past the end,
    where its legend sits on no data; the viewer opens following the data (Rerun < 0.45: `_FOLLOWING`): time cursor
    at the end of the flight, drones where they ended. A flight that crashed or lost control (`lost`) says so in the 3-D view's title, and
    one that lost control and came back to stay (`recovered`) says when."""
    names = list(logs)
    t0, t1 = t_range
    axis = rrb.TimeAxis(link="Independent", view_range=rr.TimeRange(
        start=rr.TimeRangeBoundary.absolute(seconds=t0),
        end=rr.TimeRangeBoundary.absolute(seconds=t1 + LEGEND_MARGIN * (t1 - t0))))
    crashed = [n for n, log in logs.items() if log.crash_time is not None]
    lost_t = {n: t for n, log in logs.items() if (t := lost_at(log, (lost or {}).get(n))) is not None}
    status_axis = rrb.TimeAxis(link="Independent", view_range=rr.TimeRange(
        start=rr.TimeRangeBoundary.absolute(seconds=t0), end=rr.TimeRangeBoundary.absolute(seconds=t1)))

    def view(p: Plot, plots_in_tab: int) -> rrb.TimeSeriesView:
        y = p.y_range(t_range)
        shown = legend_fits(p.entries, plots_in_tab)
        return rrb.TimeSeriesView(name=p.title, origin="/", contents=[f"+ /{q}" for q in p.paths], axis_x=axis,
                                  axis_y=rrb.ScalarAxis(range=y) if y is not None else None,
                                  plot_legend=rrb.PlotLegend(corner="RightTop", visible=shown))

    order: list[str | tuple[str, list[Plot]]] = []  # a top-level tab's (name, plots), or a group's name
    groups: dict[str, list[tuple[str, list[Plot]]]] = {}
    for name, tab in tabs if tabs is not None else plot_tabs(logs):
        if isinstance(name, str):
            order.append((name, tab))
            continue
        if name[0] not in groups:  # a tab inside its group's tab
            groups[name[0]] = []
            order.append(name[0])
        groups[name[0]].append((name[1], tab))

    def column(name: str, tab: list[Plot]) -> rrb.Vertical:
        return rrb.Vertical(*(view(p, len(tab)) for p in tab), name=name)

    top = []
    for item in order:
        if isinstance(item, str):  # the inner names shortened where the bar would overflow (it hides tabs)
            inner = groups[item]
            top.append(rrb.Tabs(*(column(n, tab) for n, (_, tab) in zip(fit_tab_names([n for n, _ in inner]), inner)),
                                name=item))
        else:
            top.append(column(*item))
    names_top = [item if isinstance(item, str) else item[0] for item in order]
    if open_tab is not None and open_tab not in names_top:
        raise ValueError(f"open_tab {open_tab!r}: no such plot tab; the tabs are {', '.join(names_top)}")
    plots = rrb.Tabs(*top, active_tab=None if open_tab is None else names_top.index(open_tab))
    scene = ["+ /world/**", *(f"+ /{n}/world/**" for n in names)]
    title = "world"
    ends = [f"{n} {crash_text(logs[n])}" if i == 0 else f"{n} at {logs[n].crash_time:.2f} s"
            for i, n in enumerate(crashed)]
    back = {n: r for n in lost_t if (r := recovered_at(logs[n], (lost or {}).get(n), (recovered or {}).get(n)))}
    ends += [(f"{n} lost control at {t:.2f} s" if i == 0 else f"{n} at {t:.2f} s") +
             (f", recovered at {back[n]:.2f} s" if n in back else "") for i, (n, t) in enumerate(lost_t.items())]
    if ends:  # the first thing read of a flight that did not fly to the end in control: in the 3-D view's title
        title += "  —  " + ";  ".join(ends)
    world = rrb.Spatial3DView(name=title, origin="/", contents=scene)
    chase = rrb.Spatial3DView(name=f"chase {names[0]}", origin="/", contents=scene, eye_controls=rrb.EyeControls3D(
        kind="Orbital", position=np.asarray(end, dtype=float) + [-0.6, -0.6, 0.35], look_target=end,
        eye_up=[0.0, 0.0, 1.0], tracking_entity=f"/{names[0]}/world/drone"))
    docs = rrb.Tabs(
        chase,
        rrb.TextDocumentView(name="scenario", origin="/scenario/yaml"),
        rrb.TextDocumentView(name="parameters", origin="/scenario/params"),
        rrb.TextLogView(name="events", origin="/", contents=[f"+ /{n}/events" for n in names]),
    )
    if len(names) == 1:
        lanes = 2 + (4 if logs[names[0]].rotor_fault is not None else 0)  # + a fault lane per rotor
        status = rrb.StateTimelineView(name="status", origin="/", contents=[f"+ /{names[0]}/status/**"],
                                       time_view=status_axis)
    else:  # one phase lane per flight; the saturation lanes in a tab of their own
        lanes = len(names)
        status = rrb.Tabs(
            rrb.StateTimelineView(name="phase", origin="/", contents=[f"+ /{n}/status/phase" for n in names],
                                  time_view=status_axis),
            rrb.StateTimelineView(name="saturation", origin="/",
                                  contents=[f"+ /{n}/status/saturation" for n in names], time_view=status_axis))
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(world, status, docs, row_shares=[3, 0.25 + 0.45 * lanes, 2]),
            plots,
            column_shares=[2, 3],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline=TIMELINE, **_FOLLOWING),
    )
