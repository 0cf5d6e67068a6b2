"""Sweep files (``qsmc sweep``): a base scenario, the controllers, and axes over any scenario key.

Every axis is a ``--set`` path (``faults.rotor_speed[0].delta``) and each of its values becomes exactly
the override ``--set path=value`` of `scenario.load`, so any scenario key can be swept and every value is
checked as a scenario value would be. The file itself is checked with the scenario schema's machinery:
every problem is one line naming the file, line, column and key, and nothing is flown.

Flights: every grid point (the product of the ``grid`` axes, in file order, the last fastest) × every
random sample × every seed × every controller. Random samples are drawn here, before anything flies,
from one stream per axis keyed by (``random.seed``, the axis path): the same file gives the same
values, and raising ``samples`` keeps the first ones.
"""

from __future__ import annotations

import itertools
import json
import math
import re
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from . import scenario as scn
from .controllers import KINDS
from .scenario import ScenarioError, _parse_set
from .spec import ListOf, Loc, Map, Num, Spec, Str, Vec, _Ctx, _fail, _join, _loc, _show

STATS = ("success_rate", "success_low", "success_high", "failure_rate", "crash_rate", "lost_rate", "median", "p90")


# --------------------------------------------------------------------------- schema pieces
class AnyValue(Spec):
    """Any YAML value; kept as its node (for error locations) and its safe Python value."""

    what = "a value"

    def __init__(self, default: Any = scn.MISSING) -> None:
        self.default = default

    def check(self, node, path, ctx):
        return Value(node, ctx.loader.construct_object(node, deep=True), _loc(node, ctx.file))


@dataclass(frozen=True)
class Value:
    node: Node = field(repr=False, compare=False)
    value: Any
    loc: Loc = field(compare=False)


class Paths(Spec):
    """A mapping from ``--set`` key paths (checked against the scenario schema) to values of `item`."""

    what = "a mapping"

    def __init__(self, item: Spec, doc: str = "") -> None:
        self.item, self.default, self.doc = item, {}, doc

    def check(self, node, path, ctx):
        if scn._is_null(node):
            return {}
        if not isinstance(node, MappingNode):
            raise _fail(_loc(node, ctx.file), path, f"expected a mapping of scenario key paths, got {_show(node)}")
        out: dict[str, tuple[Loc, Any]] = {}
        seen: dict[str, str] = {}
        for knode, vnode in node.value:
            if not isinstance(knode, ScalarNode) or knode.tag != "tag:yaml.org,2002:str":
                raise _fail(_loc(knode, ctx.file), path, "keys must be scenario key paths like faults.onset")
            key = knode.value
            kpath = _join(path, key)
            if key != key.strip():  # 'faults.onset ' would be another key of this mapping, yet the same path
                raise _fail(_loc(knode, ctx.file), kpath, "the key has spaces around it; write it without them")
            try:
                parts, _ = _parse_set(f"{key}=")
                _check_path(parts, key)
            except ScenarioError as e:
                msg = _strip_label(_strip_label(str(e), f"--set {key}=0"), f"--set {key}=")
                raise _fail(_loc(knode, ctx.file), kpath if not msg.startswith(key) else path, msg) from None
            norm = ".".join(map(str, parts))
            if norm in NOT_AXES:
                raise _fail(_loc(knode, ctx.file), kpath, NOT_AXES[norm])
            if norm in seen:
                raise _fail(_loc(knode, ctx.file), kpath, f"the same key path as {seen[norm]!r} above")
            seen[norm] = key
            out[key] = (_loc(knode, ctx.file), self.item.check(vnode, kpath, ctx))
        return out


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


class Grid(Spec):
    """A non-empty list of values."""

    what = "a list"

    def check(self, node, path, ctx):
        if not isinstance(node, SequenceNode) or not node.value:
            raise _fail(_loc(node, ctx.file), path, f"expected a non-empty list of values, got "
                        f"{'an empty list' if isinstance(node, SequenceNode) else _show(node)}")
        values = [AnyValue().check(c, _join(path, i), ctx) for i, c in enumerate(node.value)]
        seen = set()
        for v in values:
            x = v.value
            text = yaml_text(float(x) if isinstance(x, int) and not isinstance(x, bool) else x)
            if text in seen:
                raise _fail(v.loc, path, f"the value {yaml_text(x)} is listed twice")
            seen.add(text)
        return values


