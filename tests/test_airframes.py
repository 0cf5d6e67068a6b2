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


def test_crazyflie2_values_are_from_their_cited_sources() -> None:
    """Förster 2015 as Bitcraze's firmware quotes it: the inertia of controller_lee.c and the torque/thrust ratio
    THRUST_TO_TORQUE_m (docs/model.md has the table of sources)."""
    cf = airframes.PRESETS["crazyflie2"]
    assert cf["inertia"] == (16.571710e-6, 16.655602e-6, 29.261652e-6)
    assert cf["c_m"] / cf["c_t"] == pytest.approx(0.005964552, rel=1e-12)
    assert (cf["mass"], cf["c_t"], cf["omega_max"], cf["motor_tau"]) == (0.027, 2.3e-8, 2500.0, 0.072)


HEXAGON = "trajectory: {kind: hexagon, speed: 0.05, altitude: 0.5}\nduration: 12\nmetrics: {settle: 5.0}\n"


@pytest.mark.parametrize("name", airframes.PRESET_NAMES)
@pytest.mark.parametrize("kind", ["proposed", "tsmc", "btsmc", "aibs"])
def test_every_preset_flies_every_built_in_controller(name: str, kind: str) -> None:
    """Each preset with each built-in controller's gains for it (the registered defaults, or the preset's tuned
    gains) flies 12 s of the hexagon without a crash and in control (|e_p| below metrics.lost_band after the
    take-off). The default gains crashed crazyflie2 within 0.5-1.8 s."""
    sc = scenario.loads(f"vehicle: {{preset: {name}}}\ncontroller: {{kind: {kind}}}\n{HEXAGON}", "p.yaml")
    log = sim.run(sc, None).log
    n = log.n
    err = np.linalg.norm(log.pos[:n] - log.pos_ref[:n], axis=1)[log.t[:n] >= sc.cfg.metrics.settle]
    assert log.crash_time is None, f"{name} {kind}: crashed at {log.crash_time} s ({log.crash_reason})"
    assert err.max() < sc.cfg.metrics.lost_band, f"{name} {kind}: lost control"  # the project's 'in control'


def test_crazyflie2_brings_its_tuned_gains_below_the_scenarios_own() -> None:
    """The preset fills each gain block naming no gains_file from tuned/crazyflie2/<kind>.yaml and names it; a gain
    written in the scenario or given by --set stays; an explicit gains_file replaces the preset's."""
    import yaml

    tuned = airframes.TUNED / "crazyflie2"
    want = yaml.safe_load((tuned / "proposed.yaml").read_text())["gains"]
    sc = scenario.loads("vehicle: {preset: crazyflie2}\ncontroller: {kind: proposed, attitude: {K: 3.5}}\n"
                        "duration: 1\n", "p.yaml", ["controller.position_z.k=77"])
    c = sc.cfg["controller"]
    assert c["gains_file"] == str(tuned / "proposed.yaml")
    assert c["position_xy"]["beta"] == want["position_xy"]["beta"] and c["shaping"]["omega_n"] == want["shaping"]["omega_n"]
    assert c["attitude"]["K"] == 3.5 and c["position_z"]["k"] == 77
    assert sc.cfg["compare"]["gains"]["tsmc"]["gains_file"] == str(tuned / "tsmc.yaml")
    own = scenario.loads("vehicle: {preset: crazyflie2}\ncontroller: {kind: tsmc, gains_file: g.yaml}\nduration: 1\n",
                         str(ROOT / "tuned" / "g.yaml"), ["controller.gains_file=" + str(ROOT / "tuned" / "tsmc.yaml")])
    assert own.cfg["controller"]["gains_file"] == str(ROOT / "tuned" / "tsmc.yaml")
    paper = scenario.loads("duration: 1\n", "p.yaml").cfg["controller"]
    assert paper["gains_file"] is None  # the paper's vehicle flies the registered defaults


