"""The viewer's blueprint and styles, read back from the .rrd: y ranges after take-off, legends where no data is,
references unlike their flights, the view opening at the end, compare labels apart and every flight's status.
(What these look like: docs/viewer.md and its screenshots.)"""

from __future__ import annotations

import inspect
import math
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
import rerun.blueprint as rrb

from qsmc import rerun_layout, rerun_log, scenario as scn, sim
from qsmc.flightlog import FlightLog

HEX = Path(__file__).resolve().parent.parent / "scenarios" / "hexagon_fault.yaml"


@pytest.fixture(scope="module")
def log() -> FlightLog:
    return sim.run(scn.load(HEX, ["duration=8", "faults.onset=6"]), None).log


def _first(col):
    """The first value of an Arrow column; times as integer nanoseconds (without pandas, pyarrow refuses to
    turn a nanosecond timestamp into a datetime unless it happens to fall on a whole microsecond)."""
    import pyarrow as pa

    if pa.types.is_timestamp(col.type) or pa.types.is_duration(col.type):
        col = col.cast(pa.int64())
    return col.to_pylist()[0]


def _blueprint_rows(path: Path) -> list[tuple[str, bool, dict]]:
    reader = rr.chunk.RrdReader(path)
    rows = []
    for c in reader.stream(store=reader.blueprints()[0]):
        b = c.to_record_batch()
        rows.append((c.entity_path, c.is_static, {n: _first(b.column(n)) for n in b.schema.names}))
    return rows


def _styles(path: Path) -> dict[str, dict]:
    out = {}
    for c in rr.chunk.RrdReader(path).stream():
        b = c.to_record_batch()
        if c.is_static and ("SeriesLines:colors" in b.schema.names or "Points3D:positions" in b.schema.names
                            or "Boxes3D:show_labels" in b.schema.names):
            out.setdefault(c.entity_path, {}).update({n: _first(b.column(n)) for n in b.schema.names})
    return out


def _write(tmp_path: Path, flights: dict[str, FlightLog]) -> Path:
    path = tmp_path / "f.rrd"
    rerun_log.write_rrd(path, flights, scenario_name="t", scenario_text="name: t\n", params={})
    return path


def test_y_range_is_set_after_take_off(log: FlightLog) -> None:
    t_range = (float(log.t[0]), float(log.t[log.n - 1]))
    thrust = rerun_layout.Plot("thrust", [], [(log.t, log.wrench_cmd[:, 0])], 1)
    lo, hi = rerun_layout.y_range_of(thrust, t_range)
    after = log.wrench_cmd[log.t >= rerun_layout.TAKEOFF_SKIP, 0]
    assert log.wrench_cmd[log.t < 1.0, 0].max() > hi + 2 * (hi - lo)  # the take-off peak is off scale
    assert np.mean((after >= lo) & (after <= hi)) >= 0.998 and hi - lo < 3 * np.ptp(after)


def test_legend_only_where_it_fits() -> None:
    assert rerun_layout.legend_fits(2, 4) and rerun_layout.legend_fits(5, 3)
    assert not rerun_layout.legend_fits(8, 4) and not rerun_layout.legend_fits(14, 4) and not rerun_layout.legend_fits(0, 1)


def test_blueprint_opens_at_the_end_with_legends_right_of_the_data(log: FlightLog, tmp_path: Path) -> None:
    rows = _blueprint_rows(_write(tmp_path, {"proposed": log}))
    play = {k: v for p, _, r in rows if p == "/time_panel" for k, v in r.items()}  # (static or not: by version)
    assert play["TimePanelBlueprint:timeline"] == ["sim_time"]
    if rerun_layout._FOLLOWING:  # Rerun < 0.45: the blueprint holds the play state
        assert play["TimePanelBlueprint:play_state"] == [3]  # Following: cursor at the end of the data
    else:  # Rerun >= 0.45: the viewer's own (rerun.Viewer.set_time), not the file's
        assert "TimePanelBlueprint:play_state" not in play
        assert "play_state" not in inspect.signature(rrb.TimePanel.__init__).parameters
    t_end = log.t[log.n - 1]
    ranges = [r["TimeAxis:view_range"][0] for _, _, r in rows if "TimeAxis:view_range" in r]
    plots = [v for v in ranges if v["end"] > t_end * 1e9 * 1.1]
    assert len(plots) >= 12 and all(v["start"] == 0 for v in ranges)  # plots run past the end: the legend's room
    legends = [r for _, _, r in rows if "PlotLegend:visible" in r]
    shown = [r for r in legends if r["PlotLegend:visible"] == [True]]
    assert shown and all(r["PlotLegend:corner"] == [rr.blueprint.Corner2D.RightTop.value] for r in shown)
    assert len(shown) < len(legends)  # rotor speeds (8 lines) and the controller internals: hidden
    assert sum("ScalarAxis:range" in r for _, _, r in rows) >= 12


