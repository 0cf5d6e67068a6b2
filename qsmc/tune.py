"""``qsmc tune``: tune one controller's gains with Optuna on a declared training set.

    qsmc tune TRAIN.yaml --controller KIND [--trials N] [--seed S] [--out GAINS.yaml] [--storage DB]
                         [--engine local|ray] [--jobs N] [--address ADDR] [--set PATH=VALUE ...]

A training file (``tuned/train.yaml`` is the equal-budget protocol's) names the scenarios, the seeds, the
values drawn from each seed, the trial budget, the sampler seed and the held-out scenarios::

    scenarios: [../scenarios/train_disturbed_nofault.yaml]   # relative to this file
    seeds: [1, 2, 3]                                         # every scenario flies once per seed
    draws:                                                   # per seed, drawn reproducibly from it
      - {key: disturbance.force.x.sine.phase, uniform: [0.0, 6.283185307179586]}
    trials: 40                                               # the budget: finished trials in the study
    sampler_seed: 0
    batch: 4                                                 # trials asked at once, flown in parallel
    held_out: [../scenarios/hexagon_fault.yaml]              # judged on later; never trained on

**The objective** (minimised), the mean over the training flights (scenarios × seeds) of

    c = RMSE ‖p − p_ref‖ over t ≥ metrics.settle                  if the flight never fails,
    c = b · (1 + (T − t_fail) / (T − metrics.settle))             if it fails at t_fail,

where a flight fails when it crashes or loses control (‖e_p‖ > b = metrics.lost_band after settle,
`metrics.lost_time`), and T is the duration. A flight that flies in control has c ≤ b, so any failure
costs more than any success, and a later failure less than an earlier one (b ≤ c ≤ 2b). A flight that
raises costs 2b. The RMSE is the length-weighted combination of the rows' two windows (settle–onset and
onset–end, `compare.table_row`), which is the RMSE over t ≥ settle.

**The search** is Optuna's TPE (multivariate, constant liar for the parallel batch) over every gain
that the controller registry gives a ``search`` range, on the log scale where it says ``log``: nothing
outside the declared ranges is ever flown. The sampler is re-seeded from (sampler_seed, number of
finished trials) before each batch, so a study gives the same trials whether it ran at once or was
interrupted and resumed (a batch cut short is flown again with the parameters it had drawn).

**The study** lives in Optuna's RDB storage in a SQLite file (default: the gains file with ``.db``),
locked while a process tunes it; running the same command again resumes it until ``trials`` trials
have finished. A study made with different settings (controller, search space, training flights,
seed) is refused rather than mixed.

**The output** is a gains file a scenario names with ``controller.gains_file`` or
``compare.gains.<kind>.gains_file`` (docs/scenarios.md), and ``<gains>.summary.json``.

The flights run through one function, `Runner.fly_rows`, on the sweep engines (`qsmc.engines`: the
local process pool, or Ray with ``--engine ray``), one row of `compare.table_row` numbers per flight.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator

from . import scenario
from .controllers import registry
from .scenario import Scenario, ScenarioError
from .spec import ListOf, Map, Num, Str, Vec, _Ctx

OBJECTIVE_VERSION = 1  # part of a study's identity: change it when `flight_cost` changes meaning
ENGINES = ("local", "ray")


class TuneError(Exception):
    """A problem with the tuning request; the message is one line."""


# --------------------------------------------------------------------------- the training file
TRAIN = Map({
    "scenarios": ListOf(Str(), min_len=1, doc="training scenarios, relative to this file"),
    "seeds": ListOf(Num(integer=True, ge=0), min_len=1, doc="each scenario flies once per seed"),
    "draws": ListOf(Map({"key": Str(doc="a --set key path"),
                         "uniform": Vec(2, elem=Num(), doc="[low, high]"),
                         "only": ListOf(Str(), default=[], doc="the scenarios (as listed) it applies to; [] = all")},
                        default_ok=False), default=[],
                    doc="values drawn per seed (uniform), applied as --set overrides"),
    "trials": Num(40, integer=True, ge=1, doc="the budget: finished trials"),
    "sampler_seed": Num(0, integer=True, ge=0),
    "batch": Num(4, integer=True, ge=1, doc="trials asked at once and flown in parallel"),
    "startup_trials": Num(10, integer=True, ge=1, doc="TPE's random trials before it models the objective"),
    "unseeded": ListOf(Str(), default=[], doc="scenarios (as listed) in which a seed changes nothing (no noise, "
                       "no draw): flown once per trial, at the first seed, and counted once per seed"),
    "held_out": ListOf(Str(), default=[], doc="scenarios the tuned gains are judged on; never trained on"),
})


@dataclass
class Training:
    path: Path
    cfg: dict
    flights: list[Scenario]  # one per (scenario, seed), in that order; controller: the file's own
    labels: list[str]  # "<scenario name> seed <s>"
    held_out: list[Path]
    same: list[int] = field(default_factory=list)  # index of the first identical flight (flown once per trial)


def load_training(path: str | Path, overrides: list[str] = ()) -> Training:
    """Read a training file and build its flights; ScenarioError with a one-line message on bad input."""
    import numpy as np

    path = Path(path)
    text = scenario.read_text(path, "training")  # the scenario loader's checks: no FIFO, device, huge file
    root = scenario.compose(text, str(path))
    cfg = TRAIN.check(root, "", _Ctx(str(path), root.start_mark.line + 1))
    base = path.parent
    flights, labels = [], []
    for i, d in enumerate(cfg["draws"]):
        for o in d["only"]:
            if o not in cfg["scenarios"]:
                raise ScenarioError(f"{path}: draws[{i}].only: {o!r} is not one of the scenarios listed")
    for i, u in enumerate(cfg["unseeded"]):
        if u not in cfg["scenarios"]:
            raise ScenarioError(f"{path}: unseeded[{i}]: {u!r} is not one of the scenarios listed")
        if any(not d["only"] or u in d["only"] for d in cfg["draws"]):
            raise ScenarioError(f"{path}: unseeded[{i}]: a draw applies to {u!r}, so its seeds differ")
    same: list[int] = []
    for i, rel in enumerate(cfg["scenarios"]):
        sp = base / rel
        for n, s in enumerate(cfg["seeds"]):
            if rel in cfg["unseeded"] and n > 0:
                same.append(same[-1])
                flights.append(flights[-1])
                labels.append(f"{flights[-1].name} seed {s} (= seed {cfg['seeds'][0]})")
                continue
            rng = np.random.default_rng(s)  # the seed draws every sampled value, in the order declared
            values = [float(rng.uniform(*d["uniform"])) for d in cfg["draws"]]  # the same for every scenario
            sets = [f"seed={s}"] + [f"{d['key']}={v:.17g}" for d, v in zip(cfg["draws"], values)
                                    if not d["only"] or rel in d["only"]]
            sc = scenario.load(sp, sets + list(overrides))
            if rel in cfg["unseeded"] and any(sc.cfg["noise"][ax]["variance"] for ax in ("roll", "pitch", "yaw")):
                raise ScenarioError(f"{path}: unseeded: {rel!r} has measurement noise, which its seed draws")
            same.append(len(flights))
            flights.append(sc)
            labels.append(f"{sc.name} seed {s}")
    held = [base / h for h in cfg["held_out"]]
    t = Training(path, cfg, flights, labels, held)
    t.same = same
    check_disjoint(t, [scenario.load(h) for h in held])
    return t


def training_files(path: str | Path) -> set[Path]:
    """The training scenario files a training file names (resolved), without building its flights."""
    path = Path(path)
    root = scenario.compose(scenario.read_text(path, "training"), str(path))
    cfg = TRAIN.check(root, "", _Ctx(str(path), root.start_mark.line + 1))
    return {(path.parent / p).resolve() for p in cfg["scenarios"]}


_NOT_FLOWN = ("name", "description", "output", "assertions", "controller", "compare", "metrics")


def flown_key(sc: Scenario) -> str:
    """What a flight is, apart from the controller that flies it: everything that shapes the plant,
    the reference and the disturbances (the gains and the reporting keys left out)."""
    return json.dumps({k: v for k, v in sc.cfg.thaw().items() if k not in _NOT_FLOWN}, sort_keys=True, default=str)


def check_disjoint(training: Training, held_out: Iterable[Scenario]) -> None:
    """Training and held-out never overlap: no held-out scenario is a training file or flies a training flight."""
    train_files = {(training.path.parent / p).resolve() for p in training.cfg["scenarios"]}
    train_keys = {flown_key(sc): label for sc, label in zip(training.flights, training.labels)}
    for sc in held_out:
        if sc.path.resolve() in train_files:
            raise ScenarioError(f"{training.path}: held_out: {sc.path} is also a training scenario")
        if flown_key(sc) in train_keys:
            raise ScenarioError(f"{training.path}: held_out: {sc.path} flies the same flight as the training "
                                f"flight {train_keys[flown_key(sc)]}")


# --------------------------------------------------------------------------- the objective
def flight_cost(row: dict, cfg: dict) -> float:
    """The cost of one training flight (see the module docstring): RMSE after settle, or a failure penalty."""
    settle, onset, T = cfg["metrics"]["settle"], cfg["faults"]["onset"], cfg["duration"]
    band = cfg["metrics"]["lost_band"]
    if row.get("error"):
        return 2.0 * band
    lost = row["lost_time"]
    if not math.isinf(lost) or row.get("crashed"):
        t_fail = min(lost, row["crash_time"])
        return band * (1.0 + max(0.0, T - t_fail) / (T - settle))
    w_pre, w_post = max(0.0, min(onset, T) - settle), max(0.0, T - max(onset, settle))
    num = den = 0.0
    for w, r in ((w_pre, row["rmse_pre"]), (w_post, row["rmse_post"])):
        if w > 0.0 and not math.isnan(r):
            num += w * r * r
            den += w
    return math.sqrt(num / den) if den > 0.0 else 2.0 * band


# --------------------------------------------------------------------------- flying
class Runner:
    """Where the flights run: the sweep engines (`qsmc.engines`: a local process pool, or Ray).
    `fly_rows` is the one entry point; as a context manager it keeps the engine's workers for the study."""

    def __init__(self, engine: str = "local", jobs: int | None = None, address: str | None = None) -> None:
        if engine not in ENGINES:
            raise TuneError(f"--engine {engine}: expected one of {', '.join(ENGINES)}")
        self.engine, self.jobs, self.address = engine, jobs, address
        self._engine = None

    def __enter__(self) -> "Runner":
        return self

    def __exit__(self, *exc) -> None:
        if self._engine is not None:
            self._engine.close()
            self._engine = None

    def fly_rows(self, flights: list[Scenario]) -> list[dict]:
        """Fly each scenario's own controller; one row (`engines.measure`'s) per scenario, in the order given."""
        from . import engines

        if self._engine is None:
            try:
                self._engine = engines.make(self.engine, jobs=self.jobs, address=self.address)
            except ImportError as e:
                raise TuneError(f"--engine {self.engine}: {e}; pip install 'qsmc[cluster]'") from None
        specs = [engines.FlightSpec.of(sc) for sc in flights]
        where: dict[str, list[int]] = {}
        for i, spec in enumerate(specs):
            where.setdefault(spec.key, []).append(i)
        rows: list[dict | None] = [None] * len(specs)
        for spec, row in self._engine.run(specs):  # in the order they finish; equal keys fly alike
            rows[where[spec.key].pop(0)] = row
        return rows  # type: ignore[return-value]