def test_a_preset_without_tuned_gains_for_the_controller_is_refused(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setattr(airframes, "TUNED", tmp_path)  # no tuned/crazyflie2/ (a wheel install, or a plug-in kind)
    with pytest.raises(scenario.ScenarioError) as e:
        scenario.loads("vehicle: {preset: crazyflie2}\ncontroller: {kind: btsmc}\nduration: 1\n", "p.yaml")
    msg = str(e.value)
    assert msg.startswith("p.yaml:1:19: vehicle.preset: crazyflie2 has no tuned gains of btsmc") and "\n" not in msg
    assert "qsmc tune tuned/crazyflie2/train.yaml --controller btsmc" in msg
    written = "vehicle: {preset: crazyflie2}\ncontroller: {kind: btsmc, attitude: {k: 3.0}}\nduration: 1\n"
    assert scenario.loads(written, "p.yaml").cfg["controller"]["gains_file"] is None  # the scenario's own gains


def test_a_preset_refuses_default_gains_under_compare_gains_too(tmp_path: Path, monkeypatch, capsys) -> None:
    """Issue 22.11: the combination the loader refuses for controller.kind (the preset's default gains crash it) is
    refused for every other block that is to fly, built-in or plug-in, in run --controller, compare --controllers,
    compare.controllers and sweep, one line and exit 2; a block with gains of its own flies."""
    from qsmc import cli, controllers
    from qsmc.controllers.controller_template import ENTRY

    controllers.register(ENTRY, replace=True)  # a plug-in: never has tuned gains for the preset
    try:
        path = tmp_path / "cf.yaml"
        path.write_text("vehicle: {preset: crazyflie2}\nduration: 1\n")
        monkeypatch.chdir(tmp_path)
        for argv, key in ((["run", str(path), "--controller", ENTRY.name, "--no-rrd"], f"compare.gains.{ENTRY.name}"),
                          (["compare", str(path), "--controllers", f"proposed,{ENTRY.name}", "--no-rrd"],
                           f"compare.gains.{ENTRY.name}")):
            assert cli.main(argv) == cli.EXIT_BAD_INPUT, argv
            err = capsys.readouterr().err
            assert err.count("\n") == 1 and f"{key}: crazyflie2 has no tuned gains of {ENTRY.name}" in err, err
            assert f"give {key}.gains_file or gains of its own" in err, err
        listed = tmp_path / "listed.yaml"
        listed.write_text(f"vehicle: {{preset: crazyflie2}}\nduration: 1\ncompare: {{controllers: [proposed, "
                          f"{ENTRY.name}]}}\n")
        assert cli.main(["compare", str(listed), "--no-rrd"]) == cli.EXIT_BAD_INPUT
        err = capsys.readouterr().err
        assert f"compare.controllers: compare.gains.{ENTRY.name}: crazyflie2 has no tuned gains" in err, err
        assert scenario.load(listed)  # `qsmc run` flies controller.kind only: a scenario may list what it does not fly
        monkeypatch.setattr(airframes, "TUNED", tmp_path)  # a built-in without its tuned file (before #25: a wheel)
        path.write_text("vehicle: {preset: crazyflie2}\nduration: 1\ncontroller: {kind: proposed, attitude: {K: 3.5}}\n")
        assert cli.main(["run", str(path), "--controller", "tsmc", "--no-rrd"]) == cli.EXIT_BAD_INPUT
        assert "compare.gains.tsmc: crazyflie2 has no tuned gains of tsmc" in capsys.readouterr().err
        sweep = tmp_path / "s.yaml"  # (a built-in: the sweep file's controller choices are those known at its first use)
        sweep.write_text("scenario: cf.yaml\ncontrollers: [tsmc]\ngrid: {duration: [1, 2]}\n")
        assert cli.main(["sweep", str(sweep), "--dry-run"]) == cli.EXIT_BAD_INPUT
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "controllers: tsmc: crazyflie2 has no tuned gains" in err, err
    finally:
        controllers.unregister(ENTRY.name)
    own = scenario.load(path, ["compare.gains.tsmc.attitude.k=300"])  # gains of its own: the researcher's choice
    assert default_ok(own, "tsmc")


def default_ok(sc, kind: str) -> bool:
    from qsmc.scenario.semantics import controller_problem

    return controller_problem(sc.cfg, kind) is None
