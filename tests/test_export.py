"""Time series out: FlightLog.to_arrow/to_pandas, qsmc export from a scenario and from an .rrd, atomic writes."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq
import pytest

from qsmc import cli, export, rerun_log, scenario as scn, sim
from qsmc.flightlog import COLUMNS, DERIVED, FlightLog

ROOT = Path(__file__).resolve().parent.parent
HEX = ROOT / "scenarios" / "hexagon_fault.yaml"


@pytest.fixture(scope="module")
def log() -> FlightLog:
    """2.5 s of hexagon_fault with the fault moved to t = 1 s: take-off, fault, saturation and telemetry."""
    sc = scn.load(HEX, ["duration=2.5", "faults.onset=1.0"])
    return sim.run(sc, None).log


def _expected(log: FlightLog) -> dict[str, np.ndarray]:
    """Every exported column computed here from the FlightLog fields directly (not through COLUMNS)."""
    n = log.n
    out = {"t_s": log.t[:n]}
    xyz, rpy = "xyz", ("roll", "pitch", "yaw")
    for field, parts, unit in (("pos", xyz, "m"), ("vel", xyz, "m_per_s"), ("quat", "wxyz", ""),
                               ("euler", rpy, "rad"), ("euler_meas", rpy, "rad"), ("pos_ref", xyz, "m"),
                               ("euler_ref", rpy, "rad")):
        for j, p in enumerate(parts):
            out[f"{field}_{p}" + (f"_{unit}" if unit else "")] = getattr(log, field)[:n, j]
    for j, p in enumerate(xyz):
        out[f"pos_err_{p}_m"] = log.pos[:n, j] - log.pos_ref[:n, j]
    for j, p in enumerate(rpy):
        d = log.euler[:n, j] - log.euler_ref[:n, j]
        out[f"euler_err_{p}_rad"] = np.arctan2(np.sin(d), np.cos(d))
    for field in ("omega_cmd", "omega_act"):
        for j in range(4):
            out[f"{field}_{j + 1}_rad_per_s"] = getattr(log, field)[:n, j]
    for field in ("wrench_cmd", "wrench_act"):
        for j, (p, unit) in enumerate((("T", "N"), ("Mx", "N_m"), ("My", "N_m"), ("Mz", "N_m"))):
            out[f"{field}_{p}_{unit}"] = getattr(log, field)[:n, j]
    out["saturated"] = log.saturated[:n]
    for field, unit in (("dist_force", "N"), ("dist_torque", "N_m"), ("drag_force", "N")):
        for j, p in enumerate(xyz):
            out[f"{field}_{p}_{unit}"] = getattr(log, field)[:n, j]
    for j, name in enumerate(log.telemetry_names):
        out[f"ctrl_{name}"] = log.telemetry[:n, j]
    return out


def test_every_logged_field_has_a_declared_column() -> None:
    """A new FlightLog series needs an entry in flightlog.COLUMNS (telemetry is exported by its own names)."""
    declared = {c.source for c in COLUMNS}
    arrays = [f.name for f in dataclasses.fields(FlightLog) if f.type in ("np.ndarray",)]
    assert set(FlightLog.SERIES) <= set(arrays) | {"telemetry"}
    missing = [f for f in FlightLog.SERIES if f != "telemetry" and f not in declared]
    assert not missing, f"FlightLog fields without an entry in flightlog.COLUMNS: {missing}"
    assert declared - set(FlightLog.SERIES) == DERIVED


def test_declared_widths_cover_each_field(log: FlightLog) -> None:
    """The parts of a field's entries cover each of its columns exactly once."""
    for source in {c.source for c in COLUMNS}:
        data = log.series(source)
        width = 1 if data.ndim == 1 else data.shape[1]
        cols = sorted(c.first + j for c in COLUMNS if c.source == source for j in range(max(len(c.parts), 1)))
        assert cols == list(range(width)), source


def test_to_arrow_equals_the_flight_log(log: FlightLog) -> None:
    table = log.to_arrow()
    want = _expected(log)
    assert table.column_names == list(want)
    assert table.num_rows == log.n > 0
    for name, values in want.items():
        got = table[name].to_numpy()
        if name.startswith("euler_err"):
            np.testing.assert_allclose(got, values, rtol=0, atol=1e-12, err_msg=name)
        else:
            np.testing.assert_array_equal(got, values, err_msg=name)  # bit for bit
    assert log.saturated[:log.n].any(), "the test flight should saturate the allocator somewhere"
    meta = table.schema.metadata
    assert meta[b"qsmc.controller"] == b"proposed" and meta[b"qsmc.fault_onset_s"] == b"1.0"