def test_reference_lines_do_not_look_like_their_flight(log: FlightLog, tmp_path: Path) -> None:
    """Alone, a flight's references are grey; overlaid, each is its flight's colour greyed (saturation < 40 %)."""
    def rgb(c: int) -> np.ndarray:
        return np.array([(c >> 24) & 255, (c >> 16) & 255, (c >> 8) & 255], float)

    def saturation(c: np.ndarray) -> float:
        return float((c.max() - c.min()) / c.max())

    one = _styles(_write(tmp_path, {"proposed": log}))
    flown, ref = (rgb(one[f"/proposed/{p}/roll"]["SeriesLines:colors"][0]) for p in ("attitude", "attitude_ref"))
    assert np.ptp(ref) < 20 and saturation(flown) > 0.5
    two = _styles(_write(tmp_path, {"proposed": log, "tsmc": log}))
    for n in ("proposed", "tsmc"):
        flown, ref = (rgb(two[f"/{n}/{p}/pitch"]["SeriesLines:colors"][0]) for p in ("attitude", "attitude_ref"))
        assert saturation(ref) < 0.4 * saturation(flown)


def test_compare_labels_apart_and_every_flight_has_a_status_lane(log: FlightLog, tmp_path: Path) -> None:
    names = ["proposed", "tsmc", "btsmc", "aibs"]
    path = _write(tmp_path, dict.fromkeys(names, log))
    styles = _styles(path)
    assert all(styles[f"/{n}/world/drone/body"]["Boxes3D:show_labels"] == [False] for n in names)
    at = np.array([styles[f"/{n}/world/label"]["Points3D:positions"][0] for n in names])
    gaps = np.linalg.norm(at[:, None] - at[None], axis=2)[np.triu_indices(len(names), 1)]
    assert gaps.min() > 0.1  # m, apart along the same path
    queries = [r["ViewContents:query"] for _, _, r in _blueprint_rows(path) if "ViewContents:query" in r]
    assert [f"+ /{n}/status/phase" for n in names] in queries
    single = _styles(_write(tmp_path, {"proposed": log}))
    assert single["/proposed/world/drone/body"]["Boxes3D:show_labels"] == [True]


def _nodes(path: Path) -> dict[str, dict]:
    """The blueprint's entities (/container/<id>, /view/<id>, ...) with every component's value."""
    reader = rr.chunk.RrdReader(path)
    nodes: dict[str, dict] = defaultdict(dict)
    for c in reader.stream(store=reader.blueprints()[0]):
        b = c.to_record_batch()
        for n in b.schema.names:
            nodes[c.entity_path][n] = _first(b.column(n))
    return nodes


def _name(nodes: dict, ref: str) -> str:
    node = nodes["/" + ref]
    return (node.get("ContainerBlueprint:display_name") or node.get("ViewBlueprint:display_name") or [""])[0]


def _tab_bars(nodes: dict) -> list[list[str]]:
    """The names of the tabs of each Tabs container."""
    return [[_name(nodes, ref) for ref in n["ContainerBlueprint:contents"]] for n in nodes.values()
            if n.get("ContainerBlueprint:container_kind") == [rr.blueprint.components.ContainerKind.Tabs.value]]


def _plots(nodes: dict) -> dict[str, list[str]]:
    """Each time-series view's name and its contents' queries."""
    out = {}
    for path, n in nodes.items():
        if n.get("ViewBlueprint:class_identifier") == ["TimeSeries"]:
            out[n["ViewBlueprint:display_name"][0]] = nodes[f"{path}/ViewContents"]["ViewContents:query"]
    return out


def _crashed(log: FlightLog, t: float = 7.5) -> FlightLog:
    """The flight cut at t as if it had crashed there (its fault onset at 6 s is before)."""
    import dataclasses

    cut = log.rows(0, int(round(t * 1000)))
    return dataclasses.replace(cut, crash_time=float(cut.t[cut.n - 1]), crash_reason="tilt over 80 degrees",
                               crash_kind="tilt")


