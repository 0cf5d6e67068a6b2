"""Shared fixtures. The tests import the installed qsmc (`pip install -e '.[test]'`): no sys.path edits,
so they pass from any working directory."""

import math
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = sorted((ROOT / "scenarios").glob("*.yaml"))


@pytest.fixture
def root() -> Path:
    return ROOT


@pytest.fixture(name="double_integrator")
def double_integrator_fixture():
    """`double_integrator(step, ...)`: close one axis law around a double integrator (see below)."""
    return double_integrator


def double_integrator(step, e0=0.5, de0=0.0, T=15.0, dt=1e-3, dist=lambda t: 0.3 * math.sin(2 * t)):
    """Close `step(e, de, dt) -> u` around ë = u + dist(t); return the final (e, ė)."""
    e, de, t = e0, de0, 0.0
    for _ in range(int(T / dt)):
        u = step(e, de, dt)
        de += (u + dist(t)) * dt
        e += de * dt
        t += dt
    return e, de
