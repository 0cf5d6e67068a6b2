"""Sensors (qsmc/sensors.py): the controller sees only measurements; noise, bias, random walk, delay."""

from __future__ import annotations

from pathlib import Path

import math

import numpy as np
import pytest

from qsmc import scenario, sim
from qsmc.sensors import Sensors

ROOT = Path(__file__).resolve().parent.parent

CFG = {"delay_steps": 0, **{g: {"std": 0.0, "bias": (0.0, 0.0, 0.0), "random_walk": 0.0}
                            for g in ("position", "velocity", "attitude", "body_rates")}}


def test_statistics_of_the_table() -> None:
    cfg = {**CFG, "position": {"std": 0.02, "bias": (0.1, -0.2, 0.3), "random_walk": 0.0},
           "body_rates": {"std": 0.0, "bias": (0.0, 0.0, 0.0), "random_walk": 0.01}}
    n, dt = 200_000, 0.001
    s = Sensors(cfg, n, dt, seed=3)
    pos = s.table[:, 0:3]
    # sample mean within 4 std errors of the bias, sample std within 4 std errors (~σ/sqrt(2n)) of σ
    assert np.all(np.abs(pos.mean(axis=0) - (0.1, -0.2, 0.3)) < 4 * 0.02 / math.sqrt(n))
    assert np.all(np.abs(pos.std(axis=0) / 0.02 - 1.0) < 4 / math.sqrt(2 * n))
    rates = s.table[:, 9:12]  # a random walk: increments of std σ_rw sqrt(dt), from 0
    assert np.all(rates[0] == 0.0)
    inc = np.diff(rates, axis=0)
    assert np.all(np.abs(inc.std(axis=0) / (0.01 * math.sqrt(dt)) - 1.0) < 4 / math.sqrt(2 * n))
    assert np.all(s.table[:, 3:9] == 0.0)


def test_seeded() -> None:
    cfg = {**CFG, "attitude": {"std": 0.01, "bias": (0.0, 0.0, 0.0), "random_walk": 0.0}}
    assert np.array_equal(Sensors(cfg, 100, 0.001, 1).table, Sensors(cfg, 100, 0.001, 1).table)
    assert not np.array_equal(Sensors(cfg, 100, 0.001, 1).table, Sensors(cfg, 100, 0.001, 2).table)


@pytest.mark.parametrize("delay", [0, 3])
def test_the_controller_sees_the_measurement_and_the_log_holds_both(delay: int) -> None:
    sets = ["duration=2", "sim.control_rate_hz=500", f"sensors.delay_steps={delay}", "sensors.position.std=0.01",
            "sensors.velocity.bias=[0.1, 0, 0]", "sensors.attitude.std=0.002", "sensors.body_rates.random_walk=0.05"]
    s = sim.setup(scenario.load(ROOT / "scenarios" / "hexagon_fault.yaml", sets))
    log = sim.simulate(s)
    n, every = log.n, s.control_every
    truth = np.hstack([log.pos[:n], log.vel[:n], log.euler[:n], log.rates[:n]])[::every]
    noisy = truth + s.sensors.table[: len(truth)]
    delayed = np.vstack([np.repeat(noisy[:1], delay, axis=0), noisy])[: len(noisy)]
    meas = np.hstack([log.pos_meas[:n], log.vel_meas[:n], log.euler_meas[:n], log.rates_meas[:n]])[::every]
    np.testing.assert_array_equal(meas, delayed)
    assert not np.array_equal(meas[:, :3], truth[:, :3])


def test_a_shorter_flight_gets_a_prefix_of_the_same_noise() -> None:
    cfg = {**CFG, "attitude": {"std": 0.01, "bias": (0.0, 0.0, 0.0), "random_walk": 0.001}}
    assert np.array_equal(Sensors(cfg, 300, 0.001, 1).table[:100], Sensors(cfg, 100, 0.001, 1).table)
