"""Pins the flight results bit for bit, so optimisations of the loop cannot change them silently.

Both loops must match the pins: the Python loop (the reference, which --update uses) and the
compiled one. Regenerate (only after a deliberate change of behaviour) with: python tests/test_pinned.py --update
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import pytest

from qsmc import kernel, metrics, scenario, sim
from qsmc.compare import flight_scenario

ROOT = Path(__file__).resolve().parent.parent

PINNED = Path(__file__).parent / "data" / "pinned_flights.json"
CASES = {  # name: (scenario, --set overrides, controller kind)
    "hexagon_fault_proposed": ("scenarios/hexagon_fault.yaml", ["duration=44"], "proposed"),
    "hexagon_fault_tsmc": ("scenarios/hexagon_fault.yaml", ["duration=44"], "tsmc"),
    "hexagon_fault_btsmc": ("scenarios/hexagon_fault.yaml", ["duration=44"], "btsmc"),
    "hexagon_fault_aibs": ("scenarios/hexagon_fault.yaml", ["duration=44"], "aibs"),
    "hexagon_noise_proposed": ("scenarios/hexagon_noise.yaml", ["duration=6"], "proposed"),
    "spiral_fault_ctrl_250hz": ("scenarios/spiral_fault.yaml", ["duration=42", "sim.control_rate_hz=250"], "proposed"),
}
SERIES = ("t", "pos", "vel", "quat", "euler", "euler_meas", "pos_ref", "euler_ref", "omega_cmd", "omega_act",
          "wrench_cmd", "saturated", "telemetry")


def fingerprint(path: str, overrides: list[str], kind: str, loop: str = "python") -> dict:
    log = sim.simulate(sim.setup(flight_scenario(scenario.load(ROOT / path, overrides), kind)), loop=loop)
    values = {name: metrics.metric(log, name).hex() for name in scenario.METRICS}
    values.update({f"{name}@40": metrics.metric(log, name, after=40.0).hex()
                   for name in ("rmse_pos", "max_pos_error", "rmse_att", "chattering_index")})
    digest = hashlib.sha256()
    for name in SERIES:
        digest.update(getattr(log, name)[: log.n].tobytes())
    return {"n": log.n, "metrics": values, "series_sha256": digest.hexdigest()}


@pytest.mark.parametrize("loop", ["compiled", "python"])
@pytest.mark.parametrize("case", sorted(CASES))
def test_flight_is_bit_identical_to_the_pinned_one(case, loop):
    if loop == "compiled" and kernel.unavailable() is not None:
        pytest.skip(kernel.unavailable())
    expected = json.loads(PINNED.read_text())[case]
    got = fingerprint(*CASES[case], loop=loop)
    assert got["n"] == expected["n"]
    changed = {k: (float.fromhex(v), float.fromhex(expected["metrics"][k]))
               for k, v in got["metrics"].items() if v != expected["metrics"][k]}
    assert not changed, f"metrics changed (new, pinned): {changed}"
    assert got["series_sha256"] == expected["series_sha256"], "a logged series changed"


if __name__ == "__main__" and sys.argv[1:] == ["--update"]:
    PINNED.parent.mkdir(exist_ok=True)
    PINNED.write_text(json.dumps({c: fingerprint(*a) for c, a in sorted(CASES.items())}, indent=1) + "\n")
    print(f"wrote {PINNED}")
