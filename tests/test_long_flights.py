"""Long flights (docs/long_flights.md): the log in chunks, kept in memory, spilled to a file or not kept; metrics
accumulated while flying; the .rrd streamed. CI flies short flights with small chunks so that every chunk path
runs (unaligned chunk edges, the last short chunk, a crash); the 1-hour flight is in benchmarks/run.py (e)."""

from __future__ import annotations

import math
import os
import time
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from qsmc import logstore, metrics, scenario, sim
from tests.test_rerun_log import _content

ROOT = Path(__file__).resolve().parent.parent

FAULT = ROOT / "scenarios" / "hexagon_fault.yaml"
WIND = ROOT / "scenarios" / "rotor_loss_lag_wind.yaml"  # motor lag, a rotor fault library entry, wind, sensors
CRASH = "disturbance.torque.x={window: {start: 20.0, end: 20.3, value: 5.0}}"  # flips it: tilt crash at 20.03 s


def series(log) -> dict[str, bytes]:
    return {k: np.ascontiguousarray(getattr(log, k)[: log.n]).tobytes() for k in log.SERIES}


def test_tapered_blocks_shrink_by_halves_towards_the_end_and_hold_the_same_rows():
    """The .rrd stream's blocks: big ones, then halves of what is left down to `taper`, so that little is left to
    write when the loop ends; the chunks and the log are the rows of an untapered flight, bit for bit."""
    sc = scenario.load(FAULT, ["duration=41"])
    whole = sim.simulate(sim.setup(sc), keep="memory")
    chunks = []
    log = sim.simulate(sim.setup(sc), keep="memory", chunk=8192, taper=1024, on_chunk=chunks.append)
    assert log.loop == "compiled"
    assert [c.n for c in chunks] == [8192] * 4 + [4096, 2048, 1024, 1024, 40]  # 41,000 rows
    joined = {k: b"".join(np.ascontiguousarray(getattr(c, k)[: c.n]).tobytes() for c in chunks) for k in whole.SERIES}
    assert joined == series(whole) == series(log)


@pytest.mark.parametrize("loop", ["compiled", "python"])
def test_the_rows_are_the_same_kept_in_memory_in_a_file_or_in_chunks(loop, tmp_path):
    sc = scenario.load(FAULT, ["duration=41" if loop == "compiled" else "duration=1.5"])
    whole = sim.simulate(sim.setup(sc), loop=loop, keep="memory")
    chunk = 7_777 if loop == "compiled" else 333  # not a divisor of the flight: a short last chunk
    spilled = sim.simulate(sim.setup(sc), loop=loop, keep="file", chunk=chunk, spill_dir=str(tmp_path))
    assert isinstance(spilled.pos, np.memmap) or isinstance(spilled.pos.base, np.memmap)
    assert list(tmp_path.iterdir()) == []  # the spill file is unlinked, mapped until the log goes
    chunks = []
    none = sim.simulate(sim.setup(sc), loop=loop, keep="none", chunk=chunk, on_chunk=chunks.append)
    assert none.n == 0 and none.rows_flown == whole.n and none.t_end == whole.t[whole.n - 1]
    assert [c.n for c in chunks[:-1]] == [chunk] * (len(chunks) - 1) and sum(c.n for c in chunks) == whole.n
    joined = {k: b"".join(np.ascontiguousarray(getattr(c, k)[: c.n]).tobytes() for c in chunks) for k in whole.SERIES}
    want = series(whole)  # wrench_act too: it is computed row by row, without BLAS, so chunks give the same bits
    assert series(spilled) == {k: want[k] for k in joined}
    assert joined == {k: want[k] for k in joined}
    for name in scenario.METRICS:  # batch metrics on the file-backed log: the same bits
        assert metrics.metric(spilled, name).hex() == metrics.metric(whole, name).hex(), name


