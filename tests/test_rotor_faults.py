"""The rotor fault library (qsmc/rotor_faults.py): each kind, windows, the composition order, bad values."""

from __future__ import annotations

from pathlib import Path

import math
import random

import numpy as np
import pytest

from qsmc import scenario, sim
from qsmc.profiles import Constant, Sine, Sum, Window
from qsmc.rotor_faults import RotorFaults
from qsmc.rotor_faults import FaultSet, RotorFault, bounds

ROOT = Path(__file__).resolve().parent.parent

FAULT = ROOT / "scenarios" / "hexagon_fault.yaml"
W = [700.0, 710.0, 720.0, 730.0]


def test_the_paper_faults_give_the_same_bits_through_the_library() -> None:
    delta = (Sum([Sine(-100.0, 1.0), Constant(-100.0)]), Sum([Constant(-100.0)]), Sum([Sine(-200.0, 0.5)]),
             Constant(0.0))
    old = RotorFaults(40.0, delta, 1200.0)
    new = FaultSet([RotorFault(i, "speed_offset", 40.0, math.inf, d) for i, d in enumerate(delta[:3])], 1200.0)
    rng = random.Random(3)
    for _ in range(2000):  # speeds from the allocator: >= 0, and some above omega_max
        t = rng.uniform(0.0, 80.0)
        w = [rng.uniform(1150.0, 1300.0) if rng.random() < 0.1 else rng.uniform(0.0, 1200.0) for _ in range(4)]
        omega, u = new.apply(t, w)
        assert omega == old.apply(t, w) and u == [x * x for x in omega]


def test_loss_of_effectiveness_scales_ctrl_not_speed() -> None:
    fs = FaultSet([RotorFault(1, "loss_of_effectiveness", 1.0, math.inf, Constant(0.25)),
                   RotorFault(1, "loss_of_effectiveness", 2.0, math.inf, Constant(0.5))], 1200.0)
    omega, u = fs.apply(0.5, W)
    assert omega == W and u[1] == W[1] ** 2
    omega, u = fs.apply(1.5, W)
    assert omega == W and u[1] == 0.75 * W[1] ** 2 and fs.state[1] == 2.0
    omega, u = fs.apply(2.5, W)
    assert u[1] == pytest.approx(0.375 * W[1] ** 2) and u[0] == W[0] ** 2  # effectiveness multiplies


def test_stuck_freezes_at_start_and_releases_at_end() -> None:
    fs = FaultSet([RotorFault(2, "stuck", 1.0, 3.0)], 1200.0)
    fs.apply(1.0, W)  # t = start: not yet (start < t < end)
    fs.apply(1.001, [w + 1.0 for w in W])
    omega, _ = fs.apply(2.0, [100.0] * 4)
    assert omega[2] == W[2] + 1.0 and omega[0] == 100.0 and fs.overridden[2]
    omega, _ = fs.apply(3.0, [100.0] * 4)
    assert omega[2] == 100.0 and not fs.overridden[2]


def test_composition_order() -> None:
    """offset → clip → stuck → total loss → effectiveness; total loss wins over stuck."""
    fs = FaultSet([RotorFault(0, "speed_offset", 0.0, math.inf, Constant(-800.0)),
                   RotorFault(0, "stuck", 1.0, math.inf),
                   RotorFault(0, "total_loss", 2.0, 3.0),
                   RotorFault(0, "loss_of_effectiveness", 0.0, math.inf, Constant(0.5))], 1200.0)
    omega, u = fs.apply(0.5, W)
    assert omega[0] == 0.0 and u[0] == 0.0 and fs.state[0] == 1 + 2  # 700 - 800 clipped to 0
    omega, u = fs.apply(1.5, [1000.0] * 4)
    assert omega[0] == 200.0 and u[0] == 0.5 * 200.0**2 and fs.state[0] == 1 + 2 + 4  # stuck at 1000 - 800
    omega, u = fs.apply(2.5, [1000.0] * 4)
    assert omega[0] == 0.0 and fs.state[0] == 15
    omega, u = fs.apply(3.5, [1100.0] * 4)
    assert omega[0] == 200.0  # still stuck at the value of its first step


def test_intermittent_through_window_profiles() -> None:
    k = Sum([Window(1.0, 2.0, Constant(1.0)), Window(3.0, 4.0, Constant(1.0))])
    fs = FaultSet([RotorFault(3, "loss_of_effectiveness", 0.0, math.inf, k)], 1200.0)
    on = [fs.apply(t, W)[1][3] == 0.0 for t in (0.5, 1.5, 2.5, 3.5, 4.5)]
    assert on == [False, True, False, True, False]


