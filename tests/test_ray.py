"""The Ray engine on a real 2-node Ray cluster started here (a head and a second node on 127.0.0.1):
the same sweep gives the same rows as the local process pool."""

from __future__ import annotations

import os
import secrets
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("ray", reason="Ray is not installed (pip install 'qsmc[cluster]')")
# one worker of pytest-xdist runs this module: one cluster (the module's fixture) for all its tests, never two at once
pytestmark = pytest.mark.xdist_group("ray_cluster")

ROOT = Path(__file__).resolve().parent.parent
BASE = ROOT / "scenarios" / "hexagon_fault.yaml"
SWEEP = f"""\
name: ray_small
scenario: {BASE}
controllers: [proposed, aibs]
set:
  duration: 2.5
  metrics.settle: 1.0
  faults.onset: 1.0
  faults.rotor_speed: [{{rotor: 2, delta: 0.0}}]
  noise.pitch.variance: 1.0e-4
seeds: [4, 5]
grid:
  faults.rotor_speed[0].delta: [0.0, -650.0]
random:
  samples: 2
  seed: 9
  draws:
    disturbance.force.y.sine.amplitude: {{uniform: [0.0, 0.3]}}
worst: {{k: 0}}
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _ray_bin() -> str:
    here = Path(sys.executable).parent / "ray"
    return str(here) if here.exists() else "ray"


def _start(args: list[str], env: dict, log: Path) -> subprocess.Popen:
    """`ray start ... --block` in a process group of its own: ending it (SIGTERM) stops the node's processes,
    and the process group catches any left over. Nothing else on the machine is touched
    (`ray stop` would stop every Ray node of this user, other people's included)."""
    f = open(log, "w")
    p = subprocess.Popen([_ray_bin(), "start", *args, "--block"], env=env, stdout=f, stderr=subprocess.STDOUT,
                         stdin=subprocess.DEVNULL, process_group=0)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if "block forever" in log.read_text(errors="replace"):
            return p
        if p.poll() is not None:
            break
        time.sleep(0.25)
    _stop(p)
    pytest.fail(f"ray start did not come up: {log.read_text(errors='replace')[-2000:]}")


def _stop(p: subprocess.Popen) -> None:
    if p.poll() is None:
        p.send_signal(signal.SIGTERM)
        try:
            p.wait(timeout=60)
        except subprocess.TimeoutExpired:
            pass
    try:
        os.killpg(p.pid, signal.SIGKILL)  # the process group we created for this node: whatever is left of it
    except ProcessLookupError:
        pass
    p.wait()


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ray")
    port = _free_port()
    # a token of our own for this cluster only (Ray >= 2.5x turns token authentication on by default)
    env = dict(os.environ, RAY_AUTH_TOKEN=secrets.token_hex(32), RAY_USAGE_STATS_ENABLED="0",
               PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    common = ["--node-ip-address=127.0.0.1", "--num-cpus=1", "--object-store-memory=100000000"]
    head = _start(["--head", f"--port={port}", "--include-dashboard=false", *common], env, tmp / "head.log")
    nodes = [head]
    try:
        nodes.append(_start([f"--address=127.0.0.1:{port}", *common], env, tmp / "worker.log"))
        yield f"127.0.0.1:{port}", env, tmp
    finally:
        for p in reversed(nodes):
            _stop(p)


def _rows(out: Path) -> list[dict]:
    import pyarrow.parquet as pq

    return [{k: repr(v) for k, v in r.items() if k != "wall_time"} for r in pq.read_table(out / "rows.parquet").to_pylist()]


@pytest.mark.slow
def test_ray_two_nodes_give_the_local_rows(cluster) -> None:
    address, env, tmp = cluster
    sw = tmp / "s.yaml"
    sw.write_text(SWEEP)
    run = lambda *a: subprocess.run([sys.executable, "-m", "qsmc", "sweep", str(sw), "--no-rrd", *a], cwd=tmp,  # noqa: E731
                                    env=env, capture_output=True, text=True, timeout=600, stdin=subprocess.DEVNULL)
    ray_run = run("--engine", "ray", "--address", address, "--out", str(tmp / "ray"))
    assert ray_run.returncode == 0, ray_run.stderr[-3000:]
    assert "on Ray, 2 CPUs on 2 nodes" in ray_run.stderr
    local = run("--engine", "local", "--jobs", "2", "--out", str(tmp / "local"))
    assert local.returncode == 0, local.stderr
    ray_rows, local_rows = _rows(tmp / "ray"), _rows(tmp / "local")
    assert len(ray_rows) == 16 and ray_rows == local_rows
    assert any(r["success"] == "False" for r in ray_rows) and any(r["success"] == "True" for r in ray_rows)
    # resuming on Ray skips what is done
    again = run("--engine", "ray", "--address", address, "--out", str(tmp / "ray"))
    assert again.returncode == 0 and "16 already flown, 0 to fly" in again.stderr


# --------------------------------------------------------------------------- issue 23.7: signals and addresses
LONG = SWEEP.replace("duration: 2.5", "duration: 6.0").replace("seeds: [4, 5]", "seeds: [4, 5, 6, 7]")


def _descendants(pid: int) -> set[int]:
    out, todo = set(), [pid]
    while todo:
        p = todo.pop()
        try:
            kids = [int(x) for t in Path(f"/proc/{p}/task").iterdir()
                    for x in (t / "children").read_text().split()]
        except OSError:
            continue
        out.update(kids)
        todo.extend(kids)
    return out


def _alive(pid: int) -> bool:
    try:
        return "zombie" not in Path(f"/proc/{pid}/status").read_text().lower()
    except OSError:
        return False


@pytest.mark.slow
@pytest.mark.parametrize("where", ["own", "cluster"])
def test_sigterm_with_the_ray_engine_exits_130_and_leaves_nothing(where: str, cluster) -> None:
    """It exited 15 or 134 with Ray's C++ crash dump."""
    address, env, tmp = cluster
    sw = tmp / f"term_{where}.yaml"
    sw.write_text(LONG)
    out = tmp / f"term_{where}"
    more = ["--jobs", "1"] if where == "own" else ["--address", address]
    p = subprocess.Popen([sys.executable, "-m", "qsmc", "sweep", str(sw), "--engine", "ray", "--out", str(out), *more],
                         cwd=tmp, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         stdin=subprocess.DEVNULL)
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline and p.poll() is None:
        j = out / "rows.jsonl"
        if j.exists() and j.read_bytes().count(b"\n") >= 1:
            break
        time.sleep(0.05)
    kids = _descendants(p.pid)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err[-3000:]
    assert "interrupted;" in err and "Traceback" not in err and "*** SIGTERM" not in err and "Aborted" not in err
    assert sorted(x.name for x in out.iterdir()) == ["rows.jsonl"]  # no rows.parquet, summary, figures
    time.sleep(2)
    assert not [k for k in kids if _alive(k)]  # its own Ray (raylet, GCS, workers) is gone with it


def _flying(env: dict) -> list[int]:
    """The processes of this test's cluster that run a flight task now: Ray titles a worker `ray::_ray_fly` while it
    runs one, and the cluster's processes carry the fixture's own RAY_AUTH_TOKEN (not another Ray's on the machine)."""
    token = f"RAY_AUTH_TOKEN={env['RAY_AUTH_TOKEN']}".encode()
    out = []
    for d in Path("/proc").iterdir():
        try:
            if d.name.isdigit() and (d / "cmdline").read_bytes().startswith(b"ray::_ray_fly") \
                    and token in (d / "environ").read_bytes().split(b"\0"):
                out.append(int(d.name))
        except OSError:
            pass
    return out


@pytest.mark.slow
def test_an_interrupted_cluster_sweep_leaves_no_flight_running_on_the_cluster(cluster) -> None:
    """The driver no longer cancels its tasks (ray.cancel raced a task's reply and aborted the driver, exit 1):
    ending the driver must end its flights on the cluster, which keeps running."""
    address, env, tmp = cluster
    sw = tmp / "stuck.yaml"
    sw.write_text(LONG.replace("duration: 6.0", "duration: 3000.0"))  # flights that outlast the test
    p = subprocess.Popen([sys.executable, "-m", "qsmc", "sweep", str(sw), "--no-rrd", "--engine", "ray",
                          "--address", address, "--out", str(tmp / "stuck")], cwd=tmp, env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and p.poll() is None and len(_flying(env)) < 2:
        time.sleep(0.1)
    assert len(_flying(env)) == 2, "the cluster's two CPUs never both ran a flight"
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130 and "interrupted;" in err, err[-3000:]
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and _flying(env):
        time.sleep(0.1)
    assert not _flying(env), "a flight still runs on the cluster after its driver ended"


@pytest.mark.slow
def test_the_ray_engine_without_address_starts_its_own_while_a_cluster_runs(cluster) -> None:
    """ray.init(address=None) joined the running cluster and refused num_cpus: every such sweep failed."""
    address, env, tmp = cluster
    sw = tmp / "own.yaml"
    sw.write_text(SWEEP)
    r = subprocess.run([sys.executable, "-m", "qsmc", "sweep", str(sw), "--no-rrd", "--engine", "ray", "--jobs", "1",
                        "--out", str(tmp / "own")], cwd=tmp, env=dict(env, RAY_ADDRESS=address), capture_output=True,
                       text=True, timeout=600, stdin=subprocess.DEVNULL)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "on Ray, 1 CPUs on 1 node" in r.stderr  # its own instance, not the 2-node cluster