def test_to_pandas_equals_the_flight_log(log: FlightLog) -> None:
    pytest.importorskip("pandas")
    df = log.to_pandas()
    assert list(df.columns) == log.column_names()
    np.testing.assert_array_equal(df["omega_act_3_rad_per_s"].to_numpy(), log.omega_act[:log.n, 2])
    np.testing.assert_array_equal(df["t_s"].to_numpy(), log.t[:log.n])
    assert df.attrs["qsmc.controller"] == "proposed"


def test_to_pandas_without_pandas_says_so(log: FlightLog, monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "pandas", None)  # import pandas now raises ImportError
    with pytest.raises(ImportError, match=r"needs pandas.*pip install pandas.*to_arrow"):
        log.to_pandas()


@pytest.mark.parametrize("fmt", ["parquet", "csv"])
def test_written_file_reads_back_equal(log: FlightLog, tmp_path: Path, fmt: str) -> None:
    path = export.write_table(export.log_table(log, "hexagon_fault"), tmp_path / f"flight.{fmt}")
    back = pq.read_table(path) if fmt == "parquet" else pacsv.read_csv(path)
    assert back.column_names == log.column_names()
    for name, values in _expected(log).items():
        got = back[name].to_numpy()
        if name.startswith("euler_err"):
            np.testing.assert_allclose(got, values, rtol=0, atol=1e-12, err_msg=name)
        else:
            np.testing.assert_array_equal(got, values, err_msg=name)  # CSV too: shortest round-trip decimals
    if fmt == "parquet":
        assert back.schema.metadata[b"qsmc.scenario"] == b"hexagon_fault"
    assert [p.name for p in tmp_path.iterdir()] == [f"flight.{fmt}"]
    assert (path.stat().st_mode & 0o777) == 0o666 & ~_umask()


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


def _rrd(log: FlightLog, path: Path, max_rows: int | None = None, monkeypatch=None) -> Path:
    if max_rows is not None:
        monkeypatch.setattr(rerun_log, "MAX_SERIES_ROWS", max_rows)
    rerun_log.write_rrd(path, {"proposed": log}, scenario_name="t", scenario_text="name: t\n", params={})
    return path


def test_rrd_export_gives_the_plotted_series(log: FlightLog, tmp_path: Path) -> None:
    """Below MAX_SERIES_ROWS the .rrd holds every sample: the export equals the log (as stored)."""
    table = export.rrd_table(_rrd(log, tmp_path / "f.rrd"))
    n = log.n
    np.testing.assert_allclose(table["t_s"].to_numpy(), log.t[:n], rtol=0, atol=1e-9)
    close = lambda name, want: np.testing.assert_allclose(table[name].to_numpy(), want, rtol=2e-7, atol=1e-30,  # noqa: E731
                                                         err_msg=name)
    close("position_x_m", log.pos[:n, 0])
    close("position_ref_z_m", log.pos_ref[:n, 2])
    close("attitude_roll_deg", np.degrees(log.euler[:n, 0]))
    close("rotors_omega_cmd_4_rad_per_s", log.omega_cmd[:n, 3])
    close("wrench_act_Mx_N_m", log.wrench_act[:n, 1])
    close("controller_s_x", log.telemetry[:n, 0])
    assert "position_error_fault_onset" not in table.column_names  # a plot marker, not a series


def test_rrd_export_of_an_enveloped_series_keeps_its_extremes(log: FlightLog, tmp_path: Path, monkeypatch) -> None:
    table = export.rrd_table(_rrd(log, tmp_path / "f.rrd", 500, monkeypatch))
    col = table["rotors_omega_act_1_rad_per_s"].to_numpy()
    kept = col[np.isfinite(col)]
    assert 500 <= len(kept) <= 504 < log.n
    want = log.omega_act[:log.n, 0]
    np.testing.assert_allclose([kept.min(), kept.max()], [want.min(), want.max()], rtol=2e-7)  # float32 or 64
    assert table.num_rows > len(kept)  # the series are enveloped separately: NaN where one has no sample


