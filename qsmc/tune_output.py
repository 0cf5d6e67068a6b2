"""What ``qsmc tune`` writes and how it says where it came from: the study's `Result`, the gains file a scenario
names (``gains_file``), its ``.summary.json`` (the training flights, every --set, the sampler and Optuna, the
objective against today's gains), and the checks of those files before anything flies.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

from .tune_training import OBJECTIVE_VERSION, Training, TuneError, nest, search_space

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


def loses_text(res: Result) -> str:
    """What the warning says when the tuned gains score worse than today's on the training flights."""
    d = res.best_value - res.defaults_value
    pct = 100.0 * d / res.defaults_value if res.defaults_value > 0 else math.inf
    return (f"the tuned gains lose to today's gains on the training flights: objective {res.best_value:.6g} m "
            f"against {res.defaults_value:.6g} m, {d:.3g} m ({pct:.1f} %) worse; the best of {res.n_trials} "
            "trials is written anyway (give more --trials, or keep today's gains)")
