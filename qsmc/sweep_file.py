"""A sweep file's keys (``qsmc sweep``, docs/sweeps.md) as pydantic models, and its values as ``--set`` text.

`SweepConfig` is the file; its ``random.draws`` are `Draws` ({key path: one distribution}), also the environments'
per-episode draws (`DrawsConfig`, qsmc.envs). Every key path (``set:``, ``grid:``, ``random.draws``, an assertion's
``where:``) is checked against the scenario's models (`_key_problem`), and every value is plain YAML data. The
models are validated through the scenario's error adapter (`scenario.validating.validate`), so that each problem
is one line at its YAML node: ``file:line:col: key.path: message``. `sweep.load` reads a file with them.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Annotated, Any, Literal, Union

import annotated_types as at
from pydantic import AfterValidator, Field, PlainValidator, RootModel, TypeAdapter, model_validator
from pydantic_core import PydanticCustomError

from . import scenario as scn
from . import sections
from .controllers import KINDS
from .scenario import ScenarioError, _parse_set
from .sections import Float, Int, Section, Str, Vec2

STATS = ("success_rate", "success_low", "success_high", "failure_rate", "crash_rate", "lost_rate", "median", "p90")


# --------------------------------------------------------------------------- the file's models
# pydantic models, validated through the scenario's adapter (scenario/validating.py): every error is one line at
# its YAML node. A key path's checks (`_key_problem`) and a grid's values raise at the key or value they are about.
def _expected(what: str) -> PydanticCustomError:
    """A value of the wrong shape: "expected <what>, got <the value as written>"."""
    return PydanticCustomError("expected", "expected {what}", {"what": what})


# keys a sweep sets otherwise (its rows have columns of these names): refused in set:, grid: and random.draws
NOT_AXES = {
    "seed": "use the sweep's seeds: for this key",
    "controller.kind": "use the sweep's controllers: for this key",
    "controller": "the whole controller block is not an axis (its kind is the sweep's controllers:); "
                  "sweep its gains one key at a time, e.g. controller.attitude.K",
}


def _check_path(parts: list, key: str) -> None:
    """Raise the scenario's own one-line error if `key` is not a key path of the scenario schema (any list
    item: whether item [n] exists is checked per flight, against the scenario it edits)."""
    scn.schema_at(parts, f"--set {key}=")


def _strip_label(msg: str, label: str) -> str:
    return msg[len(label) + 2:] if msg.startswith(label + ": ") else msg


def _key_problem(key: str, seen: dict[str, str]) -> PydanticCustomError | None:
    """What is wrong with `key` as a key path of this mapping (None: nothing; `seen`: the paths above it)."""
    if key != key.strip():  # 'faults.onset ' would be another key of this mapping, yet the same path
        return sections.rule("the key has spaces around it; write it without them", at_key=True)
    try:
        parts, _ = _parse_set(f"{key}=")
        _check_path(parts, key)
    except ScenarioError as e:
        msg = _strip_label(_strip_label(str(e), f"--set {key}=0"), f"--set {key}=")
        return sections.rule(msg, at_key=True, name_up=int(msg.startswith(key)))  # "faults.onsett: no such key"
    norm = ".".join(map(str, parts))
    if norm in NOT_AXES:
        return sections.rule(NOT_AXES[norm], at_key=True)
    if norm in seen:
        return sections.rule(f"the same key path as {seen[norm]!r} above", at_key=True)
    seen[norm] = key
    return None


def paths(item: Any) -> Any:
    """A mapping from ``--set`` key paths (checked against the scenario's models) to values of `item`; null is {}."""
    values = TypeAdapter(dict[str, item])

    def check(value: Any) -> dict[str, Any]:
        if value is None:
            return {}
        if not isinstance(value, dict):
            raise _expected("a mapping of scenario key paths")
        seen: dict[str, str] = {}
        keys = list(value)
        for i, key in enumerate(keys):
            problem = _key_problem(key, seen)
            if problem is not None:
                values.validate_python({k: value[k] for k in keys[:i]})  # a value above the key fails first
                raise sections.error_at((key,), problem, key)
        return values.validate_python(value)

    return Annotated[dict[str, item], PlainValidator(check)]


def _grid(value: Any) -> list[Any]:
    """A grid axis: a non-empty list of values, none listed twice (1 and 1.0 are the same value)."""
    if not isinstance(value, list):
        raise _expected("a non-empty list of values")
    if not value:
        raise sections.rule("expected a non-empty list of values, got an empty list")
    seen = set()
    for i, x in enumerate(value):
        text = yaml_text(float(x) if isinstance(x, int) and not isinstance(x, bool) else x)
        if text in seen:
            raise sections.error_at((i,), sections.rule(f"the value {yaml_text(x)} is listed twice", name_up=1), x)
        seen.add(text)
    return value


Grid = Annotated[list, PlainValidator(_grid)]


# ----- distributions (random.draws; also the per-episode draws of the environments, qsmc.envs)
def _low_below_high(v: tuple) -> tuple:
    if not v[0] < v[1]:
        raise sections.rule(f"expected [low, high] with low < high, got [{v[0]:g}, {v[1]:g}]")
    return v


def _low_to_high(v: tuple) -> tuple:
    if not v[0] <= v[1]:
        raise sections.rule(f"expected [low, high] with low <= high, got [{v[0]}, {v[1]}]")
    return v


class UniformDraw(Section):
    uniform: Annotated[Vec2, AfterValidator(_low_below_high)] = sections.key(doc="[low, high)")


class IntegerDraw(Section):
    integer: Annotated[tuple[Int, ...], at.Len(2, 2), AfterValidator(_low_to_high)] = sections.key(
        doc="[low, high], both in")


class NormalConfig(Section):
    mean: Float = sections.key()
    std: Float = sections.key(gt=0.0)
    min: Float | None = sections.key(None, "the draw is clipped to it")
    max: Float | None = sections.key(None, "the draw is clipped to it")

    @model_validator(mode="after")
    def _ordered(self) -> "NormalConfig":
        if self.min is not None and self.max is not None and not self.min < self.max:
            raise sections.rule("min must be below max")
        return self


class NormalDraw(Section):
    normal: NormalConfig = sections.key()


class ChoiceDraw(Section):
    NULL_IS_EMPTY = ("choice",)
    choice: Annotated[tuple[Any, ...], at.MinLen(1)] = sections.key(doc="values, each drawn as often")


@dataclass(frozen=True)
class Draw:
    kind: str  # uniform, normal, integer, choice
    args: Any  # uniform, integer: (low, high); normal: its NormalConfig; choice: the values


DISTRIBUTIONS: dict[str, type[Section]] = {"uniform": UniformDraw, "integer": IntegerDraw, "normal": NormalDraw,
                                           "choice": ChoiceDraw}


def _distribution(value: Any) -> Draw:
    if not isinstance(value, dict) or len(value) != 1:
        raise sections.rule(f"expected a mapping with exactly one of: {', '.join(DISTRIBUTIONS)}")
    (kind, _), = value.items()
    if kind not in DISTRIBUTIONS:
        raise sections.error_at((), PydanticCustomError("choice", "unknown value {value!r}", {
            "value": kind, "choices": tuple(DISTRIBUTIONS), "at_key": True}), kind)
    return Draw(kind, DISTRIBUTIONS[kind].model_validate(value)[kind])


Distribution = Annotated[Union[UniformDraw, IntegerDraw, NormalDraw, ChoiceDraw], PlainValidator(_distribution)]
Draws = paths(Distribution)
Values = paths(Any)  # set:, assertions' where:
GridAxes = paths(Grid)


class DrawsConfig(RootModel[Draws]):
    """A file (or mapping) of draws only: the environments' per-episode draws (qsmc.envs)."""


# ----- the sweep file
class SeedRange(Section):
    start: Int = sections.key(0, ge=0)
    count: Int = sections.key(ge=1, le=100_000)


_SEED_LIST = TypeAdapter(Annotated[tuple[Annotated[Int, Field(ge=0)], ...], at.MinLen(1)])


def _seeds(value: Any) -> list[int]:
    """A list of seeds, or {start, count}."""
    if isinstance(value, dict):
        r = SeedRange.model_validate(value)
        return list(range(r.start, r.start + r.count))
    seeds = list(_SEED_LIST.validate_python([] if value is None else value))
    if len(set(seeds)) != len(seeds):
        raise sections.rule("a seed is listed twice")
    return seeds


class AssertionConfig(Section):
    controller: Literal[KINDS + ("each",)] = sections.key(doc="the controller, or each flown controller in turn")
    stat: Literal[STATS] = sections.key(doc="success_low/high: the 95 % Wilson interval's bounds")
    metric: Str | None = sections.key(None, "for median and p90: a row metric")
    at_least: Float | None = sections.key(None)
    at_most: Float | None = sections.key(None)
    where: Values = sections.key({}, "only the flights whose axis has this value (or one of a list of values)")


class FigureConfig(Section):
    x: Str = sections.key(doc="a grid axis")
    y: Str | None = sections.key(None, "a second grid axis: a heat map; else a line")
    stat: Literal["failure_rate", "crash_rate", "lost_rate", "success_rate"] = sections.key("failure_rate")


class RandomConfig(Section):
    samples: Int = sections.key(1, ge=1, le=1_000_000)
    seed: Int = sections.key(0, ge=0)
    draws: Draws = sections.key({})


class SummaryConfig(Section):
    metrics: tuple[Str, ...] = sections.key(("rmse_post", "max_post", "recovery_time"),
                                   "the metrics summary.md shows (summary.csv has all)")
    bins: Int = sections.key(5, "random axes are summarized in this many bins", ge=1, le=100)


class WorstConfig(Section):
    k: Int = sections.key(3, ge=0, le=100)
    by: Str = sections.key("max_post")


NAME_WHAT = "a name of letters, digits, '_', '-' and '.'"


class SweepConfig(Section):
    """A sweep file (`sweep.load(...).cfg`)."""

    NULL_IS_EMPTY = ("controllers", "figures")
    name: Annotated[Str, Field(pattern=sections.NAME_PATTERN)] | None = sections.key(
        None, "defaults to the file name", json_schema_extra={"pattern_what": NAME_WHAT})
    description: Str = sections.key("")
    scenario: Str = sections.key(doc="the base scenario, relative to this file")
    controllers: Annotated[tuple[Literal[KINDS], ...], at.MinLen(1)] = sections.key(
        None, "default: the base scenario's compare.controllers")
    set: Values = sections.key({}, "overrides of the base scenario for every flight")
    seeds: Annotated[Union[SeedRange, tuple[Int, ...]], PlainValidator(_seeds)] = sections.key(
        None, "default: the base scenario's seed")
    grid: GridAxes = sections.key({}, "axes: every combination of their values is flown")
    random: RandomConfig = sections.key(RandomConfig)
    summary: SummaryConfig = sections.key(SummaryConfig)
    figures: tuple[FigureConfig, ...] = sections.key(None, "default: one per grid axis")
    worst: WorstConfig = sections.key(WorstConfig)
    assertions: tuple[AssertionConfig, ...] = sections.key(())


# --------------------------------------------------------------------------- values as overrides
def yaml_text(v: Any) -> str:
    """`v` as YAML flow text that the scenario loader reads back as exactly `v` (floats round-trip)."""
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return ".nan"
        if math.isinf(v):
            return ".inf" if v > 0 else "-.inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(yaml_text(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))}: {yaml_text(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {type(v).__name__} as YAML")
