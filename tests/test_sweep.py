"""qsmc sweep: the sweep file, its flights and draws, the statistics, and the run going wrong for real
(bad input, a killed sweep, a killed worker, a flight that raises, two writers, a full disk)."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from qsmc import engines, journal, results, scenario, sweep

ROOT = Path(__file__).resolve().parent.parent
BASE = ROOT / "scenarios" / "hexagon_fault.yaml"

# 2 controllers × 3 fault sizes × 2 seeds = 12 short flights (3 s, fault at 1.5 s)
SMALL = f"""\
name: small
scenario: {BASE}
controllers: [proposed, tsmc]
set:
  duration: 3.0
  metrics.settle: 1.0
  faults.onset: 1.5
  faults.rotor_speed: [{{rotor: 1, delta: 0.0}}]
  noise.roll.variance: 1.0e-4
seeds: [1, 2]
grid:
  faults.rotor_speed[0].delta: [0.0, -300.0, -600.0]
worst: {{k: 1, by: max_post}}
assertions:
  - {{controller: proposed, stat: success_rate, at_least: 0.9, where: {{"faults.rotor_speed[0].delta": [0.0, -300.0]}}}}
"""


def qsmc(*args: str, cwd: Path, **kw) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-m", "qsmc", *args], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=300, stdin=subprocess.DEVNULL, **kw)


def slow_popen(*args: str, cwd: Path, delay: float = 0.2) -> subprocess.Popen:
    """`qsmc sweep ARGS` in a process of its own whose flights each wait `delay` s before their set-up (in the
    forked workers too), with the rows `qsmc sweep` gives (wall_time aside). A flight of SMALL takes 25 ms, so a
    kill or an interrupt sent after the first rows had only about 0.2 s to arrive before the sweep ended; on a
    busy machine that is too little. With the wait it has seconds."""
    script = textwrap.dedent(f"""
        import sys, time
        from qsmc import cli, sim
        real = sim.setup
        def setup(*a, **k):
            time.sleep({delay!r})
            return real(*a, **k)
        sim.setup = setup
        sys.exit(cli.main(["sweep", *sys.argv[1:]]))
    """)
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.Popen([sys.executable, "-c", script, *args], cwd=cwd, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL)


def write(tmp: Path, text: str, name: str = "s.yaml") -> Path:
    p = tmp / name
    p.write_text(textwrap.dedent(text))
    return p


def rows_of(out: Path) -> list[dict]:
    import pyarrow.parquet as pq

    rows = pq.read_table(out / "rows.parquet").to_pylist()
    for r in rows:
        r.pop("wall_time")
    return rows


def same(a: list[dict], b: list[dict]) -> bool:
    """Equal rows, NaN equal to NaN (compared as repr)."""
    return [{k: repr(v) for k, v in r.items()} for r in a] == [{k: repr(v) for k, v in r.items()} for r in b]


uses_reference = pytest.mark.xdist_group("sweep_reference")  # its tests in one pytest-xdist worker: flown once


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> tuple[Path, list[dict]]:
    """The small sweep flown once, uninterrupted, on the local engine."""
    tmp = tmp_path_factory.mktemp("ref")
    sw = write(tmp, SMALL)
    r = qsmc("sweep", str(sw), "--out", str(tmp / "out"), "--jobs", "2", cwd=tmp)
    assert r.returncode == 0, r.stderr
    return tmp / "out", rows_of(tmp / "out")


# --------------------------------------------------------------------------- statistics and draws
def test_wilson_interval_matches_published_values() -> None:
    # Newcombe (1998), Table I / Brown, Cai & DasGupta (2001): Wilson 95 % intervals
    lo, hi = results.wilson(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-4)
    lo, hi = results.wilson(5, 10)
    assert (lo, hi) == (pytest.approx(0.2366, abs=1e-4), pytest.approx(0.7634, abs=1e-4))
    lo, hi = results.wilson(81, 263)
    assert (lo, hi) == (pytest.approx(0.2553, abs=1e-4), pytest.approx(0.3662, abs=1e-4))
    assert all(math.isnan(x) for x in results.wilson(0, 0))


def test_empirical_quantiles() -> None:
    assert results.quantile([3.0, 1.0, 2.0, math.nan], 0.5) == 2.0
    assert results.quantile([1.0, 2.0, 3.0, 4.0], 0.5) == 2.0  # inverted CDF: no interpolation
    assert results.quantile([float(i) for i in range(1, 11)], 0.9) == 9.0
    assert results.quantile([1.0, math.inf, math.inf], 0.5) == math.inf
    assert math.isnan(results.quantile([math.nan], 0.5))


def test_draws_are_reproducible_bounded_and_keep_their_prefix(tmp_path: Path) -> None:
    p = write(tmp_path, f"""\
        scenario: {BASE}
        random:
          samples: 400
          seed: 11
          draws:
            faults.onset: {{uniform: [10.0, 20.0]}}
            faults.rotor_speed[0].rotor: {{integer: [1, 4]}}
            disturbance.force.x: {{choice: [0.0, {{sine: {{amplitude: 0.1, omega: 2.0}}}}]}}
            vehicle.mass: {{normal: {{mean: 0.41, std: 0.01, min: 0.40}}}}
        set: {{faults.rotor_speed: [{{rotor: 1, delta: -50.0}}]}}
        """)
    a, b = sweep.load(p), sweep.load(p)
    va = {x.path: x.values for x in a.axes}
    assert va == {x.path: x.values for x in b.axes}
    assert all(10.0 <= v < 20.0 for v in va["faults.onset"])
    assert set(va["faults.rotor_speed[0].rotor"]) == {1, 2, 3, 4}
    assert len({json.dumps(v) for v in va["disturbance.force.x"]}) == 2
    masses = va["vehicle.mass"]
    assert min(masses) == 0.40 and 0.405 < sum(masses) / len(masses) < 0.415
    p.write_text(p.read_text().replace("samples: 400", "samples: 450"))
    more = {x.path: x.values for x in sweep.load(p).axes}
    assert all(more[k][:400] == v for k, v in va.items())  # more samples keep the first ones
    p.write_text(p.read_text().replace("seed: 11", "seed: 12"))
    assert {x.path: x.values for x in sweep.load(p).axes}["faults.onset"][:400] != va["faults.onset"]


@pytest.mark.parametrize("v", [0.1, 1.0 / 3.0, 1e-300, 5e-324, 123456789.123, 7, 2.5e20])
def test_a_number_reaches_the_scenario_exactly(v) -> None:
    sc = scenario.load(BASE, [f"faults.onset={sweep.yaml_text(v)}"])
    assert repr(sc.cfg["faults"]["onset"]) == repr(float(v))


@pytest.mark.parametrize("v", ['a "quoted" ü: [x], {y}', "yes", "null", "1e5", "#not a comment"])
def test_a_string_reaches_the_scenario_exactly(v) -> None:
    assert scenario.load(BASE, [f"description={sweep.yaml_text(v)}"]).cfg["description"] == v


def test_a_profile_reaches_the_scenario_exactly() -> None:
    v = {"sum": [{"sine": {"amplitude": -100.0, "omega": 1.0}}, -100.0]}
    sc = scenario.load(BASE, [f"faults.rotor_speed[0].delta={sweep.yaml_text(v)}"])
    assert sc.cfg["faults"]["rotor_speed"][0]["delta"] == scenario.load(BASE).cfg["faults"]["rotor_speed"][0]["delta"]


def test_flights_cross_grid_samples_seeds_and_controllers(tmp_path: Path) -> None:
    sw = sweep.load(write(tmp_path, SMALL))
    flights = sw.flights()
    assert len(flights) == 3 * 2 * 2
    assert [f.controller for f in flights[:4]] == ["proposed", "tsmc", "proposed", "tsmc"]
    assert [f.seed for f in flights[:4]] == [1, 1, 2, 2]
    sw.resolve(flights)
    assert len({f.spec.key for f in flights}) == 12
    f = flights[5]
    assert f.spec.scenario.cfg["faults"]["rotor_speed"][0]["delta"] == -300.0
    assert f.spec.scenario.cfg["seed"] == 1 and f.spec.kind == "tsmc"
    # the key is of the flight, not of labels: the same flight from a renamed sweep has the same key
    sw2 = sweep.load(write(tmp_path, SMALL.replace("name: small", "name: other"), "t.yaml"))
    fl2 = sw2.flights()
    sw2.resolve(fl2)
    assert [g.spec.key for g in fl2] == [g.spec.key for g in flights]


# --------------------------------------------------------------------------- bad input
BAD = [
    ("grid:\n  faults.onset: [10, -1]\n", "s.yaml:3:22: grid.'faults.onset'[1]: faults.onset: must be >= 0 s, got -1"),
    ("grid:\n  faults.onsett: [10]\n", "s.yaml:3:3: grid: faults.onsett: no such key; did you mean 'onset'?"),
    ("controllers: [proposd]\n", "s.yaml:2:15: controllers[0]: unknown value 'proposd'"),
    ("random:\n  samples: 10\n  draws:\n    faults.onset: {normal: {mean: 1, std: 5}}\n",
     "s.yaml:5:28: random.draws.'faults.onset' (sample 0 = "),
    ("random:\n  draws:\n    faults.onset: {uniform: [5, 1]}\n", "s.yaml:4:29: random.draws.'faults.onset'.uniform: "
     "expected [low, high] with low < high"),
    ("set: {vehicle.omega_max: 500}\n", "s.yaml:2:26: set.'vehicle.omega_max': vehicle.omega_max: omega_max = 500"),
    ("grid: {faults.onset: [1, 2]}\nset: {faults.onset: 3}\n", "s.yaml:2:8: grid.'faults.onset': also in set"),
    ("grid: {seed: [1, 2]}\n", "s.yaml:2:8: grid.seed: use the sweep's seeds: for this key"),
    ("grid: {faults.onset: [1, 1.0]}\n", "s.yaml:2:26: grid.'faults.onset': the value 1.0 is listed twice"),
    ("grid: {faults.onset: [1, 2]}\nassertions:\n  - {controller: proposed, stat: success_rate, at_least: 1, "
     "where: {faults.onset: 3}}\n", "assertions[0].where.'faults.onset': 3 is not one of the axis's values"),
    ("assertions:\n  - {controller: proposed, stat: median, at_most: 1}\n", "s.yaml:3:5: assertions[0]: stat median "
     "needs a metric"),
    ("worst: {by: rmse}\n", "s.yaml:2:13: worst.by: unknown metric 'rmse'; did you mean 'rmse_pre'?"),
    ("seeds: [1, 1]\n", "s.yaml:2:8: seeds: a seed is listed twice"),
    ("grid: {faults.onset: [1]}\nfigures: [{x: faults.offset}]\n", "figures[0].x: 'faults.offset' is not a grid axis"),
    ("grid: {vehicle.mass: [0.41, 3.0]}\n", "s.yaml: flight 4 (vehicle.mass = 3.0): "),
    ("bogus: 1\n", "s.yaml:2:1: bogus: unknown key"),
    ("grid: {faults.onset: !!python/object:os.system [1]}\n", "is not allowed"),
    # the sweep file's models (sweep.SweepConfig) through the scenario's error adapter: the same lines as the
    # hand-built specs gave before them
    ("seeds: {start: 1, cont: 3}\n", "s.yaml:2:19: seeds.cont: unknown key; did you mean 'count'?"),
    ("seeds: null\n", "s.yaml:2:8: seeds: expected at least 1 items, got 0"),
    ("controllers: null\n", "s.yaml:2:14: controllers: expected at least 1 items, got 0"),
    ("random:\n  draws:\n    faults.onset: {normal: {mean: 1, std: 1, mni: 0}}\n",
     "s.yaml:4:46: random.draws.'faults.onset'.normal.mni: unknown key; did you mean 'min'?"),
    ("random:\n  draws:\n    faults.onset: {normal: {mean: 1, std: 1, min: 3, max: 2}}\n",
     "s.yaml:4:28: random.draws.'faults.onset'.normal: min must be below max"),
    ("random:\n  draws:\n    faults.onset: {integer: [5, 1]}\n",
     "s.yaml:4:29: random.draws.'faults.onset'.integer: expected [low, high] with low <= high, got [5, 1]"),
    ("random:\n  draws:\n    faults.onset: {choice: null}\n",
     "s.yaml:4:28: random.draws.'faults.onset'.choice: expected at least 1 items, got 0"),
    ("random:\n  draws:\n    faults.onset: {uniform: [1, 2], normal: {mean: 1, std: 1}}\n",
     "s.yaml:4:19: random.draws.'faults.onset': expected a mapping with exactly one of: uniform, integer, normal, choice"),
    ("random: {sed: 1}\n", "s.yaml:2:10: random.sed: unknown key; did you mean 'seed'?"),
    ("random: {samples: .inf}\n", "s.yaml:2:19: random.samples: expected a finite number, got '.inf'"),
    ("grid: {'faults.onset ': [1]}\n", "s.yaml:2:8: grid.'faults.onset ': the key has spaces around it"),
    ("grid: {controller: [1]}\n", "s.yaml:2:8: grid.controller: the whole controller block is not an axis"),
    ("grid: {faults.onset: []}\n", "s.yaml:2:22: grid.'faults.onset': expected a non-empty list of values, got an empty list"),
    ("grid: {faults.onset: [1, {a: 1}, {a: 1}]}\n", 's.yaml:2:34: grid.\'faults.onset\': the value {"a": 1} is listed twice'),
    ("set: 3\n", "s.yaml:2:6: set: expected a mapping of scenario key paths, got '3'"),
    ("name: 'a b'\n", "s.yaml:2:7: name: expected a name of letters, digits, '_', '-' and '.', got 'a b'"),
    ("summary: {bins: 101}\n", "s.yaml:2:17: summary.bins: must be <= 100, got 101"),
    ("figures: [{x: a, stat: median}]\n", "s.yaml:2:24: figures[0].stat: unknown value 'median', expected one of "
     "failure_rate, crash_rate, lost_rate, success_rate"),
    ("assertions: [{stat: success_rate, at_least: 1}]\n", "s.yaml:2:14: assertions[0].controller: required key is missing"),
    ("assertions: [{controller: proposed, stat: success_rate, at_least: 1, where: 3}]\n",
     "s.yaml:2:77: assertions[0].where: expected a mapping of scenario key paths, got '3'"),
]


@pytest.mark.parametrize("body,message", BAD)
def test_bad_sweep_file_is_one_line_exit_2_and_nothing_flown(body: str, message: str, tmp_path: Path, capsys) -> None:
    from qsmc import cli

    p = tmp_path / "s.yaml"
    p.write_text(f"scenario: {BASE}\n{body}")
    code = cli.main(["sweep", str(p), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("qsmc: ") and "Traceback" not in err
    assert message in err, err
    assert not (tmp_path / "out").exists()


def test_sweep_file_is_a_frozen_pydantic_model(tmp_path: Path) -> None:
    """The sweep file's keys are pydantic models (issue 21), read as attributes or items, never changed in place;
    spec.py keeps only the safe loader and its errors."""
    from pydantic import BaseModel

    from qsmc import spec

    sw = sweep.load(write(tmp_path, SMALL))
    assert isinstance(sw.cfg, sweep.SweepConfig) and isinstance(sw.cfg, BaseModel)
    assert sw.cfg.worst.k == sw.cfg["worst"]["k"] == 1 and sw.cfg.seeds == [1, 2] and sw.cfg.random.samples == 1
    assert sw.cfg.controllers == ("proposed", "tsmc") and sw.cfg.figures is None
    with pytest.raises(TypeError):
        sw.cfg.worst["k"] = 5
    assert not [n for n in ("Spec", "Num", "Str", "Vec", "ListOf", "Map", "Record", "_Ctx") if hasattr(spec, n)]


def test_missing_base_scenario_and_bad_command_line(tmp_path: Path, capsys) -> None:
    from qsmc import cli

    p = write(tmp_path, "scenario: nothere.yaml\n")
    assert cli.main(["sweep", str(p)]) == 2
    assert "s.yaml:1:1: scenario: " in capsys.readouterr().err
    p = write(tmp_path, SMALL)
    assert cli.main(["sweep", str(p), "--set", "duration=-1", "--out", str(tmp_path / "o")]) == 2
    assert "--set duration=-1: duration: must be > 0 s" in capsys.readouterr().err
    assert cli.main(["sweep", str(p), "--jobs", "0"]) == 2
    assert cli.main(["sweep", str(p), "--address", "auto"]) == 2
    assert "--address is for --engine ray" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_dry_run_counts_and_estimates_without_flying(tmp_path: Path) -> None:
    p = write(tmp_path, SMALL)
    r = qsmc("sweep", str(p), "--dry-run", "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "small: 12 flights (2 controllers × 2 seeds × 3 axis points)" in r.stdout
    assert "0 already in" in r.stdout and "12 to fly" in r.stdout and "estimate: " in r.stdout
    assert not (tmp_path / "out").exists()


def test_shipped_envelope_sweep_is_valid() -> None:
    sw = sweep.load(ROOT / "sweeps" / "fault_envelope.yaml")
    flights = sw.flights()
    sw.resolve(flights)
    assert sw.controllers == ["proposed", "tsmc", "btsmc", "aibs"] and len(sw.seeds) == 3
    deltas = next(a for a in sw.axes if a.path.endswith("delta")).values
    assert deltas[0] == 0.0 and len(deltas) >= 8
    assert len(flights) == 4 * 3 * len(deltas) * len(next(a for a in sw.axes if a.path == "faults.onset").values)
    assert len({f.spec.key for f in flights}) == len(flights)


# --------------------------------------------------------------------------- a real run
@uses_reference
def test_sweep_writes_rows_summary_figures_and_worst_rrd(reference, tmp_path: Path) -> None:
    out, rows = reference
    assert len(rows) == 12 and [r["index"] for r in rows] == list(range(12))
    assert all(r["error"] is None and r["loop"] in ("compiled", "python") for r in rows)
    by = {(r["controller"], r["faults.rotor_speed[0].delta"], r["seed"]): r for r in rows}
    assert by[("proposed", 0.0, 1)]["success"] and not by[("proposed", -600.0, 1)]["success"]
    assert by[("proposed", 0.0, 1)]["rmse_post"] != by[("proposed", 0.0, 2)]["rmse_post"]  # the seed drives noise
    # a row is the flight `qsmc run` flies with the row's overrides
    r = by[("tsmc", -300.0, 2)]
    sc = scenario.load(BASE, json.loads(r["overrides"]))
    again = engines.fly(engines.FlightSpec.of(sc, "tsmc"))
    assert all(repr(again[k]) == repr(r[k]) for k in again if k != "wall_time")
    import csv

    with open(out / "rows.csv") as f:
        csv_rows = list(csv.DictReader(f))
    assert [float(c["rmse_post"]) for c in csv_rows] == [x["rmse_post"] for x in rows]
    md = (out / "summary.md").read_text()
    assert "| proposed | **all** | all | 6 |" in md and "PASS proposed: success_rate" in md
    s = list(csv.DictReader(open(out / "summary.csv")))
    g = next(x for x in s if x["controller"] == "proposed" and x["value"] == "-600.0")
    assert g["flights"] == "2" and g["successes"] == "0" and float(g["ci95_high"]) == pytest.approx(0.6576, abs=1e-4)
    assert (out / "envelope_failure_rate_faults_rotor_speed_0__delta.png").stat().st_size > 10_000
    from rerun.chunk import RrdReader  # the file is a complete, loadable recording with the worst flight

    rerun = Path(sys.executable).parent / "rerun"
    for kind in ("proposed", "tsmc"):
        if rerun.exists():  # the rerun CLI that rerun-sdk installs
            v = subprocess.run([str(rerun), "rrd", "verify", str(out / f"worst_{kind}.rrd")], capture_output=True,
                               text=True, timeout=120)
            assert v.returncode == 0, v.stderr[-2000:]
        entities = {str(c.entity_path).lstrip("/").split("/")[0] for c in RrdReader(out / f"worst_{kind}.rrd").stream()}
        worst = results.worst([dict(x, wall_time=0.0) for x in rows], kind, 1, "max_post")[0]
        # named by its axis values and seed, e.g. proposed_1_delta-600_seed2 (not by its row index)
        assert f"{kind}_1_delta{worst['faults.rotor_speed[0].delta']:g}_seed{worst['seed']}" in entities
    assert not by[("proposed", -600.0, 1)]["success"] and worst["controller"] == "tsmc"
    assert not list(out.glob("*.partial")) and not list(out.glob(".*partial"))


def test_a_crash_is_a_row_with_its_time_and_kind() -> None:
    sc = scenario.load(BASE, ["duration=3", "faults.onset=1.0", "faults.rotor_speed=[{rotor: 1, delta: -900.0}]"])
    row = engines.fly(engines.FlightSpec.of(sc, "tsmc"))
    assert row["crashed"] and not row["success"] and row["crash_kind"] == "tilt" and 1.0 < row["crash_time"] < 3.0
    assert json.loads(json.dumps(row, allow_nan=True))["crash_kind"] == "tilt"


def test_local_workers_live_from_run_to_run_until_close() -> None:
    """A tuning study's batches are one `run` each: they reuse the workers instead of forking anew, a worker
    that died between runs is replaced, an abandoned run ends its busy workers, and close() ends the rest."""
    sc = scenario.load(BASE, ["duration=0.2"])
    specs = [engines.FlightSpec.of(sc, kind) for kind in ("proposed", "tsmc")]
    engine = engines.LocalEngine(jobs=2)
    try:
        assert sorted(s.key for s, _ in engine.run(specs)) == sorted(s.key for s in specs)
        first = {p.pid for _, p in engine._idle}
        assert len(first) == 2 and len(engine.worker_rss) == 2
        list(engine.run(specs))
        assert {p.pid for _, p in engine._idle} == first  # the same two processes flew the second run
        dead = engine._idle[0][1]
        dead.kill()
        dead.join()
        assert len(list(engine.run(specs))) == 2
        pids = {p.pid for _, p in engine._idle}
        assert len(pids) == 2 and dead.pid not in pids
        abandoned = engine.run(specs * 3)
        next(abandoned)
        flying = [p for p, spec in engine._flying.values() if spec is not None]
        abandoned.close()  # the consumer stops mid-run: both workers were still flying, so both are ended
        assert len(flying) == 2 and engine._idle == [] and not any(p.is_alive() for p in flying)
        list(engine.run(specs))
        kept = [p for _, p in engine._idle]
        assert len(kept) == 2 and all(p.is_alive() for p in kept)
    finally:
        engine.close()
    assert engine._idle == [] and not any(p.is_alive() for p in kept)


@uses_reference
def test_rerun_skips_finished_flights_and_gives_the_same_rows(reference, tmp_path: Path) -> None:
    out, rows = reference
    import shutil

    copy = tmp_path / "out"
    shutil.copytree(out, copy)
    r = qsmc("sweep", str(write(tmp_path, SMALL)), "--out", str(copy), "--no-rrd", "--no-figures", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "12 already flown, 0 to fly" in r.stderr
    assert same(rows_of(copy), rows)


def test_failed_assertion_exits_1(tmp_path: Path) -> None:
    head = SMALL.split("assertions:")[0]
    p = write(tmp_path, head + "assertions:\n  - {controller: each, stat: success_rate, at_least: 0.9}\n")
    r = qsmc("sweep", str(p), "--out", str(tmp_path / "out"), "--no-rrd", "--no-figures", cwd=tmp_path)
    assert r.returncode == 1, r.stderr
    assert "assertion failed: proposed: success_rate = 0.6667 >= 0.9; 4/6 succeeded" in r.stderr


def _journal_lines(path: Path) -> int:
    return path.read_bytes().count(b"\n") if path.exists() else 0


@uses_reference
def test_killed_sweep_keeps_every_finished_row_and_resumes(reference, tmp_path: Path) -> None:
    _, ref = reference
    p = write(tmp_path, SMALL)
    out = tmp_path / "out"
    proc = slow_popen(str(p), "--out", str(out), "--jobs", "1", "--no-rrd", cwd=tmp_path)
    deadline = time.monotonic() + 120
    while _journal_lines(out / "rows.jsonl") < 3 and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.02)
    proc.kill()  # SIGKILL: no cleanup at all
    proc.wait()
    kept = journal.read(out / "rows.jsonl")
    assert 3 <= len(kept) < 12
    assert not (out / "rows.parquet").exists()
    r = qsmc("sweep", str(p), "--out", str(out), "--no-rrd", "--no-figures", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert f"{len(kept)} already flown, {12 - len(kept)} to fly" in r.stderr
    assert same(rows_of(out), ref)


def test_a_torn_last_line_is_dropped(tmp_path: Path) -> None:
    j = tmp_path / "rows.jsonl"
    with journal.Journal(j) as jr:
        jr.append("a", {"x": 1.5})
        jr.append("b", {"x": math.inf})
    with open(j, "ab") as f:
        f.write(b'{"key": "c", "row": {"x"')  # killed in the middle of a write
    assert set(journal.read(j)) == {"a", "b"}
    with journal.Journal(j) as jr:
        assert set(jr.rows) == {"a", "b"}
        jr.append("d", {"x": 2.0})
    assert set(journal.read(j)) == {"a", "b", "d"} and journal.read(j)["b"]["x"] == math.inf


def _children(pid: int) -> list[int]:
    try:
        return [int(x) for x in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


@uses_reference
def test_killed_worker_loses_nothing(reference, tmp_path: Path) -> None:
    _, ref = reference
    p = write(tmp_path, SMALL)
    out = tmp_path / "out"
    proc = slow_popen(str(p), "--out", str(out), "--jobs", "2", "--no-rrd", "--no-figures", cwd=tmp_path)
    deadline = time.monotonic() + 120
    while _journal_lines(out / "rows.jsonl") < 1 and time.monotonic() < deadline:
        time.sleep(0.01)
    kids = _children(proc.pid)
    if not kids:
        proc.kill()
        pytest.skip("/proc/PID/task/PID/children is not available")
    os.kill(kids[0], signal.SIGKILL)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stderr
    assert same(rows_of(out), ref)


def test_a_flight_that_raises_is_a_row_with_its_error(tmp_path: Path) -> None:
    p = write(tmp_path, SMALL)
    script = textwrap.dedent(f"""
        import sys
        from qsmc import cli, sim
        real = sim.setup
        def setup(sc, *a, **k):
            if sc.cfg["seed"] == 2 and sc.cfg["faults"]["rotor_speed"][0]["delta"] == -300.0:
                raise RuntimeError("boom in the worker")
            return real(sc, *a, **k)
        sim.setup = setup
        sys.exit(cli.main(["sweep", {str(p)!r}, "--out", {str(tmp_path / 'out')!r}, "--no-rrd", "--no-figures"]))
    """)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    r = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 1, r.stderr
    rows = rows_of(tmp_path / "out")
    bad = [x for x in rows if x["error"]]
    assert len(bad) == 2 and all("RuntimeError: boom in the worker" in x["error"] for x in bad)
    assert all(not x["success"] and math.isnan(x["rmse_post"]) for x in bad)
    assert sum(1 for x in rows if not x["error"]) == 10
    assert "2 flights raised an error" in r.stderr


@uses_reference
def test_two_writers_the_second_is_refused(reference, tmp_path: Path) -> None:
    _, ref = reference
    p = write(tmp_path, SMALL)
    out = tmp_path / "out"
    out.mkdir()
    # the first writer: another process with the directory's journal open (as a running sweep has it)
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time\nfrom qsmc import journal\n"
                               f"j = journal.Journal(__import__('pathlib').Path({str(out / 'rows.jsonl')!r})).open()\n"
                               "print('open', flush=True)\ntime.sleep(600)"],
                              env=dict(os.environ, PYTHONPATH=str(ROOT)), stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "open"
        second = qsmc("sweep", str(p), "--out", str(out), cwd=tmp_path)
        assert second.returncode == 2
        assert "rows.jsonl: another qsmc sweep is writing this output directory" in second.stderr
        assert sorted(x.name for x in out.iterdir()) == ["rows.jsonl"] and not (out / "rows.jsonl").read_bytes()
    finally:
        holder.kill()
        holder.wait()
    r = qsmc("sweep", str(p), "--out", str(out), "--no-rrd", "--no-figures", cwd=tmp_path)  # the lock went with it
    assert r.returncode == 0, r.stderr
    assert same(rows_of(out), ref)


def test_full_disk_keeps_every_written_row(tiny_tmpfs: Path, tmp_path: Path) -> None:
    out = tiny_tmpfs / "out"
    r = qsmc("sweep", str(write(tmp_path, SMALL)), "--out", str(out), "--no-rrd", "--no-figures", cwd=tmp_path)
    assert r.returncode == 3, r.stderr  # an output file could not be written
    last = r.stderr.splitlines()[-1]
    assert last.startswith("qsmc: ") and "No space left on device" in last and "Traceback" not in r.stderr
    assert "rows.jsonl: cannot write the journal" in last
    data = (out / "rows.jsonl").read_bytes()
    assert data.endswith(b"\n")  # no torn line: every byte on disk is a whole row
    kept = journal.read(out / "rows.jsonl")
    assert len(kept) == data.count(b"\n") and 0 < len(kept) < 12
    assert sorted(x.name for x in out.iterdir()) == ["rows.jsonl"]  # nothing half-written beside it


def test_ctrl_c_keeps_the_rows_ends_the_workers_and_exits_130(tmp_path: Path) -> None:
    p = write(tmp_path, SMALL)
    out = tmp_path / "out"
    proc = slow_popen(str(p), "--out", str(out), "--jobs", "2", "--no-rrd", "--no-figures", cwd=tmp_path)
    deadline = time.monotonic() + 120
    while _journal_lines(out / "rows.jsonl") < 2 and time.monotonic() < deadline:
        time.sleep(0.01)
    kids = _children(proc.pid)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    kept = journal.read(out / "rows.jsonl")
    assert f"interrupted; {len(kept)} of 12 flights have rows in" in stderr and "Traceback" not in stderr
    assert not (out / "rows.parquet").exists() and not (out / "summary.md").exists()
    for pid in kids:  # the workers are gone (reaped by the sweep before it exited)
        assert not Path(f"/proc/{pid}").exists() or "zombie" in Path(f"/proc/{pid}/status").read_text().lower()
