"""Benchmark (issue #24): the cost of the spinning-flight terms and of the fault detector, in one process and run.

Flies the same 10 s hover of the total_rotor_loss vehicle (no fault) with the proposed controller, each variant
`--repeat` times interleaved, in the loop it flies now (`sim.simulate`'s "auto": the compiled loop, the terms and
the detector in C) and, for reference, in the Python loop; prints the median CPU time of `sim.simulate` and its
ratio to the flight with every new term off in the same loop:

  off         the terms and the detector off (the 1/30 s motor lag on in every variant, which rotor inertia needs)
  +inertia    vehicle.rotor_inertia
  +drag       vehicle.rotational_drag
  +rotordrag  vehicle.rotor_drag k_d, k_z (RotorPy's Hummingbird values)
  all terms   the three together                                  target: <= 1.25 x off
  detector    off + detector.kind: thrust_residual                target: <= 1.10 x off

    python benchmarks/ftc_cost.py [--repeat 5] [--duration 10]
    python benchmarks/ftc_cost.py --rotor-loss [--repeat 1]
    python benchmarks/ftc_cost.py --detector-step [--repeat 7]

--rotor-loss flies scenarios/total_rotor_loss.yaml as shipped (80 s, `ftc`, the detector and the terms on) in the
Python loop (before: the only loop it could fly) and in the loop it flies now (the compiled plant, ftc's update in
Python), interleaved, and prints the wall time of each and their ratio.

--detector-step times `RotorFDI.update` alone: the detector's inputs of the `detector` variant's flight are recorded
once, then replayed `--repeat` times through a fresh detector (median µs a step). Less sensitive to a loaded machine
than the flight ratios (no MuJoCo step, no controller in the measurement).
"""

from __future__ import annotations

import argparse
import statistics
import time

from qsmc import scenario, sim

SCENARIO = "scenarios/total_rotor_loss.yaml"
BASE = ["controller.kind=proposed", "detector.kind=none", "vehicle.rotor_inertia=0",
        "vehicle.rotational_drag=[0, 0, 0]", "faults.rotors=[]", "initial.position=[0, 0, 1]",
        "trajectory={kind: waypoints, waypoints: [{t: 0, pos: [0, 0, 1]}]}", "disturbance.force.x=0", "disturbance.force.y=0"]
VARIANTS = {
    "off": [],
    "+inertia": ["vehicle.rotor_inertia=3e-6"],
    "+drag": ["vehicle.rotational_drag=[0, 0, 1.2e-3]"],
    "+rotordrag": ["vehicle.rotor_drag={k_d: 1.19e-4, k_z: 2.32e-4}"],
    "all terms": ["vehicle.rotor_inertia=3e-6", "vehicle.rotational_drag=[0, 0, 1.2e-3]",
                  "vehicle.rotor_drag={k_d: 1.19e-4, k_z: 2.32e-4}"],
    "detector": ["detector.kind=thrust_residual"],
}
LOOPS = ("auto", "python")  # the loop each variant flies now, and the Python loop for reference


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=None, help="rounds (default 5; 1 with --rotor-loss)")
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--detector-step", action="store_true", help="time the detector's update alone (see above)")
    ap.add_argument("--rotor-loss", action="store_true", help="the shipped 80 s total_rotor_loss flight (see above)")
    a = ap.parse_args()
    if a.detector_step:
        a.repeat = a.repeat or 7
        detector_step(a)
        return
    if a.rotor_loss:
        a.repeat = a.repeat or 1
        rotor_loss(a)
        return
    a.repeat = a.repeat or 5
    scs = {name: scenario.load(SCENARIO, BASE + [f"duration={a.duration}"] + extra) for name, extra in VARIANTS.items()}
    times: dict[tuple[str, str], list[float]] = {(name, lp): [] for lp in LOOPS for name in scs}
    flown: dict[str, str] = {}
    for _ in range(a.repeat):  # interleaved, so that a drift of the machine's speed hits every variant alike
        for lp in LOOPS:
            for name, sc in scs.items():
                s = sim.setup(sc)
                t0 = time.process_time()
                log = sim.simulate(s, loop=lp, keep="memory")
                times[(name, lp)].append(time.process_time() - t0)
                assert log.crash_time is None, (name, log.crash_reason)
                if lp == "auto":
                    flown[name] = sim.loop_text(log.loop, log.loop_note)
    print(f"{a.duration:g} s hover, CPU time of sim.simulate, median of {a.repeat} interleaved rounds")
    for lp in LOOPS:
        base = statistics.median(times[("off", lp)])
        print(f"  {'as it flies now (auto)' if lp == 'auto' else 'Python loop (reference)'}:")
        for name in scs:
            m = statistics.median(times[(name, lp)])
            where = f"   [{flown[name]}]" if lp == "auto" else ""
            print(f"    {name:<12} {m:7.3f} s   {m / base:5.2f} x off{where}")


def rotor_loss(a) -> None:
    sc = scenario.load(SCENARIO)
    walls: dict[str, list[float]] = {"python": [], "auto": []}
    notes: dict[str, str] = {}
    for _ in range(a.repeat):
        for lp in ("python", "auto"):
            s = sim.setup(sc)
            t0 = time.perf_counter()
            log = sim.simulate(s, loop=lp, keep="memory")
            walls[lp].append(time.perf_counter() - t0)
            notes[lp] = f"{sim.loop_text(log.loop, log.loop_note)}; {log.n} steps, " + \
                ("no crash" if log.crash_time is None else f"crash at {log.crash_time:.3f} s ({log.crash_reason})")
    py, now = statistics.median(walls["python"]), statistics.median(walls["auto"])
    print(f"{SCENARIO} as shipped ({sc.cfg.duration:g} s, {sc.cfg.controller.kind}), wall time of sim.simulate, "
          f"median of {a.repeat}")
    print(f"  before  {py:7.2f} s   [{notes['python']}]")
    print(f"  now     {now:7.2f} s   [{notes['auto']}]")
    print(f"  {py / now:.2f}x faster")


def detector_step(a) -> None:
    sc = scenario.load(SCENARIO, BASE + [f"duration={a.duration}"] + VARIANTS["detector"])
    s = sim.setup(sc)
    calls = []
    update = s.detector.update

    def record(t, meas, omega_cmd, dt):
        calls.append((t, tuple(meas), tuple(omega_cmd), dt))
        return update(t, meas, omega_cmd, dt)

    s.detector.update = record
    sim.simulate(s, loop="python", keep="memory")
    det = sim.setup(sc).detector
    per_step = []
    for _ in range(a.repeat):
        det.reset()
        upd = det.update
        t0 = time.process_time()
        for t, meas, omega_cmd, dt in calls:
            upd(t, meas, omega_cmd, dt)
        per_step.append((time.process_time() - t0) / len(calls) * 1e6)
    print(f"detector update alone: {statistics.median(per_step):.2f} us a step (median of {a.repeat}, "
          f"{len(calls)} steps of a {a.duration:g} s hover)")


if __name__ == "__main__":
    main()
