"""Issue #23 (campaigns under kills, bad files and hostile paths) and #22.8-9 (tune provenance, sweep figures):
each test here failed on the main branch before the fix it names."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from qsmc import cli, engines, journal, results, sweep

ROOT = Path(__file__).resolve().parent.parent
BASE = ROOT / "scenarios" / "hexagon_fault.yaml"
ENV = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))

TINY = f"""\
name: tiny
scenario: {BASE}
controllers: [proposed]
set:
  duration: 1.5
  metrics.settle: 0.5
  faults.onset: 1.0
  faults.rotor_speed: [{{rotor: 1, delta: 0.0}}]
seeds: [1]
grid:
  faults.rotor_speed[0].delta: [0.0, -650.0]
worst: {{k: 1}}
"""


def qsmc(*args: str, cwd: Path, timeout: float = 300, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "qsmc", *args], cwd=cwd, env=ENV, capture_output=True, text=True,
                          timeout=timeout, stdin=subprocess.DEVNULL, **kw)


def one_line(err: str) -> bool:
    return err.count("\n") == 1 and err.startswith("qsmc: ") and "Traceback" not in err


def bad_sweep(tmp: Path, body: str, capsys, name: str = "s.yaml") -> str:
    p = tmp / name
    p.write_text(f"scenario: {BASE}\n{body}")
    code = cli.main(["sweep", str(p), "--out", str(tmp / "out"), "--dry-run"])
    err = capsys.readouterr().err
    assert code == 2 and one_line(err), err
    assert not (tmp / "out").exists()
    return err


# --------------------------------------------------------------------------- 23.6: axes that replaced or corrupted
@pytest.mark.parametrize("where", ["grid", "set", "random.draws"])
def test_a_key_with_spaces_around_it_is_refused(where: str, tmp_path: Path, capsys) -> None:
    value = {"grid": "[1.0, 2.0]", "set": "1.0", "random.draws": "{uniform: [1.0, 2.0]}"}[where]
    other = {"grid": "[3.0]", "set": "3.0", "random.draws": "{uniform: [3.0, 4.0]}"}[where]
    head = "random:\n  draws:\n" if where == "random.draws" else f"{where}:\n"
    ind = "    " if where == "random.draws" else "  "
    err = bad_sweep(tmp_path, f"{head}{ind}'faults.onset ': {value}\n{ind}faults.onset: {other}\n", capsys)
    assert "'faults.onset ': the key has spaces around it" in err


def test_the_same_path_written_twice_in_one_mapping_is_refused(tmp_path: Path, capsys) -> None:
    err = bad_sweep(tmp_path, "set:\n  faults.rotor_speed: [{rotor: 1, delta: 0.0}]\ngrid:\n"
                    "  faults.rotor_speed[0].delta: [0.0]\n  faults.rotor_speed[00].delta: [1.0]\n", capsys)
    assert "the same key path as 'faults.rotor_speed[0].delta'" in err


def test_the_whole_controller_block_is_not_an_axis(tmp_path: Path, capsys) -> None:
    err = bad_sweep(tmp_path, "grid:\n  controller: [{kind: tsmc}, {kind: aibs}]\n", capsys)
    assert "grid.controller: the whole controller block is not an axis" in err


# --------------------------------------------------------------------------- 23.8: sweeps that never start or crash late
def test_the_flight_count_is_checked_before_any_flight_is_built(tmp_path: Path, capsys) -> None:
    t0 = time.monotonic()
    err = bad_sweep(tmp_path, "seeds: {start: 0, count: 100000}\ngrid: {faults.onset: [1.0, 2.0]}\n"
                    "random: {samples: 1000000, draws: {vehicle.mass: {uniform: [0.4, 0.42]}}}\n", capsys)
    assert time.monotonic() - t0 < 10.0
    assert "800,000,000,000 flights (2 values of faults.onset × 1,000,000 random samples × 100,000 seeds × " \
           "4 controllers)" in err and f"({sweep.MAX_FLIGHTS:,})" in err
    assert "20,000" in (ROOT / "docs" / "sweeps.md").read_text()  # the limit is documented


def test_an_axis_on_a_later_list_item_is_accepted_as_qsmc_run_accepts_it(tmp_path: Path) -> None:
    p = tmp_path / "s.yaml"
    p.write_text(f"scenario: {BASE}\ncontrollers: [proposed]\nset:\n  duration: 1.0\n"
                 "  faults.rotor_speed: [{rotor: 1, delta: 0.0}, {rotor: 2, delta: 0.0}]\n"
                 "grid:\n  faults.rotor_speed[1].delta: [0.0, -100.0]\n")
    sw = sweep.load(p)
    flights = sw.flights()
    sw.resolve(flights)
    assert [f.spec.scenario.cfg.faults.rotor_speed[1].delta for f in flights] == [0.0, -100.0]
    # an item beyond the list is still refused, per flight, at the line that asked for it
    p.write_text(p.read_text().replace("[1].delta", "[3].delta"))
    sw = sweep.load(p)
    with pytest.raises(sweep.ScenarioError, match=r"s.yaml:\d+:\d+: grid.'faults.rotor_speed\[3\].delta'\[0\]: "
                       r"faults.rotor_speed: has no item \[3\]"):
        sw.resolve(sw.flights())


@pytest.mark.parametrize("k", [0, 1, 3, 6, 7, 12, 43])
def test_the_line_figure_draws_all_success_and_all_failure_groups(k: int, tmp_path: Path) -> None:
    """Wilson bounds of 0/n and n/n lay a hair beyond the rate; errorbar refused the negative length."""
    pytest.importorskip("matplotlib")
    p = tmp_path / "s.yaml"
    p.write_text(TINY)
    sw = sweep.load(p)
    for n in (k, 2 * k + 1):
        rows = [{"controller": "proposed", "faults.rotor_speed[0].delta": d, "success": ok, "crashed": not ok,
                 "lost": False, "error": None} for d in (0.0, -650.0) for ok in [True] * n + [False] * (k - n if k > n else 0)]
        rows += [{"controller": "proposed", "faults.rotor_speed[0].delta": -650.0, "success": False, "crashed": True,
                  "lost": False, "error": None}] * n
        for stat in ("failure_rate", "success_rate", "crash_rate", "lost_rate"):
            assert results.draw(sw, rows, {"x": "faults.rotor_speed[0].delta", "y": None, "stat": stat})
    for n in range(1, 101):
        for kk in (0, n):
            lo, hi = results.wilson(kk, n)
            assert lo <= kk / n <= hi


# --------------------------------------------------------------------------- 22.9: figures that do not mislead
def test_figures_put_numbers_on_a_true_scale_with_the_schemas_names_and_units(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    p = tmp_path / "s.yaml"
    deltas = [0.0, -200.0, -350.0, -450.0, -600.0]
    p.write_text(f"scenario: {BASE}\ncontrollers: [proposed, tsmc]\nset:\n  faults.rotor_speed: [{{rotor: 1, delta: 0.0}}]\n"
                 f"grid:\n  faults.rotor_speed[0].delta: {deltas}\n  faults.onset: [12.0, 20.0, 40.0]\n"
                 "  vehicle.mass: [0.41]\n")
    sw = sweep.load(p)
    # the single-valued axis gives no figure
    figs = results.default_figures(sw)
    assert [(f["x"], f["y"]) for f in figs] == [("faults.rotor_speed[0].delta", "faults.onset"),
                                                ("faults.rotor_speed[0].delta", None), ("faults.onset", None)]
    rows = [{"controller": c, "faults.rotor_speed[0].delta": d, "faults.onset": o, "vehicle.mass": 0.41,
             "success": d > -400, "crashed": d <= -400, "lost": False, "error": None}
            for c in sw.controllers for d in deltas for o in (12.0, 20.0, 40.0)]
    line = results.figure(sw, rows, figs[1])
    ax = line.axes[0]
    assert sorted(ax.get_xticks()) == sorted(deltas)  # at their values, not at 0, 1, 2, 3, 4
    assert ax.get_xlabel().startswith("rotor speed offset [rad/s]") and "faults.rotor_speed[0].delta" in ax.get_xlabel()
    xs = sorted({round(x, 6) for ln in ax.lines for x in ln.get_xdata()})
    assert max(xs) - min(xs) > 550  # the points span the true range
    heat = results.figure(sw, rows, figs[0])
    hax = heat.axes[0]
    assert sorted(hax.get_xticks()) == sorted(deltas) and sorted(hax.get_yticks()) == [12.0, 20.0, 40.0]
    assert "[s]" in heat.axes[0].get_ylabel()


def slow_popen(command: str, *args: str, cwd: Path, delay: float = 0.3, env: dict | None = None) -> subprocess.Popen:
    """`qsmc COMMAND ARGS` in a process of its own whose flights each wait `delay` s before their set-up (the
    rows unchanged): a signal or a change on disk sent after the first rows has seconds to arrive."""
    script = textwrap.dedent(f"""
        import sys, time
        from qsmc import cli, sim
        real = sim.setup
        def setup(*a, **k):
            time.sleep({delay!r})
            return real(*a, **k)
        sim.setup = setup
        sys.exit(cli.main([{command!r}, *sys.argv[1:]]))
    """)
    return subprocess.Popen([sys.executable, "-c", script, *args], cwd=cwd, env=env or ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL)


def _lines(path: Path) -> int:
    return path.read_bytes().count(b"\n") if path.exists() else 0


# --------------------------------------------------------------------------- 23.9, 23.10: the journal
def test_a_changed_row_in_the_journal_is_caught_and_flown_again(tmp_path: Path, capsys) -> None:
    """A flipped digit in a finished row changed the summary silently: each line now carries a checksum."""
    p = tmp_path / "s.yaml"
    p.write_text(TINY)
    out = tmp_path / "out"
    assert cli.main(["sweep", str(p), "--out", str(out), "--jobs", "1", "--no-rrd", "--no-figures"]) == 0
    capsys.readouterr()
    j = out / "rows.jsonl"
    good = journal.read(j)
    lines = j.read_bytes().splitlines(keepends=True)
    entry = json.loads(lines[0])
    text = lines[0].decode()
    v = repr(entry["row"]["rmse_post"])
    flipped = v[:-1] + ("1" if v[-1] != "1" else "2")
    lines[0] = text.replace(v, flipped, 1).encode()
    assert lines[0] != text.encode()
    j.write_bytes(b"".join(lines))
    assert entry["key"] not in journal.read(j)  # not a row any more
    assert cli.main(["sweep", str(p), "--out", str(out), "--jobs", "1", "--no-rrd", "--no-figures"]) == 0
    err = capsys.readouterr().err
    assert "rows.jsonl: line 1 is not a row: checksum mismatch" in err and "1 already flown, 1 to fly" in err
    drop = lambda rows: {k: {c: repr(v) for c, v in r.items() if c != "wall_time"} for k, r in rows.items()}  # noqa: E731
    assert drop(journal.read(j)) == drop(good)  # flown again: the true row


@pytest.mark.parametrize("line", [
    b'{"key": "k", "row": 5}', b'[1, 2]', b'"text"', b'{"key": 1, "row": {}}',
    b'{"key": "k", "row": {"success": true}}',
])
def test_a_journal_line_of_the_wrong_shape_is_not_a_traceback(line: bytes, tmp_path: Path) -> None:
    p = tmp_path / "s.yaml"
    p.write_text(TINY)
    out = tmp_path / "out"
    out.mkdir()
    if b"success" in line:  # of the right shape for the journal, with a good checksum, but not a sweep row
        line = journal.line_of("k", {"success": True}).rstrip(b"\n")
    (out / "rows.jsonl").write_bytes(line + b"\n")
    for extra in (["--dry-run"], ["--no-rrd", "--no-figures", "--jobs", "1"]):
        r = qsmc("sweep", str(p), "--out", str(out), *extra, cwd=tmp_path)
        assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    assert "rows.jsonl: line 1 is not a row" in r.stderr
    assert len(journal.read(out / "rows.jsonl", engines.row_problem)) == 2


def test_an_output_folder_replaced_under_a_running_sweep_is_exit_3(tmp_path: Path) -> None:
    """It exited 0, its journal on the old inode: the rows flown since were in a file nobody can read."""
    p = tmp_path / "s.yaml"
    p.write_text(TINY.replace("[0.0, -650.0]", "[0.0, -100.0, -200.0, -300.0, -650.0]"))
    out = tmp_path / "out"
    proc = slow_popen("sweep", str(p), "--out", str(out), "--jobs", "1", "--no-rrd", "--no-figures", cwd=tmp_path,
                      delay=1.0)
    deadline = time.monotonic() + 120
    while _lines(out / "rows.jsonl") < 1 and time.monotonic() < deadline:
        time.sleep(0.02)
    os.rename(out, tmp_path / "old")
    out.mkdir()
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 3, err
    assert "the output directory" in err and "was removed or replaced while the sweep ran" in err
    assert err.strip().splitlines()[-1].startswith("qsmc: ") and "Traceback" not in err
    assert list(out.iterdir()) == []  # no summary beside nothing


@pytest.mark.parametrize("args,message", [
    (["sweep"], "qsmc: sweep: the following arguments are required: sweep (see qsmc sweep --help)"),
    (["tune", "t.yaml"], "qsmc: tune: the following arguments are required: --controller"),
    (["sweep", "s.yaml", "--engine", "slurm"], "qsmc: sweep: argument --engine: invalid choice: 'slurm'"),
    (["tune", "t.yaml", "--controller", "tsmc", "--trials", "x"], "argument --trials: invalid int value: 'x'"),
    (["bogus"], "qsmc: argument COMMAND: invalid choice: 'bogus'"),
])
def test_argparse_errors_are_one_line_exit_2(args: list[str], message: str, tmp_path: Path) -> None:
    r = qsmc(*args, cwd=tmp_path)
    assert r.returncode == 2 and one_line(r.stderr) and message in r.stderr, r.stderr
    assert "usage:" not in r.stderr


def test_a_sweep_file_named_dots_yaml_does_not_write_beside_itself(tmp_path: Path, capsys) -> None:
    err = bad_sweep(tmp_path, "", capsys, name="...yaml")
    assert "...yaml: name: the sweep is named after its file, '..'" in err
    assert cli.main(["sweep", str(tmp_path / "...yaml"), "--dry-run"]) == 2  # no --out: still refused
    assert not (tmp_path / "runs").exists()


# --------------------------------------------------------------------------- 23.1, 23.2: tune killed and resumed
TRAIN_SC = ROOT / "tuned" / "train_hexagon_disturbed.yaml"


def _train_file(tmp: Path, trials: int = 4, batch: int = 2, startup: int = 2) -> Path:
    p = tmp / "train.yaml"
    p.write_text(f"scenarios: [{TRAIN_SC}]\nseeds: [1, 2]\n"
                 "draws:\n  - {key: disturbance.force.x.sine.phase, uniform: [0.0, 6.283185307179586]}\n"
                 f"trials: {trials}\nsampler_seed: 7\nbatch: {batch}\nstartup_trials: {startup}\nheld_out: []\n")
    return p


def _killed_at_param(n: int) -> str:
    """A `qsmc tune` that SIGKILLs itself right after Optuna has stored the n-th trial parameter of the run."""
    return textwrap.dedent(f"""
        import os, signal, sys
        import optuna.storages._rdb.storage as rdb
        from qsmc import cli
        real, stored = rdb.RDBStorage._set_trial_param, [0]
        def set_trial_param(self, *a, **k):
            real(self, *a, **k)
            stored[0] += 1
            if stored[0] == {n}:
                os.kill(os.getpid(), signal.SIGKILL)
        rdb.RDBStorage._set_trial_param = set_trial_param
        sys.exit(cli.main(["tune", *sys.argv[1:]]))
    """)


@pytest.mark.slow
@pytest.mark.parametrize("where", ["mid_params_random", "mid_params_tpe", "between_asks"])
def test_a_tune_killed_anywhere_resumes_to_the_uninterrupted_study(where: str, tmp_path: Path) -> None:
    """23.1: killed while Optuna stored a trial's parameters (one commit each), every later run failed with
    KeyError; 23.2: killed between two asks of a batch, the resume re-seeded and gave other trials."""
    optuna = pytest.importorskip("optuna")
    from qsmc import tune

    p = len(tune.search_space("btsmc"))
    kill_at = {"mid_params_random": p + 1, "mid_params_tpe": 2 * p + 1, "between_asks": 3 * p}[where]
    train = _train_file(tmp_path)
    out = tmp_path / "g" / "btsmc.yaml"
    args = [str(train), "--controller", "btsmc", "--out", str(out), "--set", "duration=12", "--jobs", "1", "-q"]
    k = subprocess.run([sys.executable, "-c", _killed_at_param(kill_at), *args], cwd=tmp_path, env=ENV,
                       capture_output=True, text=True, timeout=600)
    assert k.returncode == -signal.SIGKILL, k.stderr
    db = out.with_suffix(".db")
    left = optuna.load_study(study_name="btsmc", storage=f"sqlite:///{db}").trials
    running = [t for t in left if t.state.name == "RUNNING"]
    assert running and (len(running[-1].params) < p if where.startswith("mid") else len(left) == 3), left
    r = qsmc("tune", *args, cwd=tmp_path, timeout=600)
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    after = sorted(optuna.load_study(study_name="btsmc", storage=f"sqlite:///{db}").trials, key=lambda t: t.number)
    with tune.Runner("local", 1) as runner:
        tune.tune("btsmc", tune.load_training(train, ["duration=12"]), tmp_path / "whole.db", runner)
    whole = sorted(optuna.load_study(study_name="btsmc", storage=f"sqlite:///{tmp_path / 'whole.db'}").trials,
                   key=lambda t: t.number)
    done = [t for t in after if t.state.name == "COMPLETE"]
    assert len(done) == 4 and [t.state.name for t in whole] == ["COMPLETE"] * 4
    assert [t.params for t in done] == [t.params for t in whole]
    assert [t.value for t in done] == [t.value for t in whole]
    # the batch the kill left unfinished was discarded (FAIL, which the sampler never sees) and asked again
    assert all(t.state.name == "FAIL" and "discarded" in t.user_attrs for t in after if t not in done)
    summary = json.loads(out.with_name("btsmc.summary.json").read_text())
    assert summary["trial_values"] == [t.value for t in whole] and summary["trials"] == 4


# --------------------------------------------------------------------------- 23.3, 23.9: tune's outputs and inputs
def _tiny_train(tmp: Path) -> Path:
    p = tmp / "t1.yaml"
    p.write_text(f"scenarios: [{TRAIN_SC}]\nseeds: [1]\ntrials: 1\nsampler_seed: 7\nbatch: 1\nstartup_trials: 1\n")
    return p


@pytest.mark.parametrize("what", ["fifo_out", "dir_out", "fifo_storage", "dir_storage", "not_a_study", "no_dir",
                                  "fifo_train", "dev_zero_train", "address_without_ray"])
def test_tune_refuses_bad_outputs_and_inputs_before_flying(what: str, tmp_path: Path) -> None:
    """--out was never checked (a FIFO or device was replaced by a regular file, exit 0), --out DIR flew the
    whole study before exit 3, a bad --storage was a traceback, a FIFO training file blocked forever."""
    pytest.importorskip("optuna")
    train = _tiny_train(tmp_path)
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    (tmp_path / "d").mkdir()
    (tmp_path / "notdb.db").write_text("not a database\n")
    args, message = {
        "fifo_out": (["--out", str(fifo)], f"--out {fifo}: exists and is not a regular file"),
        "dir_out": (["--out", str(tmp_path / "d")], "is a directory; give a file name such as"),
        "fifo_storage": (["--storage", str(fifo)], f"--storage {fifo}: exists and is not a regular file"),
        "dir_storage": (["--storage", str(tmp_path / "d")], "is a directory; give a file such as"),
        "not_a_study": (["--storage", str(tmp_path / "notdb.db")], "cannot open the study: file is not a database"),
        "no_dir": (["--out", str(fifo / "g.yaml")], f"cannot create the output directory {fifo}"),
        "fifo_train": ([], "is not a regular file (a device, pipe or socket); expected a training .yaml file"),
        "dev_zero_train": ([], "/dev/zero: is not a regular file"),
        "address_without_ray": (["--address", "127.0.0.1:1"], "--address is for --engine ray"),
    }[what]
    src = str(fifo) if what == "fifo_train" else "/dev/zero" if what == "dev_zero_train" else str(train)
    r = qsmc("tune", src, "--controller", "tsmc", "--set", "duration=2", *args, cwd=tmp_path, timeout=60)
    assert r.returncode == 2 and one_line(r.stderr) and message in r.stderr, r.stderr
    assert fifo.exists() and not fifo.is_file()  # the FIFO is still a FIFO
    assert not (tmp_path / "runs").exists()
    assert (tmp_path / "notdb.db").read_text() == "not a database\n"


def test_tune_on_a_full_disk_is_one_line_exit_3(tiny_tmpfs: Path, tmp_path: Path) -> None:
    pytest.importorskip("optuna")
    r = qsmc("tune", str(_tiny_train(tmp_path)), "--controller", "tsmc", "--set", "duration=2",
             "--out", str(tiny_tmpfs / "g.yaml"), cwd=tmp_path, timeout=120)
    assert r.returncode == 3 and one_line(r.stderr), r.stderr
    assert "cannot write the study: database or disk is full" in r.stderr
    assert not (tiny_tmpfs / "g.yaml").exists()


# --------------------------------------------------------------------------- 22.8: tune provenance
def test_tune_records_its_overrides_and_warns_when_the_tuned_gains_lose(tmp_path: Path) -> None:
    """One random trial of tsmc scores 0.167 m against today's 0.0058 m: written without a word before, and the
    --set duration=12 it was trained with was recorded nowhere."""
    pytest.importorskip("optuna")
    out = tmp_path / "g" / "tsmc.yaml"
    out.parent.mkdir()
    r = qsmc("tune", str(_tiny_train(tmp_path)), "--controller", "tsmc", "--set", "duration=12",
             "--set", "metrics.settle=9", "--out", str(out), "--jobs", "1", cwd=tmp_path, timeout=300)
    assert r.returncode == 0, r.stderr
    summary = json.loads(out.with_name("tsmc.summary.json").read_text())
    assert summary["overrides"] == ["duration=12", "metrics.settle=9"]
    assert summary["beats_defaults"] is False and summary["best_value"] > summary["defaults_value"]
    text = out.read_text()
    assert "--set duration=12 --set metrics.settle=9" in text  # in the file's comment and its source line
    import yaml

    assert "--set duration=12 --set metrics.settle=9" in yaml.safe_load(text)["source"]
    d = summary["best_value"] - summary["defaults_value"]
    warn = [ln for ln in r.stderr.splitlines() if "warning" in ln]
    assert len(warn) == 1 and "lose to today's gains" in warn[0]
    assert f"{d:.3g} m ({100 * d / summary['defaults_value']:.1f} %) worse" in warn[0]
    assert summary["warning"] in warn[0]
    # and the gains file still loads as a gains file
    from qsmc import scenario

    scenario.load(BASE, [f"compare.gains.tsmc.gains_file={out}"])


# --------------------------------------------------------------------------- 23.4: a scenario file cannot clobber
@pytest.mark.parametrize("rrd", ["../victim.txt", "ABS", "victim.txt", "link/x.rrd", "../x.rrd"])
def test_a_scenario_file_cannot_write_outside_the_output_area(rrd: str, tmp_path: Path, capsys) -> None:
    area = tmp_path / "area"
    (area / "scen").mkdir(parents=True)
    outside = tmp_path / "outside"
    outside.mkdir()
    (area / "link").symlink_to(outside)
    victim = tmp_path / "victim.txt"
    victim.write_text("mine\n")
    (area / "victim.txt").write_text("mine\n")
    rrd = str(victim) if rrd == "ABS" else rrd
    text = BASE.read_text().replace("  rrd: null ", f"  rrd: {rrd} ")
    assert f"rrd: {rrd}" in text
    sc = area / "scen" / "x.yaml"
    sc.write_text(text)
    cwd = os.getcwd()
    os.chdir(area)
    try:
        code = cli.main(["run", str(sc), "--set", "duration=0.3", "-q"])
        err = capsys.readouterr().err
        assert code == 2 and one_line(err) and f"output.rrd {rrd}: " in err, err
        assert "give --out on the command line to write elsewhere" in err
        assert victim.read_text() == "mine\n" and (area / "victim.txt").read_text() == "mine\n"
        assert list(outside.iterdir()) == [] and not (tmp_path / "x.rrd").exists()
        # the command line may say where: --out, or a --set of output.rrd
        assert cli.main(["run", str(sc), "--set", "duration=0.3", "-q", "--out", str(outside / "y.rrd")]) in (0, 1)
        assert (outside / "y.rrd").is_file()
        assert cli.main(["run", str(sc), "--set", "duration=0.3", "-q", "--set", f"output.rrd={outside / 'z.rrd'}"]) in (0, 1)
        assert (outside / "z.rrd").is_file()
    finally:
        os.chdir(cwd)
    capsys.readouterr()


# --------------------------------------------------------------------------- 23.7: an unreachable Ray address
def test_an_unreachable_ray_address_is_one_line_exit_2_within_seconds(tmp_path: Path) -> None:
    """ray.init retried it for over 5 minutes."""
    pytest.importorskip("ray")
    import socket

    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    p = tmp_path / "s.yaml"
    p.write_text(TINY)
    t0 = time.monotonic()
    r = qsmc("sweep", str(p), "--engine", "ray", "--address", f"127.0.0.1:{port}", "--out", str(tmp_path / "o"),
             cwd=tmp_path, timeout=60)
    assert time.monotonic() - t0 < 30
    assert r.returncode == 2 and one_line(r.stderr) and f"--address 127.0.0.1:{port}: no Ray cluster at" in r.stderr, \
        r.stderr
    assert "Connection refused" in r.stderr
    assert not (tmp_path / "o").exists()  # nothing written: no empty journal, no folder


# --------------------------------------------------------------------------- 23.10: decided and documented
def test_sigterm_while_the_worst_flights_fly_leaves_no_partial_set(tmp_path: Path) -> None:
    """The rows, summaries and figures were written before the worst flights were flown again, so a SIGTERM
    then left a partial set although campaign.py said an interrupted run writes none."""
    p = tmp_path / "s.yaml"
    p.write_text(TINY)
    out = tmp_path / "out"
    proc = slow_popen("sweep", str(p), "--out", str(out), "--jobs", "1", cwd=tmp_path, delay=2.0)
    deadline = time.monotonic() + 120
    while _lines(out / "rows.jsonl") < 2 and time.monotonic() < deadline:  # every flight flown: the worst next
        time.sleep(0.02)
    time.sleep(0.5)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "interrupted; 2 of 2 flights have rows" in err and "Traceback" not in err
    assert sorted(x.name for x in out.iterdir()) == ["rows.jsonl"]


def test_a_gains_file_in_a_sweeps_set_is_relative_to_the_sweep_file(tmp_path: Path) -> None:
    """It resolved against the current directory, while scenario: resolved against the sweep file."""
    (tmp_path / "sw").mkdir()
    (tmp_path / "g").mkdir()
    (tmp_path / "g" / "tsmc.yaml").write_text("kind: tsmc\ngains:\n  attitude: {k: 321.0}\n")
    p = tmp_path / "sw" / "s.yaml"
    p.write_text(f"scenario: {BASE}\ncontrollers: [tsmc]\nset:\n  compare.gains.tsmc.gains_file: ../g/tsmc.yaml\n"
                 "grid:\n  faults.onset: [1.0, 2.0]\n")
    elsewhere = tmp_path / "elsewhere" / "deeper"  # where ../g/tsmc.yaml is no file
    elsewhere.mkdir(parents=True)
    cwd = os.getcwd()
    os.chdir(elsewhere)
    try:
        sw = sweep.load(Path("..") / ".." / "sw" / "s.yaml")
        flights = sw.flights()
        sw.resolve(flights)
    finally:
        os.chdir(cwd)
    assert [f.spec.scenario.cfg.controller.attitude.k for f in flights] == [321.0, 321.0]
def _policy_paths(sw: sweep.Sweep) -> set[str]:
    flights = [f for f in sw.flights() if f.controller == "policy"]
    sw.resolve(flights)
    return {f.spec.scenario.cfg.compare.gains["policy"].path for f in flights}


def test_a_policy_in_a_sweeps_set_is_relative_to_the_sweep_file_and_a_set_to_the_cwd(tmp_path: Path,
                                                                                     monkeypatch) -> None:
    """Issue 25: the policy's path in a sweep's set: resolved against the current directory (only gains_file was
    rebased); it is relative to the sweep file, as in a scenario, and --set's stays relative to the current one."""
    from qsmc import resources

    (tmp_path / "sw").mkdir()
    (tmp_path / "p").mkdir()
    policy = resources.POLICIES / "hover_loe_ppo.onnx"
    (tmp_path / "p" / "pol.onnx").write_bytes(policy.read_bytes())
    p = tmp_path / "sw" / "s.yaml"
    p.write_text(f"scenario: {ROOT / 'scenarios' / 'hover_loe.yaml'}\ncontrollers: [policy]\n"
                 "set:\n  compare.gains.policy.path: ../p/pol.onnx\ngrid:\n  faults.onset: [1.0, 2.0]\n")
    elsewhere = tmp_path / "elsewhere" / "deeper"  # where ../p/pol.onnx is no file
    elsewhere.mkdir(parents=True)
    monkeypatch.chdir(elsewhere)
    rel = Path("..") / ".." / "sw" / "s.yaml"
    assert {Path(x).resolve() for x in _policy_paths(sweep.load(rel))} == {(tmp_path / "p" / "pol.onnx").resolve()}
    with pytest.raises(sweep.ScenarioError, match=r"--set compare.gains.policy.path=../p/pol.onnx: .*no such file"):
        sweep.load(rel, ["compare.gains.policy.path=../p/pol.onnx"])  # the command line's: relative to here, no file
    monkeypatch.chdir(tmp_path / "p")
    got = _policy_paths(sweep.load(Path("..") / "sw" / "s.yaml", ["compare.gains.policy.path=pol.onnx"]))
    assert {Path(x).resolve() for x in got} == {(tmp_path / "p" / "pol.onnx").resolve()}


def test_the_shipped_policy_sweep_flies_from_any_directory_by_name(tmp_path: Path, monkeypatch) -> None:
    """Issue 25: sweeps/loe_envelope_policy.yaml named policies/hover_loe_ppo.onnx relative to the current
    directory (it only loaded from the repository root); `qsmc sweep NAME` takes a shipped sweep by name."""
    from qsmc import resources

    monkeypatch.chdir(tmp_path)
    path = resources.sweep_path("loe_envelope_policy")
    assert Path(path) == resources.SWEEPS / "loe_envelope_policy.yaml"
    assert resources.sweep_path("no_such_sweep") == "no_such_sweep"  # the loader then says "no such file"
    assert _policy_paths(sweep.load(path)) == {str(resources.POLICIES / "hover_loe_ppo.onnx")}
    assert "loe_envelope_policy" in resources.shipped_sweeps()
    r = qsmc("sweep", "no_such_sweep", "--dry-run", cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.strip() == "qsmc: no_such_sweep: no such file", r.stderr


