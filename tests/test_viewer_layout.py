"""The viewer's blueprint and styles, read back from the .rrd: y ranges after take-off, legends where no data is,
references unlike their flights, the view opening at the end, compare labels apart and every flight's status.
(What these look like: docs/viewer.md and its screenshots.)"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import rerun as rr

from qsmc import rerun_log, scenario as scn, sim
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
    thrust = rerun_log._Plot("thrust", [], [(log.t, log.wrench_cmd[:, 0])], 1)
    lo, hi = rerun_log._y_range(thrust, t_range)
    after = log.wrench_cmd[log.t >= rerun_log.TAKEOFF_SKIP, 0]
    assert log.wrench_cmd[log.t < 1.0, 0].max() > hi + 2 * (hi - lo)  # the take-off peak is off scale
    assert np.mean((after >= lo) & (after <= hi)) >= 0.998 and hi - lo < 3 * np.ptp(after)


def test_legend_only_where_it_fits() -> None:
    assert rerun_log._legend_fits(2, 4) and rerun_log._legend_fits(5, 3)
    assert not rerun_log._legend_fits(8, 4) and not rerun_log._legend_fits(14, 4) and not rerun_log._legend_fits(0, 1)


def test_blueprint_opens_at_the_end_with_legends_right_of_the_data(log: FlightLog, tmp_path: Path) -> None:
    rows = _blueprint_rows(_write(tmp_path, {"proposed": log}))
    play = [r for p, static, r in rows if p == "/time_panel" and static]
    assert play and play[0]["TimePanelBlueprint:play_state"] == [3]  # Following: cursor at the end of the data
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
