"""The safe YAML loader every qsmc file is read with, its one-line errors, and the small specs of the files that
are not scenarios.

`_Loader` composes YAML with PyYAML's safe loader only (no tags but the standard ones, no aliases, at most
`MAX_DEPTH` levels; `scenario.composing` refuses merge keys and duplicates), so no value is ever evaluated.
Every problem is a `ScenarioError` whose text is one line naming the file, line, column and key (`_fail`, `Loc`).
A scenario's keys are pydantic models (qsmc/config.py); the sweep and training files (qsmc/sweep.py,
qsmc/tune.py) still declare theirs with the `Spec` blocks below (Num, Str, Vec, ListOf, Map), which check a
composed node and return plain values.
"""

from __future__ import annotations

import difflib
import math
import re
from dataclasses import dataclass
from typing import Any

import yaml
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

MISSING = object()
_STD_TAGS = {f"tag:yaml.org,2002:{t}" for t in ("str", "int", "float", "bool", "null", "map", "seq")}


class _Refused(Exception):
    """Raised while composing: a YAML construct a scenario may not use (at `mark`, under `path`)."""

    def __init__(self, mark: yaml.Mark, path: str, msg: str) -> None:
        super().__init__(msg)
        self.mark, self.path, self.msg = mark, path, msg


class _Loader(yaml.SafeLoader):
    """Safe loading, plus YAML 1.2 floats: PyYAML alone reads `1e-6` and `1.5e3` as strings.

    Aliases (``*name``) are refused: they add nothing a scenario needs, and a few lines of nested
    aliases ("billion laughs") expand to billions of nodes. Nesting is bounded by MAX_DEPTH, so
    a deep file is an error instead of a RecursionError.
    """

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._segments: list[str | int | None] = []

    def _path(self) -> str:
        path = ""
        for seg in self._segments:
            if seg is not None:
                path = _join(path, seg)
        return path

    def compose_node(self, parent: Node | None, index: Any) -> Node:
        if isinstance(parent, SequenceNode):
            seg: str | int | None = len(parent.value)
        elif isinstance(parent, MappingNode) and isinstance(index, ScalarNode):
            seg = index.value
        else:
            seg = None  # the root, or a mapping key
        self._segments.append(seg)
        try:
            if self.check_event(yaml.AliasEvent):
                ev = self.peek_event()
                raise _Refused(ev.start_mark, self._path(),
                               f"YAML aliases (*{ev.anchor}) are not supported in a scenario; write the value out")
            if len(self._segments) > MAX_DEPTH:
                raise _Refused(self.peek_event().start_mark, "",
                               f"the YAML is nested more than {MAX_DEPTH} levels deep")
            return super().compose_node(parent, index)
        finally:
            self._segments.pop()


_Loader.yaml_implicit_resolvers = {k: list(v) for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()}
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


MAX_DEPTH = 50  # nesting levels; real scenarios use fewer than 10
_NULL_TAG = "tag:yaml.org,2002:null"
_CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f\u200b-\u200f\u2028-\u202e\u2066-\u2069]")  # breaks, controls, bidi


def one_line(text: str) -> str:
    """Escape line breaks and control characters so a message is exactly one line."""
    return _CONTROL.sub(lambda m: m.group().encode("unicode_escape").decode("ascii"), text)


class ScenarioError(Exception):
    """A scenario problem; str() is the one-line message for the user."""

    def __init__(self, message: str) -> None:
        super().__init__(one_line(message))


@dataclass(frozen=True)
class Loc:
    file: str
    line: int  # 1-based; 0 when the value did not come from the file
    col: int

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.col}" if self.line else self.file


def _loc(node: Node, file: str) -> Loc:
    m = node.start_mark
    if m.name.startswith("--set"):
        return Loc(m.name, 0, 0)
    return Loc(file, m.line + 1, m.column + 1)


