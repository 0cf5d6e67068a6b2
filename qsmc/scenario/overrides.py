"""`--set path.to.key=value`: edits of the composed YAML tree that follow the schema along the path."""

from __future__ import annotations

import difflib
import re

import yaml
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from dataclasses import dataclass
from typing import Any

from .. import config
from ..spec import _NULL_TAG, ScenarioError, _is_null, _join, _show
from .composing import _check_tree, _compose_yaml
from .registered import _refresh, controller_model, controller_models
from .validating import _model_in


@dataclass(frozen=True)
class Key:
    """A key of the scenario models as --set follows it: its annotation and pydantic field (unit, note)."""

    ann: Any
    info: Any = None

    @property
    def unit(self) -> str:
        extra = getattr(self.info, "json_schema_extra", None)
        return extra.get("unit", "") if isinstance(extra, dict) else ""

    @property
    def doc(self) -> str:
        d = getattr(self.info, "description", None) or ""
        return d.removesuffix(f"[{self.unit}]").strip() if self.unit else d

    def _profile(self) -> bool:
        return config.is_profile(self.ann)

    def _seq(self) -> Any:
        ann = self.ann
        while hasattr(ann, "__metadata__"):
            ann = ann.__origin__
        for a in (ann, *(getattr(ann, "__args__", ()) or ())):
            b = a
            while hasattr(b, "__metadata__"):
                b = b.__origin__
            if getattr(b, "__origin__", None) is tuple:
                return b.__args__[0]
        return None

    @property
    def model(self) -> Any:
        return None if self._profile() or self._seq() is not None else _model_in(self.ann)

    @property
    def what(self) -> str:
        if self._profile():
            return "a number or a profile"
        if self._seq() is not None:
            return "a list"
        if self.model is not None:
            return "a mapping"
        text = str(self.ann)
        if "int" in text and "float" not in text:
            return "an integer"
        if "float" in text:
            return "a number"
        if "bool" in text:
            return "true or false"
        return "a value"

    def kinds(self) -> dict[str, dict[str, Any]] | None:
        """{kind: {key: FieldInfo}} of a block whose ``kind`` selects its keys, else None."""
        from .. import trajectories

        if self.model is config.TrajectoryConfig:
            return {n: {k: f for k, f in k_.model.model_fields.items() if k != "kind"}
                    for n, k_ in trajectories.kinds().items()}
        if self.model is config.ControllerConfig:
            return {n: dict(m.model_fields) for n, m in controller_models().items()}
        return None

    def keys(self) -> list[str]:
        if self._profile():
            return list(config.PROFILE_PARTS)
        kinds = self.kinds()
        if kinds is not None:
            return ["kind", *dict.fromkeys(k for fs in kinds.values() for k in fs)]
        if self.model is config.CompareGainsConfig:
            return list(_refresh()["names"])
        return list(self.model.model_fields) if self.model is not None else []

    @property
    def refused(self) -> dict[str, str]:
        return dict(getattr(self.model, "REFUSED", {}) or {})

    def child(self, part: str | int) -> "Key | None":
        item = self._seq()
        if item is not None:
            return Key(item, self.info) if isinstance(part, int) else None
        if isinstance(part, int):
            return None
        if self._profile():
            m = config.PROFILE_PARTS.get(part)
            return None if m is None else Key(m.model_fields[part].annotation, m.model_fields[part])
        kinds = self.kinds()
        if kinds is not None:
            if part == "kind":
                return Key(config.Str, self.model.model_fields["kind"])
            f = next((fs[part] for fs in kinds.values() if part in fs), None)
            return None if f is None else Key(f.annotation, f)
        if self.model is config.CompareGainsConfig:
            m = controller_model(part)
            return None if m is None else Key(m)
        f = self.model.model_fields.get(part) if self.model is not None else None
        return None if f is None else Key(f.annotation, f)


SCHEMA = Key(config.ScenarioConfig)


_SEG = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)")


def _parse_set(item: str) -> tuple[list[str | int], str]:
    if "=" not in item:
        raise ScenarioError(f"--set {item}: expected path.to.key=value")
    path, value = item.split("=", 1)
    parts: list[str | int] = []
    for seg in path.strip().split("."):
        m = _SEG.fullmatch(seg)
        if not m:
            raise ScenarioError(f"--set {item}: {path!r} is not a key path like controller.attitude.K or faults.rotor_speed[0].rotor")
        parts.append(m.group(1))
        parts.extend(int(i) for i in re.findall(r"\[(\d+)\]", m.group(2)))
    return parts, value


