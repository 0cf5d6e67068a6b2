"""Shipped claims survive round-off: each shipped scenario's assertions hold on ten seeds (where the flight draws from
its seed) or under ten 1e-9 m changes of the initial position (where it does not), for every controller they name,
and the claims that are distributions over seeds hold as sweep claims (sweeps/*_seeds.yaml).

A claim that flips under a change of the last bits (another CPU's libm, another MuJoCo release) is not a claim about
the controller; a chaotic flight's claim belongs in a seed sweep with a Wilson bound (docs/reproducibility.md).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from qsmc import cli, metrics, scenario, sim

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = sorted((ROOT / "scenarios").glob("*.yaml"))
SEED_SWEEPS = sorted((ROOT / "sweeps").glob("*_seeds.yaml"))
pytestmark = pytest.mark.slow
def variants(path: Path) -> list[str]:
    """Ten seeds where the flight draws from its seed (noise, sensors, turbulence), else ten 1e-9 m changes of the
    scenario's initial position: either moves the last bits of every state, as another CPU's libm or MuJoCo release
    would."""
    sc = scenario.load(path)
    s = sim.setup(sc)
    if s.noise is not None or s.sensors is not None or (s.wind is not None and s.wind.turbulent):
        return [f"seed={k}" for k in range(1, 11)]
    x, y, z = sc.cfg.initial.position
    return [f"initial.position=[{x + k * 1e-9!r},{y - k * 1e-9!r},{z!r}]" for k in range(1, 11)]


def _kinds(path: Path) -> list[str]:
    sc = scenario.load(path)
    named = {a["controller"] for a in sc.cfg["assertions"]} - {None, "any"}
    return sorted(named | {sc.cfg["controller"]["kind"]})


@pytest.mark.parametrize("path,kind", [(p, k) for p in SCENARIOS for k in _kinds(p)],
                         ids=lambda v: v.stem if isinstance(v, Path) else v)
def test_assertions_hold_on_ten_seeds_and_under_tiny_perturbations(path: Path, kind: str) -> None:
    failed = []
    for variant in variants(path):
        sc = scenario.for_controller(scenario.load(path, [variant]), kind)
        log = sim.simulate(sim.setup(sc))
        mine = [a for a in sc.cfg["assertions"] if metrics.applies(a, kind)]
        assert mine, f"no assertion applies to {kind}"
        results = metrics.check_assertions(log, mine, metrics.Settings.of(sc.cfg))
        failed += [f"{variant}: {r.text} (measured {r.measured})" for r in results if not r.passed]
    assert not failed, "; ".join(failed)


def test_a_seed_sweep_states_each_chaotic_claim() -> None:
    claimed = {scenario_of(p) for p in SEED_SWEEPS}
    assert ROOT / "scenarios" / "rotor_loss_lag_wind.yaml" in claimed
    assert ROOT / "scenarios" / "total_rotor_loss.yaml" in claimed  # ftc: sweeps/total_rotor_loss_seeds.yaml


def scenario_of(path: Path) -> Path:
    from qsmc import sweep

    return Path(sweep.load(path).base_path).resolve()


@pytest.mark.parametrize("path", SEED_SWEEPS, ids=lambda p: p.stem)
def test_shipped_seed_sweep_passes_its_assertions(path: Path, tmp_path: Path, capsys) -> None:
    code = cli.main(["sweep", str(path), "--out", str(tmp_path / "out"), "--no-figures"])
    out, err = capsys.readouterr()
    assert code == 0, out + err
    assert "FAIL" not in out and out.count("PASS") >= 2
