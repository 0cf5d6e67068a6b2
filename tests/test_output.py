"""Every output file is valid or absent: each .rrd passes `rerun rrd verify`; a full disk (a real small tmpfs),
a directory removed mid-flight or two processes writing the same --out never leave a broken file under the name."""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Iterator

import pytest

from qsmc import cli, output, rerun_log, scenario, sim

ROOT = Path(__file__).resolve().parent.parent
FAULT = ROOT / "scenarios" / "hexagon_fault.yaml"
# one assertion that always holds: nothing on stderr (a failure must be its only line), and not "nothing was
# checked" (exit 5)
ALWAYS = "assertions=[{metric: crash_time, above: -1.0}]"
QUIET = ["--set", ALWAYS, "-q"]
ENOSPC_LINE = "cannot write the file: No space left on device"


def qsmc(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-m", "qsmc", *args], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=300, stdin=subprocess.DEVNULL)


def rerun_exe() -> str:
    exe = Path(sys.executable).parent / "rerun"  # the CLI of rerun-sdk, installed next to this Python
    found = str(exe) if exe.exists() else shutil.which("rerun")
    assert found, "the rerun CLI of rerun-sdk is not installed"
    return found


def rrd_verify(path: Path) -> subprocess.CompletedProcess:
    return subprocess.run([rerun_exe(), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120,
                          env=dict(os.environ, RERUN_ANALYTICS="off"), stdin=subprocess.DEVNULL)


def assert_verified(path: Path) -> None:
    proc = rrd_verify(path)
    assert proc.returncode == 0, f"rerun rrd verify {path}:\n{proc.stdout}{proc.stderr}"
    assert "verified without error" in proc.stdout + proc.stderr


def no_temporary_files(directory: Path) -> bool:
    return not [p for p in directory.iterdir() if p.name.endswith(output.TEMP_SUFFIX)]


# --------------------------------------------------------------------------- rerun rrd verify
def test_every_rrd_passes_rerun_verify(tmp_path: Path, capsys) -> None:
    """A run, a crashed flight and a comparison: Rerun's own check, footers included, finds no error (it found
    "Expected Float64 but found Float32" on every Scalars column when they were stored as float32)."""
    run, crash, cmp = tmp_path / "run.rrd", tmp_path / "crash.rrd", tmp_path / "cmp"
    assert cli.main(["run", str(FAULT), "--set", "duration=2", "--out", str(run), *QUIET]) == cli.EXIT_OK
    assert cli.main(["run", str(FAULT), "--set", "controller.position_z.k=1e12", "--set", "duration=5",
                     "--out", str(crash), "-q"]) == cli.EXIT_FAILED
    assert "crashed at t =" in capsys.readouterr().out
    assert cli.main(["compare", str(FAULT), "--controllers", "proposed,tsmc", "--set", "duration=2",
                     "--no-figures", "--out", str(cmp)]) in (cli.EXIT_OK, cli.EXIT_FAILED)
    for path in (run, crash, cmp / "compare.rrd"):
        assert_verified(path)
        rerun_log.check_rrd_file(path)
    assert no_temporary_files(tmp_path) and no_temporary_files(cmp)


def test_scalars_are_float64_at_full_precision(tmp_path: Path) -> None:
    from rerun.chunk import RrdReader

    log = sim.simulate(sim.setup(scenario.load(FAULT, ["duration=0.2"])))
    path = tmp_path / "x.rrd"
    rerun_log.write_rrd(path, {"proposed": log}, scenario_name="x", scenario_text="", params={})
    values = []
    for chunk in RrdReader(path).stream():
        if chunk.entity_path == "/proposed/position/z" and not chunk.is_static:
            col = chunk.to_record_batch().column("Scalars:scalars")
            assert str(col.type.value_type) == "double"
            values.extend(v[0] for v in col.to_pylist())
    assert values == log.pos[: log.n, 2].tolist()  # bit for bit, not rounded to float32


def test_truncated_rrd_is_refused(tmp_path: Path) -> None:
    """The footer check that `output` applies before naming the file refuses any truncation of a real .rrd."""
    path = tmp_path / "x.rrd"
    log = sim.simulate(sim.setup(scenario.load(FAULT, ["duration=0.1"])))
    rerun_log.write_rrd(path, {"proposed": log}, scenario_name="x", scenario_text="", params={})
    data = path.read_bytes()
    rerun_log.check_rrd_bytes(data)
    for cut in (0, 3, 100, len(data) // 2, len(data) - 33, len(data) - 32, len(data) - 1):
        with pytest.raises(ValueError):
            rerun_log.check_rrd_bytes(data[:cut])
    with pytest.raises(ValueError):
        rerun_log.check_rrd_bytes(data + b"\0")


# --------------------------------------------------------------------------- output.atomic
def test_atomic_publishes_only_a_verified_file(tmp_path: Path) -> None:
    path = tmp_path / "f.bin"
    output.write_bytes(path, b"first")
    assert path.read_bytes() == b"first" and list(tmp_path.iterdir()) == [path]
    assert (path.stat().st_mode & 0o777) == 0o666 & ~output._UMASK  # as open() would make it, not mkstemp's 0600

    def refuse(tmp: str) -> None:
        assert Path(tmp).parent == tmp_path and Path(tmp).read_bytes() == b"second"  # fsynced, in the same dir
        raise ValueError("no footer")

    with pytest.raises(output.OutputError, match=r"f.bin: the written file is incomplete: no footer"):
        output.write_bytes(path, b"second", verify=refuse)
    with pytest.raises(KeyboardInterrupt):
        with output.atomic(path) as f:
            f.write(b"third")
            raise KeyboardInterrupt
    assert path.read_bytes() == b"first" and list(tmp_path.iterdir()) == [path]


def test_atomic_uses_a_unique_temporary_file(tmp_path: Path) -> None:
    path = tmp_path / "f.bin"
    with output.atomic(path) as a, output.atomic(path) as b:
        names = [Path(os.readlink(f"/proc/self/fd/{f.fileno()}")) for f in (a, b)]
        assert names[0] != names[1] and names[0].parent == names[1].parent == tmp_path
        a.write(b"a")
        b.write(b"b")
        assert len(list(tmp_path.iterdir())) == 2
    assert path.read_bytes() == b"a" and list(tmp_path.iterdir()) == [path]  # b then a: the later rename wins


# --------------------------------------------------------------------------- a full disk, for real
@contextlib.contextmanager
def tmpfs(where: Path, size: int) -> Iterator[Path]:
    """A real tmpfs of `size` bytes at `where` (as root, as in CI); skipped where mounting is refused."""
    where.mkdir()
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here (needs root): {proc.stderr.strip() or proc.returncode}")
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], check=False)


def fill(directory: Path) -> None:
    """Fill the file system of `directory` to the last byte."""
    with open(directory / "filler", "wb", buffering=0) as f, contextlib.suppress(OSError):
        while True:
            f.write(b"\0" * 4096)


def assert_output_failure(proc: subprocess.CompletedProcess, path: Path, what: str = ENOSPC_LINE,
                          other_stderr: tuple[str, ...] = ()) -> None:
    """Exit 3, exactly one line on stderr (besides the given prefixes) naming the file; metrics printed first."""
    assert proc.returncode == cli.EXIT_OUTPUT, (proc.returncode, proc.stdout, proc.stderr)
    lines = [ln for ln in proc.stderr.splitlines() if not ln.startswith(other_stderr or ("\0",))]
    assert lines == [f"qsmc: {path}: {what}"], proc.stderr  # no Traceback, no log line of Rerun's
    assert "wrote" not in proc.stdout


def test_full_disk_at_the_start_of_the_rrd(tmp_path: Path) -> None:
    with tmpfs(tmp_path / "disk", 256 * 1024) as disk:
        fill(disk)
        out = disk / "x.rrd"
        proc = qsmc("run", str(FAULT), "--set", "duration=2", "--out", str(out), *QUIET, cwd=tmp_path)
        assert_output_failure(proc, out)
        assert "RMSE |p| [m]" in proc.stdout and "crashed" in proc.stdout  # the metrics are out
        assert sorted(p.name for p in disk.iterdir()) == ["filler"]  # neither x.rrd nor a temporary file


@pytest.mark.slow
def test_full_disk_mid_rrd_keeps_the_previous_file(tmp_path: Path) -> None:
    """The file system fills in the middle of the .rrd: the previous complete recording stays under the name."""
    probe = tmp_path / "probe.rrd"  # the two files it needs are made in this process; the run that fails is real
    assert cli.main(["run", str(FAULT), "--set", "duration=2", "--out", str(probe), *QUIET]) == cli.EXIT_OK
    full = probe.stat().st_size
    previous = tmp_path / "previous.rrd"
    assert cli.main(["run", str(FAULT), "--set", "duration=0.3", "--out", str(previous), *QUIET]) == cli.EXIT_OK
    room = previous.stat().st_size + full // 2  # the previous file, and half of the new one
    with tmpfs(tmp_path / "disk", -(-room // 4096) * 4096) as disk:
        out = disk / "x.rrd"
        shutil.copyfile(previous, out)
        proc = qsmc("run", str(FAULT), "--set", "duration=2", "--out", str(out), *QUIET, cwd=tmp_path)
        assert_output_failure(proc, out)
        assert "RMSE |p| [m]" in proc.stdout
        assert [p.name for p in disk.iterdir()] == ["x.rrd"]  # the temporary file is gone
        assert out.read_bytes() == previous.read_bytes()
        assert_verified(out)


@pytest.mark.slow
def test_full_disk_in_compare(tmp_path: Path) -> None:
    """qsmc compare: a full disk at the tables, and one that fills in the middle of compare.rrd."""
    args = ["compare", str(FAULT), "--controllers", "proposed", "--set", "duration=2", "--set", ALWAYS,
            "--set", "compare.assertions=[]", "--no-figures"]
    assert cli.main([*args, "--out", str(tmp_path / "probe")]) == cli.EXIT_OK  # the sizes; the failing runs are real
    sizes = {p.name: p.stat().st_size for p in (tmp_path / "probe").iterdir()}
    assert sorted(sizes) == ["compare.rrd", "table.csv", "table.md"]
    with tmpfs(tmp_path / "full", 256 * 1024) as disk:
        fill(disk)
        out = disk / "cmp"
        out.mkdir()
        proc = qsmc(*args, "--out", str(out), cwd=tmp_path)
        assert_output_failure(proc, out / "table.md", other_stderr=("hexagon_fault: flying",))
        assert "RMSE" in proc.stdout  # the table is printed first
        assert list(out.iterdir()) == []
    room = sizes["table.md"] + sizes["table.csv"] + sizes["compare.rrd"] // 2 + 3 * 4096
    with tmpfs(tmp_path / "half", -(-room // 4096) * 4096) as disk:
        out = disk / "cmp"
        proc = qsmc(*args, "--out", str(out), cwd=tmp_path)
        assert_output_failure(proc, out / "compare.rrd", other_stderr=("hexagon_fault: flying",))
        assert sorted(p.name for p in out.iterdir()) == ["table.csv", "table.md"]  # complete; no compare.rrd
        assert (out / "table.csv").read_bytes() == (tmp_path / "probe" / "table.csv").read_bytes()


# --------------------------------------------------------------------------- the output directory
def test_python_run_checks_the_directory_before_flying(tmp_path: Path, monkeypatch) -> None:
    def no_flight(*args, **kwargs):
        raise AssertionError("flew although the .rrd cannot be written")

    monkeypatch.setattr(sim, "simulate", no_flight)
    out = tmp_path / "runs" / "mine.rrd"
    with pytest.raises(output.OutputError, match=f"{out}: the directory {out.parent} does not exist"):
        sim.run(scenario.load(FAULT, ["duration=0.2"]), str(out))
    assert list(tmp_path.iterdir()) == []


def test_directory_removed_mid_flight_is_one_line(tmp_path: Path, monkeypatch, capsys) -> None:
    out = tmp_path / "runs" / "x.rrd"
    out.parent.mkdir()
    real = sim.simulate

    def flight_then_rmdir(*args, **kwargs):
        log = real(*args, **kwargs)
        shutil.rmtree(out.parent)  # as a user cleaning up while the flight runs (the .rrd's temporary file in it)
        return log

    monkeypatch.setattr(sim, "simulate", flight_then_rmdir)
    code = cli.main(["run", str(FAULT), "--set", "duration=0.3", "--out", str(out), *QUIET])
    captured = capsys.readouterr()
    assert code == cli.EXIT_OUTPUT
    assert captured.err == f"qsmc: {out}: cannot write the file: the directory {out.parent} does not exist " \
                           "(any more)\n"
    assert "RMSE |p| [m]" in captured.out and "wrote" not in captured.out
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- two writers
def _flight_end(path: Path) -> tuple[set[str], list[int]]:
    """The recordings in a .rrd, and the sim_time stamps (ns) of /proposed/position/x."""
    import pyarrow as pa
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    recordings = {r.recording_id for r in reader.recordings()}
    times: list[int] = []
    for chunk in reader.stream():
        if chunk.entity_path == "/proposed/position/x" and not chunk.is_static:
            times.extend(chunk.to_record_batch().column("sim_time").cast(pa.int64()).to_pylist())
    return recordings, times


@pytest.mark.slow
def test_two_processes_writing_the_same_out(tmp_path: Path) -> None:
    """Started together, flying flights of different lengths: the name always holds one complete flight."""
    out = tmp_path / "same.rrd"
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    durations = {"0.6": None, "0.9": None}
    ends = set()
    for round_ in range(3):
        procs = [subprocess.Popen([sys.executable, "-m", "qsmc", "run", str(FAULT), "--set", f"duration={d}",
                                   "--out", str(out), *QUIET], cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True) for d in durations]
        for p in procs:
            stdout, stderr = p.communicate(timeout=300)
            assert p.returncode == 0 and f"wrote {out}" in stdout, (round_, p.returncode, stderr)
        assert [p.name for p in tmp_path.iterdir()] == ["same.rrd"], list(tmp_path.iterdir())
        assert_verified(out)
        recordings, times = _flight_end(out)
        assert len(recordings) == 1
        assert times == sorted(set(times))  # one flight: no time twice
        ends.add(times[-1])
        assert min(abs(times[-1] - float(d) * 1e9) for d in durations) <= 2e6, times[-1]  # one of the two
    # (which of the two wins a round is up to the scheduler; each round holds exactly one of them)


def test_figures_are_written_atomically(tmp_path: Path) -> None:
    """A figure goes through output.atomic too: complete PNG under its name, or nothing (here: a full disk)."""
    pytest.importorskip("matplotlib")
    from qsmc import compare

    def chart(path: Path) -> compare._Chart:
        line = (([0.0, 1.0], [0.0, 1.0]), {"label": "a"})
        return compare._Chart(str(path), "t", ("y", "z"), [[line], [line]], [None, None])

    good = tmp_path / "good.png"
    assert compare._draw(chart(good))
    assert good.read_bytes().startswith(b"\x89PNG") and list(tmp_path.iterdir()) == [good]
    with tmpfs(tmp_path / "disk", 64 * 1024) as disk:
        fill(disk)
        with pytest.raises(output.OutputError, match=f"{disk / 'f.png'}: {ENOSPC_LINE}"):
            compare._draw(chart(disk / "f.png"))
        assert [p.name for p in disk.iterdir()] == ["filler"]


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_a_signal_waits_for_the_rename(sig: str, tmp_path: Path, monkeypatch) -> None:
    """A signal during the rename is handled after it: the file is either renamed or removed, never half."""
    import signal

    path = tmp_path / "f.bin"
    real_replace = os.replace

    def replace_and_signal(src, dst):
        os.kill(os.getpid(), getattr(signal, sig))  # arrives in the middle of the publishing step
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", replace_and_signal)
    caught: list[int] = []
    old = signal.signal(getattr(signal, sig), lambda s, f: caught.append(s))
    try:
        output.write_bytes(path, b"data")
    finally:
        signal.signal(getattr(signal, sig), old)
    assert caught == [getattr(signal, sig)]  # delivered, after the rename
    assert path.read_bytes() == b"data" and list(tmp_path.iterdir()) == [path]