def _fail(loc: Loc, path: str, msg: str) -> ScenarioError:
    return ScenarioError(f"{loc}: {path or '<top>'}: {msg}" if path else f"{loc}: {msg}")


def _show(node: Node) -> str:
    if isinstance(node, ScalarNode):
        if node.tag == _NULL_TAG:
            return "null (no value)"
        v = node.value
        return repr(v if len(v) <= 40 else v[:37] + "...")
    return "a mapping" if isinstance(node, MappingNode) else "a list"


def _is_null(node: Node) -> bool:
    return isinstance(node, ScalarNode) and node.tag == _NULL_TAG


def _join(path: str, key: str | int) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    if not key.isidentifier():  # e.g. a key with spaces or dots: quote it so the path stays readable
        key = repr(key if len(key) <= 40 else key[:37] + "...")
    return f"{path}.{key}" if path else key


# --------------------------------------------------------------------------- schema
class Spec:
    default: Any = MISSING
    doc: str = ""

    def check(self, node: Node | None, path: str, ctx: "_Ctx") -> Any:
        raise NotImplementedError

    what = "a value"  # what a value of this spec is, for messages

    def make_default(self, path: str, ctx: "_Ctx", loc: Loc | None = None) -> Any:
        """The value of a key that is absent; `loc` is the mapping it is missing from."""
        if self.default is MISSING:
            raise _fail(loc or Loc(ctx.file, ctx.top_line, 1), path, "required key is missing")
        return self.default

    def child(self, key: str | int) -> "Spec | None":
        """The spec of `key` inside a value of this spec (for --set paths); None if it has no such part."""
        return None

    def freeze(self, value: Any) -> Any:
        """`value` (checked by this spec) made read-only: mappings become `Record`s, lists tuples."""
        return freeze(value)


class _Ctx:
    def __init__(self, file: str, top_line: int) -> None:
        self.file, self.top_line = file, top_line
        self.loader = _Loader("")

    def scalar(self, node: ScalarNode, path: str = "") -> Any:
        """The Python value of a scalar (int, float, bool, None or str); never runs code."""
        try:
            return self.loader.construct_object(node)
        except (yaml.YAMLError, ValueError, KeyError, TypeError):  # e.g. `!!int abc`, an int of 5000 digits
            tag = node.tag.rsplit(":", 1)[-1]
            raise _fail(_loc(node, self.file), path, f"{_show(node)} is not a valid YAML {tag}") from None


class Num(Spec):
    def __init__(self, default: Any = MISSING, *, gt: float | None = None, ge: float | None = None,
                 lt: float | None = None, le: float | None = None, unit: str = "", doc: str = "",
                 integer: bool = False, nullable: bool = False) -> None:
        self.default, self.gt, self.ge, self.lt, self.le = default, gt, ge, lt, le
        self.unit, self.doc, self.integer, self.nullable = unit, doc, integer, nullable

    @property
    def what(self) -> str:
        return "an integer" if self.integer else "a number"

    def check(self, node, path, ctx):
        what = self.what
        if not isinstance(node, ScalarNode):
            raise _fail(_loc(node, ctx.file), path, f"expected {what}, got {_show(node)}")
        v = ctx.scalar(node, path)
        if v is None and self.nullable:
            return None
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise _fail(_loc(node, ctx.file), path, f"expected {what}, got {_show(node)}")
        try:
            f = float(v)
        except OverflowError:  # an integer beyond the float range
            f = math.inf
        if not math.isfinite(f):
            raise _fail(_loc(node, ctx.file), path, f"expected a finite number, got {_show(node)}")
        if self.integer and not f.is_integer():
            raise _fail(_loc(node, ctx.file), path, f"expected an integer, got {_show(node)}")
        v = int(v) if self.integer else f
        for bound, ok, word in ((self.gt, lambda b: v > b, ">"), (self.ge, lambda b: v >= b, ">="),
                                (self.lt, lambda b: v < b, "<"), (self.le, lambda b: v <= b, "<=")):
            if bound is not None and not ok(bound):
                raise _fail(_loc(node, ctx.file), path, f"must be {word} {bound:g}{' ' + self.unit if self.unit else ''}, got {v:g}")
        return int(v) if self.integer else float(v)


