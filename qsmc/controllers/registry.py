"""The controller registry: the one list of controllers that everything else derives from.

Each controller registers beside its code (`register(Entry(...))` at the end of its module): its
name, title, class, gains (blocks of `Gain`, each with its default, unit, valid range and search
range), flags, and `paper` (its place in [Z25]'s comparison, for the paper's four). The scenario
schema (`controller:` and `compare.gains`), `make`, the CLI help, the docs table and `qsmc tune` all
read it; nothing else lists controllers. qsmc's own are found by importing every module of
`qsmc.controllers`: a new one is a new module, listed nowhere else.

A controller from outside the package registers the same way, either by calling `register` before
loading a scenario, or through an entry point in its package's metadata::

    [project.entry-points."qsmc.controllers"]
    mine = "my_package.my_controller:ENTRY"  # an Entry named "mine", or a module that registers "mine"

It then flies by name (`controller.kind: mine`, `qsmc run --controller mine`) in the Python loop.
The entry point's name must be the registered name, and may not be a built-in's: either mistake is a
`PluginError` naming the distribution and both names (exit 2 from the CLI). A plug-in that fails to
import is left out without a word, and named in the error when its controller is asked for.
No name is ever evaluated: an entry point names a module to import, as Python packaging defines.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable, Mapping

if TYPE_CHECKING:
    from ..vehicle import VehicleParams
    from .base import Controller

from ..exitcodes import BadInput

ENTRY_POINT_GROUP = "qsmc.controllers"


class PluginError(BadInput):
    """An installed plug-in registers under another name than its entry point's, or a built-in's name."""


class NameTaken(ValueError):
    """`register` of a name that another entry holds."""

    def __init__(self, name: str, message: str) -> None:
        super().__init__(message)
        self.name = name


@dataclass(frozen=True)
class Gain:
    """One gain: default, unit, the range in which it is valid, and the range `qsmc tune` searches.

    Bounds follow the schema's words: gt/ge/lt/le (None = unbounded). ``search`` is (low, high) for
    tuning, on a log scale when ``log``; None means the gain is not tuned (a structural choice such
    as the exponents A, B or a documented saturation).
    """

    default: float
    unit: str = ""
    doc: str = ""
    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    integer: bool = False
    search: tuple[float, float] | None = None
    log: bool = False

    def __post_init__(self) -> None:
        if self.search is not None:
            lo, hi = self.search
            if not (lo < hi) or (self.log and lo <= 0.0):
                raise ValueError(f"search range {self.search} is empty or not positive on a log scale")
            for v in (lo, hi, self.default):
                if not self.valid(v):
                    raise ValueError(f"{v:g} lies outside the valid range of this gain")

    def valid(self, v: float) -> bool:
        return ((self.gt is None or v > self.gt) and (self.ge is None or v >= self.ge)
                and (self.lt is None or v < self.lt) and (self.le is None or v <= self.le)
                and math.isfinite(v) and (not self.integer or float(v).is_integer()))


Block = Mapping[str, Gain]


class LazyOptions(Mapping):
    """An entry's ``options`` built by ``make()`` when first read: their pydantic fields need `qsmc.config` (and
    pydantic), which listing the controllers (``qsmc run --help``) should not import."""

    def __init__(self, make: Callable[[], Mapping[str, Any]]) -> None:
        self._make, self._options = make, None

    def _get(self) -> Mapping[str, Any]:
        if self._options is None:
            self._options = dict(self._make())
        return self._options

    def __getitem__(self, name: str) -> Any:
        return self._get()[name]

    def __iter__(self):
        return iter(self._get())

    def __len__(self) -> int:
        return len(self._get())


def block(**gains: Gain) -> dict[str, Gain]:
    """A named group of gains (e.g. position_xy); keeps declaration order."""
    return dict(gains)


@dataclass(frozen=True)
class Entry:
    """What qsmc knows of one controller kind.

    ``factory(vehicle, gains, yaw0)`` builds it from the nominal vehicle and the validated gain
    blocks (a dict of dicts, one per name in ``gains``). ``integral_surface`` names the blocks whose
    sliding surface is an integral one (any 0 < A/B < 2) rather than NTSM (1 < A/B < 2).
    ``flags``: "reconstruction" (built from a paper's published structure only), "baseline".
    ``paper``: its place in [Z25]'s comparison (1 = the proposed controller, then the baselines as the paper
    lists them), 0 for any other controller. The paper's four are what `qsmc compare` and the reproduction
    report fly by default (`paper_names`).
    ``options``: keys of the controller block beside its gain blocks, as pydantic fields {name: (annotation,
    `qsmc.config.key(...)`)} ({"path": (str | None, key(None, ...))}: the ONNX file of the `policy` controller; a key
    whose field says ``json_schema_extra={"file": True}`` is a path relative to the scenario file; a `LazyOptions` builds them when first read); the factory gets them with the gain blocks. ``validate(cfg, block)``
    checks a block against its scenario when the scenario is read: None, or (key, message) for a one-line error.
    """

    name: str
    title: str
    factory: Callable[["VehicleParams", dict, float], "Controller"]
    gains: Mapping[str, Block]
    flags: frozenset[str] = frozenset()
    integral_surface: frozenset[str] = frozenset()
    doc: str = ""
    paper: int = 0
    options: Mapping[str, Any] = field(default_factory=dict)
    validate: Callable[[Mapping, Mapping], "tuple[str, str] | None"] | None = None

    @property
    def module(self) -> str:
        return getattr(self.factory, "__module__", "") or ""

    def make(self, vehicle: "VehicleParams", gains: dict, yaw0: float = 0.0) -> "Controller":
        return self.factory(vehicle, {k: gains[k] for k in (*self.gains, *self.options)}, yaw0)

    def defaults(self) -> dict[str, dict[str, float]]:
        return {b: {k: g.default for k, g in gs.items()} for b, gs in self.gains.items()}


_REGISTRY: dict[str, Entry] = {}
_state: dict = {"builtin": False, "plugins": False, "version": 0, "error": None}
_FAILED: dict[str, str] = {}  # entry-point name: why its plug-in did not load


def register(entry: Entry, *, replace: bool = False) -> Entry:
    """Add a controller kind. A name is taken once, unless `replace` (e.g. reloading a notebook cell)."""
    if not entry.name.isidentifier():
        raise ValueError(f"controller name {entry.name!r} must be an identifier (letters, digits, _)")
    if entry.name in _REGISTRY and not replace and _REGISTRY[entry.name] != entry:
        raise NameTaken(entry.name, f"controller {entry.name!r} is registered already (by "
                        f"{_REGISTRY[entry.name].module})")
    _REGISTRY[entry.name] = entry
    _state["version"] += 1
    return entry


def _builtin(e: Entry) -> bool:
    return e.module.startswith(f"{__package__}.")


def unregister(name: str) -> None:
    _REGISTRY.pop(name, None)
    _state["version"] += 1


def _load_builtin() -> None:
    """Import every module of qsmc.controllers: each controller module registers its own entry."""
    if not _state["builtin"]:
        _state["builtin"] = True
        import importlib
        import pkgutil

        from .. import controllers

        for mod in sorted(m.name for m in pkgutil.iter_modules(controllers.__path__)):
            importlib.import_module(f"{__package__}.{mod}")


def _plugin_error(ep, dist: str, registered: list[str]) -> PluginError:
    clash = [n for n in registered if n in _REGISTRY and _builtin(_REGISTRY[n])]
    who = f"controller plug-in {ep.name!r} of distribution {dist!r} ({ep.value})"
    if clash:
        return PluginError(f"{who} registers {clash[0]!r}, the name of a built-in controller: give the entry point "
                           "and its controller another name")
    if not registered:
        return PluginError(f"{who} registers no controller; the entry point must name an Entry called "
                           f"{ep.name!r}, or a module that registers it")
    return PluginError(f"{who} registers {', '.join(map(repr, registered))}: the entry point's name must be the "
                       "registered name")


def _load_plugins() -> None:
    """Import the modules that installed packages name under the qsmc.controllers entry point; each must register
    exactly its entry point's name, which no built-in holds (else PluginError, raised by every later call too)."""
    if _state["plugins"]:
        if _state["error"] is not None:
            raise _state["error"]
        return
    _state["plugins"] = True
    from importlib.metadata import entry_points

    for ep in entry_points(group=ENTRY_POINT_GROUP):
        dist = ep.dist.name if getattr(ep, "dist", None) is not None else "?"
        before = dict(_REGISTRY)
        try:
            obj = ep.load()
            if isinstance(obj, Entry) and obj.name not in _REGISTRY:
                register(obj)
        except NameTaken as e:  # it registers a name that is taken
            _state["error"] = _plugin_error(ep, dist, [e.name])
            raise _state["error"] from None
        except Exception as e:  # a broken plug-in must not break qsmc for everyone else: said when it is asked for
            _FAILED[ep.name] = (f"its plug-in (entry point {ep.name} = {ep.value} of distribution {dist!r}) "
                                f"failed to load: {type(e).__name__}: {e}")
            continue
        registered = [n for n in _REGISTRY if before.get(n) is not _REGISTRY[n]]
        if isinstance(obj, Entry) and obj.name not in registered:
            registered.append(obj.name)
        if not registered and ep.name in _REGISTRY:  # registered already, by an earlier import of its module
            registered = [ep.name]
        if registered != [ep.name] or _builtin(_REGISTRY[ep.name]):
            _state["error"] = _plugin_error(ep, dist, registered)
            raise _state["error"]


