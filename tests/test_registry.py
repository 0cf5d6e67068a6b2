"""The controller registry: one list for the schema, make, the CLI and the docs; plug-ins by name."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from qsmc import controllers, metrics, scenario, sim
from qsmc.controllers import registry
from qsmc.controllers.controller_template import ENTRY as TEMPLATE

ROOT = Path(__file__).resolve().parent.parent
CASE0 = ROOT / "scenarios" / "case0_hexagon_nofault.yaml"


@pytest.fixture
def template():
    controllers.register(TEMPLATE, replace=True)
    yield TEMPLATE
    controllers.unregister(TEMPLATE.name)


def test_every_list_of_controllers_is_the_registry():
    names = registry.names()
    assert names[:4] == registry.paper_names() and len(registry.paper_names()) == 4
    assert tuple(controllers.KINDS) == names
    assert set(scenario.controller_gains()) == set(names)
    assert scenario.SCHEMA.fields["compare"].fields["controllers"].default == names[:4]
    for n, e in registry.entries().items():
        assert n in registry.markdown_table()
        assert set(scenario.controller_gains()[n]) == set(e.gains)


def test_gain_defaults_lie_inside_their_search_ranges():
    for e in registry.entries().values():
        for gains in e.gains.values():
            for k, g in gains.items():
                assert g.valid(g.default), k
                if g.search:
                    assert g.search[0] <= g.default <= g.search[1], (e.name, k)


def test_a_gain_outside_its_valid_range_is_refused_at_declaration():
    with pytest.raises(ValueError):
        registry.Gain(1.0, ge=0.0, search=(-1.0, 2.0))
    with pytest.raises(ValueError):
        registry.Gain(1.0, search=(0.0, 2.0), log=True)


def test_a_registered_controller_flies_by_name_with_validated_gains(template):
    assert "template" in controllers.KINDS
    sc = scenario.for_controller(scenario.load(CASE0, ["duration=12"]), "template")
    log = sim.simulate(sim.setup(sc))
    assert log.controller == "template" and log.loop == "plant"  # its update in Python, the plant in C (plantloop)
    assert log.crash_time is None
    assert metrics.metric(log, "rmse_pos", after=8.0) < 0.01  # measured 0.0027 m on Case 0 (t >= 10 s, 30 s)
    with pytest.raises(scenario.ScenarioError, match="position.kp: must be >= 0"):
        scenario.load(CASE0, ["compare.gains.template.position.kp=-1"])


def test_an_unknown_kind_is_one_line_with_the_registered_names(template):
    with pytest.raises(scenario.ScenarioError, match="unknown value 'mine'.*template"):
        scenario.load(CASE0, ["controller.kind=mine"])


def test_names_are_taken_once():
    with pytest.raises(ValueError, match="registered already"):
        controllers.register(registry.Entry(name="proposed", title="x", factory=lambda v, g, y=0.0: None, gains={}))


def test_an_entry_point_plugin_flies_from_the_cli(tmp_path):
    """A package outside qsmc, found only through its installed metadata (a real entry point)."""
    pkg = tmp_path / "site"
    (pkg / "my_ctl").mkdir(parents=True)
    src = (ROOT / "qsmc" / "controllers" / "controller_template.py").read_text()
    src = src.replace("from ..vehicle", "from qsmc.vehicle").replace("from .base", "from qsmc.controllers.base") \
        .replace("from .registry", "from qsmc.controllers.registry") \
        .replace('name="template"', 'name="my_pd"').replace('name = "template"', 'name = "my_pd"')
    (pkg / "my_ctl" / "__init__.py").write_text(src)
    dist = pkg / "my_ctl-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: my-ctl\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[qsmc.controllers]\nmy_pd = my_ctl:ENTRY\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(pkg), str(ROOT)])}
    help_text = subprocess.run([sys.executable, "-m", "qsmc", "run", "--help"], capture_output=True, text=True,
                               env=env, check=True).stdout
    assert "my_pd" in help_text
    r = subprocess.run([sys.executable, "-m", "qsmc", "run", str(CASE0), "--controller", "my_pd", "--no-rrd",
                        "--set", "duration=6", "--set", "compare.gains.my_pd.position.kp=5"],
                       capture_output=True, text=True, env=env, cwd=tmp_path)
    assert r.returncode in (0, 1), r.stderr
    assert "my_pd" in r.stdout and "compiled plant, Python controller" in r.stdout
    assert "Traceback" not in r.stderr


class Lissajous:
    """A user's own trajectory: x = a sin(w t), y = a sin(2 w t) at a fixed altitude."""

    def __init__(self, a: float, w: float, z: float) -> None:
        self.a, self.w, self.z = a, w, z

    def __call__(self, t):
        import math

        a, w = self.a, self.w
        return (a * math.sin(w * t), a * math.sin(2 * w * t), self.z,
                a * w * math.cos(w * t), 2 * a * w * math.cos(2 * w * t), 0.0,
                -a * w * w * math.sin(w * t), -4 * a * w * w * math.sin(2 * w * t), 0.0, 0.0, 0.0)


def test_a_registered_trajectory_flies_by_name_in_the_python_loop():
    from qsmc import spec, trajectories

    kind = trajectories.Kind("lissajous", {"a": spec.Num(0.3, gt=0.0, unit="m"), "w": spec.Num(0.4, unit="rad/s"),
                                           "altitude": spec.Num(0.6, unit="m")},
                             lambda c: Lissajous(c["a"], c["w"], c["altitude"]))
    trajectories.register(kind)
    try:
        sc = scenario.load(CASE0, ["duration=15", "trajectory.kind=lissajous", "trajectory.a=0.4"])
        assert sc.cfg["trajectory"] == {"kind": "lissajous", "a": 0.4, "w": 0.4, "altitude": 0.6}
        log = sim.simulate(sim.setup(sc))
        assert log.loop == "python" and "trajectory Lissajous" in log.loop_note
        assert log.crash_time is None and metrics.metric(log, "rmse_pos", after=8.0) < 0.05
        with pytest.raises(scenario.ScenarioError, match="trajectory.a: must be > 0"):
            scenario.load(CASE0, ["trajectory.kind=lissajous", "trajectory.a=-1"])
    finally:
        trajectories.unregister("lissajous")
    with pytest.raises(scenario.ScenarioError, match="unknown value 'lissajous'"):
        scenario.load(CASE0, ["trajectory.kind=lissajous"])
