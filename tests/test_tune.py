"""qsmc tune: a short study improves its objective and repeats exactly, a killed study resumes where it
stopped (and ends as an uninterrupted one), the search stays in the registry's ranges, gains files, the
held-out check, the objective."""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

optuna = pytest.importorskip("optuna", reason="qsmc tune needs the tune extra (pip install 'qsmc[tune]')")

from qsmc import scenario, tune  # noqa: E402
from qsmc.controllers import registry  # noqa: E402
from qsmc.scenario import ScenarioError  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
TRAIN_SC = ROOT / "tuned" / "train_hexagon_disturbed.yaml"
SHORT = ["duration=12"]  # s: a short flight, settle at 10 s; the objective is the RMSE over the last 2 s


def _train_file(tmp: Path, trials: int = 6, batch: int = 2, startup: int = 2, held_out: str = "", extra: str = "") -> Path:
    p = tmp / "train.yaml"
    p.write_text(f"scenarios: [{TRAIN_SC}]\nseeds: [1, 2]\n"
                 "draws:\n  - {key: disturbance.force.x.sine.phase, uniform: [0.0, 6.283185307179586]}\n"
                 f"trials: {trials}\nsampler_seed: 7\nbatch: {batch}\nstartup_trials: {startup}\n"
                 f"held_out: [{held_out}]\n{extra}", encoding="utf-8")
    return p


def _study(db: Path, name: str):
    return optuna.load_study(study_name=name, storage=f"sqlite:///{db}")


def _run(tmp: Path, kind: str, jobs: int) -> tuple[tune.Result, list, float]:
    training = tune.load_training(_train_file(tmp), SHORT)
    db = tmp / f"{kind}-{jobs}.db"
    with tune.Runner("local", jobs) as runner:
        res = tune.tune(kind, training, db, runner)
        today, _ = tune.defaults_value(kind, training, runner)
    trials = sorted(_study(db, kind).trials, key=lambda t: t.number)
    return res, trials, today


@pytest.mark.slow
def test_short_tuning_improves_and_repeats_exactly(tmp_path):
    """6 trials (2 random, then TPE) on two short disturbed flights: the proposed controller's Table 2 x/y gains
    follow the disturbance by ~0.1 m, so tuning must beat them, and its first draw."""
    res, trials, today = _run(tmp_path, "proposed", jobs=2)
    assert len(trials) == 6 and all(t.state.name == "COMPLETE" for t in trials)
    values = [t.value for t in trials]
    assert res.best_value == min(values) and res.best_value < values[0], values
    assert res.best_value < 0.5 * today, (res.best_value, today)
    space = tune.search_space("proposed")
    for t in trials:  # every flown gain inside the registry's search range (and so its valid range)
        assert set(t.params) == set(space)
        for name, v in t.params.items():
            lo, hi, _ = space[name]
            b, k = name.split(".")
            assert lo <= v <= hi and registry.get("proposed").gains[b][k].valid(v)
    again, trials2, _ = _run(tmp_path, "proposed", jobs=1)  # same seed, another worker count: the same study
    assert [t.params for t in trials2] == [t.params for t in trials]
    assert [t.value for t in trials2] == values and again.best_params == res.best_params


