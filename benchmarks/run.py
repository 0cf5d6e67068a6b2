"""Benchmark: the closed loop against raw MuJoCo stepping, in one process and one run.

  (a) floor:      raw mj_step of models/scene.xml, the scenario's integrator and timestep, for its
                  duration, with constant hover controls; beside it, the floor of any per-step Python
                  loop (read qpos/qvel, write ctrl and xfrc_applied, mj_step), for reference
  (b) no log:     qsmc's closed loop end to end without writing an .rrd (controller, faults,
                  disturbances, metrics and assertions); beside it the same in the Python loop,
                  for reference
  (c) full run:   the same, writing the .rrd
  (d) comparison: `qsmc compare` with 4 controllers and --jobs 2 (a subprocess; skipped if the
                  command is not available), against the sum of the 4 single runs
  (e) effects:    (b) with the plant effects beyond the paper switched on (EFFECTS: a 1/30 s motor lag,
                  a 3 m/s mean wind with moderate Dryden turbulence, noise on every measured state), in
                  whichever loop flies them; e/b is the cost of the effects (target: <= 1.3 in the compiled loop)

Prints the median wall time over --repeat runs, the real-time factor, the ratios b/a and c/a,
the peak RSS of one `qsmc run` and the .rrd size. (a), (b) and (c) run interleaved, one of each per
round, and b/a, c/a are the medians of the per-round ratios: on a shared machine whose speed drifts
within seconds, ratios of separately measured medians are not reliable. (d) and its 4 single runs
are interleaved the same way. Usage: python benchmarks/run.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import mujoco  # noqa: E402

from qsmc import metrics, scenario, sim  # noqa: E402
from qsmc.model import build_model  # noqa: E402

SCENARIO = ROOT / "scenarios" / "hexagon_fault.yaml"
EFFECTS = ["vehicle.motor_tau=0.0333333333333333", "wind.mean=[3, 0, 0]", "wind.turbulence.intensity=moderate",
           "sensors.position.std=0.005", "sensors.velocity.std=0.01", "sensors.attitude.std=0.002",
           "sensors.body_rates.std=0.005", "sensors.body_rates.random_walk=1e-4"]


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
    args = ap.parse_args()

    tmp = Path(tempfile.mkdtemp(prefix="qsmc-bench-"))
    # First, while this process is still small: a forked child counts its parent's pages until it
    # execs, so RUSAGE_CHILDREN's max is this `qsmc run`'s own peak only if the parent is smaller.
    one = [sys.executable, "-m", "qsmc", "run", args.scenario, "--quiet", "--out", str(tmp / "rss.rrd")]
    subprocess.run(one, env=dict(os.environ, PYTHONPATH=str(ROOT)), capture_output=True, check=True)
    rss_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0

    sc = scenario.load(args.scenario)
    cfg = sc.cfg
    duration = cfg["duration"]
    _, plant = sim.vehicle_params(cfg)
    model = build_model(plant, cfg["sim"]["timestep"], cfg["sim"]["integrator"])
    n_steps = int(round(duration / model.opt.timestep))
    hover = plant.mass * plant.gravity / (4.0 * plant.c_t)

    def floor() -> None:
        data = mujoco.MjData(model)
        data.qpos[2] = 0.5
        data.ctrl[:] = hover
        step = mujoco.mj_step
        for _ in range(n_steps):
            step(model, data)

    def python_floor() -> None:
        """What any per-step Python loop pays: read the state, write ctrl and xfrc_applied, mj_step."""
        data = mujoco.MjData(model)
        data.qpos[2] = 0.5
        xfrc = data.xfrc_applied[1]
        step = mujoco.mj_step
        u = [hover] * 4
        for _ in range(n_steps):
            x, y, z, qw, qx, qy, qz = data.qpos.tolist()
            vx, vy, vz, p, q, r = data.qvel.tolist()
            data.ctrl[:] = u
            xfrc[:] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            step(model, data)

    loops = set()

    def no_log() -> None:
        r = sim.run(scenario.load(args.scenario), None)
        metrics.summarize(r.log)
        loops.add(r.log.loop if r.log.loop == "compiled" else f"python ({r.log.loop_note})")

    def no_log_python() -> None:
        r = sim.run(scenario.load(args.scenario), None, loop="python")
        metrics.summarize(r.log)

    effects_loop = set()

    def effects() -> None:
        r = sim.run(scenario.load(args.scenario, EFFECTS), None)
        metrics.summarize(r.log)
        effects_loop.add(r.log.loop if r.log.loop == "compiled" else f"python ({r.log.loop_note})")

    rrd = tmp / "bench.rrd"

    def full() -> None:
        r = sim.run(scenario.load(args.scenario), str(rrd))
        metrics.summarize(r.log)

    no_log()  # warm-up: imports, first compile
    full()
    effects()
    times = interleaved({"a": floor, "a2": python_floor, "b": no_log, "c": full, "e": effects}, args.repeat)
    b_py = median_time(no_log_python, max(1, args.repeat // 2))
    a, a2, b, c, e = (statistics.median(times[k]) for k in ("a", "a2", "b", "c", "e"))
    ratio = {k: statistics.median(x / y for x, y in zip(times[k], times["a"])) for k in ("b", "c", "e")}
    e_over_b = statistics.median(x / y for x, y in zip(times["e"], times["b"]))
    rows = [("(a) raw mj_step", a), ("    Python loop floor: state in, ctrl out", a2),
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
    return 0


if __name__ == "__main__":
    sys.exit(main())
