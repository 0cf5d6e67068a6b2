"""Benchmark: the closed loop against raw MuJoCo stepping, in one process and one run.

  (a) floor:      raw mj_step of models/scene.xml, the scenario's integrator and timestep, for its
                  duration, with constant hover controls, as the Python bindings step it; beside it the same
                  with the bindings' timer hook off (a0: mjcb_time reads the clock ~16 times per step for
                  mjData.timer only; qsmc's compiled loop flies with it off, so a0 is the physics alone and
                  b/a0, c/a0 are the stricter ratios), and the floor of any per-step Python loop (read
                  qpos/qvel, write ctrl and xfrc_applied, mj_step), for reference
  (b) no log:     qsmc's closed loop end to end without writing an .rrd (controller, faults,
                  disturbances, metrics and assertions); beside it the same in the Python loop,
                  for reference
  (c) full run:   the same, writing the .rrd
  (d) comparison: `qsmc compare` with 4 controllers and --jobs 2 (a subprocess; skipped if the
                  command is not available), against the sum of the 4 single runs
  (e) effects:    (b) with the plant effects beyond the paper switched on (EFFECTS: a 1/30 s motor lag,
                  a 3 m/s mean wind with moderate Dryden turbulence, noise on every measured state), in
                  whichever loop flies them; e/b is the cost of the effects (target: <= 1.3 in the compiled loop)

  (e) sweep:      `qsmc sweep` of --sweep-flights flights of the scenario (4 controllers × seeds) on 1 and
                  on 2 local processes, and on a 2-node Ray cluster started here (one CPU per node); each
                  sweep's flying throughput against cores / (a), its per-flight cost against (a), the peak
                  RSS of a worker, Ray against the local pool; each sweep sits between two timings of (a)
                  and is divided by their mean
  (f) long flight: a 1-hour flight of the scenario (--long-duration, 3600 s: 3.6 M steps at 1 kHz) in one
                  `qsmc run` with its .rrd (a fresh process), against its floor: raw mj_step of the same steps,
                  measured just before and just after it in this process (their mean); prints the wall ratio,
                  the run's peak RSS, the .rrd size and whether `rerun rrd verify` passes. --long-only runs just
                  this; --no-long skips it.

Prints the median wall time over --repeat runs, the real-time factor, the ratios b/a and c/a,
the peak RSS of one `qsmc run` and the .rrd size. (a), (b) and (c) run interleaved, one of each per
round, and b/a, c/a are the medians of the per-round ratios: on a shared machine whose speed drifts
within seconds, ratios of separately measured medians are not reliable. (d) and its 4 single runs
are interleaved the same way. Usage: python benchmarks/run.py [--repeat 5] [--sweep-flights 200] [--no-sweep] [--no-ray]
"""

from __future__ import annotations

import argparse
import contextlib
import os
import re
import statistics
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import mujoco  # noqa: E402

from qsmc import metrics, scenario, sim  # noqa: E402
from qsmc.plant import build_model  # noqa: E402

SCENARIO = ROOT / "scenarios" / "hexagon_fault.yaml"
EFFECTS = ["vehicle.motor_tau=0.0333333333333333", "wind.mean=[3, 0, 0]", "wind.turbulence.intensity=moderate",
           "sensors.position.std=0.005", "sensors.velocity.std=0.01", "sensors.attitude.std=0.002",
           "sensors.body_rates.std=0.005", "sensors.body_rates.random_walk=1e-4"]


@contextlib.contextmanager
def timer_hook_off():
    """MuJoCo's mjcb_time hook off (the Python bindings set one that reads the clock ~16 times per mj_step, for
    mjData.timer only), as qsmc's compiled loop flies: the floor without it is the physics alone."""
    import ctypes

    from qsmc import kernel

    hook = ctypes.c_void_p.from_address(kernel._mujoco_addresses()[3])
    saved, hook.value = hook.value, None
    try:
        yield
    finally:
        hook.value = saved