@pytest.mark.slow
def test_killed_study_resumes_where_it_stopped(tmp_path):
    """A real `qsmc tune` process killed mid-study; running it again finishes the budget, no trial lost or
    doubled, and ends with the same trials as an uninterrupted study. It is killed after its first trial, with
    nine to go (about 2 s of flying): a busy machine must not let it finish before the kill arrives."""
    trials = 10
    train = _train_file(tmp_path, trials=trials, batch=1)
    out = tmp_path / "g" / "btsmc.yaml"
    db = out.with_suffix(".db")
    cmd = [sys.executable, "-m", "qsmc", "tune", str(train), "--controller", "btsmc", "--out", str(out),
           "--set", SHORT[0], "--jobs", "1"]
    p = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    seen = []
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:  # wait for the first finished trial, then kill it mid-flight
        line = p.stderr.readline()
        if not line:
            break
        if line.strip().startswith("trial"):
            seen.append(line)
            if len(seen) == 1:
                p.send_signal(signal.SIGKILL)
                break
    p.wait(timeout=60)
    assert p.returncode == -signal.SIGKILL, (p.returncode, seen)
    assert not out.exists()  # killed before the end: no gains file
    before = _study(db, "btsmc").trials
    finished = [t for t in before if t.state.is_finished()]
    assert 1 <= len(finished) < trials
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert r.returncode == 0, r.stderr
    after = sorted(_study(db, "btsmc").trials, key=lambda t: t.number)
    assert [t.number for t in after] == list(range(trials)) and all(t.state.name == "COMPLETE" for t in after)
    assert [t.params for t in after[:len(finished)]] == [t.params for t in sorted(finished, key=lambda t: t.number)]
    # the resumed lines continue the numbering
    assert f"trial    {len(finished)}" in r.stderr or any(f"trial    {n}" in r.stderr for n in range(len(finished), trials))
    # ... and the study is the one an uninterrupted run makes
    training = tune.load_training(train, SHORT)
    with tune.Runner("local", 1) as runner:
        tune.tune("btsmc", training, tmp_path / "whole.db", runner)
    whole = sorted(_study(tmp_path / "whole.db", "btsmc").trials, key=lambda t: t.number)
    assert [t.params for t in whole] == [t.params for t in after]
    assert [t.value for t in whole] == [t.value for t in after]
    summary = json.loads(out.with_name("btsmc.summary.json").read_text())
    assert summary["trials"] == trials and summary["best_value"] == min(t.value for t in after)
    # the gains file flies: a scenario naming it gets the best trial's gains
    sc = scenario.load(ROOT / "scenarios" / "hexagon_fault.yaml", [f"compare.gains.btsmc.gains_file={out}"])
    best = min(after, key=lambda t: t.value)
    for name, v in best.params.items():
        b, k = name.split(".")
        assert scenario.for_controller(sc, "btsmc").cfg["controller"][b][k] == v


def test_a_study_with_other_settings_is_refused(tmp_path):
    training = tune.load_training(_train_file(tmp_path, trials=1, batch=1), SHORT)
    db = tmp_path / "s.db"
    with tune.Runner("local", 1) as runner:
        tune.tune("tsmc", training, db, runner)
        other = tune.load_training(_train_file(tmp_path, trials=1, batch=1), ["duration=11"])
        with pytest.raises(tune.TuneError, match="other settings"):
            tune.tune("tsmc", other, db, runner)


def test_objective_definition():
    cfg = scenario.load(TRAIN_SC).cfg  # settle 10 s, onset 40 s, duration 80 s, lost band 1 m
    ok = {"rmse_pre": 0.03, "rmse_post": 0.04, "lost_time": math.inf, "crash_time": math.inf, "crashed": False}
    assert tune.flight_cost(ok, cfg) == pytest.approx(math.sqrt((30 * 0.03**2 + 40 * 0.04**2) / 70))
    early = dict(ok, lost_time=17.0)
    late = dict(ok, lost_time=73.0, crash_time=75.0, crashed=True)
    assert tune.flight_cost(early, cfg) == pytest.approx(1.0 + 63.0 / 70.0)
    assert tune.flight_cost(late, cfg) == pytest.approx(1.0 + 7.0 / 70.0)
    assert 1.0 < tune.flight_cost(late, cfg) < tune.flight_cost(early, cfg) <= 2.0
    assert tune.flight_cost({"error": "boom"}, cfg) == 2.0


def test_held_out_never_overlaps_training(tmp_path):
    with pytest.raises(ScenarioError, match="also a training scenario"):
        tune.load_training(_train_file(tmp_path, held_out=str(TRAIN_SC)))
    twin = tmp_path / "twin.yaml"  # another file flying a training flight
    twin.write_text(TRAIN_SC.read_text().replace("name: train_hexagon_disturbed", "name: twin"))
    p = tmp_path / "t2.yaml"
    p.write_text(f"scenarios: [{TRAIN_SC}]\nseeds: [1]\nheld_out: [{twin}]\n")
    with pytest.raises(ScenarioError, match="same flight as the training flight"):
        tune.load_training(p)
    shipped = tune.load_training(ROOT / "tuned" / "train.yaml")  # the protocol's: Cases 1-3 held out
    assert [h.name for h in shipped.held_out] == ["hexagon_fault.yaml", "spiral_fault.yaml", "hexagon_noise.yaml"]
    # Case 0 (nothing a seed changes) flies once per trial and counts once per seed; the disturbed hexagon's
    # seeds draw its phases (only there)
    assert shipped.same == [0, 0, 0, 3, 4, 5]
    phases = {sc.cfg.disturbance.force.x.sine.phase for sc in shipped.flights[3:]}
    assert len(phases) == 3 and all(0.0 <= p < 6.3 for p in phases)
    assert all(sc.cfg.disturbance.force.x == 0.0 for sc in shipped.flights[:3])


