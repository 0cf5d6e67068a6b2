"""Shared fixtures. The tests import the installed qsmc (`pip install -e '.[test]'`): no sys.path edits,
so they pass from any working directory."""

import math
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = sorted((ROOT / "scenarios").glob("*.yaml"))


def pytest_configure(config: pytest.Config) -> None:
    """Python's bytecode cache for the Python processes the session starts (the pytest-xdist workers and the
    tests' `qsmc ...` subprocesses, which inherit the environment). With PYTHONDONTWRITEBYTECODE set (as in this
    project's sandbox and many CI images) every one of them compiled qsmc from source again, 0.2 s of CPU each;
    without it, the first one writes qsmc/__pycache__ (git-ignored), as Python does by default."""
    if not hasattr(config, "workerinput"):  # the controller: the workers and their subprocesses inherit this
        import os

        os.environ.pop("PYTHONDONTWRITEBYTECODE", None)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The tests marked slow first, each group in its order (pytest-xdist hands tests to whichever worker is free,
    in this order: a slow test handed out last would keep one worker busy after the other ends)."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)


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


@pytest.fixture(name="synthetic_log")
def synthetic_log_fixture():
    """`synthetic_log(n, extra, seed)`: a random FlightLog laid out like a flown one."""
    return synthetic_log


def synthetic_log(n: int, extra: int = 500, seed: int = 0) :
    """A random flight of n valid rows, `extra` junk rows after them, laid out like sim._to_log's (Fortran)."""
    import numpy as np

    from qsmc.flightlog import FlightLog

    rng = np.random.default_rng(seed)
    log = FlightLog.allocate(n + extra, ("s",), n=n, fault_onset=0.4 * n * 1e-3)
    for name in log.SERIES:
        a = getattr(log, name)
        if name == "saturated":
            a[:] = rng.random(a.shape) < 0.2
        elif name != "t":
            setattr(log, name, np.asfortranarray(rng.standard_normal(a.shape) * 2.0))
    log.t[:] = np.arange(n + extra) * 1e-3
    log.t[n:] = rng.random(extra) * n * 1e-3  # junk rows inside every window: they must be ignored
    log.euler_ref[:n] += 3.0  # so that the wrap to [-pi, pi) matters
    return log


@pytest.fixture
def tiny_tmpfs(tmp_path: Path):
    """A real 8 kB tmpfs (test_output.tmpfs): a disk that fills up after a few rows."""
    from tests.test_output import tmpfs

    with tmpfs(tmp_path / "full", 8192) as mnt:
        yield mnt


def generated(code: str) -> str:
    """What `code` writes to stdout in a fresh interpreter, as the generators run (``python -m qsmc.scenario
    --update-docs``): no controller or trajectory kind that another test registered in this worker is in it."""
    return subprocess.run([sys.executable, "-c", f"import sys\n{code}"], capture_output=True, text=True,
                          check=True).stdout
