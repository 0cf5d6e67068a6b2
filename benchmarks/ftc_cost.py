"""Benchmark (issue #24): the cost of the spinning-flight terms and of the fault detector, in one process and run.

Flies the same 10 s hover of the total_rotor_loss vehicle (no fault) with the proposed controller, each variant
`--repeat` times interleaved, and prints the median wall time of `sim.simulate` and its ratio to the flight with
every new term off:

  off         the terms and the detector off, in the Python loop (the loop the terms need) and, for
              reference, in the compiled loop (which flies it: the terms are not in C)
  +inertia    vehicle.rotor_inertia (with the 1/30 s motor lag in every variant, which the term needs)
  +drag       vehicle.rotational_drag
  +rotordrag  vehicle.rotor_drag k_d, k_z (RotorPy's Hummingbird values)
  all terms   the three together                                  target: <= 1.25 x off (Python loop)
  detector    off + detector.kind: thrust_residual                target: <= 1.10 x off (Python loop)

    python benchmarks/ftc_cost.py [--repeat 5] [--duration 10]
    python benchmarks/ftc_cost.py --detector-step [--repeat 7]

--detector-step times `RotorFDI.update` alone: the detector's inputs of the `detector` variant's flight are recorded
once, then replayed `--repeat` times through a fresh detector (median µs a step). Less sensitive to a loaded machine
than the flight ratios (no MuJoCo step, no controller in the measurement).
"""

from __future__ import annotations

import argparse
import statistics
import time

from qsmc import scenario, sim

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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--detector-step", action="store_true", help="time the detector's update alone (see above)")
    a = ap.parse_args()
    if a.detector_step:
        detector_step(a)
        return
    scs = {name: scenario.load("scenarios/total_rotor_loss.yaml", BASE + [f"duration={a.duration}"] + extra)
           for name, extra in VARIANTS.items()}
    times: dict[str, list[float]] = {name: [] for name in scs}
    times["off, compiled"] = []
    for _ in range(a.repeat):  # interleaved, so that a drift of the machine's speed hits every variant alike
        for name, sc in scs.items():
            s = sim.setup(sc)
            t0 = time.process_time()
            log = sim.simulate(s, loop="python", keep="memory")
            times[name].append(time.process_time() - t0)
            assert log.crash_time is None, (name, log.crash_reason)
        s = sim.setup(scs["off"])
        t0 = time.process_time()
        log = sim.simulate(s, keep="memory")
        times["off, compiled"].append(time.process_time() - t0)
        assert log.loop == "compiled"
    base = statistics.median(times["off"])
    print(f"{a.duration:g} s hover, median of {a.repeat}, Python loop unless said")
    for name, ts in times.items():
        m = statistics.median(ts)
        print(f"  {name:<15} {m:7.3f} s   {m / base:5.2f} x off")


def detector_step(a) -> None:
    sc = scenario.load("scenarios/total_rotor_loss.yaml", BASE + [f"duration={a.duration}"] + VARIANTS["detector"])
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