def test_every_plot_marks_the_fault_onset_and_a_crash(log: FlightLog, tmp_path: Path) -> None:
    """The fault-onset line is on every time-series plot, not only the error plot; a crashed flight's crash is a
    labelled line on every plot, the title of the 3-D view and its drone's label (the default view says it)."""
    crashed = _crashed(log)
    path = _write(tmp_path, {"proposed": crashed})
    nodes = _nodes(path)
    plots = _plots(nodes)
    assert len(plots) >= 12
    for title, query in plots.items():
        assert any(q.endswith("/fault_onset") for q in query), title
        assert any(q.endswith("/crash") for q in query), title
    views = [n["ViewBlueprint:display_name"][0] for n in nodes.values() if "ViewBlueprint:display_name" in n]
    assert "world  —  proposed crashed at 7.50 s: tilt over 80 degrees" in views
    styles = _styles(path)
    assert styles["/proposed/world/drone/body"]["Boxes3D:show_labels"] == [True]
    labels = {p: st["SeriesLines:names"][0] for p, st in styles.items() if "/markers/" in p}
    assert labels["/proposed/markers/position_x_m/crash"] == "crashed at 7.50 s"
    assert labels["/proposed/markers/position_x_m/fault_onset"] == "fault onset 6.00 s"
    calm = _plots(_nodes(_write(tmp_path, {"proposed": log})))
    assert not any(q.endswith("/crash") for query in calm.values() for q in query)  # no crash, no crash line


def test_five_flights_fit_the_tab_bar_at_1400_px(log: FlightLog, tmp_path: Path) -> None:
    """A compare of five flights (plug-ins have long names) shows every tab: the per-flight actuation is one tab
    holding a tab per flight, and no tab bar is wider than the plot column at 1400x800 (the viewer hides tabs
    that do not fit)."""
    names = ["proposed", "tsmc", "btsmc", "aibs", "geometric_se3_integral"]
    crashed = _crashed(log)
    nodes = _nodes(_write(tmp_path, {n: crashed if n == "tsmc" else log for n in names}))
    bars = _tab_bars(nodes)
    plot_bars = [b for b in bars if "position" in b or "proposed" in b]
    assert len(plot_bars) == 2
    top, inner = sorted(plot_bars, key=lambda b: "position" not in b)
    assert top == ["position", "position error", "attitude", "actuation", "disturbance"]
    assert inner[:4] == names[:4] and inner[4].startswith("geometric")  # every flight has its tab
    for bar in plot_bars:
        assert rerun_log.tab_bar_width(bar) <= rerun_log.TAB_BAR_PX, bar
    plots = _plots(nodes)
    assert any(q.endswith("tsmc/markers/tsmc_thrust_n_pale_commanded/crash") for q in plots["tsmc thrust [N]  (pale: commanded)"])


def test_long_flight_names_are_shortened_to_fit() -> None:
    names = [f"proposed_{i}_flight{100 + i}_seed_{i}" for i in range(5)]
    short = rerun_log.fit_tab_names(names)
    assert rerun_log.tab_bar_width(names) > rerun_log.TAB_BAR_PX >= rerun_log.tab_bar_width(short)
    assert all(s.endswith("…") and n.startswith(s[:-1]) for s, n in zip(short, names))
    assert rerun_log.fit_tab_names(["proposed", "tsmc"]) == ["proposed", "tsmc"]


def test_open_tab_chooses_the_tab_the_viewer_opens_on(log: FlightLog, tmp_path: Path) -> None:
    path = tmp_path / "o.rrd"
    rerun_log.write_rrd(path, {"proposed": log, "tsmc": log}, scenario_name="t", scenario_text="", params={},
                        open_tab="actuation")
    nodes = _nodes(path)
    top = next(n for n in nodes.values() if n.get("ContainerBlueprint:contents") and
               [_name(nodes, r) for r in n["ContainerBlueprint:contents"]][:1] == ["position"])
    assert _name(nodes, top["ContainerBlueprint:active_tab"][0]) == "actuation"
    with pytest.raises(ValueError, match="no such plot tab"):
        rerun_log.write_rrd(tmp_path / "x.rrd", {"proposed": log}, scenario_name="t", scenario_text="", params={},
                            open_tab="nope")
    assert not (tmp_path / "x.rrd").exists()


def _views(nodes: dict) -> list[str]:
    return [n["ViewBlueprint:display_name"][0] for n in nodes.values() if "ViewBlueprint:display_name" in n]