def test_a_crash_in_a_chunked_flight_ends_it_where_the_whole_one_ends():
    sc = scenario.load(FAULT, ["duration=30", CRASH])
    whole = sim.simulate(sim.setup(sc), keep="memory")
    assert whole.crash_time is not None
    chunks = []
    none = sim.simulate(sim.setup(sc), keep="none", chunk=4_096, on_chunk=chunks.append)
    assert (none.crash_time, none.crash_reason, none.rows_flown) == (whole.crash_time, whole.crash_reason, whole.n)
    assert np.concatenate([c.pos for c in chunks]).tobytes() == whole.pos[: whole.n].tobytes()


@pytest.mark.slow
@pytest.mark.parametrize("crash", [False, True])
def test_a_run_that_keeps_no_rows_gives_the_batch_metrics_and_a_valid_rrd(crash, tmp_path, monkeypatch):
    """100 s with chunks of 2 500 steps (40 chunks): metrics accumulated while flying agree with the batch ones to
    1e-12, the .rrd is streamed, bounded and passes `rerun rrd verify`."""
    monkeypatch.setitem(sim._RrdStream.TARGET_CHUNK, "none", 2_500)
    sc = scenario.load(FAULT, ["duration=100"] + [CRASH.replace("20.", "75.")] * crash)
    batch = sim.run(sc, str(tmp_path / "batch.rrd"), keep="memory")
    long = sim.run(sc, str(tmp_path / "long.rrd"), keep="none")
    assert long.log.n == 0 and long.metrics is not None and long.log.rows_flown == batch.log.n
    assert [(a.text, a.passed) for a in long.assertions] == [(a.text, a.passed) for a in batch.assertions]
    for a, b in zip(long.assertions, batch.assertions):
        assert a.value == b.value or abs(a.value - b.value) <= 1e-12 * abs(b.value), a.text
    st = metrics.Settings.of(sc.cfg)
    s_long, s_batch = metrics.summarize(long.log, st, long.metrics), metrics.summarize(batch.log, st)
    assert s_long.rows == s_batch.rows and s_long.peak_omega_cmd == s_batch.peak_omega_cmd
    assert s_long.recovery == s_batch.recovery
    size = (tmp_path / "long.rrd").stat().st_size
    assert size < 1.5 * (tmp_path / "batch.rrd").stat().st_size
    assert sorted(p.name for p in tmp_path.iterdir()) == ["batch.rrd", "long.rrd"]
    from tests.test_output import rerun_exe

    verify = subprocess.run([rerun_exe(), "rrd", "verify", str(tmp_path / "long.rrd")], capture_output=True, text=True)
    assert verify.returncode == 0, verify.stdout + verify.stderr


@pytest.mark.slow
@pytest.mark.parametrize("path, log_rate", [(FAULT, 1000.0), (FAULT, 250.0), (WIND, 1000.0)])
def test_the_rrd_streamed_while_flying_is_the_one_written_after(path, log_rate, tmp_path, monkeypatch):
    monkeypatch.setitem(sim._RrdStream.TARGET_CHUNK, "memory", 1_000)
    duration = 12 if path == FAULT else 3  # 12 000 rows: decimated; the effects fly in the Python loop
    sc = scenario.load(path, [f"duration={duration}", f"output.log_rate_hz={log_rate:g}"])
    streamed = sim.run(sc, str(tmp_path / "streamed.rrd"))
    sim.write_rrd(streamed, str(tmp_path / "after.rrd"))
    a, b = _content(tmp_path / "streamed.rrd"), _content(tmp_path / "after.rrd")
    assert a.keys() == b.keys()
    for entity in a:
        assert a[entity] == b[entity], entity


def test_an_interrupt_mid_flight_leaves_no_rrd_and_no_spill_file(tmp_path, monkeypatch):
    monkeypatch.setattr(logstore.tempfile, "gettempdir", lambda: str(tmp_path))
    monkeypatch.setitem(sim._RrdStream.TARGET_CHUNK, "none", 2_000)
    sc = scenario.load(FAULT, ["duration=20"])
    seen = []

    def progress(t: float) -> None:
        seen.append(t)
        if t > 8.0:
            deadline = time.monotonic() + 60  # for the consumer thread to have opened the .rrd (a busy machine: later)
            while not any(p.name.endswith(".partial") for p in tmp_path.iterdir()) and time.monotonic() < deadline:
                time.sleep(0.01)
            assert any(p.name.endswith(".partial") for p in tmp_path.iterdir())  # the .rrd is being streamed
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sim.run(sc, str(tmp_path / "x.rrd"), progress=progress, keep="none")
    assert seen and list(tmp_path.iterdir()) == []

    def interrupt(t: float) -> None:
        if t > 8.0:
            assert len(list(tmp_path.iterdir())) == 1  # the spill file
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sim.simulate(sim.setup(sc), interrupt, keep="file")
    assert list(tmp_path.iterdir()) == []