class OneOf(Spec):
    """A mapping with exactly one of `parts` (a distribution)."""

    what = "a mapping"

    def __init__(self, parts: dict[str, Spec]) -> None:
        self.parts, self.default = parts, scn.MISSING

    def check(self, node, path, ctx):
        if not isinstance(node, MappingNode) or len(node.value) != 1:
            raise _fail(_loc(node, ctx.file), path, f"expected a mapping with exactly one of: {', '.join(self.parts)}")
        knode, vnode = node.value[0]
        kind = Str(choices=tuple(self.parts)).check(knode, path, ctx)
        sub = _join(path, kind)
        v = self.parts[kind].check(vnode, sub, ctx)
        loc = _loc(vnode, ctx.file)
        if kind == "uniform" and not v[0] < v[1]:
            raise _fail(loc, sub, f"expected [low, high] with low < high, got [{v[0]:g}, {v[1]:g}]")
        if kind == "integer" and not v[0] <= v[1]:
            raise _fail(loc, sub, f"expected [low, high] with low <= high, got [{v[0]}, {v[1]}]")
        if kind == "normal" and v["min"] is not None and v["max"] is not None and not v["min"] < v["max"]:
            raise _fail(loc, sub, "min must be below max")
        return Draw(kind, v, loc)


@dataclass(frozen=True)
class Draw:
    kind: str  # uniform, normal, integer, choice
    args: Any
    loc: Loc


class Seeds(Spec):
    """A list of seeds, or {start, count}."""

    what = "a list of seeds"
    default = None

    def check(self, node, path, ctx):
        if isinstance(node, MappingNode):
            m = Map({"start": Num(0, integer=True, ge=0), "count": Num(integer=True, ge=1, le=100_000)})
            v = m.check(node, path, ctx)
            return list(range(v["start"], v["start"] + v["count"]))
        seeds = ListOf(Num(integer=True, ge=0), min_len=1).check(node, path, ctx)
        if len(set(seeds)) != len(seeds):
            raise _fail(_loc(node, ctx.file), path, "a seed is listed twice")
        return seeds


ASSERTION = Map({
    "controller": Str(choices=KINDS + ("each",), doc="the controller, or each flown controller in turn"),
    "stat": Str(choices=STATS, doc="success_low/high: the 95 % Wilson interval's bounds"),
    "metric": Str(None, nullable=True, doc="for median and p90: a row metric"),
    "at_least": Num(None, nullable=True), "at_most": Num(None, nullable=True),
    "where": Paths(AnyValue(), doc="only the flights whose axis has this value (or one of a list of values)"),
}, default_ok=False)

FIGURE = Map({
    "x": Str(doc="a grid axis"), "y": Str(None, nullable=True, doc="a second grid axis: a heat map; else a line"),
    "stat": Str("failure_rate", choices=("failure_rate", "crash_rate", "lost_rate", "success_rate")),
}, default_ok=False)

# random.draws: {key path: one distribution}; also the per-episode fault draws of the environments (qsmc.envs)
DRAWS = Paths(OneOf({
    "uniform": Vec(2), "integer": Vec(2, elem=Num(integer=True)),
    "normal": Map({"mean": Num(), "std": Num(gt=0.0), "min": Num(None, nullable=True),
                   "max": Num(None, nullable=True)}),
    "choice": ListOf(AnyValue(), min_len=1)}))

SWEEP = Map({
    "name": Str(None, nullable=True, pattern=(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,99}", "a name of letters, digits, "
                                              "'_', '-' and '.'"), doc="defaults to the file name"),
    "description": Str(""),
    "scenario": Str(doc="the base scenario, relative to this file"),
    "controllers": ListOf(Str(choices=KINDS), default=None, min_len=1,
                          doc="default: the base scenario's compare.controllers"),
    "set": Paths(AnyValue(), doc="overrides of the base scenario for every flight"),
    "seeds": Seeds(),
    "grid": Paths(Grid(), doc="axes: every combination of their values is flown"),
    "random": Map({
        "samples": Num(1, integer=True, ge=1, le=1_000_000),
        "seed": Num(0, integer=True, ge=0),
        "draws": DRAWS,
    }),
    "summary": Map({
        "metrics": ListOf(Str(), default=["rmse_post", "max_post", "recovery_time"],
                          doc="the metrics summary.md shows (summary.csv has all)"),
        "bins": Num(5, integer=True, ge=1, le=100, doc="random axes are summarized in this many bins"),
    }),
    "figures": ListOf(FIGURE, default=None),
    "worst": Map({"k": Num(3, integer=True, ge=0, le=100), "by": Str("max_post")}),
    "assertions": ListOf(ASSERTION, default=[]),
})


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


