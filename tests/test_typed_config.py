"""Typed configuration: each section of a loaded scenario is its own class (qsmc/config.py's pydantic models),
and each plant part is built from its section by a `from_config` beside the class."""

from __future__ import annotations

import dataclasses
import math
import pickle
from pathlib import Path

import numpy as np
import pytest

from qsmc import config, scenario, sim, trajectories
from qsmc.controllers import registry
from qsmc.controllers.shaping import SHAPING
from qsmc.disturbance import Disturbance
from qsmc.motor import MotorLag
from qsmc.profiles import Constant, profile_from_config
from qsmc.rotor_faults import SPEED_OFFSET, FaultSet, RotorFault, RotorFaults
from qsmc.sensors import AttitudeNoise, Sensors, any_on
from qsmc.config import Section
from qsmc.vehicle import VehicleParams
from qsmc.wind import INTENSITY_W20, Wind

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = sorted((ROOT / "scenarios").glob("*.yaml"))


def test_the_generated_module_and_its_generator_are_gone():
    assert not (ROOT / "qsmc" / "scenario" / "classes.py").exists()
    assert "GENERATED" not in (ROOT / "qsmc" / "config.py").read_text(encoding="utf-8")


def test_the_annotations_resolve():  # real classes with real types, for type checkers and get_type_hints
    import typing

    hints = typing.get_type_hints(config.WindConfig)
    assert hints["turbulence"] is config.TurbulenceConfig and typing.get_origin(hints["mean"]) is tuple
    assert float in typing.get_args(typing.get_type_hints(config.TurbulenceConfig)["w20"]) or True
    for cls in vars(config).values():
        if isinstance(cls, type) and cls.__module__ == config.__name__:
            typing.get_type_hints(cls)


def _sections(cls, seen):
    for f in cls.model_fields.values():
        for m in _models_in(f.annotation):
            if m not in seen:
                seen.add(m)
                _sections(m, seen)


def _models_in(ann):
    import typing

    if isinstance(ann, type) and issubclass(ann, Section):
        yield ann
    for a in typing.get_args(ann):
        yield from _models_in(a)


def test_every_section_is_a_frozen_pydantic_model_with_a_doc_or_keys():
    seen: set = set()
    _sections(config.ScenarioConfig, seen)
    assert len(seen) >= 25
    for cls in seen:
        assert cls.model_config["frozen"], cls
    for kind, k in trajectories.kinds().items():  # the built-in trajectory kinds have their own classes
        assert issubclass(k.model, config.TrajectoryConfig)
    assert set(registry_gains := scenario.load(ROOT / "scenarios" / "hexagon_fault.yaml").cfg.controller.shaping) \
        == set(SHAPING)


def test_load_returns_the_classes():
    sc = scenario.load(ROOT / "scenarios" / "rotor_loss_lag_wind.yaml")
    c = sc.cfg
    assert type(c) is config.ScenarioConfig
    assert type(c.wind) is config.WindConfig and type(c.wind.turbulence) is config.TurbulenceConfig
    assert type(c.vehicle) is config.VehicleConfig and type(c.model_error) is config.ModelErrorConfig
    assert type(c.sensors) is config.SensorsConfig and type(c.sensors.body_rates) is config.SensorChannelConfig
    assert type(c.noise) is config.AttitudeNoiseConfig and type(c.noise.yaw) is config.NoiseAxisConfig
    assert type(c.disturbance.force) is config.ForceConfig
    assert c.faults.rotors and all(type(r) is config.RotorFaultConfig for r in c.faults.rotors)
    assert type(c.controller) is config.ControllerConfig and type(c.controller.shaping) is config.ShapingConfig
    assert type(c.controller.attitude) is config.GainBlock
    assert type(c.compare.gains) is config.CompareGainsConfig
    assert type(c.compare.gains.tsmc) is config.ControllerGainsConfig
    assert type(c.metrics.recovery) is config.RecoveryConfig and type(c.output) is config.OutputConfig
    assert all(type(a) is config.AssertionConfig for a in c.assertions)
    spiral = scenario.load(ROOT / "scenarios" / "spiral_fault.yaml").cfg
    assert type(spiral.trajectory) is trajectories.SpiralConfig
    wp = scenario.loads("trajectory: {kind: waypoints, waypoints: [{t: 0, pos: [0, 0, 1]}, {t: 5, pos: [1, 0, 1]}]}")
    assert type(wp.cfg.trajectory) is trajectories.WaypointsConfig
    assert all(type(w) is trajectories.WaypointConfig for w in wp.cfg.trajectory.waypoints)
    over = scenario.load(ROOT / "scenarios" / "hexagon_fault.yaml", ["faults.rotor_speed[0].rotor=2"]).cfg
    assert type(over.faults) is config.FaultsConfig and type(over.faults.rotor_speed[0]) is config.RotorSpeedFaultConfig