def test_bounds_contain_the_profile() -> None:
    p = Sum([Window(1.0, 2.0, Sine(0.3, 5.0, offset=0.2)), Constant(0.1)])
    lo, hi = bounds(p)
    vals = [p(t) for t in np.linspace(0.0, 3.0, 3001)]
    assert lo <= min(vals) and max(vals) <= hi and (lo, hi) == pytest.approx((-0.0 + 0.1 - 0.1, 0.6))


def test_a_lost_rotor_in_flight() -> None:
    """Total loss of rotor 1 from 2 s: its actual speed and thrust are 0, its command is not; logged per rotor."""
    sc = scenario.load(FAULT, ["duration=3", "faults.rotor_speed=[]",
                               "faults.rotors=[{rotor: 1, kind: total_loss, start: 2.0}]"])
    log = sim.simulate(sim.setup(sc))
    t = log.t[: log.n]
    after = t > 2.0
    assert np.all(log.omega_act[: log.n][after, 0] == 0.0) and np.all(log.omega_cmd[: log.n][after, 0] > 0.0)
    assert np.all(log.rotor_fault[: log.n][after, 0] == 8.0) and np.all(log.rotor_fault[: log.n][~after] == 0.0)
    assert log.fault_onset == 2.0


def test_loe_in_flight_reaches_the_actuator() -> None:
    sc = scenario.load(FAULT, ["duration=2", "faults.rotor_speed=[]",
                               "faults.rotors=[{rotor: 2, kind: loss_of_effectiveness, start: 1.0, k: 0.5}]"])
    log = sim.simulate(sim.setup(sc))
    after = log.t[: log.n] > 1.0
    eff = log.rotor_effectiveness[: log.n]
    assert np.all(eff[after, 1] == 0.5) and np.all(eff[~after] == 1.0) and np.all(eff[:, [0, 2, 3]] == 1.0)


@pytest.mark.parametrize("sets, message", [
    (["faults.rotors=[{rotor: 2, kind: loss_of_effectiveness, k: 1.5}]"], "faults.rotors[0].k: k must stay in [0, 1]"),
    (["faults.rotors=[{rotor: 2, kind: loss_of_effectiveness, k: {sine: {amplitude: 0.6, omega: 1}}}]"],
     "can reach [-0.6, 0.6]"),
    (["faults.rotors=[{rotor: 5, kind: stuck}]"], "faults.rotors[0].rotor: must be <= 4, got 5"),
    (["faults.rotors=[{rotor: 0, kind: stuck}]"], "faults.rotors[0].rotor: must be >= 1, got 0"),
    (["faults.rotors=[{rotor: 1, kind: stuck, start: 10, end: 5}]"], "faults.rotors[0].end: the fault window is empty"),
    (["faults.onset=50", "faults.rotors=[{rotor: 1, kind: total_loss, end: 45}]"], "start = 50 s (faults.onset)"),
    (["faults.rotors=[{rotor: 1, kind: stuck, k: 0.3}]"], "faults.rotors[0].k: a stuck fault takes no k"),
    (["faults.rotors=[{rotor: 1, kind: loss_of_effectiveness}]"], "a loss_of_effectiveness fault needs k"),
    (["faults.rotors=[{rotor: 1, kind: speed_offset, k: 0.2}]"], "a speed_offset fault takes no k (only delta)"),
    (["faults.rotors=[{rotor: 1, kind: jammed}]"], "unknown value 'jammed'"),
])
def test_bad_fault_values_are_one_line_errors(sets: list[str], message: str) -> None:
    with pytest.raises(scenario.ScenarioError) as e:
        scenario.load(FAULT, sets)
    assert message in str(e.value) and "\n" not in str(e.value)


def test_the_rrd_has_a_fault_lane_per_rotor_and_the_wind(tmp_path, capsys) -> None:
    from qsmc import cli
    from tests.test_rerun_log import read_back

    out = tmp_path / "f.rrd"
    code = cli.main(["run", str(FAULT), "--quiet", "--out", str(out), "--set", "duration=2", "--set", "faults.onset=1",
                     "--set", "faults.rotor_speed=[]", "--set", "faults.rotors=[{rotor: 3, kind: stuck, end: 1.05}]",
                     "--set", "wind.mean=[2, 1, 0]", "--set", "sensors.position.std=0.01",
                     "--set", "assertions=[{metric: crashed, equals: false}]"])
    assert code == 0, capsys.readouterr()
    rows, chunks, _ = read_back(out)
    for entity in [f"/proposed/status/rotor{i}" for i in range(1, 5)] + [
            "/proposed/world/wind", "/proposed/plant/wind/x", "/proposed/plant/effectiveness/3",
            "/proposed/plant/position_measured/x", "/proposed/plant/velocity_measured/z",
            "/proposed/plant/body_rates/p"]:
        assert entity in chunks, entity
    assert rows["/proposed/status/rotor3"] == 3  # healthy, stuck for 1 < t < 1.05 s, healthy
    assert rows["/proposed/status/rotor4"] == 1  # no fault on rotor 4: healthy throughout