def python_loop_floor(model, hover: float, n_steps: int) -> None:
    """What any per-step Python loop pays: read the state, write ctrl and xfrc_applied, mj_step (n_steps times)."""
    data = mujoco.MjData(model)
    data.qpos[2] = 0.5
    xfrc = data.xfrc_applied[1]
    step = mujoco.mj_step
    u = [hover] * 4
    for _ in range(n_steps):
        x, y, z, qw, qx, qy, qz = data.qpos.tolist()  # noqa: F841  (read, as a loop reads the state)
        vx, vy, vz, p, q, r = data.qvel.tolist()  # noqa: F841
        data.ctrl[:] = u
        xfrc[:] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        step(model, data)


def raw_floor(sc, timer: bool = True):
    """(a): raw mj_step of the scenario's plant at hover for its duration, as the bindings step it (timer=False:
    their timer hook off); returns (floor, model, plant, hover, n)."""
    cfg = sc.cfg
    _, plant = sim.vehicle_params(cfg)
    model = build_model(plant, cfg["sim"]["timestep"], cfg["sim"]["integrator"])
    n_steps = int(round(cfg["duration"] / model.opt.timestep))
    hover = plant.mass * plant.gravity / (4.0 * plant.c_t)

    def floor() -> None:
        data = mujoco.MjData(model)
        data.qpos[2] = 0.5
        data.ctrl[:] = hover
        step = mujoco.mj_step
        with contextlib.nullcontext() if timer else timer_hook_off():
            for _ in range(n_steps):
                step(model, data)

    return floor, model, plant, hover, n_steps


def timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def median_time(fn, repeat: int) -> float:
    return statistics.median(timed(fn) for _ in range(repeat))