# --------------------------------------------------------------------------- random draws
def _uniforms(seed: int, path: str, n: int) -> list[tuple[float, float]]:
    """n pairs of uniforms in [0, 1) from the stream of (seed, path): PCG64's raw output, which NumPy
    keeps stable across versions (its Generator methods may change), turned into doubles here."""
    import numpy as np

    ss = np.random.SeedSequence([seed, zlib.crc32(path.encode())])
    raw = np.random.PCG64(ss).random_raw(2 * n)
    u = (raw >> np.uint64(11)).astype(float) * 2.0**-53
    return [(float(u[2 * i]), float(u[2 * i + 1])) for i in range(n)]


def draw_values(d: Draw, seed: int, path: str, n: int) -> list[Any]:
    out = []
    for u1, u2 in _uniforms(seed, path, n):
        if d.kind == "uniform":
            lo, hi = d.args
            out.append(lo + (hi - lo) * u1)
        elif d.kind == "integer":
            lo, hi = d.args
            out.append(lo + min(int(u1 * (hi - lo + 1)), hi - lo))
        elif d.kind == "choice":
            out.append(d.args[min(int(u1 * len(d.args)), len(d.args) - 1)].value)
        else:  # normal by Box-Muller, clipped to [min, max]
            a = d.args
            x = a["mean"] + a["std"] * math.sqrt(-2.0 * math.log(1.0 - u1)) * math.cos(2.0 * math.pi * u2)
            if a["min"] is not None:
                x = max(x, a["min"])
            if a["max"] is not None:
                x = min(x, a["max"])
            out.append(x)
    return out


# --------------------------------------------------------------------------- the sweep
@dataclass
class Axis:
    path: str
    kind: str  # "grid" or "random"
    values: list[Any]  # grid: its values; random: one per sample
    loc: Loc
    draw: Draw | None = None
    locs: list[Loc] = field(default_factory=list)  # grid: where each value is


@dataclass
class Flight:
    """One flight of a sweep: where it sits (axis values, seed, controller) and what flies."""

    index: int
    controller: str
    seed: int
    point: dict[str, Any]  # axis path -> value
    overrides: list[str]  # --set items on the base scenario, in order (without --controller)
    spec: Any = None  # engines.FlightSpec, once resolved


@dataclass
class Sweep:
    path: Path
    name: str
    text: str
    cfg: dict
    base_path: Path
    base_text: str
    base: Any  # composed base scenario
    fixed: list[str]  # overrides for every flight: the file's set:, then the command line's --set
    axes: list[Axis]
    seeds: list[int]
    controllers: list[str]
    labels: dict[str, tuple[Loc, str]] = field(default_factory=dict)  # --set label -> (where, what)

    @property
    def grid_axes(self) -> list[Axis]:
        return [a for a in self.axes if a.kind == "grid"]

    def flights(self) -> list[Flight]:
        grid = self.grid_axes
        rand = [a for a in self.axes if a.kind == "random"]
        n_samples = len(rand[0].values) if rand else 1
        out: list[Flight] = []
        for combo in itertools.product(*(range(len(a.values)) for a in grid)):
            for s in range(n_samples):
                point = {a.path: a.values[i] for a, i in zip(grid, combo)}
                point.update({a.path: a.values[s] for a in rand})
                sets = [f"{p}={yaml_text(v)}" for p, v in point.items()]
                for seed in self.seeds:
                    for kind in self.controllers:
                        out.append(Flight(len(out), kind, seed, point, [*self.fixed, *sets, f"seed={seed}"]))
        return out

    def resolve(self, flights: list[Flight]) -> None:
        """Check every flight's scenario (raises a one-line ScenarioError at the sweep file) and key it."""
        from . import engines

        base = scn.apply_overrides(self.base, self.fixed)  # the fixed overrides once, not per flight
        cache: dict[tuple[str, ...], Any] = {}
        n = len(self.fixed)
        for f in flights:
            key = tuple(f.overrides[n:])
            sc = cache.get(key)
            if sc is None:
                cache.clear()  # flights differing only in the controller come in a row
                sc = cache[key] = self.scenario(f.overrides[n:], f, base)
            f.spec = engines.FlightSpec.of(sc, f.controller)

    def scenario(self, overrides: list[str], flight: Flight | None = None, base: Any = None) -> scn.Scenario:
        """The base scenario with `overrides` (on `base`, the base already overridden, if given); a problem is a
        one-line ScenarioError at the sweep file's line that caused it."""
        try:
            if base is None:
                return scn.resolve(self.base, self.base_text, str(self.base_path), overrides, self.base_path)
            return scn.resolve(base, self.base_text, str(self.base_path), overrides, self.base_path,
                               applied=tuple(self.fixed))
        except ScenarioError as e:
            msg = str(e)
            for label, (loc, what) in self.labels.items():
                if msg.startswith(label + ": "):
                    raise ScenarioError(f"{loc}: {what}: {msg[len(label) + 2:]}") from None
            where = f"{self.path}: flight {flight.index} ({describe(flight.point)})" if flight else str(self.path)
            raise ScenarioError(f"{where}: {msg}") from None