# --------------------------------------------------------------------------- the search space
def search_space(kind: str) -> dict[str, tuple[float, float, bool]]:
    """{"block.gain": (low, high, log)} for every gain of `kind` the registry gives a search range."""
    return {f"{b}.{k}": (g.search[0], g.search[1], g.log) for b, gains in registry.get(kind).gains.items()
            for k, g in gains.items() if g.search is not None}


def with_gains(sc: Scenario, kind: str, gains: dict[str, float]) -> Scenario:
    """`sc` flown by `kind` with `gains` ({"block.gain": value}, inside the registry's valid ranges)."""
    fsc = scenario.for_controller(sc, kind)
    ctl = {k: dict(v) if hasattr(v, "items") else v for k, v in fsc.cfg["controller"].items()}
    for name, v in gains.items():
        b, k = name.split(".")
        g = registry.get(kind).gains[b][k]
        if not g.valid(v):
            raise ValueError(f"{kind}.{name} = {v!r} lies outside its valid range")
        ctl[b][k] = float(v)
    return dataclasses.replace(fsc, cfg=fsc.cfg.replace(controller=ctl))


def nest(gains: dict[str, float]) -> dict[str, dict[str, float]]:
    out: dict[str, dict[str, float]] = {}
    for name, v in gains.items():
        b, k = name.split(".")
        out.setdefault(b, {})[k] = v
    return out