def _order(e: Entry) -> tuple:
    """Table order: the paper's four in the paper's order, qsmc's other controllers by name."""
    return (e.paper == 0, e.paper, e.name)


def entries() -> dict[str, Entry]:
    """Every registered controller: the built-ins in their table order, then the others as registered."""
    _load_builtin()
    _load_plugins()
    first = sorted((e for e in _REGISTRY.values() if _builtin(e)), key=_order)
    return {e.name: e for e in first} | {n: e for n, e in _REGISTRY.items() if not _builtin(e)}


def names() -> tuple[str, ...]:
    return tuple(entries())


def builtin_names() -> tuple[str, ...]:
    """Every controller qsmc ships (found in qsmc.controllers), in table order."""
    _load_builtin()
    return tuple(e.name for e in sorted((e for e in _REGISTRY.values() if _builtin(e)), key=_order))


def paper_names() -> tuple[str, ...]:
    """The paper's four ([Z25]'s comparison, in its order): what `qsmc compare` flies by default."""
    _load_builtin()
    return tuple(e.name for e in sorted((e for e in _REGISTRY.values() if _builtin(e) and e.paper), key=_order))


def plugin_failure(name: str) -> str | None:
    """Why the controller plug-in whose entry point is `name` did not load, or None."""
    entries()
    return _FAILED.get(name)


