"""What ``qsmc tune`` tunes on: the training file and its flights, the objective of one flight, where the flights
run (`Runner`, the sweep engines) and the gains a controller lets it search (the registry's ``search`` ranges).

`tune` (the study) and `tune_output` (the gains file and its provenance) build on it; docs/tuning.md.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Iterable

import annotated_types as at
from pydantic import Field

from . import scenario, sections
from .controllers import registry
from .scenario import Scenario, ScenarioError
from .scenario.validating import to_data, validate
from .sections import Int, Section, Str, Vec2

OBJECTIVE_VERSION = 1  # part of a study's identity: change it when `flight_cost` changes meaning
ENGINES = ("local", "ray")


class TuneError(Exception):
    """A problem with the tuning request; the message is one line."""


class TrainDrawConfig(Section):
    """A value drawn per seed (uniform), applied as a ``--set`` override."""

    key: Str = sections.key(doc="a --set key path")
    uniform: Vec2 = sections.key(doc="[low, high]")
    only: tuple[Str, ...] = sections.key((), "the scenarios (as listed) it applies to; [] = all")


class TrainConfig(Section):
    """A training file (`load_training(...).cfg`)."""

    NULL_IS_EMPTY = ("scenarios", "seeds")
    scenarios: Annotated[tuple[Str, ...], at.MinLen(1)] = sections.key(doc="training scenarios, relative to this file")
    seeds: Annotated[tuple[Annotated[Int, Field(ge=0)], ...], at.MinLen(1)] = sections.key(
        doc="each scenario flies once per seed")
    draws: tuple[TrainDrawConfig, ...] = sections.key((), "values drawn per seed (uniform), applied as --set overrides")
    trials: Int = sections.key(40, "the budget: finished trials", ge=1)
    sampler_seed: Int = sections.key(0, ge=0)
    batch: Int = sections.key(4, "trials asked at once and flown in parallel", ge=1)
    startup_trials: Int = sections.key(10, "TPE's random trials before it models the objective", ge=1)
    unseeded: tuple[Str, ...] = sections.key((), "scenarios (as listed) in which a seed changes nothing (no noise, no "
                                      "draw): flown once per trial, at the first seed, and counted once per seed")
    held_out: tuple[Str, ...] = sections.key((), "scenarios the tuned gains are judged on; never trained on")


TRAIN = TrainConfig


def _read(path: Path) -> TrainConfig:
    """The checked training file at `path` (a one-line ScenarioError on bad input)."""
    text = scenario.read_text(path, "training")  # the scenario loader's checks: no FIFO, device, huge file
    root = scenario.compose(text, str(path))
    return validate(TrainConfig, to_data(root, str(path)), root, str(path))


@dataclass
class Training:
    path: Path
    cfg: TrainConfig
    flights: list[Scenario]  # one per (scenario, seed), in that order; controller: the file's own
    labels: list[str]  # "<scenario name> seed <s>"
    held_out: list[Path]
    same: list[int] = field(default_factory=list)  # index of the first identical flight (flown once per trial)


def load_training(path: str | Path, overrides: list[str] = ()) -> Training:
    """Read a training file and build its flights; ScenarioError with a one-line message on bad input."""
    import numpy as np

    path = Path(path)
    cfg = _read(path)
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
    cfg = _read(path)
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