# --------------------------------------------------------------------------- the study
@dataclass
class Result:
    kind: str
    best_value: float
    best_params: dict[str, float]
    best_number: int
    n_trials: int
    costs: list[float]  # the best trial's per-flight costs
    defaults_value: float | None = None
    wall: float = 0.0
    values: list[float] = field(default_factory=list)  # every trial's objective, by number
    overrides: list[str] = field(default_factory=list)  # the command line's --set, applied to every training flight


def _optuna():
    try:
        import optuna
    except ImportError:
        raise TuneError("qsmc tune needs Optuna: pip install 'qsmc[tune]'") from None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


@contextlib.contextmanager
def _storage_errors(db: Path, opening: bool) -> Iterator[dict]:
    """SQLite's and Optuna's storage errors as one line: while the study is opened (phase["opening"]) a bad
    --storage (not a study, unreadable: TuneError, exit 2); later a failed write (a full disk: OutputError,
    exit 3; every trial told before it is kept)."""
    from . import output

    phase = {"opening": opening}
    try:
        yield phase
    except Exception as e:  # noqa: BLE001 - only the storage's own errors are turned into a line
        mod = type(e).__module__ or ""
        cause = e.__cause__ or e.__context__
        if not (mod.startswith(("sqlalchemy", "sqlite3")) or type(e).__name__ == "StorageInternalError"):
            raise
        inner = getattr(e, "orig", None) or getattr(cause, "orig", None) or cause or e
        why = str(inner).strip().splitlines()[0] if str(inner).strip() else type(inner).__name__
        if phase["opening"] and "full" not in why and "space" not in why:
            raise TuneError(f"--storage {db}: cannot open the study: {why}") from None
        raise output.OutputError(f"{db}: cannot write the study: {why}; the trials finished before are kept") from None