def test_unseeded_must_be_unseeded(tmp_path):
    p = tmp_path / "t.yaml"
    p.write_text(f"scenarios: [{TRAIN_SC}]\nseeds: [1, 2]\nunseeded: [{TRAIN_SC}]\n"
                 "draws:\n  - {key: disturbance.force.x.sine.phase, uniform: [0.0, 1.0]}\n")
    with pytest.raises(ScenarioError, match="a draw applies to"):
        tune.load_training(p)
    noisy = ROOT / "scenarios" / "hexagon_noise.yaml"
    p.write_text(f"scenarios: [{noisy}]\nseeds: [1, 2]\nunseeded: [{noisy}]\n")
    with pytest.raises(ScenarioError, match="has measurement noise"):
        tune.load_training(p)


def test_bad_training_file_is_one_line_exit_2(tmp_path):
    p = _train_file(tmp_path, extra="trails: 3\n")
    r = subprocess.run([sys.executable, "-m", "qsmc", "tune", str(p), "--controller", "tsmc"],
                       capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.strip().count("\n") == 0 and "train.yaml:10:1: trails: unknown key" in r.stderr


TRAIN_BAD = [  # a training file's model (tune_training.TrainConfig) through the scenario's error adapter
    ("trails: 3\n", "train.yaml:1:1: trails: unknown key; did you mean 'trials'?"),  # before "scenarios is missing"
    ("seeds: [1]\n", "train.yaml:1:1: scenarios: required key is missing"),
    ("scenarios: null\nseeds: [1]\n", "train.yaml:1:12: scenarios: expected at least 1 items, got 0"),
    ("scenarios: [3]\nseeds: [1]\n", "train.yaml:1:13: scenarios[0]: expected a string, got '3'"),
    ("scenarios: [{B}]\nseeds: [-1]\n", "train.yaml:2:9: seeds[0]: must be >= 0, got -1"),
    ("scenarios: [{B}]\nseeds: null\n", "train.yaml:2:8: seeds: expected at least 1 items, got 0"),
    ("scenarios: [{B}]\nseeds: [1]\nbatch: 1.5\n", "train.yaml:3:8: batch: expected an integer, got '1.5'"),
    ("scenarios: [{B}]\nseeds: [1]\ntrials: .inf\n", "train.yaml:3:9: trials: expected a finite number, got '.inf'"),
    ("scenarios: [{B}]\nseeds: [1]\nstartup_trials: 0\n", "train.yaml:3:17: startup_trials: must be >= 1, got 0"),
    ("scenarios: [{B}]\nseeds: [1]\ndraws: [3]\n", "train.yaml:3:9: draws[0]: expected a mapping, got '3'"),
    ("scenarios: [{B}]\nseeds: [1]\ndraws: [{uniform: [1, 2]}]\n", "train.yaml:3:9: draws[0].key: required key is missing"),
    ("scenarios: [{B}]\nseeds: [1]\ndraws: [{key: faults.onset, uniform: [1]}]\n",
     "train.yaml:3:38: draws[0].uniform: expected a list of 2 numbers, got 1 items"),
    ("scenarios: [{B}]\nseeds: [1]\ndraws: [{key: faults.onset, uniform: [1, 2], bogus: 1}]\n",
     "train.yaml:3:46: draws[0].bogus: unknown key; allowed: key, uniform, only"),
    ("scenarios: [{B}]\nseeds: [1]\nheld_out: 3\n", "train.yaml:3:11: held_out: expected a list, got '3'"),
]


@pytest.mark.parametrize("body,message", TRAIN_BAD)
def test_bad_training_file_names_file_line_and_key(body: str, message: str, tmp_path) -> None:
    p = tmp_path / "train.yaml"
    p.write_text(body.replace("{B}", str(TRAIN_SC)), encoding="utf-8")
    with pytest.raises(ScenarioError) as e:
        tune.load_training(p)
    assert message in str(e.value) and "\n" not in str(e.value), str(e.value)


def test_training_file_is_a_frozen_pydantic_model(tmp_path) -> None:
    t = tune.load_training(_train_file(tmp_path))
    assert isinstance(t.cfg, tune.TRAIN) and t.cfg.trials == t.cfg["trials"] == 6 and t.cfg.seeds == (1, 2)
    assert t.cfg.draws[0].key == "disturbance.force.x.sine.phase" and t.cfg.draws[0].only == ()
    with pytest.raises(TypeError):
        t.cfg["trials"] = 7


# --------------------------------------------------------------------------- gains files
def _gains(tmp: Path, text: str, name: str = "g.yaml") -> Path:
    p = tmp / name
    p.write_text(text, encoding="utf-8")
    return p


def test_gains_file_precedence_and_relative_path(tmp_path, monkeypatch):
    (tmp_path / "tuned").mkdir()
    _gains(tmp_path / "tuned", "kind: proposed\ngains:\n  position_xy: {K: 3.0, eta: 2.5}\n  attitude: {K1: 30.0}\n")
    sc_text = (ROOT / "scenarios" / "hexagon_fault.yaml").read_text()
    sc_text = sc_text.replace("  kind: proposed          #", "  gains_file: tuned/g.yaml\n  kind: proposed          #")
    sp = tmp_path / "case.yaml"
    sp.write_text(sc_text)
    cfg = scenario.load(sp).cfg  # the path is relative to the scenario file, and the file beats its keys
    assert cfg["controller"]["position_xy"]["K"] == 3.0 and cfg["controller"]["attitude"]["K1"] == 30.0
    assert cfg["controller"]["position_xy"]["beta"] == 0.5  # not in the gains file: the scenario's
    cfg = scenario.load(sp, ["controller.attitude.K1=25"]).cfg  # --set beats the file
    assert cfg["controller"]["attitude"]["K1"] == 25.0 and cfg["controller"]["position_xy"]["K"] == 3.0
    monkeypatch.chdir(tmp_path)  # from --set, the path is relative to the current directory
    cfg = scenario.load(ROOT / "scenarios" / "hexagon_fault.yaml", ["controller.gains_file=tuned/g.yaml"]).cfg
    assert cfg["controller"]["position_xy"]["eta"] == 2.5


@pytest.mark.parametrize("text, message", [
    ("kind: tsmc\ngains: {}\n", "g.yaml:1:7: kind: the file holds gains of 'tsmc', but it is named for controller 'proposed'"),
    ("kind: proposed\ngains:\n  attitude: {K2: 3}\n", "g.yaml:3:14: gains.attitude.K2: unknown gain; did you mean 'K'?"),
    ("kind: proposed\ngains:\n  attitude: {K: -1}\n", "g.yaml:3:17: gains.attitude.K: must be >= 0, got -1"),
    ("kind: proposed\ngains:\n  atitude: {K: 1}\n", "g.yaml:3:3: gains.atitude: no gain block 'atitude' for proposed; did you mean 'attitude'?"),
    ("kind: proposed\n", "g.yaml: gains: required key is missing"),
    ("kind: proposed\ngains: {}\nnote: x\n", "g.yaml:3:1: note: unknown key; allowed: kind, gains, source"),
])
def test_bad_gains_file_is_one_line(tmp_path, text, message):
    g = _gains(tmp_path, text)
    with pytest.raises(ScenarioError) as e:
        scenario.load(ROOT / "scenarios" / "hexagon_fault.yaml", [f"controller.gains_file={g}"])
    assert str(e.value).endswith(message) or message in str(e.value), str(e.value)
    assert "\n" not in str(e.value)


def test_missing_gains_file_names_the_scenario_key(tmp_path):
    r = subprocess.run([sys.executable, "-m", "qsmc", "run", str(ROOT / "scenarios" / "hexagon_fault.yaml"),
                        "--no-rrd", "--set", "compare.gains.tsmc.gains_file=nope.yaml"],
                       capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "compare.gains.tsmc.gains_file: nope.yaml: no such file" in r.stderr


def test_shipped_tuned_gains_load():
    """Every gains file under tuned/ is valid for its controller and names only searched gains."""
    files = sorted((ROOT / "tuned").glob("*.yaml"))
    for p in files:
        if p.name.startswith("train"):
            continue
        kind = p.stem
        where = "controller" if kind == "proposed" else f"compare.gains.{kind}"
        sc = scenario.load(ROOT / "scenarios" / "hexagon_fault.yaml", [f"{where}.gains_file={p}"])
        flown = scenario.for_controller(sc, kind).cfg["controller"]
        summary = json.loads(p.with_name(f"{kind}.summary.json").read_text())
        for b, blk in summary["gains"].items():
            for k, v in blk.items():
                assert flown[b][k] == v and f"{b}.{k}" in tune.search_space(kind)