def schema_at(parts: list[str | int], label: str) -> tuple[Key, Key]:
    """(the key at key path `parts`, the key of its container), following the models alone (list items of any
    index); a path that is not a key path is a one-line ScenarioError starting with `label`."""
    spec = SCHEMA
    path = ""
    parent = SCHEMA
    for part in parts:
        parent = spec
        sub = spec.child(part)
        if sub is None:
            if isinstance(part, int):
                raise ScenarioError(f"{label}: {path}: is {spec.what}, not a list, so it has no item [{part}]")
            if part in spec.refused:
                raise ScenarioError(f"{label}: {_join(path, part)}: {spec.refused[part]}")
            keys = spec.keys()
            if not keys:
                raise ScenarioError(f"{label}: {path}: is {spec.what}, not a mapping, so it has no key {part!r}")
            hint = difflib.get_close_matches(part, keys, 1)
            extra = f"; did you mean {hint[0]!r}?" if hint else f"; allowed: {', '.join(keys)}"
            raise ScenarioError(f"{label}: {_join(path, part)}: no such key{extra}")
        spec, path = sub, _join(path, part)
    return spec, parent


def _apply_set(root: MappingNode, item: str) -> None:
    """Apply one ``--set path.to.key=value`` to the composed file, following the schema along the path.

    Missing mappings on the way are created, ``[n]`` may replace item n or append at n = length, and
    the value is YAML checked like the file (safe tags only, no aliases) and later by the schema.
    """
    parts, value = _parse_set(item)
    label = f"--set {item}"
    spec, parent = schema_at(parts, label)  # first the schema: is this a key path at all?
    path = ""
    for part in parts:
        path = _join(path, part)
    vnode = _compose_yaml(value, label, at_line=False) if value.strip() else None
    if vnode is None:
        vnode = ScalarNode(_NULL_TAG, "")
    _retag(vnode, label)
    _check_tree(vnode, label, path)
    mark = vnode.start_mark
    node: Node = root
    path = ""
    for i, part in enumerate(parts):  # then the file: find or make the containers on the way
        here = _join(path, part)
        if i == len(parts) - 1:
            kinds = parent.kinds() if part == "kind" else None
            switch = kinds is not None
            if switch:  # a new kind: the file's keys of the old kind go, but for those both kinds share
                was = _get_child(node, "kind")
                default = parent.model.model_fields["kind"].default
                old = kinds.get(was.value if isinstance(was, ScalarNode) else default, {})
            _put_child(node, part, vnode, label, path)
            if switch and isinstance(vnode, ScalarNode) and vnode.value in kinds:
                shared = {k for k, f in kinds[vnode.value].items() if k in old and repr(old[k]) == repr(f)}
                node.value[:] = [(k, v) for k, v in node.value if k.value == "kind" or k.value in shared
                                 or k.start_mark.name.startswith("--set")]
            return
        want = SequenceNode if isinstance(parts[i + 1], int) else MappingNode
        child = _get_child(node, part)
        if child is None or _is_null(child):
            child = want("tag:yaml.org,2002:" + ("seq" if want is SequenceNode else "map"), [], mark, mark)
            _put_child(node, part, child, label, path)
        elif not isinstance(child, want):
            raise ScenarioError(f"{label}: {here}: is {_show(child)} in the scenario, not a "
                                f"{'list' if want is SequenceNode else 'mapping'}; set the whole value instead")
        node, path = child, here


def _get_child(node: Node, part: str | int) -> Node | None:
    if isinstance(part, int):
        return node.value[part] if isinstance(node, SequenceNode) and part < len(node.value) else None
    return next((v for k, v in node.value if k.value == part), None) if isinstance(node, MappingNode) else None


def _put_child(node: Node, part: str | int, new: Node, label: str, path: str) -> None:
    """Set key or item `part` of `node` (a mapping or list, as `_apply_set` ensures) to `new`."""
    if isinstance(part, int):
        n = len(node.value)
        if part < n:
            node.value[part] = new
        elif part == n:
            node.value.append(new)
        else:
            raise ScenarioError(f"{label}: {path}: has no item [{part}]: it has {n} (use [{n}] to add one)")
        return
    for j, (k, _) in enumerate(node.value):
        if k.value == part:
            node.value[j] = (k, new)
            return
    node.value.append((ScalarNode("tag:yaml.org,2002:str", part, new.start_mark, new.start_mark), new))


def _retag(node: Node, label: str) -> None:
    mark = yaml.Mark(label, 0, 0, 0, None, None)
    node.start_mark = node.end_mark = mark
    for child in (node.value if isinstance(node, SequenceNode) else
                  [x for kv in node.value for x in kv] if isinstance(node, MappingNode) else []):
        _retag(child, label)


def apply_overrides(root: MappingNode, overrides: list[str] | tuple[str, ...]) -> MappingNode:
    """A copy of the composed tree `root` with ``--set`` `overrides` applied (`root` itself if there are none);
    their values are checked later, by `resolve`."""
    if not overrides:
        return root
    root = _copy_tree(root)
    for item in overrides:
        _apply_set(root, item)
    return root


def _copy_tree(node: Node) -> Node:
    """A copy of the mappings and lists of a composed tree (what `_apply_set` changes); scalars are shared."""
    if isinstance(node, MappingNode):
        return MappingNode(node.tag, [(k, _copy_tree(v)) for k, v in node.value], node.start_mark, node.end_mark,
                           node.flow_style)
    if isinstance(node, SequenceNode):
        return SequenceNode(node.tag, [_copy_tree(v) for v in node.value], node.start_mark, node.end_mark,
                            node.flow_style)
    return node