def test_an_exception_in_on_chunk_ends_the_flight():
    def boom(chunk):
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"):
        sim.simulate(sim.setup(scenario.load(FAULT, ["duration=30"])), keep="none", chunk=1000, on_chunk=boom)


def test_auto_keeps_a_long_flight_out_of_memory(monkeypatch):
    monkeypatch.setenv("QSMC_LOG_MEMORY_MB", "1")  # 1 MB: a 2 s flight (2 000 rows, ~1.8 MB) does not fit
    log = sim.simulate(sim.setup(scenario.load(FAULT, ["duration=2"])))
    assert log.n == 2000 and isinstance(log.t.base, np.memmap)
    r = sim.run(scenario.load(FAULT, ["duration=2"]), None)
    assert r.log.n == 0 and r.log.rows_flown == 2000 and not math.isnan(r.metrics.metric("rmse_pos"))


def test_cli_long_flight_prints_its_metrics(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT), QSMC_LOG_MEMORY_MB="1")
    p = subprocess.run([sys.executable, "-m", "qsmc", "run", str(FAULT), "--set", "duration=3", "-q", "--out",
                        str(tmp_path / "x.rrd")], env=env, capture_output=True, text=True, timeout=120)
    assert "3.00 s flown" in p.stdout and "RMSE |p| [m]" in p.stdout and (tmp_path / "x.rrd").exists(), p.stderr


def _long_env() -> dict:
    return dict(os.environ, PYTHONPATH=str(ROOT), QSMC_LOG_MEMORY_MB="1")  # every flight is a long one


def test_a_disk_that_fills_mid_stream_leaves_nothing_and_one_line(tmp_path):
    """A real 1 MB tmpfs fills while the .rrd of a long flight (keeps no rows, ~5 MB of .rrd) is streamed: the
    flight goes on, its metrics are printed, then one line and exit 3; nothing is left on the disk."""
    from tests.test_output import ENOSPC_LINE, QUIET, assert_output_failure, tmpfs

    with tmpfs(tmp_path / "disk", 1 << 20) as disk:
        out = disk / "x.rrd"
        p = subprocess.run([sys.executable, "-m", "qsmc", "run", str(FAULT), "--set", "duration=30", *QUIET, "--out",
                            str(out)], env=_long_env(), capture_output=True, text=True, timeout=300)
        assert_output_failure(p, out, ENOSPC_LINE)
        assert "30.00 s flown" in p.stdout and "RMSE |p| [m]" in p.stdout
        assert list(disk.iterdir()) == []


@pytest.mark.parametrize("sig", ["SIGTERM", "SIGINT"])
def test_a_signal_mid_stream_leaves_nothing_and_one_line(sig, tmp_path):
    import signal

    out = tmp_path / "x.rrd"
    p = subprocess.Popen([sys.executable, "-m", "qsmc", "run", str(FAULT), "--set", "duration=600", "-q", "--out",
                          str(out)], env=_long_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not any(f.stat().st_size > 100_000 for f in tmp_path.iterdir()):
        time.sleep(0.05)  # until the temporary .rrd holds part of the flight
    partial = [f.name for f in tmp_path.iterdir()]
    p.send_signal(getattr(signal, sig))
    stdout, stderr = p.communicate(timeout=120)
    assert len(partial) == 1 and partial[0].endswith(".partial"), partial
    assert p.returncode == 130, stderr
    assert stderr.strip().splitlines() == ["qsmc: interrupted; no output file was written"], stderr
    assert list(tmp_path.iterdir()) == []
