"""write_rrd: the .rrd read back with Rerun's own reader holds the expected entities and rows, written atomically."""

from __future__ import annotations

import uuid
from collections import defaultdict
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

pytest.importorskip("rerun")
from rerun.chunk import RrdReader  # noqa: E402

from qsmc import decimate, rerun_flight, rerun_log  # noqa: E402
from qsmc.flightlog import FlightLog  # noqa: E402

TELEMETRY = ("s_z", "s_roll", "k_hat")


def make_log(n: int = 400, capacity: int = 500, *, seed: int = 0, fault: float | None = 0.2,
             crash: float | None = None) -> FlightLog:
    """A drone on a noisy circle at 1 kHz; rows >= n are garbage that must not be written."""
    rng = np.random.default_rng(seed)
    log = FlightLog.allocate(capacity, TELEMETRY, fault_onset=fault, crash_time=crash,
                             crash_reason="tilt limit" if crash is not None else None,
                             rotor_positions=np.array([[0.145, 0, 0], [0, 0.145, 0], [-0.145, 0, 0], [0, -0.145, 0]]))
    t = np.arange(capacity) * 1e-3
    yaw = 0.5 * t
    log.t[:] = t
    log.pos_ref[:] = np.stack([np.cos(t), np.sin(t), 1.0 + 0 * t], axis=1)
    log.pos[:] = log.pos_ref + 0.01 * rng.standard_normal((capacity, 3))
    log.euler[:] = np.stack([0.01 * np.sin(9 * t), 0.02 * np.cos(7 * t), yaw], axis=1)
    log.euler_ref[:] = log.euler + 0.001
    log.euler_meas[:] = log.euler + 0.001 * rng.standard_normal((capacity, 3))
    log.quat[:] = np.stack([np.cos(yaw / 2), 0 * t, 0 * t, np.sin(yaw / 2)], axis=1)
    log.omega_cmd[:] = 600 + rng.standard_normal((capacity, 4))
    log.omega_act[:] = log.omega_cmd - 1
    log.wrench_cmd[:] = [4.0, 0.0, 0.0, 0.0]
    log.wrench_act[:] = [3.9, 0.0, 0.0, 0.0]
    log.saturated[:] = np.arange(capacity) % 100 < 10
    log.telemetry[:] = rng.standard_normal((capacity, len(TELEMETRY)))
    log.n = n
    log.pos[n:] = np.nan
    return log


def write(path: Path, flights: dict[str, FlightLog]) -> None:
    rerun_log.write_rrd(path, flights, scenario_name="unit_circle", scenario_text="name: unit_circle\nduration: 0.4\n",
                        params={"mass": 0.41, "gains": {"k1": 2.0}, "note": "a|b"})


def read_back(path: Path) -> tuple[dict[str, int], dict[str, list], RrdReader]:
    """Temporal rows per entity path, and the static/temporal chunks per path."""
    reader = RrdReader(path)
    rows: dict[str, int] = defaultdict(int)
    chunks: dict[str, list] = defaultdict(list)
    for chunk in reader.stream():
        chunks[chunk.entity_path].append(chunk)
        if not chunk.is_static:
            rows[chunk.entity_path] += chunk.num_rows
    return dict(rows), dict(chunks), reader


def column(chunks: list, name: str) -> list:
    """All values of one column over the given chunks, in chunk order (durations as int ns)."""
    values: list = []
    for chunk in chunks:
        batch = chunk.to_record_batch()
        if name in batch.schema.names:
            col = batch.column(name)
            values.extend((col.cast(pa.int64()) if pa.types.is_duration(col.type) else col).to_pylist())
    return values