def interleaved(fns: dict, repeat: int) -> dict[str, list[float]]:
    """Times of each fn, `repeat` rounds, each round running every fn once: a shared machine's drift (its speed
    changes by tens of percent within seconds) then hits all of them alike, and the per-round ratios cancel it."""
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(repeat):
        for k, fn in fns.items():
            times[k].append(timed(fn))
    return times


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--scenario", default=str(SCENARIO))
    ap.add_argument("--no-compare", action="store_true", help="skip (d)")
    ap.add_argument("--no-long", action="store_true", help="skip (f)")
    ap.add_argument("--long-only", action="store_true", help="only (f)")
    ap.add_argument("--long-duration", type=float, default=3600.0, help="s of flight for (f)")
    ap.add_argument("--sweep-flights", type=int, default=200, help="flights of (e), a multiple of 4")
    ap.add_argument("--no-sweep", action="store_true", help="skip (e)")
    ap.add_argument("--no-ray", action="store_true", help="skip the Ray part of (e)")
    ap.add_argument("--only-sweep", action="store_true", help="only (a) and (e)")
    ap.add_argument("--skip-single", action="store_true", help="(e) without the 1-process sweep")
    args = ap.parse_args()
    if args.long_only:
        return long_flight(args)

    tmp = Path(tempfile.mkdtemp(prefix="qsmc-bench-"))
    # the peak of one `qsmc run`, as the process reports it (VmHWM: see _RUN_AND_REPORT_RSS)
    one = [sys.executable, "-c", _RUN_AND_REPORT_RSS, "run", args.scenario, "--quiet", "--out", str(tmp / "rss.rrd")]
    proc = subprocess.run(one, env=dict(os.environ, PYTHONPATH=str(ROOT)), capture_output=True, text=True, check=True)
    rss_mb = [int(line.split()[1]) / 1024.0 for line in proc.stderr.splitlines() if line.startswith("MAXRSS_KB")][0]

    sc = scenario.load(args.scenario)
    cfg = sc.cfg
    duration = cfg["duration"]
    floor, model, plant, hover, n_steps = raw_floor(sc)
    floor_no_timer = raw_floor(sc, timer=False)[0]

    def python_floor() -> None:
        python_loop_floor(model, hover, n_steps)

    loops = set()

    def no_log() -> None:
        r = sim.run(scenario.load(args.scenario), None)
        r.summary  # what `qsmc run` prints
        loops.add(r.log.loop if r.log.loop == "compiled" else f"python ({r.log.loop_note})")

    def no_log_python() -> None:
        r = sim.run(scenario.load(args.scenario), None, loop="python")
        r.summary  # what `qsmc run` prints

    effects_loop = set()

    def effects() -> None:
        r = sim.run(scenario.load(args.scenario, EFFECTS), None)
        r.summary  # what `qsmc run` prints
        effects_loop.add(r.log.loop if r.log.loop == "compiled" else f"python ({r.log.loop_note})")

    rrd = tmp / "bench.rrd"

    def full() -> None:
        r = sim.run(scenario.load(args.scenario), str(rrd))
        r.summary  # what `qsmc run` prints

    if args.only_sweep:
        sweep_bench(args, tmp, floor, duration, floor_no_timer)
        return 0
    no_log()  # warm-up: imports, first compile
    full()
    effects()
    times = interleaved({"a": floor, "a0": floor_no_timer, "a2": python_floor, "b": no_log, "c": full,
                         "e": effects}, args.repeat)
    b_py = median_time(no_log_python, max(1, args.repeat // 2))
    a, a0, a2, b, c, e = (statistics.median(times[k]) for k in ("a", "a0", "a2", "b", "c", "e"))
    ratio = {k: statistics.median(x / y for x, y in zip(times[k], times["a"])) for k in ("b", "c", "e")}
    ratio0 = {k: statistics.median(x / y for x, y in zip(times[k], times["a0"])) for k in ("b", "c")}
    e_over_b = statistics.median(x / y for x, y in zip(times["e"], times["b"]))
    rows = [("(a) raw mj_step", a), ("    the same, the bindings' timer hook off", a0),
            ("    Python loop floor: state in, ctrl out", a2),
            ("(b) closed loop, no .rrd", b), ("    the same in the Python loop", b_py), ("(c) closed loop + .rrd", c),
            ("(e) (b) + lag, wind, full sensor noise", e)]

    d = single_sum = None
    if not args.no_compare:
        env = dict(os.environ, PYTHONPATH=str(ROOT))
        cmd = [sys.executable, "-m", "qsmc", "compare", args.scenario, "--jobs", "2", "--out", str(tmp / "cmp")]
        probe = subprocess.run([sys.executable, "-m", "qsmc", "compare", "--help"], env=env, capture_output=True)
        if probe.returncode == 0:
            def single(kind: str):
                one = [sys.executable, "-m", "qsmc", "run", args.scenario, "--quiet", "--controller", kind,
                       "--out", str(tmp / f"{kind}.rrd")]
                return lambda: subprocess.run(one, env=env, capture_output=True)

            fns = {"d": lambda: subprocess.run(cmd, env=env, capture_output=True)}
            fns.update({k: single(k) for k in ("proposed", "tsmc", "btsmc", "aibs")})
            dt = interleaved(fns, max(3, args.repeat // 2))
            sums = [sum(dt[k][i] for k in fns if k != "d") for i in range(len(dt["d"]))]
            d, single_sum = statistics.median(dt["d"]), statistics.median(sums)
            d_ratio = statistics.median(x / y for x, y in zip(dt["d"], sums))
            rows.append(("(d) qsmc compare, 4 controllers, --jobs 2", d))

    print(f"scenario {Path(args.scenario).name}: {duration:g} s of flight, {n_steps} steps of "
          f"{model.opt.timestep * 1e3:g} ms, integrator {cfg['sim']['integrator']}; {os.cpu_count()} cores; "
          f"median of {args.repeat}")
    print(f"{'':44} {'wall [s]':>9} {'x real time':>12} {'/ (a)':>7}")
    for label, t in rows:
        print(f"{label:44} {t:9.3f} {duration / t:12.1f} {t / a:7.2f}")
    print(f"b/a = {ratio['b']:.2f}   c/a = {ratio['c']:.2f}   (medians of the per-round ratios; b, c flown in the "
          f"{', '.join(sorted(loops))} loop; Python loop / compiled loop = {b_py / b:.1f})")
    print(f"against the floor with the timer hook off (the physics alone; qsmc's compiled loop flies so): "
          f"b/a0 = {ratio0['b']:.2f}   c/a0 = {ratio0['c']:.2f}")
    print(f"e/b = {e_over_b:.2f}   (median of the per-round ratios; e flown in the {', '.join(sorted(effects_loop))} "
          f"loop; target <= 1.3 in the compiled loop)")
    if d is not None:
        print(f"d / sum of 4 single runs = {d:.2f} / {single_sum:.2f}: {d_ratio:.2f} (median of the per-round ratios)")
    print(f"peak RSS of one `qsmc run` (a fresh process, .rrd written): {rss_mb:.0f} MB;  .rrd size: "
          f"{rrd.stat().st_size / 1e6:.1f} MB")
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "qsmc", "run", "--help"], env=dict(os.environ, PYTHONPATH=str(ROOT)),
                   capture_output=True, check=True)
    print(f"startup of `qsmc run --help`: {time.perf_counter() - t0:.2f} s")
    if not args.no_sweep:
        sweep_bench(args, tmp, floor, duration, floor_no_timer)
    return 0 if args.no_long else long_flight(args)


# the child reports its own peak RSS, VmHWM: RUSAGE_CHILDREN would give the largest of all children so far, and
# even the child's own ru_maxrss holds this (larger) process's peak, which Linux carries across the exec
_RUN_AND_REPORT_RSS = ("import sys\nfrom qsmc import cli, engines\ncode = cli.main(sys.argv[1:])\n"
                       "print(f'MAXRSS_KB {engines._rss_mb() * 1024:.0f}', file=sys.stderr)\n"
                       "sys.exit(code)")


def long_flight(args) -> int:
    """(f): a long flight in one `qsmc run` with the .rrd, against raw mj_step of the same steps."""
    sc = scenario.load(args.scenario, [f"duration={args.long_duration:g}"])
    floor, model, plant, hover, n_steps = raw_floor(sc)
    floor_no_timer = raw_floor(sc, timer=False)[0]

    tmp = Path(tempfile.mkdtemp(prefix="qsmc-bench-long-"))
    rrd = tmp / "long.rrd"
    cmd = [sys.executable, "-c", _RUN_AND_REPORT_RSS, "run", args.scenario, "--set",
           f"duration={args.long_duration:g}", "--quiet", "--out", str(rrd)]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    a1, a01 = timed(floor), timed(floor_no_timer)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
    run_wall = time.perf_counter() - t0
    a02, a2 = timed(floor_no_timer), timed(floor)
    rss = [int(line.split()[1]) / 1024.0 for line in proc.stderr.splitlines() if line.startswith("MAXRSS_KB")]
    loop = "compiled" if "compiled loop" in proc.stdout else "Python"
    rerun = shutil.which("rerun", path=str(Path(sys.executable).parent)) or "rerun"  # the venv's, activated or not
    verify = subprocess.run([rerun, "rrd", "verify", str(rrd)], capture_output=True, text=True) \
        if rrd.exists() else None
    floor_mean, floor0_mean = (a1 + a2) / 2.0, (a01 + a02) / 2.0
    print(f"(f) long flight: {Path(args.scenario).name} for {args.long_duration:g} s ({n_steps} steps), one `qsmc run` "
          f"with the .rrd ({loop} loop, exit {proc.returncode}); {os.cpu_count()} cores, load average "
          f"{os.getloadavg()[0]:.1f}")
    print(f"    raw mj_step of the same steps: {a1:.2f} s before, {a2:.2f} s after (mean {floor_mean:.2f} s); the timer "
          f"hook off: {a01:.2f} s, {a02:.2f} s (mean {floor0_mean:.2f} s: the run is "
          f"{run_wall / floor0_mean:.2f} x that)")
    print(f"    qsmc run: {run_wall:.2f} s wall = {run_wall / floor_mean:.2f} x the floor (target <= 1.6);  peak RSS "
          f"{rss[0] if rss else float('nan'):.0f} MB (target <= 250);  .rrd "
          f"{rrd.stat().st_size / 1e6 if rrd.exists() else float('nan'):.1f} MB (target <= 50);  rerun rrd verify: "
          f"{'clean' if verify is not None and verify.returncode == 0 else 'FAILED'}")



FLEW = re.compile(r"flew (\d+) flights in ([\d.]+) s .* on (\d+) worker processes \(peak RSS (\d+) MB\)")


def sweep_bench(args, tmp: Path, floor, duration: float, floor0) -> None:
    """(e): qsmc sweep on 1 and 2 local processes and on a 2-node Ray cluster."""
    n = max(4, args.sweep_flights // 4 * 4)
    spec = tmp / "bench_sweep.yaml"
    spec.write_text(f"name: bench\nscenario: {Path(args.scenario).resolve()}\n"
                    f"controllers: [proposed, tsmc, btsmc, aibs]\nseeds: {{start: 0, count: {n // 4}}}\n"
                    "worst: {k: 0}\n")
    env = dict(os.environ, PYTHONPATH=str(ROOT), RAY_USAGE_STATS_ENABLED="0")

    def sweep(name: str, *extra: str, env=env) -> dict:
        """One sweep between two timings of (a): flights/s flying, end to end, (a) around it, worker RSS."""
        a0, z0 = timed(floor), timed(floor0)
        cmd = [sys.executable, "-m", "qsmc", "sweep", str(spec), "--out", str(tmp / f"sweep_{name}"), "--no-rrd",
               "--no-figures", *extra]
        t0 = time.perf_counter()
        r = subprocess.run(cmd, env=env, capture_output=True, text=True)
        total = time.perf_counter() - t0
        z1, a1 = timed(floor0), timed(floor)
        m = FLEW.search(r.stderr)
        if r.returncode not in (0, 1) or not m:
            raise RuntimeError(f"qsmc sweep {name} failed: {r.stderr[-2000:]}")
        flights, fly_s, workers, rss = int(m[1]), float(m[2]), int(m[3]), float(m[4])
        return dict(name=name, flights=flights, fly=fly_s, total=total, a=(a0 + a1) / 2, a0=(z0 + z1) / 2,
                    workers=workers, rss=rss, load=os.getloadavg()[0])

    # where one flight's time goes, in this process: set-up, the closed loop, the row (engines.fly's parts)
    from qsmc import engines

    sc = scenario.load(args.scenario)
    parts: dict[str, list[float]] = {"a": [], "setup": [], "simulate": [], "row": []}
    for _ in range(3):
        parts["a"].append(timed(floor))
        t0 = time.perf_counter()
        s = sim.setup(sc)
        t1 = time.perf_counter()
        log = sim.simulate(s)
        t2 = time.perf_counter()
        engines.measure(log, sc.cfg)
        t3 = time.perf_counter()
        parts["setup"].append(t1 - t0)
        parts["simulate"].append(t2 - t1)
        parts["row"].append(t3 - t2)
    share = {k: statistics.median(x / a for x, a in zip(v, parts["a"])) for k, v in parts.items() if k != "a"}
    runs = [] if args.skip_single else [sweep("local1", "--jobs", "1")]
    runs.append(sweep("local2", "--jobs", "2"))
    ray_note = ""
    if not args.no_ray:
        try:
            import ray  # noqa: F401
        except ImportError:
            ray_note = "Ray not installed (pip install '.[cluster]'): no Ray run"
        else:
            with ray_cluster(tmp, env) as (address, renv):
                runs.append(sweep("local2_again", "--jobs", "2"))  # beside the Ray run, same conditions
                runs.append(sweep("ray2", "--engine", "ray", "--address", address, env=renv))
    print(f"\n(e) qsmc sweep of {n} flights of {Path(args.scenario).name} ({duration:g} s each; 4 controllers x "
          f"{n // 4} seeds), no .rrd; (a) = raw mj_step of one flight, timed before and after each sweep")
    print(f"{'':26} {'flying [s]':>10} {'flights/s':>9} {'end to end [s]':>14} {'(a) [s]':>8} "
          f"{'per flight/(a)':>14} {'vs cores/(a)':>12} {'vs cores/(a0)':>13} {'RSS/worker':>10} {'load':>5}")
    by = {}
    for r in runs:
        cores = 1 if r["name"] == "local1" else 2
        thr = r["flights"] / r["fly"]
        r["thr"] = thr
        by[r["name"]] = r
        print(f"{r['name']:26} {r['fly']:10.1f} {thr:9.2f} {r['total']:14.1f} {r['a']:8.3f} "
              f"{r['fly'] * cores / r['flights'] / r['a']:14.2f} {thr * r['a'] / cores:12.2f} "
              f"{thr * r['a0'] / cores:13.2f} {r['rss']:8.0f} MB "
              f"{r['load']:5.1f}")
    print(f"one flight in this process, in units of (a) (medians of 3): set-up {share['setup']:.2f}, closed loop "
          f"{share['simulate']:.2f}, row (metrics) {share['row']:.2f}; sum {sum(share.values()):.2f}")
    two = by["local2"]
    one = by.get("local1")
    print(f"throughput on 2 processes / (cores / (a)) = {two['thr'] * two['a'] / 2:.2f} (target >= 0.8; against "
          f"(a0), the floor with the bindings' timer hook off: {two['thr'] * two['a0'] / 2:.2f})"
          + (f"; 1 process: {one['thr'] * one['a']:.2f}; 2 / 1 process = {two['thr'] / one['thr']:.2f}" if one else ""))
    print(f"1000 flights at the 2-process rate: {1000 / two['thr'] / 60:.1f} min (target about 4 min); peak worker "
          f"RSS {max(r['rss'] for r in runs):.0f} MB (target <= 250 MB)")
    if "ray2" in by:
        ref = by["local2_again"]
        print(f"Ray, 2 nodes x 1 CPU / local pool, 2 processes, run back to back: {by['ray2']['thr'] / ref['thr']:.2f} "
              f"(target >= 0.85); per (a): {by['ray2']['thr'] * by['ray2']['a'] / (ref['thr'] * ref['a']):.2f}")
    elif ray_note:
        print(ray_note)


@contextlib.contextmanager
def ray_cluster(tmp: Path, env: dict):
    """A head and a second node on 127.0.0.1, one CPU each, each `ray start --block` in its own process group and
    stopped by its pid (never `ray stop`, which would stop other users' Ray nodes on this machine)."""
    import secrets
    import signal
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    renv = dict(env, RAY_AUTH_TOKEN=secrets.token_hex(32))
    ray_bin = str(Path(sys.executable).parent / "ray")
    common = ["--node-ip-address=127.0.0.1", "--num-cpus=1", "--object-store-memory=100000000", "--block"]
    procs = []

    def start(args: list[str], log: Path) -> None:
        f = open(log, "w")
        # a process group of its own (stopped by its id), in this session: with the kernel's autogroup
        # scheduling a new session would get a CPU share of its own, and Ray an unfair edge on a shared machine
        p = subprocess.Popen([ray_bin, "start", *args, *common], env=renv, stdout=f, stderr=subprocess.STDOUT,
                             stdin=subprocess.DEVNULL, process_group=0)
        procs.append(p)
        deadline = time.monotonic() + 180
        while "block forever" not in log.read_text(errors="replace"):
            if p.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"ray start failed: {log.read_text(errors='replace')[-1000:]}")
            time.sleep(0.25)

    try:
        start(["--head", f"--port={port}", "--include-dashboard=false"], tmp / "ray_head.log")
        start([f"--address=127.0.0.1:{port}"], tmp / "ray_node.log")
        yield f"127.0.0.1:{port}", renv
    finally:
        for p in reversed(procs):
            p.send_signal(signal.SIGTERM)
            with contextlib.suppress(subprocess.TimeoutExpired):
                p.wait(timeout=60)
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGKILL)
            p.wait()


if __name__ == "__main__":
    sys.exit(main())
