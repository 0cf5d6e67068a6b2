"""The loaded configuration: read-only records with attribute access, and the JSON Schema editors use."""

from __future__ import annotations

import copy
import dataclasses
import json
import pickle
from pathlib import Path

import pytest
import yaml

from qsmc import scenario
from qsmc.config import Section as Record

from .conftest import generated

ROOT = Path(__file__).resolve().parent.parent
FAULT = ROOT / "scenarios" / "hexagon_fault.yaml"


def test_the_configuration_is_read_only_all_the_way_down():
    cfg = scenario.load(FAULT).cfg
    assert isinstance(cfg, Record) and cfg.vehicle.mass == cfg["vehicle"]["mass"] == 0.41
    with pytest.raises(TypeError, match="read-only"):
        cfg["duration"] = 1.0
    with pytest.raises(TypeError, match="read-only"):
        cfg.vehicle.mass = 1.0
    with pytest.raises(TypeError, match="read-only"):
        cfg.faults.rotor_speed[0]["rotor"] = 2
    assert isinstance(cfg.faults.rotor_speed, tuple)
    with pytest.raises(AttributeError, match="no key 'speeed'"):
        cfg.trajectory.speeed


def test_records_replace_pickle_copy_and_serialise():
    cfg = scenario.load(FAULT).cfg
    short = cfg.replace(duration=5.0)
    assert short.duration == 5.0 and cfg.duration == 80.0 and short.vehicle is cfg.vehicle
    with pytest.raises(KeyError):
        cfg.replace(durration=5.0)
    assert pickle.loads(pickle.dumps(cfg)) == cfg and isinstance(pickle.loads(pickle.dumps(cfg)), Record)
    assert copy.deepcopy(cfg) is cfg
    assert json.loads(cfg.model_dump_json(serialize_as_any=True)) == json.loads(json.dumps(cfg.thaw()))
    sc = scenario.load(FAULT)
    assert dataclasses.replace(sc, cfg=short).cfg.duration == 5.0


def test_with_overrides_revalidates_like_the_command_line():
    sc = scenario.load(FAULT, ["duration=10"])
    more = scenario.with_overrides(sc, ["seed=3"])
    assert more.cfg.duration == 10.0 and more.cfg.seed == 3 and more.overrides == ("duration=10", "seed=3")
    with pytest.raises(scenario.ScenarioError, match="--set duration=-1: duration: must be > 0"):
        scenario.with_overrides(sc, ["duration=-1"])


def test_the_json_schema_is_current(root):
    text = (root / "docs" / "scenario.schema.json").read_text(encoding="utf-8")
    fresh = generated("from qsmc import scenario; sys.stdout.write(scenario.json_schema_text())")
    assert text == fresh, "run: python -m qsmc.scenario --update-docs"


def test_the_json_schema_accepts_the_shipped_scenarios_and_refuses_bad_ones():
    jsonschema = pytest.importorskip("jsonschema")
    schema = json.loads(scenario.json_schema_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    v = jsonschema.Draft202012Validator(schema)
    for path in sorted((ROOT / "scenarios").glob("*.yaml")):
        assert not list(v.iter_errors(yaml.safe_load(path.read_text()))), path.name
    bad = yaml.safe_load(FAULT.read_text())
    bad["vehicle"]["mass"] = -1
    bad["trajectory"]["speeed"] = 1
    bad["controller"]["attitude"]["K"] = "five"
    assert len(list(v.iter_errors(bad))) == 3


def test_the_sections_are_pydantic_models_and_the_json_schema_is_theirs():
    """The schema is the models' (model_json_schema): each section's properties are its fields, with units."""
    from pydantic import BaseModel

    from qsmc import config

    cfg = scenario.load(FAULT).cfg
    assert isinstance(cfg, BaseModel) and isinstance(cfg.wind.turbulence, BaseModel)
    defs = scenario.json_schema()["$defs"]
    for name in ("VehicleConfig", "WindConfig", "TurbulenceConfig", "RotorFaultConfig", "SensorsConfig"):
        model = getattr(config, name)
        assert set(defs[name]["properties"]) == set(model.model_fields), name
        assert defs[name]["additionalProperties"] is False
    mass = defs["VehicleConfig"]["properties"]["mass"]
    assert mass["exclusiveMinimum"] == 0.0 and mass["unit"] == "kg" and mass["default"] == cfg.vehicle.mass


def test_every_validation_error_is_one_line_naming_file_line_column_and_key():
    """pydantic's own texts never reach the user: each error is mapped to its YAML node and worded as qsmc's."""
    for text, expect in [("vehicle:\n  mass: -1\n", "x.yaml:2:9: vehicle.mass: must be > 0 kg, got -1"),
                         ("wind:\n  turbulence: {intensity: mild}\n",
                          "x.yaml:2:27: wind.turbulence.intensity: unknown value 'mild', expected one of none, light, "
                          "moderate, severe"),
                         ("controller: {kind: tsmc, attitude: {k: x}}\n", "x.yaml:1:40: controller.attitude.k: "
                          "expected a number, got 'x'"),
                         ("compare:\n  gains: {btsmc: {attitude: {kk: 1}}}\n",
                          "x.yaml:2:30: compare.gains.btsmc.attitude.kk: unknown key"),
                         ("faults: {rotors: [{rotor: 1, kind: stuck, end: 5, start: 6}]}\n",
                          "x.yaml:1:48: faults.rotors[0].end: the fault window is empty")]:
        with pytest.raises(scenario.ScenarioError) as e:
            scenario.loads(text, "x.yaml")
        assert str(e.value).startswith(expect), str(e.value)
        assert "Input should" not in str(e.value) and "\n" not in str(e.value)