def describe(point: dict[str, Any]) -> str:
    return ", ".join(f"{k} = {yaml_text(v)}" for k, v in point.items()) or "the base scenario"


MAX_FLIGHTS = 20_000  # flights per sweep file: its flights are built and checked up front (~5-12 ms each)
_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,99}")


def load(path: str | Path, overrides: list[str] = ()) -> Sweep:
    """Read and check a sweep file; `overrides` (--set) change the base scenario of every flight."""
    path = Path(path)
    file = str(path)
    text = scn.read_text(path, "sweep")
    root = scn.compose(text, file)
    cfg = SWEEP.check(root, "", _Ctx(file, root.start_mark.line + 1))
    name = cfg["name"] or path.stem
    if not _NAME.fullmatch(name) or name in (".", ".."):  # runs/<name>/ must be a folder of its own
        raise ScenarioError(f"{file}: name: the sweep is named after its file, {name!r}, which is not a name of "
                            "letters, digits, '_', '-' and '.'; give it a name: key")
    top = {k.value: k for k, _ in root.value}
    base_path = (path.parent / cfg["scenario"])
    sloc = _loc(top["scenario"], file)
    try:
        base_text = scn.read_text(base_path)
    except ScenarioError as e:
        raise ScenarioError(f"{sloc}: scenario: {e}") from None
    base = scn.compose(base_text, str(base_path))
    labels: dict[str, tuple[Loc, str]] = {}
    fixed = []
    for key, (loc, v) in cfg["set"].items():
        item = f"{key}={yaml_text(_rebased(key, v.value, path))}"
        fixed.append(item)
        labels[f"--set {item}"] = (v.loc, _join("set", key))
    fixed.extend(overrides)
    seen: dict[str, str] = {}
    r = cfg["random"]
    for where, keys in (("set", cfg["set"]), ("grid", cfg["grid"]), ("random.draws", r["draws"])):
        for key, (loc, _) in keys.items():
            norm = ".".join(map(str, _parse_set(f"{key}=")[0]))
            if norm in seen:
                raise ScenarioError(f"{loc}: {_join(where, key)}: also in {seen[norm]}; a key is set in one place")
            seen[norm] = where
    if r["draws"] == {} and "random" in top:
        raise ScenarioError(f"{_loc(top['random'], file)}: random.draws: no draws given")
    sw = Sweep(path, name, text, cfg, base_path, base_text, base, fixed, [], [], [], labels)
    base_cfg = sw.scenario(fixed).cfg  # the base with the fixed overrides: bad ones fail here
    sw.seeds = cfg["seeds"] if cfg["seeds"] is not None else [base_cfg["seed"]]
    sw.controllers = list(cfg["controllers"] if cfg["controllers"] is not None else base_cfg["compare"]["controllers"])
    if len(set(sw.controllers)) != len(sw.controllers):
        raise ScenarioError(f"{_loc(top['controllers'], file)}: controllers: a controller is listed twice")
    from .scenario.semantics import controller_problem

    for kind in sw.controllers:  # e.g. the policy without its path (set: compare.gains.policy.path)
        problem = controller_problem(base_cfg, kind)
        if problem is not None:
            where = _loc(top["controllers"], file) if "controllers" in top else str(path)
            raise ScenarioError(f"{where}: controllers: {kind}: {problem[1]}")
    sizes = [(len(values), f"values of {key}") for key, (_, values) in cfg["grid"].items()]
    sizes += [(r["samples"], "random samples")] if r["draws"] else []
    sizes += [(len(sw.seeds), "seeds"), (len(sw.controllers), "controllers")]
    count = math.prod(n for n, _ in sizes)
    if count > MAX_FLIGHTS:  # before a single flight is built: 10^7 of them would never answer
        raise ScenarioError(f"{file}: {count:,} flights ({' × '.join(f'{n:,} {w}' for n, w in sizes)}) are more "
                            f"than a sweep may hold ({MAX_FLIGHTS:,}); split them into several sweep files")
    for key, (loc, values) in cfg["grid"].items():
        vals = [_rebased(key, v.value, path) for v in values]
        sw.axes.append(Axis(key, "grid", vals, loc, locs=[v.loc for v in values]))
        for i, (v, x) in enumerate(zip(values, vals)):
            labels[f"--set {key}={yaml_text(x)}"] = (v.loc, f"{_join('grid', key)}[{i}]")
    for key, (loc, d) in r["draws"].items():
        values = [_rebased(key, v, path) for v in draw_values(d, r["seed"], key, r["samples"])]
        sw.axes.append(Axis(key, "random", values, loc, draw=d))
        for i, v in enumerate(values):
            labels.setdefault(f"--set {key}={yaml_text(v)}",
                              (d.loc, f"{_join(_join('random', 'draws'), key)} (sample {i} = {yaml_text(v)})"))
    _check_report(sw, root, file)
    return sw


