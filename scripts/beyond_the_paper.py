"""The two tables of docs/beyond_the_paper.md that `qsmc compare` does not print: which effect of
scenarios/rotor_loss_lag_wind.yaml does what (one removed at a time, then each alone), and how much loss of
effectiveness of rotor 2 each controller tolerates on Case 1. Prints Markdown rows.

Usage: python scripts/beyond_the_paper.py [--jobs 2]
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from qsmc import metrics, scenario, sim

ROOT = Path(__file__).resolve().parent.parent
KINDS = ("proposed", "tsmc", "btsmc", "aibs")
NOISE_OFF = ["sensors.position.std=0", "sensors.velocity.std=0", "sensors.attitude.std=0", "sensors.body_rates.std=0",
             "sensors.body_rates.bias=[0,0,0]", "sensors.body_rates.random_walk=0"]
CALM = ["wind.mean=[0,0,0]", "wind.turbulence.intensity=none"]
VARIANTS = {
    "all effects": [],
    "without the motor lag": ["vehicle.motor_tau=0"],
    "without the loss of effectiveness": ["faults.rotors=[]"],
    "without the wind": CALM,
    "without the sensor noise": NOISE_OFF,
    "the motor lag alone": ["faults.rotors=[]", *CALM, *NOISE_OFF],
    "the sensor noise alone": ["vehicle.motor_tau=0", "faults.rotors=[]", *CALM],
}


def fly(job: tuple[str, list[str], str]) -> str:
    path, sets, kind = job
    log = sim.simulate(sim.setup(scenario.for_controller(scenario.load(ROOT / path, sets), kind)))
    if log.crash_time is not None:
        return f"crash {log.crash_time:.2f} s"
    rmse, peak = metrics.metric(log, "rmse_pos", after=45.0), metrics.metric(log, "max_pos_error", after=40.0)
    return f"lost ({rmse:.0f} m)" if rmse > 1.0 else f"{rmse:.3f} / {peak:.2g}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args()
    ablation = [("scenarios/rotor_loss_lag_wind.yaml", sets, k) for sets in VARIANTS.values() for k in KINDS]
    ks = (0.5, 0.7, 0.8, 0.9)
    sweep = [("scenarios/hexagon_fault.yaml", ["duration=60", "faults.rotor_speed=[]",
                                               f"faults.rotors=[{{rotor: 2, kind: loss_of_effectiveness, k: {k}}}]"],
              kind) for k in ks for kind in KINDS]
    with ProcessPoolExecutor(args.jobs) as ex:
        cells = list(ex.map(fly, ablation + sweep))
    print("| variant | " + " | ".join(KINDS) + " |\n|---|---|---|---|---|")
    for i, name in enumerate(VARIANTS):
        print(f"| {name} | " + " | ".join(cells[4 * i:4 * i + 4]) + " |")
    print("\n| k | " + " | ".join(KINDS) + " |\n|---|---|---|---|---|")
    off = 4 * len(VARIANTS)
    for i, k in enumerate(ks):
        print(f"| {k} | " + " | ".join(cells[off + 4 * i:off + 4 * i + 4]) + " |")


if __name__ == "__main__":
    main()
