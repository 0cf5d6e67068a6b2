"""Airframes (qsmc/airframes.py): the "x" layout, M_c derived from the model, vehicle presets."""

from __future__ import annotations

from pathlib import Path

import dataclasses
import math

import numpy as np
import pytest

from qsmc import airframes, kernel, scenario, sim
from qsmc.plant import VehicleParams, allocation_matrix, build_model

ROOT = Path(__file__).resolve().parent.parent

P = VehicleParams()


def test_x_layout_allocation_from_the_model() -> None:
    """x: every rotor at d/sqrt(2) on both axes, so each one's roll and pitch arm is d/sqrt(2)."""
    mc = allocation_matrix(build_model(dataclasses.replace(P, layout="x")))
    a = P.c_t * P.arm_length * math.sqrt(0.5)
    np.testing.assert_allclose(mc[0], [P.c_t] * 4, rtol=1e-12)
    np.testing.assert_allclose(mc[1], [a, a, -a, -a], rtol=1e-12, atol=1e-20)  # roll: +y rotors (1, 2) lift it
    np.testing.assert_allclose(mc[2], [-a, a, a, -a], rtol=1e-12, atol=1e-20)  # pitch: -x rotors (2, 3)
    np.testing.assert_allclose(mc[3], [P.c_m, -P.c_m, P.c_m, -P.c_m], rtol=1e-12)
    assert np.linalg.matrix_rank(mc) == 4


def test_plus_layout_is_unchanged() -> None:
    mc = allocation_matrix(build_model(P))
    d = P.c_t * P.arm_length
    np.testing.assert_allclose(mc[1], [0.0, d, 0.0, -d], atol=1e-20)
    np.testing.assert_allclose(mc[2], [-d, 0.0, d, 0.0], atol=1e-20)


@pytest.mark.parametrize("name", airframes.PRESET_NAMES)
def test_every_preset_is_complete_and_flyable(name: str) -> None:
    preset = airframes.PRESETS[name]
    vehicle = scenario.SCHEMA.fields["vehicle"].fields
    assert set(preset) == set(vehicle) - {"preset", "gravity", "motor_rate_max"}  # a value for every parameter
    sc = scenario.loads(f"vehicle: {{preset: {name}}}\nduration: 1\n", "p.yaml")
    v = sc.cfg["vehicle"]
    assert all(v[k] == (tuple(x) if isinstance(x, tuple) else x) for k, x in preset.items())
    nominal, _ = sim.vehicle_params(sc.cfg)
    assert nominal.hover_omega < 0.8 * nominal.omega_max
    assert np.linalg.matrix_rank(allocation_matrix(build_model(nominal))) == 4


def test_preset_values_yield_to_the_file_and_to_set() -> None:
    sc = scenario.loads("vehicle: {preset: crazyflie2, mass: 0.032}\n", "p.yaml", ["vehicle.c_t=2.5e-8"])
    v = sc.cfg["vehicle"]
    assert (v["mass"], v["c_t"], v["layout"], v["motor_tau"]) == (0.032, 2.5e-8, "x", 0.072)


def test_the_default_preset_is_the_paper_vehicle() -> None:
    assert scenario.loads("duration: 1\n", "p.yaml").cfg["vehicle"] == \
        scenario.loads("vehicle: {preset: paper}\nduration: 1\n", "p.yaml").cfg["vehicle"] | {"preset": "paper"}


def test_x_layout_flies_in_both_loops() -> None:
    """The layout only changes the model and M_c, both of which the compiled loop reads: no refusal."""
    sc = scenario.load(ROOT / "scenarios" / "case0_hexagon_nofault.yaml", ["duration=6", "vehicle.layout=x"])
    py = sim.simulate(sim.setup(sc), loop="python")
    assert py.crash_time is None and np.abs(py.pos[py.n - 1] - py.pos_ref[py.n - 1]).max() < 0.1
    if kernel.unavailable() is None:
        c = sim.simulate(sim.setup(sc), loop="compiled")
        assert c.pos[: c.n].tobytes() == py.pos[: py.n].tobytes()


def test_bad_preset_is_a_one_line_error() -> None:
    with pytest.raises(scenario.ScenarioError, match=r"p.yaml:1:19: vehicle.preset: unknown value 'bebop'.*bebop2"):
        scenario.loads("vehicle: {preset: bebop}\n", "p.yaml")
