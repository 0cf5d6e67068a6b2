"""The safe YAML loader every qsmc file is read with, and its one-line errors.

`_Loader` composes YAML with PyYAML's safe loader only (no tags but the standard ones, no aliases, at most
`MAX_DEPTH` levels; `scenario.composing` refuses merge keys and duplicates), so no value is ever evaluated.
Every problem is a `ScenarioError` whose text is one line naming the file, line, column and key (`_fail`, `Loc`).
The keys of every file are pydantic models, validated through `scenario.validating` (which maps each error back
to its YAML node): a scenario's in qsmc/config.py, a sweep file's in qsmc/sweep.py, a training file's in
qsmc/tune_training.py.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

import yaml
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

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
