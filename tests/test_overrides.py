"""`--set` switching a tagged kind: the file's keys of the old kind go, shared ones stay."""

from pathlib import Path

import pytest

from qsmc import scenario

ROOT = Path(__file__).resolve().parent.parent
FAULT = ROOT / "scenarios" / "hexagon_fault.yaml"


def test_switching_the_trajectory_kind_drops_the_old_kinds_keys_and_keeps_shared_ones():
    base = scenario.load(FAULT).cfg["trajectory"]
    tr = scenario.load(FAULT, ["trajectory.kind=spiral", "trajectory.radius=0.7"]).cfg["trajectory"]
    assert tr["kind"] == "spiral" and tr["radius"] == 0.7 and "speed" not in tr
    assert tr["yaw_steps"] == base["yaw_steps"]  # the same key in both kinds: the file's value stays


def test_keys_set_before_the_kind_switch_are_kept():
    tr = scenario.load(FAULT, ["trajectory.radius=0.7", "trajectory.kind=spiral"]).cfg["trajectory"]
    assert tr["radius"] == 0.7


def test_switching_the_controller_kind_keeps_blocks_the_kinds_share():
    sc = scenario.load(FAULT, ["controller.position_z.k=120", "controller.kind=tsmc"])
    c = sc.cfg["controller"]
    assert c["kind"] == "tsmc" and c["position_z"]["k"] == 120.0  # tsmc's z law is the proposed one's
    assert "K" not in c["position_xy"]  # proposed's STATSMC gains are gone, tsmc's defaults are in


def test_a_key_the_new_kind_lacks_is_still_an_error_when_set_explicitly():
    with pytest.raises(scenario.ScenarioError, match="unknown key for trajectory kind 'spiral'"):
        scenario.load(FAULT, ["trajectory.kind=spiral", "trajectory.speed=1"])