def test_single_flight_entities_and_rows(tmp_path: Path) -> None:
    log = make_log(n=400, crash=0.35)
    path = tmp_path / "run.rrd"
    write(path, {"proposed": log})
    rows, chunks, reader = read_back(path)

    for p in ("/proposed/world/drone", "/proposed/position/x", "/proposed/position_ref/z",
              "/proposed/position_error/norm", "/proposed/attitude/roll", "/proposed/attitude_ref/yaw",
              "/proposed/attitude_measured/pitch", "/proposed/attitude_error/roll", "/proposed/rotors/omega_cmd/1",
              "/proposed/rotors/omega_act/4", "/proposed/wrench/cmd/T", "/proposed/wrench/act/Mz",
              *(f"/proposed/controller/{name}" for name in TELEMETRY)):
        assert rows.get(p) == log.n, p
    for p in ("/scenario/yaml", "/scenario/params", "/world/path_ref", "/proposed/world/path_flown",
              "/proposed/world/drone/rotors", "/proposed/world/drone/arms"):
        assert p in chunks and all(c.is_static for c in chunks[p]), p

    assert "```yaml\nname: unit_circle" in column(chunks["/scenario/yaml"], "TextDocument:text")[0][0]
    table = column(chunks["/scenario/params"], "TextDocument:text")[0][0]
    assert "| `gains.k1` | 2.0 |" in table and "a\\|b" in table

    x = np.array(column(chunks["/proposed/position/x"], "Scalars:scalars")).ravel()
    np.testing.assert_allclose(x, log.pos[:log.n, 0], rtol=1e-6, atol=1e-6)
    quat = np.array(column(chunks["/proposed/world/drone"], "Transform3D:quaternion")).reshape(-1, 4)
    np.testing.assert_allclose(quat, log.quat[:log.n][:, [1, 2, 3, 0]], atol=1e-6)

    events = column(chunks["/proposed/events"], "TextLog:text")
    levels = column(chunks["/proposed/events"], "TextLog:level")
    assert len(events) == 2 and any("tilt limit" in e[0] for e in events)
    assert [["WARN"], ["ERROR"]] == levels
    assert rows["/proposed/markers/position_error_norm_m/fault_onset"] == 2  # a vertical line: two samples
    assert rows["/proposed/markers/position_error_norm_m/crash"] == 2
    assert column(chunks["/proposed/status/phase"], "StateChange:state") == [["nominal"], ["fault"], ["crashed"]]

    rec = reader.recordings()
    assert len(rec) == 1 and rec[0].application_id == "qsmc"
    assert rec[0].recording_id == str(uuid.uuid5(uuid.NAMESPACE_URL, "qsmc:qsmc:unit_circle"))
    assert len(reader.blueprints()) == 1
    assert len(reader.store()) > 0  # needs the footer, so the file was closed properly
    assert list(tmp_path.iterdir()) == [path]  # and no temporary file


def test_two_flights_have_both_prefixes(tmp_path: Path) -> None:
    path = tmp_path / "two.rrd"
    write(path, {"proposed": make_log(n=300, seed=1), "tsmc": make_log(n=250, seed=2, fault=None)})
    rows, chunks, _ = read_back(path)
    for name, n in (("proposed", 300), ("tsmc", 250)):
        assert rows[f"/{name}/position/x"] == n
        assert rows[f"/{name}/world/drone"] == n
        assert f"/{name}/world/path_flown" in chunks
    assert not any(p.startswith("/tsmc/markers/") for p in rows)  # the shared onset is marked once, by proposed
    assert "/proposed/markers/position_x_m/fault_onset" in rows
    assert "/tsmc/events" not in rows
    assert sorted({p.split("/")[1] for p in rows}) == ["proposed", "tsmc"]


def test_long_series_are_decimated_keeping_extremes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(decimate, "MAX_SERIES_ROWS", 100)
    log = make_log(n=5000, capacity=5000)
    log.omega_cmd[1234, 0] = 5000.0
    log.omega_cmd[4321, 0] = -5.0
    path = tmp_path / "long.rrd"
    write(path, {"proposed": log})
    rows, chunks, _ = read_back(path)
    assert 2 < rows["/proposed/rotors/omega_cmd/1"] <= 102
    values = np.array(column(chunks["/proposed/rotors/omega_cmd/1"], "Scalars:scalars")).ravel()
    assert values.max() == 5000.0 and values.min() == -5.0
    times = column(chunks["/proposed/rotors/omega_cmd/1"], "sim_time")
    assert times == sorted(times) and times[0] == 0 and times[-1] == round(log.t[log.n - 1] * 1e9)


