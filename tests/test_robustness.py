"""Runs that go wrong end cleanly: divergence is a reported crash, Ctrl-C or a kill leaves no half-written
.rrd under the final name, and the same scenario and seed give bit-identical results."""

from __future__ import annotations

import math
import os
import pty
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from qsmc import cli, flightsetup, metrics, scenario, sim

ROOT = Path(__file__).resolve().parent.parent
FAULT = ROOT / "scenarios" / "hexagon_fault.yaml"
NOISE = ROOT / "scenarios" / "hexagon_noise.yaml"
CRASH_LINE = re.compile(r"^crashed at t = (\d+\.\d{3}) s: (.+)$", re.M)


def qsmc(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-m", "qsmc", *args], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=300, stdin=subprocess.DEVNULL)


def read_rrd(path: Path) -> dict[str, list]:
    """Chunks of a .rrd per entity path; raises if the file is not a complete, loadable recording."""
    from rerun.chunk import RrdReader

    chunks: dict[str, list] = {}
    for chunk in RrdReader(path).stream():
        chunks.setdefault(str(chunk.entity_path).lstrip("/"), []).append(chunk)
    return chunks


def column(chunks: list, name: str) -> list:
    values: list = []
    for chunk in chunks:
        batch = chunk.to_record_batch()
        if name in batch.schema.names:
            values.extend(batch.column(name).to_pylist())
    return values


def fly(overrides: list[str], path: Path = FAULT):
    return sim.simulate(sim.setup(scenario.load(path, overrides)))


# --------------------------------------------------------------------------- divergence
def test_absurd_gain_is_a_reported_crash_with_a_loadable_rrd(tmp_path: Path) -> None:
    out = tmp_path / "x.rrd"
    proc = qsmc("run", str(FAULT), "--set", "controller.position_z.k=1e12", "--set", "duration=5",
                "--out", str(out), "-q", cwd=tmp_path)
    assert "Traceback" not in proc.stderr
    assert proc.returncode == 1, proc.stderr  # from the assertions: crashed == false fails
    m = CRASH_LINE.search(proc.stdout)
    assert m, proc.stdout
    t_crash = float(m.group(1))
    assert 0.0 < t_crash < 5.0
    flown = re.search(r"proposed, (\d+\.\d+) s flown", proc.stdout)
    assert flown and abs(float(flown.group(1)) - t_crash) <= 0.006  # metrics are those of the flight up to the crash
    assert re.search(r"RMSE \|p\| \[m\] +\d+\.\d+", proc.stdout), proc.stdout
    assert "assertion failed: crashed == false" in proc.stderr
    assert out.exists() and not [p for p in tmp_path.iterdir() if p.name.endswith(".partial")]
    chunks = read_rrd(out)
    events = [t for t in column(chunks["proposed/events"], "TextLog:text") for t in (t if isinstance(t, list) else [t])]
    assert any(f"crashed at t={t_crash:.3f} s" in e for e in events), events
    times = column(chunks["proposed/position/x"], "sim_time")
    last = max(t.total_seconds() for t in times)
    assert abs(last - t_crash) < 0.011, (last, t_crash)  # the flight up to the crash, and nothing after it


def test_crash_ends_the_log_at_the_crash_and_metrics_cover_the_flight() -> None:
    log = fly(["controller.position_z.k=1e12", "duration=5"])
    assert log.crash_time is not None and log.crash_reason == "tilt over 80 degrees"
    assert log.t[log.n - 1] == log.crash_time
    assert np.isfinite(log.pos[: log.n]).all() and np.isfinite(log.quat[: log.n]).all()
    assert math.isfinite(metrics.metric(log, "rmse_pos"))
    assert metrics.metric(log, "crash_time") == log.crash_time


def test_mujoco_instability_is_dated_at_the_failure_not_after_its_reset(tmp_path: Path, monkeypatch, capfd) -> None:
    """MuJoCo resets the state (and its clock) on a bad qacc: the crash must be reported where it happened."""
    monkeypatch.chdir(tmp_path)
    log = fly(["disturbance.force.x={window: {start: 0.5, value: 1e11}}", "duration=2"])
    assert log.crash_reason.startswith("MuJoCo found the simulation unstable: Nan, Inf or huge value in QACC")
    assert 0.5 <= log.crash_time < 0.51
    assert np.isfinite(log.pos[: log.n]).all() and log.t[log.n - 1] == log.crash_time
    assert np.abs(log.pos[log.n - 1]).max() < 10.0  # the last row is the state before the blow-up, not the reset
    assert "WARNING" not in capfd.readouterr().err  # MuJoCo's own print is replaced by the crash report
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_floor_hit_after_take_off_is_a_crash() -> None:
    overrides = ["duration=3", "faults.onset=1.0"] + [f"faults.rotor_speed[{i}]={{rotor: {i + 1}, delta: -2000}}"
                                                      for i in range(4)]
    log = fly(overrides)
    assert log.crash_reason == "hit the floor"
    assert 1.0 < log.crash_time < 3.0


def test_violent_take_off_is_not_a_floor_hit() -> None:
    """mj_step reports the contacts of the state it started from: leaving the floor in one step is no crash."""
    log = fly(["disturbance.force.z={window: {start: 0.0, end: 0.002, value: 1e6}}", "duration=0.3"])
    assert log.crash_time is None, log.crash_reason
    assert log.pos[log.n - 1, 2] > 1.0


def test_numerical_failure_in_the_loop_is_a_crash(capsys) -> None:
    code = cli.main(["run", str(FAULT), "--set", "trajectory.speed=1e300", "--set", "duration=1", "--no-rrd", "-q"])
    out, err = capsys.readouterr()
    assert code == 1
    m = CRASH_LINE.search(out)
    assert m and m.group(2) == "numerical failure in the control loop: overflow", out


def test_sine_overflow_in_a_profile_is_a_crash() -> None:
    log = fly(["disturbance.force.x={sine: {amplitude: 1, omega: 1e308}}", "duration=3"])
    assert log.crash_reason == "numerical failure in the control loop: domain error"
    assert 1.0 < log.crash_time < 3.0


def test_vehicle_mujoco_refuses_is_bad_input(capsys, monkeypatch) -> None:
    """A safety net behind the schema: whatever MuJoCo still refuses to compile is exit 2, before flying."""

    def refuse(*args, **kwargs):
        raise ValueError("Error: mass and inertia of moving bodies must be larger than mjMINVAL\nElement name ...")

    monkeypatch.setattr(flightsetup, "build_model", refuse)
    code = cli.main(["run", str(FAULT), "--no-rrd", "-q"])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    assert err == (f"qsmc: {FAULT}: vehicle: MuJoCo cannot build this vehicle: mass and inertia of moving bodies "
                   "must be larger than mjMINVAL\n")


# --------------------------------------------------------------------------- Ctrl-C and kill
def _read_until(fd: int, marker: str | None) -> str:
    """Read a pty until `marker` appears (or to its end for None)."""
    seen = b""
    while marker is None or marker.encode() not in seen:
        try:
            chunk = os.read(fd, 4096)
        except OSError:  # EIO: the other side has closed
            chunk = b""
        if not chunk:
            assert marker is None, f"the run ended before {marker!r}: {seen!r}"
            break
        seen += chunk
    return seen.decode(errors="replace")


@pytest.mark.parametrize("loop", ["compiled", "python"])
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_interrupt_mid_run_leaves_no_file(sig: int, loop: str, tmp_path: Path) -> None:
    out = tmp_path / "out" / "x.rrd"
    out.parent.mkdir()
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""),
               QSMC_LOOP="python" if loop == "python" else "")
    # a 300 s flight: about a second in the compiled loop, several in Python; the signal is sent as
    # soon as the progress line shows that the simulation runs
    master, slave = pty.openpty()  # stderr on a terminal: qsmc shows its progress line there
    proc = subprocess.Popen([sys.executable, "-m", "qsmc", "run", str(FAULT), "--set", "duration=300", "--out", str(out)],
                            cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=slave, text=True)
    os.close(slave)
    stderr = _read_until(master, "simulating")
    proc.send_signal(sig)
    stdout, _ = proc.communicate(timeout=120)
    stderr += _read_until(master, None)
    os.close(master)
    assert "Traceback" not in stderr
    assert proc.returncode == cli.EXIT_INTERRUPTED, stderr
    assert stderr.strip().endswith("qsmc: interrupted; no output file was written")
    assert "RMSE" not in stdout  # interrupted before the summary
    assert list(out.parent.iterdir()) == []  # neither x.rrd nor a temporary file


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_interrupt_while_writing_removes_the_temporary_file(sig: int, tmp_path: Path, monkeypatch, capfd) -> None:
    """A real signal arrives when part of the .rrd is on disk, under its temporary name: that file goes."""
    from qsmc import rerun_log

    out = tmp_path / "x.rrd"
    real = rerun_log._log_flight
    seen: list[list[tuple[str, int]]] = []

    def interrupted(stream, *args, **kwargs):  # _log_flight(the flight's stream, its next rows)
        real(stream, *args, **kwargs)
        stream.rec.flush()
        deadline = time.monotonic() + 30
        while not any(p.stat().st_size for p in tmp_path.iterdir()) and time.monotonic() < deadline:
            time.sleep(0.01)
        seen.append([(p.name, p.stat().st_size) for p in tmp_path.iterdir()])
        os.kill(os.getpid(), sig)  # the handler of qsmc.cli raises KeyboardInterrupt here
        time.sleep(5)
        raise AssertionError("not interrupted")

    monkeypatch.setattr(rerun_log, "_log_flight", interrupted)
    code = cli.main(["run", str(FAULT), "--set", "duration=0.5", "--out", str(out), "-q"])
    assert code == cli.EXIT_INTERRUPTED
    (name, size), = seen[0]  # the writer was midway, under a temporary name
    assert name.startswith(".x.rrd.") and name.endswith(".partial") and size > 0, seen
    err = capfd.readouterr().err  # fd 2: what Rerun's Rust code would log too
    assert err.strip().splitlines()[-1] == "qsmc: interrupted; no output file was written", err
    assert "Traceback" not in err and "WARN" not in err and "ERROR" not in err, err
    assert list(tmp_path.iterdir()) == []