@contextlib.contextmanager
def _locked(db: Path) -> Iterator[None]:
    """One process tunes a study at a time (a POSIX record lock on <db>.lock, released if it dies)."""
    lock = db.with_name(db.name + ".lock")
    try:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as e:
        raise TuneError(f"{db}: cannot create its lock file {lock}: {e.strerror or e}") from None
    try:
        try:
            fcntl.lockf(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise TuneError(f"{db}: another qsmc tune is running this study") from None
        yield
    finally:
        os.close(fd)


def _identity(kind: str, training: Training) -> dict:
    return {"kind": kind, "space": {k: list(v) for k, v in search_space(kind).items()},
            "flights": [flown_key(sc) for sc in training.flights], "labels": training.labels,
            "measured": [[sc.cfg["metrics"]["settle"], sc.cfg["metrics"]["lost_band"]] for sc in training.flights],
            "sampler_seed": training.cfg["sampler_seed"], "batch": training.cfg["batch"],
            "startup_trials": training.cfg["startup_trials"], "objective": OBJECTIVE_VERSION}


def sampler_for(optuna, seed: int, n_done: int, startup: int = 10):
    """The sampler that asks one batch: seeded from (sampler_seed, finished trials) alone."""
    import numpy as np

    s = int(np.random.SeedSequence([seed, n_done]).generate_state(1)[0])
    return optuna.samplers.TPESampler(seed=s, multivariate=True, constant_liar=True, n_startup_trials=startup)


DISCARDED = ("asked by a run killed before its batch was whole (between two asks, or while Optuna stored its "
             "parameters); the batch was asked again")


def _unfinished_batch(study, space: dict, states) -> list:
    """The RUNNING trials of a batch a killed run left unfinished, if it was never whole: some of its trials
    not asked, or one with only some of its parameters (Optuna commits one parameter at a time)."""
    every = study.get_trials(deepcopy=False)
    running = [t for t in every if t.state == states.RUNNING]
    first, size = study.user_attrs.get("batch", (None, None))
    partial = [t for t in running if set(t.params) != set(space)]
    if first is None:  # a study begun before batches were recorded
        return partial
    mine = [t for t in every if first <= t.number < first + size]
    if len(mine) < size or partial:
        return [t for t in mine if t.state == states.RUNNING] + [t for t in partial if t.number < first]
    return []


def tune(kind: str, training: Training, storage: Path, runner: Runner, trials: int | None = None,
         study_name: str | None = None, progress=None, opened=None) -> Result:
    """Run (or resume) the study of `kind` on `training` until `trials` trials have finished; `opened()` is
    called once the study is open and checked, before anything flies."""
    from . import output

    optuna = _optuna()
    registry.get(kind)
    space = search_space(kind)
    if not space:
        raise TuneError(f"controller {kind!r} declares no gain with a search range in the registry")
    trials = training.cfg["trials"] if trials is None else trials
    seed, batch = training.cfg["sampler_seed"], training.cfg["batch"]
    dists = {n: optuna.distributions.FloatDistribution(lo, hi, log=log) for n, (lo, hi, log) in space.items()}
    try:
        storage.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise TuneError(f"{storage}: cannot create the directory of the study: {e.strerror or e}") from None
    name = study_name or f"{kind}"
    t0 = time.perf_counter()
    with _locked(storage), _storage_errors(storage, opening=True) as phase:
        study = optuna.create_study(study_name=name, storage=f"sqlite:///{storage}", direction="minimize",
                                    load_if_exists=True)
        study.trials  # noqa: B018 - read it now: a file that is not a study fails here, as bad input
        phase["opening"] = False
        ident = _identity(kind, training)
        have = study.user_attrs.get("identity")
        if have is not None:
            have.setdefault("startup_trials", 10)  # studies begun before the key existed
        if have is None and study.trials:
            raise TuneError(f"{storage}: study {name!r} was not made by qsmc tune")
        if have is not None and have != json.loads(json.dumps(ident)):
            diff = [k for k in ident if json.loads(json.dumps(ident[k])) != have.get(k)]
            raise TuneError(f"{storage}: study {name!r} was made with other settings ({', '.join(diff)}); "
                            "give another --storage or --study")
        if have is None:
            study.set_user_attr("identity", ident)
        if opened is not None:
            opened()

        def evaluate(batch_trials: list) -> None:
            params = [{n: t.params[n] for n in space} for t in batch_trials]
            m = len(training.flights)
            same = training.same or list(range(m))
            own = [i for i in range(m) if same[i] == i]  # a flight that repeats another (e.g. a seed that
            flown = runner.fly_rows([with_gains(training.flights[i], kind, p) for p in params for i in own])
            rows = []  # changes nothing in it) is flown once and counted each time it is listed
            for j in range(len(params)):
                got = dict(zip(own, flown[j * len(own):(j + 1) * len(own)]))
                rows += [got[same[i]] for i in range(m)]
            for j, t in enumerate(batch_trials):
                costs = [flight_cost(r, sc.cfg) for r, sc in zip(rows[j * m:(j + 1) * m], training.flights)]
                value = sum(costs) / m
                number = t.number
                study._storage.set_trial_user_attr(t._trial_id, "costs", costs)
                errors = [r["error"] for r in rows[j * m:(j + 1) * m] if r.get("error")]
                if errors:
                    study._storage.set_trial_user_attr(t._trial_id, "errors", errors[:3])
                study.tell(number, value)
                if progress:
                    progress(number, value, study.best_value)

        states = optuna.trial.TrialState
        startup = training.cfg["startup_trials"]
        # A batch is asked whole or not at all: a killed run may leave one never whole (SIGKILL between two asks,
        # or while Optuna stored a trial's parameters, one commit each; Ctrl-C and SIGTERM wait for the batch's
        # asks). Its trials are marked FAIL, which the sampler never sees, and the batch is asked again from the
        # same sampler seed and the same finished trials: the same parameters as an uninterrupted study.
        for t in _unfinished_batch(study, space, states):
            study._storage.set_trial_user_attr(t._trial_id, "discarded", DISCARDED)
            study.tell(t.number, state=states.FAIL)
        stale = [t for t in study.get_trials(deepcopy=False) if t.state == states.RUNNING]
        if stale:  # a whole batch cut short while it flew: fly it again with the parameters it had drawn
            evaluate(sorted(stale, key=lambda t: t.number))
        while True:
            every = study.get_trials(deepcopy=False)
            done = len([t for t in every if t.state == states.COMPLETE])
            if done >= trials:
                break
            size = min(batch, trials - done)
            with output.signals_held():  # Ctrl-C or SIGTERM lands after the batch's last ask, never inside it
                study.set_user_attr("batch", [len(every), size])  # trial numbers [first, first + size)
                study.sampler = sampler_for(optuna, seed, done, startup)
                asked = [study.ask(dists) for _ in range(size)]
            evaluate(asked)
        done_trials = [t for t in study.get_trials(deepcopy=False) if t.state == states.COMPLETE]
        best = study.best_trial
        return Result(kind, best.value, {n: best.params[n] for n in space}, best.number, len(done_trials),
                      list(best.user_attrs.get("costs", [])), wall=time.perf_counter() - t0,
                      values=[t.value for t in sorted(done_trials, key=lambda t: t.number)])


def defaults_value(kind: str, training: Training, runner: Runner) -> tuple[float, list[float]]:
    """The objective of the gains `kind` flies today (the registered defaults; the scenario's own block
    when it is the training scenario's controller) on the same training flights: a reference, not a trial."""
    same = training.same or list(range(len(training.flights)))
    own = [i for i in range(len(same)) if same[i] == i]
    got = dict(zip(own, runner.fly_rows([scenario.for_controller(training.flights[i], kind) for i in own])))
    costs = [flight_cost(got[same[i]], sc.cfg) for i, sc in enumerate(training.flights)]
    return sum(costs) / len(costs), costs


# --------------------------------------------------------------------------- output
def _atomic_write(path: Path, text: str) -> None:
    from . import output

    path.parent.mkdir(parents=True, exist_ok=True)
    output.write_text(path, text)  # atomic: a failed or interrupted write leaves nothing under the name


def gains_yaml(kind: str, gains: dict[str, float], source: str, overrides: list[str] = ()) -> str:
    lines = [f"# Gains of {kind} chosen by qsmc tune; name this file in a scenario as",
             "#   controller: {kind: %s, gains_file: <this file>}   or   compare.gains.%s.gains_file" % (kind, kind),
             "# (relative to the scenario file). --set on a gain overrides the value here."]
    if overrides:
        lines.append("# Tuned on training flights changed by: " + _overrides_text(overrides))
    lines += [f"kind: {kind}", f"source: {json.dumps(source)}", "gains:"]
    for b, blk in nest(gains).items():
        lines.append(f"  {b}:")
        for k, v in blk.items():
            lines.append(f"    {k}: {v!r}")
    return "\n".join(lines) + "\n"


def write_outputs(res: Result, training: Training, out: Path, storage: Path) -> tuple[Path, Path]:
    import optuna

    sets = f" {_overrides_text(res.overrides)}" if res.overrides else ""
    src = (f"qsmc tune {_rel(training.path)} --controller {res.kind}{sets}: best of {res.n_trials} trials "
           f"(trial {res.best_number}), objective {res.best_value:.6g} m")
    _atomic_write(out, gains_yaml(res.kind, res.best_params, src, res.overrides))
    summary = {
        "controller": res.kind, "training_file": _rel(training.path), "training_flights": training.labels,
        "held_out": [_rel(h) for h in training.held_out],
        "objective": "mean over the training flights of RMSE |e_p| over t >= metrics.settle [m]; a flight that "
                     "crashes or loses control (|e_p| > metrics.lost_band) at t_fail costs "
                     "b * (1 + (T - t_fail) / (T - settle)) (qsmc/tune.py, flight_cost)",
        "objective_version": OBJECTIVE_VERSION,
        "sampler": f"optuna TPESampler(multivariate=True, constant_liar=True, "
                   f"n_startup_trials={training.cfg['startup_trials']}), "
                   "re-seeded from (sampler_seed, finished trials) before each batch",
        "optuna": optuna.__version__, "sampler_seed": training.cfg["sampler_seed"], "batch": training.cfg["batch"],
        "trials": res.n_trials, "best_trial": res.best_number, "best_value": res.best_value,
        "best_costs": dict(zip(training.labels, res.costs)),
        "overrides": list(res.overrides),
        "defaults_value": res.defaults_value,
        "beats_defaults": None if res.defaults_value is None else res.best_value <= res.defaults_value,
        "warning": loses_text(res) if res.defaults_value is not None and res.best_value > res.defaults_value else None,
        "gains": nest(res.best_params),
        "search_space": {k: {"low": lo, "high": hi, "log": log} for k, (lo, hi, log) in search_space(res.kind).items()},
        "trial_values": res.values, "storage": _rel(storage), "wall_time_s": round(res.wall, 1),
    }
    sp = out.with_name(out.stem + ".summary.json")
    _atomic_write(sp, json.dumps(summary, indent=1, allow_nan=True) + "\n")
    return out, sp


def _rel(p: Path) -> str:
    try:
        return os.path.relpath(p).replace(os.sep, "/")
    except ValueError:
        return str(p)


def _check_outputs(args, training: Training, kind: str) -> tuple[Path, Path, Path]:
    """The gains file, its summary and the study's storage, checked (and the gains file's folder made) before
    anything flies, as `qsmc run` checks its .rrd: a directory, a device or a FIFO under the name, a folder
    that cannot be made or written, a storage that is not a study, are one line (exit 2). (gains, summary, storage)."""
    from . import output

    out = Path(args.out) if args.out else Path("runs") / f"tune_{training.path.stem}" / f"{kind}.yaml"
    where = f"--out {args.out}" if args.out else str(out)
    summary = out.with_name(out.stem + ".summary.json")
    storage = Path(args.storage) if args.storage else out.with_suffix(".db")
    swhere = f"--storage {args.storage}" if args.storage else f"{storage} (the study)"

    def check_storage() -> None:
        if storage.is_dir():
            raise output.OutputError(f"{swhere}: is a directory; give a file such as {storage / (kind + '.db')}")
        if storage.exists() and not storage.is_file():
            raise output.OutputError(f"{swhere}: exists and is not a regular file")
        if storage.exists():  # a study that exists is opened as it is: is it one?
            with open(storage, "rb") as f:
                if f.read(16) not in (b"SQLite format 3\x00", b""):
                    raise output.OutputError(f"{swhere}: cannot open the study: file is not a database")
        elif storage.parent.is_dir():
            output.check_target(storage, swhere)

    try:
        if args.storage:
            check_storage()
        if not out.is_dir():  # its folder is made, as the default's is (mkdir replaces nothing)
            try:
                out.parent.mkdir(parents=True, exist_ok=True)
            except OSError as e:
                raise output.OutputError(f"{where}: cannot create the output directory {out.parent}: "
                                         f"{e.strerror}") from None
        output.check_target(out, where, example=str(out / f"{kind}.yaml"))
        output.check_target(summary, f"{where}: its summary {summary}")
        check_storage()
    except output.OutputError as e:
        raise TuneError(str(e)) from None
    return out, summary, storage


def _overrides_text(overrides) -> str:
    return " ".join(f"--set {o}" for o in overrides)


def main_tune(args) -> int:
    """`qsmc tune` (cli.py parses the arguments)."""
    training = load_training(args.train, args.overrides)
    kind = args.controller
    try:
        registry.get(kind)
    except KeyError as e:
        raise TuneError(f"--controller {kind}: {e.args[0]}") from None
    if args.trials is not None and args.trials < 1:
        raise TuneError(f"--trials {args.trials}: must be at least 1")
    if args.jobs is not None and args.jobs < 1:
        raise TuneError(f"--jobs {args.jobs}: must be at least 1")
    if args.address is not None and args.engine != "ray":
        raise TuneError("--address is for --engine ray")
    out, _, storage = _check_outputs(args, training, kind)
    trials = args.trials or training.cfg["trials"]
    sets = f", with {_overrides_text(args.overrides)}" if args.overrides else ""

    def opened() -> None:
        print(f"qsmc tune: {kind} on {len(training.flights)} training flights{sets}, {trials} trials, "
              f"study {storage}", file=sys.stderr)
        from . import sim  # which loop each training flight flies, and why (the kernel's reason)

        why = [sim.python_loop_reason(scenario.for_controller(sc, kind)) for sc in training.flights]
        for line in sim.loop_lines([(kind, "compiled" if w is None else "python") for w in why],
                                   lambda k: next(w for w in why if w is not None)):
            print(line, file=sys.stderr)

    def progress(n: int, v: float, best: float) -> None:
        print(f"  trial {n:4d}  objective {v:.5g}  best {best:.5g}", file=sys.stderr, flush=True)

    with Runner(args.engine, args.jobs, args.address) as runner:
        res = tune(kind, training, storage, runner, trials, args.study, None if args.quiet else progress, opened)
        res.defaults_value, _ = defaults_value(kind, training, runner)
    res.overrides = list(args.overrides)
    paths = write_outputs(res, training, out, storage)
    print(f"best: trial {res.best_number}, objective {res.best_value:.6g} m (today's gains: "
          f"{res.defaults_value:.6g} m)")
    for b, blk in nest(res.best_params).items():
        print(f"  {b}: " + ", ".join(f"{k}={v:.4g}" for k, v in blk.items()))
    for p in paths:
        print(f"wrote {p}")
    if res.best_value > res.defaults_value:
        print(f"qsmc tune: warning: {loses_text(res)}", file=sys.stderr)
    return 0


def loses_text(res: Result) -> str:
    """What the warning says when the tuned gains score worse than today's on the training flights."""
    d = res.best_value - res.defaults_value
    pct = 100.0 * d / res.defaults_value if res.defaults_value > 0 else math.inf
    return (f"the tuned gains lose to today's gains on the training flights: objective {res.best_value:.6g} m "
            f"against {res.defaults_value:.6g} m, {d:.3g} m ({pct:.1f} %) worse; the best of {res.n_trials} "
            "trials is written anyway (give more --trials, or keep today's gains)")