def get(name: str) -> Entry:
    e = entries().get(name)
    if e is None:
        why = f": {_FAILED[name]}" if name in _FAILED else ""
        raise KeyError(f"unknown controller {name!r}{why}; registered: {', '.join(names())}")
    return e


def version() -> int:
    """Changes whenever the registry does (the scenario schema caches on it)."""
    entries()
    return _state["version"]


DOC_BEGIN, DOC_END = "<!-- BEGIN CONTROLLERS (python -m qsmc.controllers.registry --update-docs) -->", \
    "<!-- END CONTROLLERS -->"


def markdown_table() -> str:
    """The registered controllers and their gains, with units, valid and search ranges (docs/controllers.md)."""
    out = ["| controller | title | flags |", "|---|---|---|"]
    es = entries()
    for n, e in es.items():
        out.append(f"| `{n}` | {e.title} | {', '.join(sorted(e.flags)) or '—'} |")
    out += ["", "| gain | default | unit | valid | tuned over |", "|---|---|---|---|---|"]
    for n, e in es.items():
        for b, gains in e.gains.items():
            for k, g in gains.items():
                valid = " and ".join(f"{w} {v:g}" for w, v in ((">", g.gt), (">=", g.ge), ("<", g.lt), ("<=", g.le))
                                     if v is not None) or "any"
                if g.integer:
                    valid += ", integer"
                tuned = "—" if g.search is None else \
                    f"[{g.search[0]:g}, {g.search[1]:g}]{' log' if g.log else ''}"
                out.append(f"| `{n}.{b}.{k}` | `{g.default:g}` | {g.unit} | {valid} | {tuned} |")
    return "\n".join(out) + "\n"


def update_doc(path) -> bool:
    """Rewrite the controller table between the markers of docs/controllers.md; True if it changed."""
    from ..output import update_between

    return update_between(path, DOC_BEGIN, DOC_END, markdown_table())


if __name__ == "__main__":  # the registry proper is the imported module, not this __main__ copy
    import sys
    from pathlib import Path

    from qsmc.controllers import registry as _reg

    doc = Path(__file__).resolve().parent.parent.parent / "docs" / "controllers.md"
    if sys.argv[1:] == ["--update-docs"]:
        print(f"{doc}: {'updated' if _reg.update_doc(doc) else 'up to date'}")
    else:
        print(_reg.markdown_table(), end="")