def test_interrupt_keeps_a_previous_complete_file(tmp_path: Path, monkeypatch) -> None:
    from qsmc import rerun_log

    out = tmp_path / "x.rrd"
    assert cli.main(["run", str(FAULT), "--set", "duration=0.3", "--out", str(out), "-q"]) == 1
    before = out.read_bytes()

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(rerun_log, "_log_flight", interrupted)
    assert cli.main(["run", str(FAULT), "--set", "duration=0.4", "--out", str(out), "-q"]) == cli.EXIT_INTERRUPTED
    assert out.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == ["x.rrd"]
    read_rrd(out)


# --------------------------------------------------------------------------- determinism
def _fingerprint(log) -> dict[str, bytes]:
    """Every series of a flight log as raw bytes, plus every metric as its IEEE-754 bytes."""
    fp = {k: np.ascontiguousarray(getattr(log, k)[: log.n]).tobytes() for k in log.SERIES}
    fp.update({m: np.float64(metrics.metric(log, m)).tobytes() for m in scenario.METRICS})
    fp["crash"] = repr((log.crash_time, log.crash_reason)).encode()
    return fp


def test_same_scenario_and_seed_give_bit_identical_flights() -> None:
    a = fly(["duration=2"], NOISE)
    b = fly(["duration=2"], NOISE)
    assert _fingerprint(a) == _fingerprint(b)
    c = fly(["duration=2", "seed=2"], NOISE)  # the seed matters, so the check above is not vacuous
    assert c.euler_meas[: c.n].tobytes() != a.euler_meas[: a.n].tobytes()


