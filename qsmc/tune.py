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

This module runs the study (`tune`) and the command (`main_tune`); the training set, the objective and the
search space are in `tune_training`, the gains file and its provenance in `tune_output` (names re-exported).
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import sys
import time
from pathlib import Path
from typing import Iterator

from . import scenario
from .controllers import registry
from .tune_output import (  # noqa: F401  (tune.write_outputs, tune.Result, ... as before the split)
    Result, _atomic_write, _check_outputs, _overrides_text, _rel, gains_yaml, loses_text, write_outputs,
)
from .tune_training import (  # noqa: F401  (tune.load_training, tune.Runner, tune.TuneError, ... as before the split)
    ENGINES, OBJECTIVE_VERSION, TRAIN, _NOT_FLOWN, Runner, Training, TuneError, check_disjoint, flight_cost,
    flown_key, load_training, nest, search_space, training_files, with_gains,
)


# --------------------------------------------------------------------------- the study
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

        why = [sim.loop_of(scenario.for_controller(sc, kind)) for sc in training.flights]
        for line in sim.loop_lines([(kind, loop) for loop, _ in why],
                                   lambda k: next(note for _, note in why if note)):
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