def _main(argv: list[str], capsys) -> tuple[int, str, str]:
    code = cli.main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_export_from_a_scenario_at_full_rate(tmp_path: Path, capsys) -> None:
    out = tmp_path / "f.csv"
    code, text, _ = _main(["export", str(HEX), "--set", "duration=0.5", "--controller", "tsmc", "--out", str(out)],
                          capsys)
    assert code == 0 and "500 rows" in text
    t = pacsv.read_csv(out)
    assert t.num_rows == 500 and t["t_s"].to_numpy()[1] == 0.001  # every 1 kHz step
    assert "ctrl_s_roll" in t.column_names


def test_cli_export_from_a_compare_rrd_needs_a_flight(tmp_path: Path, capsys, log: FlightLog) -> None:
    rrd = tmp_path / "c.rrd"
    rerun_log.write_rrd(rrd, {"proposed": log, "other": log}, scenario_name="c", scenario_text="", params={})
    code, _, err = _main(["export", str(rrd)], capsys)
    assert code == 2 and "holds 2 flights (proposed, other)" in err and err.count("\n") == 1
    code, text, _ = _main(["export", str(rrd), "--flight", "other"], capsys)
    assert code == 0 and (tmp_path / "c.parquet").is_file() and "other from" in text


@pytest.mark.parametrize("argv, message", [
    (["export", "{rrd}", "--set", "duration=1"], "--set: only for a scenario"),
    (["export", "{rrd}", "--flight", "nope"], "no flight 'nope'"),
    (["export", str(HEX), "--flight", "x"], "--flight: only for an .rrd"),
    (["export", str(HEX), "--out", "{tmp}/f.xlsx"], "cannot tell the format"),
    (["export", str(HEX), "--out", "{tmp}/missing/f.csv"], "does not exist"),
    (["export", "{tmp}/nothing.rrd"], "no such file"),
    (["export", "{tmp}/text.rrd"], "cannot read as a Rerun .rrd"),
])
def test_cli_export_bad_input(argv, message, tmp_path: Path, capsys, log: FlightLog) -> None:
    rrd = tmp_path / "f.rrd"
    if not rrd.exists():
        _rrd(log, rrd)
    (tmp_path / "text.rrd").write_text("not an rrd\n")
    argv = [a.format(rrd=rrd, tmp=tmp_path) for a in argv]
    code, _, err = _main(argv, capsys)
    assert code == 2 and message in err and err.count("\n") == 1 and "Traceback" not in err


def test_failed_write_leaves_nothing_and_keeps_the_old_file(tmp_path: Path, log: FlightLog, monkeypatch) -> None:
    out = tmp_path / "f.parquet"
    out.write_bytes(b"old")

    def half_then_fail(table, where, **kw):
        where.write(b"PAR1 half")
        raise KeyboardInterrupt

    monkeypatch.setattr(pq, "write_table", half_then_fail)
    with pytest.raises(KeyboardInterrupt):
        export.write_table(log.to_arrow(), out)
    assert out.read_bytes() == b"old" and [p.name for p in tmp_path.iterdir()] == ["f.parquet"]


def test_full_disk_is_an_output_error_and_leaves_nothing(tmp_path: Path, capsys, log: FlightLog) -> None:
    """A real full tmpfs (skipped where mounting one is not permitted)."""
    mnt = tmp_path / "small"
    mnt.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(mnt)], capture_output=True).returncode:
        pytest.skip("cannot mount a tmpfs here")
    try:
        code, _, err = _main(["export", str(_rrd(log, tmp_path / "f.rrd")), "--out", str(mnt / "f.csv")], capsys)
        assert code == cli.EXIT_OUTPUT == 3 and "cannot write" in err and "No space left" in err
        assert err.count("\n") == 1
        assert list(mnt.iterdir()) == []
    finally:
        subprocess.run(["umount", str(mnt)], check=True)


def test_version_is_the_package_metadata(capsys) -> None:
    from importlib.metadata import version

    with pytest.raises(SystemExit) as e:
        cli.main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out == f"qsmc {version('qsmc')}\n"
    run = subprocess.run([sys.executable, "-m", "qsmc", "--version"], capture_output=True, text=True, cwd=ROOT)
    assert run.returncode == 0 and run.stdout.strip() == f"qsmc {version('qsmc')}"


def test_exported_table_is_arrow_with_float64_and_bool(log: FlightLog) -> None:
    schema = log.to_arrow().schema
    assert {str(schema.field(n).type) for n in schema.names if n != "saturated"} == {"double"}
    assert schema.field("saturated").type == pa.bool_()