def test_same_result_in_a_fresh_process(tmp_path: Path) -> None:
    """No hidden state (hash seeds, import order, a previous flight) reaches the numbers."""
    code = ("import sys, numpy as np; from qsmc import scenario, sim, metrics\n"
            f"log = sim.simulate(sim.setup(scenario.load({str(NOISE)!r}, ['duration=2'])))\n"
            "sys.stdout.write(' '.join(np.float64(metrics.metric(log, m)).tobytes().hex() for m in scenario.METRICS))\n")
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONHASHSEED="12345")
    there = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                           timeout=120, check=True).stdout.split()
    fly(["duration=1"], FAULT)  # something else first, in this process
    log = fly(["duration=2"], NOISE)
    here = [np.float64(metrics.metric(log, m)).tobytes().hex() for m in scenario.METRICS]
    assert here == there


def test_run_output_is_identical_except_the_wall_time(capsys) -> None:
    def run() -> str:
        assert cli.main(["run", str(NOISE), "--set", "duration=2", "--no-rrd", "-q"]) == 1
        out = capsys.readouterr().out
        return re.sub(r"in \d+\.\d+ s wall", "in ? s wall", out)

    assert run() == run()


def test_compare_table_does_not_depend_on_jobs(tmp_path: Path) -> None:
    tables = []
    for jobs in (1, 2):
        d = tmp_path / f"jobs{jobs}"
        proc = qsmc("compare", str(NOISE), "--controllers", "proposed,tsmc", "--jobs", str(jobs), "--set", "duration=1.5",
                    "--no-rrd", "--no-figures", "--out", str(d), cwd=tmp_path)
        assert proc.returncode in (0, 1) and "Traceback" not in proc.stderr, proc.stderr
        tables.append((d / "table.csv").read_bytes())
    assert tables[0] == tables[1]