def _phase(path: Path, name: str) -> tuple[list, dict]:
    """The phase lane's states in time order and its static configuration (value -> label)."""
    from tests.test_rerun_log import column, read_back

    _, chunks, _ = read_back(path)
    lane = chunks[f"/{name}/status/phase"]
    states = column([c for c in lane if not c.is_static], "StateChange:state")
    config = [c for c in lane if c.is_static]
    values = column(config, "StateConfiguration:values")[-1]
    labels = column(config, "StateConfiguration:labels")[-1]
    return [s[0] for s in states], dict(zip(values, labels))


def test_a_flight_that_lost_control_says_so_in_the_default_view(log: FlightLog, tmp_path: Path) -> None:
    """A flight that lost control without crashing (#22.9) is said as a crash is: the 3-D view's title, the drone's
    label, a line on every plot of the flight, the phase lane and the events. A loss of control that is the crash
    itself (metrics.lost_time is the crash time then) is the crash's, and never (inf) is nothing."""
    path = tmp_path / "lost.rrd"
    rerun_log.write_rrd(path, {"proposed": log}, scenario_name="t", scenario_text="", params={},
                        lost={"proposed": 7.25})
    nodes = _nodes(path)
    assert "world  —  proposed lost control at 7.25 s" in _views(nodes)
    plots = _plots(nodes)
    assert len(plots) >= 12 and all(any(q.endswith("/lost_control") for q in query) for query in plots.values())
    styles = _styles(path)
    assert styles["/proposed/world/drone/body"]["Boxes3D:labels"] == ["proposed lost control 7.25 s"]
    assert styles["/proposed/markers/position_x_m/lost_control"]["SeriesLines:names"] == ["lost control at 7.25 s"]
    states, labels = _phase(path, "proposed")
    assert states == ["nominal", "fault", "lost"] and labels["lost"] == "lost control 7.25 s"
    from tests.test_rerun_log import column, read_back

    events = column(read_back(path)[1]["/proposed/events"], "TextLog:text")
    assert ["proposed: lost control at t=7.250 s"] in events
    crashed = _crashed(log)  # lost control at its crash: the crash says it; never: nothing is said
    for lost in (crashed.crash_time, math.inf):
        q = tmp_path / "c.rrd"
        rerun_log.write_rrd(q, {"proposed": crashed if lost != math.inf else log}, scenario_name="t",
                            scenario_text="", params={}, lost={"proposed": lost})
        assert not any(q_.endswith("/lost_control") for query in _plots(_nodes(q)).values() for q_ in query)
        assert not any("lost control" in v for v in _views(_nodes(q)))


def test_a_compare_names_each_flight_that_lost_control(log: FlightLog, tmp_path: Path) -> None:
    names = ["proposed", "tsmc", "btsmc"]
    path = tmp_path / "cmp.rrd"
    rerun_log.write_rrd(path, {"proposed": log, "tsmc": _crashed(log), "btsmc": log}, scenario_name="t",
                        scenario_text="", params={}, lost={"proposed": 6.5, "tsmc": 7.0, "btsmc": math.inf})
    nodes = _nodes(path)
    assert ("world  —  tsmc crashed at 7.50 s: tilt over 80 degrees;  proposed lost control at 6.50 s;  tsmc at 7.00 s"
            in _views(nodes))  # tsmc lost control 0.5 s before it crashed
    plots = _plots(nodes)
    assert any(q.endswith("proposed/markers/position_x_m/lost_control") for q in plots["position x [m]"])
    assert any(q.endswith("tsmc/markers/position_x_m/lost_control") for q in plots["position x [m]"])  # 7.0 < 7.5
    assert not any("btsmc/markers" in q and not q.endswith("/fault_onset") for query in plots.values() for q in query)
    styles = _styles(path)
    assert styles["/proposed/world/label"]["Points3D:labels"] == ["proposed lost control 6.50 s"]
    assert styles["/tsmc/markers/position_x_m/lost_control"]["SeriesLines:names"] == ["tsmc lost control 7.00 s"]
    assert {n for n in names if _phase(path, n)[0][-1] == "lost"} == {"proposed"}