def _rebased(key: str, value: Any, sweep_path: Path) -> Any:
    """A ``gains_file`` named in the sweep file is relative to the sweep file, as its ``scenario:`` is (a
    scenario's own gains_file is relative to the scenario; one from the command line's --set to the current
    directory): the value flown is that path as seen from here."""
    if key.rsplit(".", 1)[-1] == "gains_file" and isinstance(value, str) and value and not Path(value).is_absolute():
        return str(sweep_path.parent / value)
    return value


def _check_report(sw: Sweep, root: MappingNode, file: str) -> None:
    """Summary metrics, figures, worst and assertions must name metrics and grid axes of this sweep."""
    from .scenario import _node_at

    from . import engines

    names = engines.metric_names()
    grid = {a.path: a for a in sw.grid_axes}
    axes_here = {a.path for a in sw.axes}

    def err(parts: list, msg: str) -> ScenarioError:
        path = ""
        for p in parts:
            path = _join(path, p)
        return _fail(_loc(_node_at(root, parts), file), path, msg)

    def metric_ok(m: str, parts: list) -> None:
        if m not in names:
            import difflib

            hint = difflib.get_close_matches(m, names, 1)
            raise err(parts, f"unknown metric {m!r}" + (f"; did you mean {hint[0]!r}?" if hint else
                                                        f"; expected one of {', '.join(names)}"))

    for i, m in enumerate(sw.cfg["summary"]["metrics"]):
        metric_ok(m, ["summary", "metrics", i])
    metric_ok(sw.cfg["worst"]["by"], ["worst", "by"])
    for i, f in enumerate(sw.cfg["figures"] or []):
        for k in ("x", "y"):
            if f[k] is not None and f[k] not in grid:
                raise err(["figures", i, k], f"{f[k]!r} is not a grid axis of this sweep"
                          + (f" (grid axes: {', '.join(grid)})" if grid else " (it has none)"))
        if f["y"] is not None and f["y"] == f["x"]:
            raise err(["figures", i, "y"], "x and y are the same axis")
    for i, a in enumerate(sw.cfg["assertions"]):
        if a["stat"] in ("median", "p90"):
            if a["metric"] is None:
                raise err(["assertions", i], f"stat {a['stat']} needs a metric")
            metric_ok(a["metric"], ["assertions", i, "metric"])
        elif a["metric"] is not None:
            raise err(["assertions", i, "metric"], f"stat {a['stat']} takes no metric")
        if (a["at_least"] is None) == (a["at_most"] is None):
            raise err(["assertions", i], "an assertion needs exactly one of at_least or at_most")
        if a["controller"] != "each" and a["controller"] not in sw.controllers:
            raise err(["assertions", i, "controller"], f"{a['controller']} is not flown in this sweep "
                      f"(controllers: {', '.join(sw.controllers)})")
        for key, (loc, v) in a["where"].items():
            if key not in grid:
                what = "a random axis: where takes grid axes" if key in axes_here else "not a grid axis of this sweep"
                raise _fail(loc, _join(_join(_join("assertions", i), "where"), key), what)
            wanted = v.value if isinstance(v.value, list) and not isinstance(grid[key].values[0], list) else [v.value]
            known = {yaml_text(x) for x in grid[key].values}
            for w in wanted:
                if yaml_text(w) not in known:
                    raise _fail(v.loc, _join(_join(_join("assertions", i), "where"), key),
                                f"{yaml_text(w)} is not one of the axis's values ({', '.join(sorted(known))})")