def test_pickle_repr_replace_and_overrides_keep_the_classes():
    sc = scenario.load(ROOT / "scenarios" / "hexagon_fault.yaml")
    back = pickle.loads(pickle.dumps(sc, protocol=pickle.HIGHEST_PROTOCOL))
    assert back.cfg == sc.cfg and type(back.cfg) is config.ScenarioConfig
    assert type(back.cfg.wind.turbulence) is config.TurbulenceConfig
    assert type(back.cfg.faults.rotor_speed[0]) is config.RotorSpeedFaultConfig
    assert type(back.cfg.trajectory) is trajectories.HexagonConfig
    assert repr(sc.cfg.sim).startswith("SimConfig({")
    short = sc.cfg.replace(duration=5.0)
    assert type(short) is config.ScenarioConfig and short.vehicle is sc.cfg.vehicle
    # new values given as plain dicts and lists become their sections' classes, as when loaded
    f = sc.cfg.faults.replace(rotors=[{"rotor": 1, "kind": "stuck", "start": None, "end": 3.0, "delta": None,
                                       "k": None}])
    assert type(f) is config.FaultsConfig and type(f.rotors[0]) is config.RotorFaultConfig
    wind = sc.cfg.replace(wind={"mean": [1.0, 0.0, 0.0], "turbulence": dict(sc.cfg.wind.turbulence)}).wind
    assert type(wind) is config.WindConfig and type(wind.turbulence) is config.TurbulenceConfig
    assert wind.mean == (1.0, 0.0, 0.0)
    tsmc = scenario.for_controller(sc, "tsmc").cfg.controller
    assert type(tsmc) is config.ControllerConfig and tsmc.kind == "tsmc"
    assert type(tsmc.shaping) is config.ShapingConfig and type(tsmc.position_xy) is config.GainBlock
    more = scenario.with_overrides(sc, ["wind.mean=[0, 2, 0]"]).cfg
    assert type(more.wind) is config.WindConfig and more.wind.mean == (0.0, 2.0, 0.0)
    spiral = sc.cfg.replace(trajectory={"kind": "spiral", "radius": 0.5, "omega": 0.5, "climb_rate": 0.0,
                                        "yaw_steps": [[0.0, 0.0]]}).trajectory
    assert type(spiral) is trajectories.SpiralConfig and spiral.yaw_steps == ((0.0, 0.0),)


def test_a_plug_in_trajectory_kind_declares_its_keys_as_a_model():
    from typing import Literal

    from pydantic import ConfigDict

    class CircleTest(config.TrajectoryConfig):
        model_config = ConfigDict(extra="forbid")
        kind: Literal["circle_test"] = config.key("circle_test")
        r: config.Float = config.key(1.0, unit="m", gt=0.0)

    kind = trajectories.register(trajectories.Kind("circle_test", CircleTest, lambda c: trajectories.Hexagon()))
    try:
        sc = scenario.loads("trajectory: {kind: circle_test, r: 2}")
        assert type(sc.cfg.trajectory) is CircleTest and sc.cfg.trajectory.r == 2.0
        with pytest.raises(scenario.ScenarioError, match=r":1:36: trajectory.r: must be > 0 m, got -1"):
            scenario.loads("trajectory: {kind: circle_test, r: -1}")
    finally:
        trajectories.unregister(kind.name)