def test_a_flight_that_lost_control_and_recovered_says_both(log: FlightLog, tmp_path: Path) -> None:
    """ftc's recovery after a total rotor loss leaves the 1 m band and comes back: the viewer said only 'lost
    control' where `qsmc run` printed 'recovered 29.26 s after the onset'. A recovery before the loss, a crash, or
    none is not said."""
    from tests.test_rerun_log import column, read_back

    path = tmp_path / "back.rrd"
    rerun_log.write_rrd(path, {"proposed": log}, scenario_name="t", scenario_text="", params={},
                        lost={"proposed": 6.5}, recovered={"proposed": 7.25})
    assert "world  —  proposed lost control at 6.50 s, recovered at 7.25 s" in _views(_nodes(path))
    assert _styles(path)["/proposed/world/drone/body"]["Boxes3D:labels"] == ["proposed lost control 6.50 s, recovered 7.25 s"]
    states, labels = _phase(path, "proposed")
    assert states == ["nominal", "fault", "lost", "recovered"] and labels["recovered"] == "recovered 7.25 s"
    assert ["proposed: recovered at t=7.250 s (in the recovery band from then to the end)"] in column(
        read_back(path)[1]["/proposed/events"], "TextLog:text")
    for flight, back in ((log, 6.0), (log, math.inf), (_crashed(log), 7.25)):
        q = tmp_path / "n.rrd"
        rerun_log.write_rrd(q, {"proposed": flight}, scenario_name="t", scenario_text="", params={},
                            lost={"proposed": 6.5}, recovered={"proposed": back})
        assert not any("recovered" in v for v in _views(_nodes(q)))
        assert "recovered" not in _phase(q, "proposed")[0]


def test_a_qsmc_run_that_recovers_is_marked(tmp_path: Path) -> None:
    """`qsmc run`'s streamed .rrd: ftc loses rotor 2 in hover, leaves a 0.3 m band and is back in a 0.5 m one."""
    from qsmc import metrics

    sc = scn.load(HEX.parent / "total_rotor_loss.yaml", [
        "faults.onset=12", "duration=26", "trajectory={kind: waypoints, waypoints: [{t: 0, pos: [0, 0, 1]}]}",
        "metrics.lost_band=0.3", "metrics.recovery.band=0.5", "metrics.recovery.hold=3"])
    path = tmp_path / "run.rrd"
    result = sim.run(sc, str(path))
    st = metrics.Settings.of(sc.cfg)
    lost, back = metrics.lost_time(result.log, st), metrics.recovered_time(result.log, st)
    assert result.log.crash_time is None and 12.0 < lost < back < 23.0, (lost, back)
    assert f"world  —  ftc lost control at {lost:.2f} s, recovered at {back:.2f} s" in _views(_nodes(path))


LOSES_CONTROL = ["duration=14", "faults.onset=11", "faults.rotor_speed=[{rotor: 1, delta: -600.0}]"]


def test_a_qsmc_run_that_loses_control_is_marked(tmp_path: Path) -> None:
    """`qsmc run` (the .rrd streamed while it flies) marks the loss of control at the scenario's metrics.lost_time."""
    from qsmc import metrics

    sc = scn.load(HEX, LOSES_CONTROL)
    path = tmp_path / "run.rrd"
    result = sim.run(sc, str(path))
    lost = metrics.lost_time(result.log, metrics.Settings.of(sc.cfg))
    assert result.log.crash_time is None and 11.0 < lost < 14.0  # lost control, never crashed
    assert f"world  —  proposed lost control at {lost:.2f} s" in _views(_nodes(path))
    assert _phase(path, "proposed")[0] == ["nominal", "fault", "lost"]


def test_a_sweeps_worst_flight_that_lost_control_is_named_and_marked(tmp_path: Path) -> None:
    """The worst-flight .rrd of a sweep names each flight by its axis values and seed and says when it lost
    control (#22.9: it named flights `proposed_1_flight14` and did not show 'lost control at 9.77 s')."""
    import pyarrow.parquet as pq

    from qsmc import cli

    sweep_file = tmp_path / "s.yaml"
    sweep_file.write_text(f"name: lost\nscenario: {HEX}\ncontrollers: [proposed]\nset:\n"
                          + "".join(f"  {s.split('=')[0]}: {s.split('=', 1)[1]}\n" for s in LOSES_CONTROL)
                          + "seeds: [3]\ngrid:\n  faults.rotor_speed[0].delta: [-100.0, -600.0]\nworst: {k: 1, by: max_post}\n")
    out = tmp_path / "out"
    assert cli.main(["sweep", str(sweep_file), "--jobs", "1", "--no-figures", "--out", str(out)]) in (0, 1)
    row = next(r for r in pq.read_table(out / "rows.parquet").to_pylist() if r["faults.rotor_speed[0].delta"] == -600)
    assert row["lost"] and not row["crashed"]
    nodes = _nodes(out / "worst_proposed.rrd")
    assert f"world  —  proposed_1_delta-600_seed3 lost control at {row['lost_time']:.2f} s" in _views(nodes)