class Str(Spec):
    what = "a string"

    def __init__(self, default: Any = MISSING, choices: tuple[str, ...] | None = None, doc: str = "",
                 nullable: bool = False, pattern: tuple[str, str] | None = None) -> None:
        self.default, self.choices, self.doc, self.nullable = default, choices, doc, nullable
        self.pattern = (re.compile(pattern[0]), pattern[1]) if pattern else None  # (regex, what it allows)

    def check(self, node, path, ctx):
        if self.nullable and _is_null(node):
            return None
        if not isinstance(node, ScalarNode) or node.tag != "tag:yaml.org,2002:str":
            raise _fail(_loc(node, ctx.file), path, f"expected a string, got {_show(node)}")
        v = node.value
        if self.choices and v not in self.choices:
            hint = difflib.get_close_matches(v, self.choices, 1)
            extra = f"; did you mean {hint[0]!r}?" if hint else ""
            raise _fail(_loc(node, ctx.file), path, f"unknown value {v!r}, expected one of {', '.join(self.choices)}{extra}")
        if self.pattern and not self.pattern[0].fullmatch(v):
            raise _fail(_loc(node, ctx.file), path, f"expected {self.pattern[1]}, got {_show(node)}")
        return v


class Vec(Spec):
    what = "a list"

    def __init__(self, n: int, default: Any = MISSING, elem: Spec | None = None, doc: str = "") -> None:
        self.n, self.default, self.elem, self.doc = n, default, elem or Num(), doc

    def child(self, key):
        return self.elem if isinstance(key, int) else None

    def check(self, node, path, ctx):
        if not isinstance(node, SequenceNode) or len(node.value) != self.n:
            got = f"{len(node.value)} items" if isinstance(node, SequenceNode) else _show(node)
            raise _fail(_loc(node, ctx.file), path, f"expected a list of {self.n} numbers, got {got}")
        return tuple(self.elem.check(c, _join(path, i), ctx) for i, c in enumerate(node.value))


class ListOf(Spec):
    what = "a list"

    def __init__(self, item: Spec, default: Any = MISSING, min_len: int = 0, doc: str = "") -> None:
        self.item, self.default, self.min_len, self.doc = item, default, min_len, doc

    def child(self, key):
        return self.item if isinstance(key, int) else None

    def check(self, node, path, ctx):
        if _is_null(node):
            node = SequenceNode("tag:yaml.org,2002:seq", [], node.start_mark, node.end_mark)
        if not isinstance(node, SequenceNode):
            raise _fail(_loc(node, ctx.file), path, f"expected a list, got {_show(node)}")
        if len(node.value) < self.min_len:
            raise _fail(_loc(node, ctx.file), path, f"expected at least {self.min_len} items, got {len(node.value)}")
        return [self.item.check(c, _join(path, i), ctx) for i, c in enumerate(node.value)]

    def freeze(self, value):
        return tuple(self.item.freeze(v) for v in value)