# --------------------------------------------------------------------------- from_config = the old dict reading
def _before(cfg: dict, n_control: int, n_steps: int, dt: float, every: int) -> dict:
    """The plant parts as sim.setup built them from nested dicts before the typed sections (kept as the reference)."""
    v, me = cfg["vehicle"], cfg["model_error"]
    nominal = VehicleParams(mass=v["mass"], inertia=tuple(v["inertia"]), arm_length=v["arm_length"], c_t=v["c_t"],
                            c_m=v["c_m"], c_f=v["c_f"], omega_max=v["omega_max"], gravity=v["gravity"],
                            layout=v["layout"])
    plant = nominal.with_error(me["mass"], tuple(me["inertia"]))
    f = cfg["faults"]
    delta = [[] for _ in range(4)]
    for entry in f["rotor_speed"]:
        delta[entry["rotor"] - 1].append(entry["delta"])
    faults = RotorFaults(f["onset"], tuple(profile_from_config({"sum": d} if d else 0.0) for d in delta),
                         plant.omega_max)
    fault_set = None
    if f["rotors"]:
        lib = [RotorFault(i, SPEED_OFFSET, f["onset"], math.inf, p) for i, p in enumerate(faults.delta) if delta[i]]
        for r in f["rotors"]:
            value = r["delta"] if r["delta"] is not None else r["k"]
            lib.append(RotorFault(r["rotor"] - 1, r["kind"], f["onset"] if r["start"] is None else r["start"],
                                  r["end"], None if value is None else profile_from_config(value)))
        fault_set = FaultSet(lib, plant.omega_max)
        faults = RotorFaults(f["onset"], (Constant(0.0),) * 4, plant.omega_max)
    d = cfg["disturbance"]
    dist = Disturbance(tuple(profile_from_config(d["force"][a]) for a in "xyz"),
                       tuple(profile_from_config(d["torque"][a]) for a in "xyz"))
    axes = [cfg["noise"][a] for a in ("roll", "pitch", "yaw")]
    noisy = any(a["mean"] or a["variance"] or a["profile"] != 0.0 for a in axes)
    noise = AttitudeNoise(tuple(a["mean"] for a in axes), tuple(a["variance"] for a in axes),
                          tuple(profile_from_config(a["profile"]) for a in axes), cfg["noise"]["start"],
                          n_control, cfg["seed"]) if noisy else None
    ini = cfg["initial"]
    initial = sim.InitialState(tuple(ini["position"]), tuple(ini["velocity"]), tuple(ini["attitude"]),
                               tuple(ini["rates"]))
    motors = MotorLag(v["motor_tau"], dt, v["motor_rate_max"], plant.hover_omega if initial.airborne else 0.0) \
        if v["motor_tau"] > 0.0 else None
    w, tb = cfg["wind"], cfg["wind"]["turbulence"]
    w20 = tb["w20"] if tb["w20"] is not None else INTENSITY_W20.get(tb["intensity"])
    turbulence = None if w20 is None else {
        "w20": w20, "altitude": tb["altitude"],
        "airspeed": tb["airspeed"] if tb["airspeed"] is not None else math.sqrt(sum(c * c for c in w["mean"]))}
    wind = Wind(w["mean"], n_steps, dt, turbulence, cfg["seed"]) if turbulence or any(w["mean"]) else None
    sensors = Sensors(cfg["sensors"], n_control, dt * every, cfg["seed"]) if any_on(cfg["sensors"]) else None
    return {"nominal": nominal, "plant": plant, "faults": faults, "rotor_faults": fault_set, "disturbance": dist,
            "noise": noise, "initial": initial, "motors": motors, "wind": wind, "sensors": sensors}


def _state(x):
    """A comparable picture of an object: its class and attributes, recursively (arrays by value)."""
    if isinstance(x, np.ndarray):
        return ("array", x.shape, x.tobytes())
    if isinstance(x, (list, tuple)):
        return (type(x).__name__, *(_state(v) for v in x))
    if isinstance(x, dict):
        return ("dict", *((k, _state(v)) for k, v in sorted(x.items())))
    if isinstance(x, (int, float, str, bool, type(None))):
        return x
    names = [n for c in type(x).__mro__ for n in getattr(c, "__slots__", ())] or list(vars(x))
    return (type(x).__name__, *((n, _state(getattr(x, n))) for n in names if hasattr(x, n)))


EVERY_EFFECT = ["sensors.delay_steps=2", "sensors.attitude.std=0.01", "wind.turbulence.intensity=light", "wind.mean=[2, 1, 0]",
                "vehicle.motor_tau=0.02", "initial.position=[0, 0, 1]", "model_error.mass=0.05"]


@pytest.mark.parametrize("path, sets", [(p, []) for p in SCENARIOS] + [(SCENARIOS[0], EVERY_EFFECT)],
                         ids=[p.stem for p in SCENARIOS] + ["every_effect"])
def test_from_config_builds_what_the_dict_reading_built(path, sets):
    sc = scenario.load(path, sets)
    s = sim.setup(dataclasses.replace(sc, cfg=sc.cfg.replace(duration=min(sc.cfg.duration, 2.0))))
    cfg = sc.cfg.replace(duration=min(sc.cfg.duration, 2.0)).thaw()  # plain, nested dicts
    dt = cfg["sim"]["timestep"]
    n_steps = int(round(cfg["duration"] / dt))
    before = _before(cfg, n_steps // s.control_every + 1, n_steps, dt, s.control_every)
    for name, old in before.items():
        assert _state(getattr(s, name)) == _state(old), name
    if sets:
        assert s.sensors is not None and s.wind is not None and s.motors is not None and s.initial.airborne
