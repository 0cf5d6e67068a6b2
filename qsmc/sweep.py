"""Sweep files (``qsmc sweep``): a base scenario, the controllers, and axes over any scenario key.

Every axis is a ``--set`` path (``faults.rotor_speed[0].delta``) and each of its values becomes exactly
the override ``--set path=value`` of `scenario.load`, so any scenario key can be swept and every value is
checked as a scenario value would be. The file itself is a pydantic model (`sweep_file.SweepConfig`; its draws,
also the environments' per-episode draws, `sweep_file.DrawsConfig`), validated through the scenario's error adapter
(`scenario.validating.validate`): every problem is one line naming the file, line, column and key, and
nothing is flown.

Flights: every grid point (the product of the ``grid`` axes, in file order, the last fastest) × every
random sample × every seed × every controller. Random samples are drawn here, before anything flies,
from one stream per axis keyed by (``random.seed``, the axis path): the same file gives the same
values, and raising ``samples`` keeps the first ones.
"""

from __future__ import annotations

import itertools
import math
import re
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from yaml.nodes import MappingNode

from . import resources
from . import scenario as scn
from .scenario import ScenarioError, _parse_set
from .scenario.validating import _node_at as _node_and_key
from .scenario.validating import to_data, validate
from .spec import Loc, _fail, _join, _loc
from .sweep_file import Draw, DrawsConfig, SweepConfig, yaml_text  # noqa: F401  (sweep.DrawsConfig as before)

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
            out.append(d.args[min(int(u1 * len(d.args)), len(d.args) - 1)])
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
    cfg: SweepConfig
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
    cfg = validate(SweepConfig, to_data(root, file), root, file)

    def key_loc(*parts: Any) -> Loc:  # where the key at `parts` is written
        node, knode, _ = _node_and_key(root, parts)
        return _loc(knode or node, file)

    def value_loc(*parts: Any) -> Loc:  # where the value at `parts` is written
        return _loc(_node_and_key(root, parts)[0], file)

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
    for key, v in cfg["set"].items():
        item = f"{key}={yaml_text(_rebased(key, v, path))}"
        fixed.append(item)
        labels[f"--set {item}"] = (value_loc("set", key), _join("set", key))
    fixed.extend(overrides)
    seen: dict[str, str] = {}
    r = cfg["random"]
    for where, keys in (("set", cfg["set"]), ("grid", cfg["grid"]), ("random.draws", r["draws"])):
        for key in keys:
            norm = ".".join(map(str, _parse_set(f"{key}=")[0]))
            if norm in seen:
                raise ScenarioError(f"{key_loc(*where.split('.'), key)}: {_join(where, key)}: also in {seen[norm]}; "
                                    "a key is set in one place")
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
    sizes = [(len(values), f"values of {key}") for key, values in cfg["grid"].items()]
    sizes += [(r["samples"], "random samples")] if r["draws"] else []
    sizes += [(len(sw.seeds), "seeds"), (len(sw.controllers), "controllers")]
    count = math.prod(n for n, _ in sizes)
    if count > MAX_FLIGHTS:  # before a single flight is built: 10^7 of them would never answer
        raise ScenarioError(f"{file}: {count:,} flights ({' × '.join(f'{n:,} {w}' for n, w in sizes)}) are more "
                            f"than a sweep may hold ({MAX_FLIGHTS:,}); split them into several sweep files")
    for key, values in cfg["grid"].items():
        vals = [_rebased(key, v, path) for v in values]
        locs = [value_loc("grid", key, i) for i in range(len(values))]
        sw.axes.append(Axis(key, "grid", vals, key_loc("grid", key), locs=locs))
        for i, (at_i, x) in enumerate(zip(locs, vals)):
            labels[f"--set {key}={yaml_text(x)}"] = (at_i, f"{_join('grid', key)}[{i}]")
    for key, d in r["draws"].items():
        values = [_rebased(key, v, path) for v in draw_values(d, r["seed"], key, r["samples"])]
        sw.axes.append(Axis(key, "random", values, key_loc("random", "draws", key), draw=d))
        for i, v in enumerate(values):
            labels.setdefault(f"--set {key}={yaml_text(v)}",
                              (value_loc("random", "draws", key, d.kind),
                               f"{_join(_join('random', 'draws'), key)} (sample {i} = {yaml_text(v)})"))
    _check_report(sw, root, file)
    return sw


def _file_field(key: str) -> tuple[bool, str | None]:
    """(is `key` a file, the kind of shipped file a bare name may name): ``gains_file``, and every controller option
    whose field says ``file`` (``compare.gains.policy.path``; ``controller.path`` if any registered controller's
    option of that name is a file), as `scenario.loading` reads them in a scenario file."""
    from .scenario.registered import controller_model, controller_models

    parts = [p for p in _parse_set(f"{key}=")[0] if isinstance(p, str)]
    if parts and parts[-1] == "gains_file":
        return True, None
    if len(parts) == 4 and parts[:2] == ["compare", "gains"]:
        models = [controller_model(parts[2])]
    elif len(parts) == 2 and parts[0] == "controller":
        models = list(controller_models().values())
    else:
        return False, None
    for m in models:
        f = m.model_fields.get(parts[-1]) if m is not None else None
        extra = f.json_schema_extra if f is not None else None
        if isinstance(extra, dict) and extra.get("file"):
            return True, extra.get("shipped")
    return False, None


def _rebased(key: str, value: Any, sweep_path: Path) -> Any:
    """A file named in the sweep file (a ``gains_file``, a controller's file option such as the policy's ``path``)
    is relative to the sweep file, as its ``scenario:`` is (a scenario's own files are relative to the scenario;
    those of the command line's --set to the current directory): the value flown is that path as seen from here.
    Where no such file is, a bare name names a shipped one as in a scenario (``path: hover_loe_ppo``)."""
    if not isinstance(value, str) or not value or Path(value).is_absolute():
        return value
    is_file, shipped = _file_field(key)
    if not is_file:
        return value
    full = sweep_path.parent / value
    if shipped and not full.exists():
        return resources.shipped(shipped, value) or str(full)
    return str(full)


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
        for key, v in a["where"].items():
            if key not in grid:
                what = "a random axis: where takes grid axes" if key in axes_here else "not a grid axis of this sweep"
                raise _fail(_loc(_node_and_key(root, ("assertions", i, "where", key))[1], file),
                            _join(_join(_join("assertions", i), "where"), key), what)
            wanted = v if isinstance(v, list) and not isinstance(grid[key].values[0], list) else [v]
            known = {yaml_text(x) for x in grid[key].values}
            for w in wanted:
                if yaml_text(w) not in known:
                    raise _fail(_loc(_node_and_key(root, ("assertions", i, "where", key))[0], file),
                                _join(_join(_join("assertions", i), "where"), key),
                                f"{yaml_text(w)} is not one of the axis's values ({', '.join(sorted(known))})")
