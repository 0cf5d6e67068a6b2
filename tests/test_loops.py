"""Which closed loop each controller flies, and why, as `qsmc compare`, `compare --seeds`, `sweep` and `tune` say
it (issue 22, point 6): one line per controller that flew the Python loop, with the kernel's reason (the
`FlightLog.loop_note` of its flights), and one naming those that flew the compiled loop."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from qsmc import cli, scenario, sim

ROOT = Path(__file__).resolve().parent.parent
BASE = ROOT / "scenarios" / "hexagon_fault.yaml"
SHORT = ["--set", "duration=1", "--set", "faults.onset=0.5"]


def _reason(kind: str) -> str:
    why = sim.python_loop_reason(scenario.for_controller(scenario.load(BASE, ["duration=1"]), kind))
    assert why is not None and "ActiveFTC" in why
    return why


def test_the_reason_before_flying_is_the_note_of_the_flight(monkeypatch) -> None:
    """sim.python_loop_reason (nothing flown) says what the flight's FlightLog.loop_note says after it."""
    sc = scenario.load(BASE, ["duration=0.3"])
    for kind in ("proposed", "ftc", "relaxed_hover"):
        fsc = scenario.for_controller(sc, kind)
        log = sim.simulate(sim.setup(fsc))
        assert (log.loop != "compiled") == (kind != "proposed")
        assert sim.loop_of(fsc) == (log.loop, log.loop_note)
        assert sim.python_loop_reason(fsc) == (log.loop_note or None)
    monkeypatch.setenv("QSMC_LOOP", "python")
    assert sim.python_loop_reason(sc) == sim.simulate(sim.setup(sc)).loop_note == "QSMC_LOOP=python"


def test_loop_lines_count_each_controllers_flights() -> None:
    flown = [("a", "compiled"), ("b", "python"), ("b", "python"), ("c", "python"), ("c", "compiled"), ("d", None)]
    lines = sim.loop_lines(flown + [("e", "plant"), ("e", "python")], {"b": "controller B", "c": "wind", "e": "E"}.get)
    assert len(lines) == 5 and lines[2].startswith("e: Python loop in 1 of its 2 flights, ")
    assert lines[3].startswith("e: compiled plant in 1 of its 2 flights, Python controller") and lines[3].endswith(
        ": E (docs/loop.md)")
    lines = lines[:2] + lines[4:]
    assert lines[0].startswith("b: Python loop, ") and lines[0].endswith(": controller B (docs/loop.md)")
    assert lines[1].startswith("c: Python loop in 1 of its 2 flights, ") and lines[1].endswith(": wind (docs/loop.md)")
    assert lines[2] == "compiled loop: a, c"


def _line_of(out: str, kind: str, loop: str = "") -> str:
    """The one line saying that `kind` flew the Python loop or the compiled plant with its Python controller."""
    starts = (f"{kind}: Python loop", f"{kind}: compiled plant") if not loop else (f"{kind}: {loop}",)
    lines = [ln for ln in out.splitlines() if ln.startswith(starts)]
    assert len(lines) == 1, out
    return lines[0]


@pytest.fixture
def plugin():
    """The copy-me template registered as a plug-in controller (name "template") for one test."""
    from qsmc.controllers import controller_template, registry

    registry.register(controller_template.ENTRY)
    yield "template"
    registry.unregister("template")


def test_compare_says_which_loop_each_controller_flies(plugin: str, tmp_path: Path, capsys) -> None:
    cli.main(["compare", str(BASE), "--controllers", f"proposed,ftc,{plugin}", *SHORT, "--jobs", "1", "--no-rrd",
              "--no-figures", "--out", str(tmp_path / "c")])
    out = capsys.readouterr().out
    assert f": {_reason('ftc')} (docs/loop.md)" in _line_of(out, "ftc")
    assert _line_of(out, plugin, "compiled plant, Python controller").endswith(
        ": controller TemplateController (docs/loop.md)")  # the kernel flies its plant (qsmc/plantloop.py)
    assert "compiled loop: proposed" in out.splitlines() and "proposed: Python loop" not in out


def test_compare_seeds_says_which_loop_each_controller_flies(tmp_path: Path, capsys) -> None:
    cli.main(["compare", str(BASE), "--controllers", "proposed,ftc", *SHORT, "--seeds", "2", "--jobs", "1",
              "--no-rrd", "--no-figures", "--out", str(tmp_path / "c")])
    out = capsys.readouterr().out
    assert f": {_reason('ftc')} (docs/loop.md)" in _line_of(out, "ftc")
    assert "compiled loop: proposed" in out.splitlines()


def test_sweep_says_which_loop_each_controller_flies(tmp_path: Path, capsys) -> None:
    sw = tmp_path / "s.yaml"
    sw.write_text(textwrap.dedent(f"""\
        name: loops
        scenario: {BASE}
        controllers: [proposed, ftc]
        set:
          duration: 1.0
          faults.onset: 0.5
        seeds: [1]
        grid:
          faults.rotor_speed[0].delta: [0.0, -300.0]
        """))
    cli.main(["sweep", str(sw), "--out", str(tmp_path / "out"), "--jobs", "1", "--no-figures", "--no-rrd"])
    out = capsys.readouterr().out
    assert f": {_reason('ftc')} (docs/loop.md)" in _line_of(out, "ftc")
    assert "compiled loop: proposed" in out.splitlines()


@pytest.mark.slow
def test_tune_says_which_loop_the_controller_flies(tmp_path: Path, capsys) -> None:
    pytest.importorskip("optuna", reason="qsmc tune needs the tune extra (pip install 'qsmc[tune]')")
    train = tmp_path / "train.yaml"
    train.write_text(f"scenarios: [{ROOT / 'tuned' / 'train_hexagon_disturbed.yaml'}]\nseeds: [1]\ntrials: 1\n"
                     "sampler_seed: 7\nbatch: 1\nstartup_trials: 1\nheld_out: []\n")
    cli.main(["tune", str(train), "--controller", "relaxed_hover", "--set", "duration=1", "--jobs", "1", "--quiet",
              "--out", str(tmp_path / "g" / "relaxed_hover.yaml")])
    err = capsys.readouterr().err
    why = sim.python_loop_reason(scenario.load(ROOT / "tuned" / "train_hexagon_disturbed.yaml",
                                               ["duration=1", "controller.kind=relaxed_hover"]))
    assert why is not None and f": {why} (docs/loop.md)" in _line_of(err, "relaxed_hover")