class Map(Spec):
    what = "a mapping"

    def __init__(self, fields: dict[str, Spec], doc: str = "", default_ok: bool = True, label: str = "",
                 refused: dict[str, str] | None = None) -> None:
        self.fields, self.doc, self.default_ok = fields, doc, default_ok
        self.label = label  # named in unknown-key messages
        self.refused = refused or {}  # keys that are not allowed here, with why (e.g. where they moved)

    def freeze(self, value):
        if isinstance(value, Record):
            return value  # frozen already
        fields = self.fields
        return Record({k: fields[k].freeze(v) if k in fields else freeze(v) for k, v in value.items()})

    def child(self, key):
        return self.fields.get(key) if isinstance(key, str) else None

    def make_default(self, path, ctx, loc=None):
        if not self.default_ok:
            raise _fail(loc or Loc(ctx.file, ctx.top_line, 1), path, "required key is missing")
        return {k: s.make_default(_join(path, k), ctx, loc) for k, s in self.fields.items()}

    def check(self, node, path, ctx):
        if _is_null(node):
            node = MappingNode("tag:yaml.org,2002:map", [], node.start_mark, node.end_mark)
        if not isinstance(node, MappingNode):
            raise _fail(_loc(node, ctx.file), path, f"expected a mapping, got {_show(node)}")
        out: dict[str, Any] = {}
        for knode, vnode in node.value:
            if not isinstance(knode, ScalarNode):
                raise _fail(_loc(knode, ctx.file), path, "keys must be plain strings")
            key = knode.value
            kpath = _join(path, key)
            if key in self.refused:
                raise _fail(_loc(knode, ctx.file), kpath, self.refused[key])
            if key not in self.fields:
                hint = difflib.get_close_matches(key, list(self.fields), 1)
                extra = f"; did you mean {hint[0]!r}?" if hint else f"; allowed: {', '.join(self.fields)}"
                raise _fail(_loc(knode, ctx.file), kpath,
                            f"unknown key{' for ' + self.label if self.label else ''}{extra}")
            out[key] = self.fields[key].check(vnode, kpath, ctx)
        for key, spec in self.fields.items():
            if key not in out:
                out[key] = spec.make_default(_join(path, key), ctx, _loc(node, ctx.file))
        return out


# --------------------------------------------------------------------------- frozen, typed values
class Record(dict):
    """A validated mapping: read-only, with attribute access (``cfg.vehicle.mass``) as well as items.

    It is a `dict` for everything that reads one (json, ``**``, iteration), but it cannot be changed:
    a different value is a new record (`replace`), or a ``--set`` override before loading. Lists in a
    record are tuples, so nothing inside it changes either.

    The sweep and training files load as these (a scenario's sections are pydantic models, qsmc/config.py).
    """

    __slots__ = ()

    def __getattr__(self, name: str) -> Any:
        try:
            return self[name]
        except KeyError:
            raise AttributeError(f"no key {name!r} here; keys: {', '.join(self)}") from None

    def _frozen(self, *args, **kwargs):
        raise TypeError("a loaded file's configuration is read-only: use .replace(key=value) or a --set override")

    __setitem__ = __delitem__ = __setattr__ = __delattr__ = _frozen
    clear = pop = popitem = setdefault = update = __ior__ = _frozen  # type: ignore[assignment]

    def replace(self, **changes: Any) -> "Record":
        """A copy with `changes` (frozen in turn)."""
        unknown = set(changes) - set(self)
        if unknown:
            raise KeyError(f"no such key: {', '.join(sorted(unknown))}")
        return type(self)({**self, **{k: freeze(v) for k, v in changes.items()}})

    def thaw(self) -> dict:
        """A plain, mutable deep copy (dicts and lists)."""
        return thaw(self)

    def __reduce__(self):
        return (type(self), (dict(self),))

    def __copy__(self) -> "Record":
        return self

    def __deepcopy__(self, memo) -> "Record":
        return self  # immutable all the way down

    def __repr__(self) -> str:
        return f"{type(self).__name__}({dict.__repr__(self)})"


def freeze(value: Any) -> Any:
    """Mappings become `Record`s and lists tuples, recursively (a spec's `freeze` gives sections their classes)."""
    if isinstance(value, Record):
        return value
    if isinstance(value, dict):
        return Record({k: freeze(v) for k, v in value.items()})
    if isinstance(value, (list, tuple)):
        return tuple(freeze(v) for v in value)
    return value


def thaw(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: thaw(v) for k, v in value.items()}
    if isinstance(value, tuple):
        return [thaw(v) for v in value]
    return value