def test_failure_leaves_no_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capfd) -> None:
    path = tmp_path / "fail.rrd"
    seen: list[list[str]] = []

    def boom(*args: object, **kwargs: object) -> None:
        seen.append([p.name for p in tmp_path.iterdir()])  # midway: only a temporary file of its own
        raise RuntimeError("boom")

    monkeypatch.setattr(rerun_log, "_log_flight", boom)
    with pytest.raises(RuntimeError, match="boom"):
        write(path, {"proposed": make_log()})
    assert len(seen) == 1 and len(seen[0]) == 1 and seen[0][0].startswith(".fail.rrd.") \
        and seen[0][0].endswith(".partial"), seen
    assert list(tmp_path.iterdir()) == []
    assert capfd.readouterr().err == ""  # no error logged by Rerun's file sink


def test_failure_keeps_previous_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "keep.rrd"
    path.write_bytes(b"previous")
    bad = make_log()
    bad.pos = bad.pos[:, :2]  # wrong shape: rerun (strict inside write_rrd) or numpy must raise
    with pytest.raises(Exception):
        write(path, {"proposed": bad})
    assert path.read_bytes() == b"previous"
    assert list(tmp_path.iterdir()) == [path]


@pytest.mark.parametrize("name", ["", "a/b", "world", "scenario", "has space"])
def test_bad_flight_names_rejected(tmp_path: Path, name: str) -> None:
    with pytest.raises(ValueError):
        write(tmp_path / "x.rrd", {name: make_log()})
    assert list(tmp_path.iterdir()) == []


