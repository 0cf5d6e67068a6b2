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
    assert text == scenario.json_schema_text(), "run: python -m qsmc.scenario --update-docs"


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