def _reference_minmax_indices(y: np.ndarray, max_rows: int) -> np.ndarray:
    """The bucket envelope as first written: pad the last bucket with y[-1], argmin/argmax per bucket, plus ends."""
    n = len(y)
    if n <= max_rows:
        return np.arange(n)
    size = -(-2 * n // max_rows)
    n_blocks = -(-n // size)
    blocks = np.concatenate((y, np.full(n_blocks * size - n, y[-1]))).reshape(n_blocks, size)
    starts = np.arange(n_blocks) * size
    i_min, i_max = starts + np.argmin(blocks, axis=1), starts + np.argmax(blocks, axis=1)
    pairs = np.stack((np.minimum(i_min, i_max), np.maximum(i_min, i_max)), axis=1)
    keep = np.ones_like(pairs, dtype=bool)
    keep[:, 1] = pairs[:, 1] != pairs[:, 0]
    idx = np.minimum(pairs[keep], n - 1)
    return np.concatenate(([0] if idx[0] else [], idx, [n - 1] if idx[-1] != n - 1 else [])).astype(np.int64)


def test_minmax_indices_match_the_reference_on_ties_nan_and_signed_zeros() -> None:
    rng = np.random.default_rng(7)
    for trial in range(600):
        n, max_rows = int(rng.integers(1, 2500)), int(rng.integers(1, 300))
        y = rng.standard_normal(n)
        kind = trial % 5
        if kind == 1:
            y = np.round(y * 2) / 2  # many ties inside buckets
        elif kind == 2:
            y[rng.random(n) < 0.05] = np.nan
        elif kind == 3:
            y[rng.random(n) < 0.1] = rng.choice([np.inf, -np.inf, 0.0, -0.0])
        elif kind == 4:
            y = np.where(rng.random(n) < 0.5, 0.0, -0.0)
        got = decimate.minmax_indices(y, max_rows)
        np.testing.assert_array_equal(got, _reference_minmax_indices(y, max_rows), err_msg=f"{trial=} {n=} {max_rows=}")
        assert got.dtype == np.int64


def test_deg_and_wrap180_are_bitwise_numpy() -> None:
    rng = np.random.default_rng(3)
    x = np.concatenate((rng.standard_normal(100_000) * 10.0 ** rng.integers(-300, 300, 100_000),
                        [0.0, -0.0, np.inf, -np.inf, np.nan, 5e-324, -5e-324, np.pi, -np.pi, 1e308, -1e308]))
    edges = [-180.0, 180.0, 179.99999999999997, -180.00000000000003, 0.0, -0.0, np.inf, -np.inf, np.nan]
    d = np.concatenate((rng.uniform(-1000.0, 1000.0, 100_000), edges))
    f32 = rng.standard_normal(1000).astype(np.float32)
    with np.errstate(all="ignore"):
        np.testing.assert_array_equal(rerun_flight.deg(x).view(np.int64), np.rad2deg(x).view(np.int64))
        wrapped = ((d + 180.0) % 360.0 - 180.0).view(np.int64)
        np.testing.assert_array_equal(rerun_flight.wrap180(d.copy()).view(np.int64), wrapped)
        assert rerun_flight.deg(f32).dtype == np.float32
        np.testing.assert_array_equal(rerun_flight.deg(f32), np.rad2deg(f32))


@pytest.mark.parametrize("layout", ["C", "F", "row buffer"])
def test_rows_of_any_layout(layout: str) -> None:
    a = np.arange(60.0).reshape(20, 3)
    if layout == "F":
        a = np.asfortranarray(a)
    elif layout == "row buffer":
        buf = np.zeros((20, 50))
        buf[:, 7:10] = a
        a = buf[:, 7:10]
    rows = rerun_flight.by_component(a)
    assert rows.flags.c_contiguous and rows.shape == (3, 20)
    np.testing.assert_array_equal(rows, np.arange(60.0).reshape(20, 3).T)


def test_line_style_matches_series_lines(tmp_path: Path) -> None:
    """The static style columns built directly read back like rr.SeriesLines logged the ordinary way."""
    import rerun as rr

    path = tmp_path / "style.rrd"
    rec = rr.RecordingStream("style_test", recording_id=str(uuid.uuid4()))
    rec.save(str(path))
    cases = [("a [m]", (76, 155, 232), 1.5, True, "MinMax"), ("b e_x", (1, 2, 255), 1.0, False, "MinMax"),
             ("fault onset", (255, 170, 0), 1.5, None, "Off")]
    for i, (label, colour, width, visible, policy) in enumerate(cases):
        kw = {} if visible is None else {"visible_series": [visible]}
        rec.log(f"ref/{i}", rr.SeriesLines(names=label, colors=colour, widths=width, aggregation_policy=policy, **kw),
                static=True)
        rec.send_columns(f"new/{i}", indexes=[], columns=rerun_flight.line_style(label, colour, width, visible, policy))
    rec.flush()
    rec.disconnect()
    _, chunks, _ = read_back(path)

    def data(chunk_list: list) -> dict:
        (chunk,) = chunk_list
        assert chunk.is_static and chunk.num_rows == 1
        batch = chunk.to_record_batch()
        return {f.name: (f.type, {k: v for k, v in (f.metadata or {}).items()}, batch.column(f.name).to_pylist())
                for f in batch.schema if (f.metadata or {}).get(b"rerun:kind") == b"data"}

    for i in range(len(cases)):
        assert data(chunks[f"/new/{i}"]) == data(chunks[f"/ref/{i}"])


def _content(path: Path) -> dict[str, tuple]:
    """Every column's values per entity path (temporal and static), sorted by time: the file's content however
    Rerun cut it into chunks."""
    _, chunks, _ = read_back(path)
    out: dict[str, tuple] = {}
    for entity, cs in chunks.items():
        if entity == "/__properties":  # the recording's start time
            continue
        for static in (True, False):
            sel = [c for c in cs if c.is_static == static]
            if not sel:
                continue
            names = sorted({n for c in sel for n in c.to_record_batch().schema.names} - {"rerun.controls.RowId"})
            if static:
                out[f"{entity} {static}"] = (names, [tuple(column(sel, n)[-1:]) for n in names])
            else:
                out[f"{entity} {static}"] = (names, _in_time_order(sel, names))
    return out


def _in_time_order(chunks: list, names: list[str]) -> pa.Table | list[tuple]:
    """The temporal rows of `chunks` as one table sorted by its timelines (the columns that are not
    "Archetype:component"); where rows share their times, as tuples sorted by their text. Either way one
    order, whatever the chunks were."""
    batches = [c.to_record_batch() for c in chunks]
    assert all(set(b.schema.names) >= set(names) for b in batches)  # every chunk holds every column
    cols = {}
    for n in names:
        col = pa.chunked_array([b.column(n) for b in batches]).combine_chunks()
        cols[n] = col.cast(pa.int64()) if pa.types.is_duration(col.type) else col
    table = pa.table(cols)
    times = [n for n in names if ":" not in n]
    if len(table.group_by(times).aggregate([])) == len(table):
        return table.sort_by([(n, "ascending") for n in times])
    return sorted(zip(*(cols[n].to_pylist() for n in names)), key=repr)


@pytest.mark.parametrize("chunk", [333, 64, 1])
def test_a_flight_streamed_in_chunks_gives_the_file_written_whole(tmp_path: Path, monkeypatch, chunk: int) -> None:
    monkeypatch.setattr(decimate, "MAX_SERIES_ROWS", 200)  # buckets of 50 rows for the 5000 below
    monkeypatch.setattr(decimate, "MAX_TRANSFORM_ROWS", 300)
    monkeypatch.setattr(decimate, "MAX_PATH_POINTS", 70)
    log = make_log(n=4999 if chunk != 1 else 997, capacity=5000, crash=0.9)
    whole, streamed = tmp_path / "whole.rrd", tmp_path / "streamed.rrd"
    write(whole, {"proposed": log})
    with rerun_log.RrdWriter(streamed, {"proposed": log.n}, scenario_name="unit_circle",
                             scenario_text="name: unit_circle\nduration: 0.4\n",
                             params={"mass": 0.41, "gains": {"k1": 2.0}, "note": "a|b"}) as w:
        for k in range(0, log.n, chunk):
            w.add("proposed", log.rows(k, k + chunk))
        w.close({"proposed": log})
    a, b = _content(whole), _content(streamed)
    assert a.keys() == b.keys()
    for entity in a:
        assert a[entity] == b[entity], entity
    rows, _, _ = read_back(streamed)
    assert 0 < rows["/proposed/position/x"] < 2 * 200 + 3 or chunk == 1


def test_an_aborted_stream_leaves_nothing(tmp_path: Path) -> None:
    log = make_log()
    path = tmp_path / "x.rrd"
    with pytest.raises(KeyboardInterrupt):
        with rerun_log.RrdWriter(path, {"proposed": log.n}, scenario_name="s", scenario_text="", params={}) as w:
            w.add("proposed", log.rows(0, 100))
            raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("n", [0, 1, 2, 4097])
def test_the_scalar_columns_are_the_ones_rerun_s_archetype_makes(n: int) -> None:
    # rerun_flight builds a series' columns from its arrays (a fifth of the Python cost): the same Arrow arrays,
    # types and descriptor as rr.Scalars.columns and rr.TimeColumn, or the file would change with it
    import rerun as rr
    from rerun._send_columns import build_column_args

    rng = np.random.default_rng(n)
    y = rng.standard_normal(n)
    y[: n // 3] = np.nan if n > 2 else y[: n // 3]
    ns = np.cumsum(rng.integers(1, 10**6, n)).astype(np.int64)
    times, cols = build_column_args([rerun_flight.time_column(ns)], [rerun_flight.scalars_column(y)])
    ref_times, ref_cols = build_column_args([rr.TimeColumn(rerun_flight.TIMELINE, duration=ns.view("timedelta64[ns]"))],
                                            rr.Scalars.columns(scalars=y))
    assert list(times) == list(ref_times) and list(cols) == list(ref_cols)
    for k in times:
        assert times[k].type == ref_times[k].type and times[k].equals(ref_times[k])
    for k in cols:  # bit for bit (NaN is not equal to itself for Arrow's equals)
        a, b = cols[k], ref_cols[k]
        assert a.type == b.type and a.null_count == b.null_count == 0 and a.offsets.equals(b.offsets)
        assert np.asarray(a.values).tobytes() == np.asarray(b.values).tobytes()
