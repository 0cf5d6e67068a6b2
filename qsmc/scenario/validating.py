"""From a composed YAML tree to a validated model: the tree becomes plain data (scalars constructed by PyYAML's safe
loader only), pydantic validates it against a model, and each pydantic error is mapped back to the YAML node at its
location: one line, ``file:line:col: key.path: message``.

The models: a scenario's `ScenarioConfig` (qsmc/config.py), a sweep file's `SweepConfig` and the environments'
draws `DrawsConfig` (qsmc/sweep_file.py), a training file's `TrainConfig` (qsmc/tune_training.py). Errors the models
raise themselves: `config.rule` (ctx ``at_key``: at the key's node; ``name_up``: named by the container's path),
``expected`` (``expected <what>, got <the value as written>``), ``choice``, ``refused``, ``profile``."""

from __future__ import annotations

import difflib
import math
import re
from typing import Any

import yaml
from pydantic import BaseModel, RootModel, ValidationError
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from .. import config
from ..spec import Loc, ScenarioError, _fail, _join, _Loader, _loc, _show

_LOADER = _Loader("")


def to_data(node: Node, file: str, path: str = "") -> Any:
    """The plain Python value of a composed node: dicts, lists, and scalars as the safe loader makes them."""
    if isinstance(node, MappingNode):
        return {k.value: to_data(v, file, _join(path, k.value)) for k, v in node.value}
    if isinstance(node, SequenceNode):
        return [to_data(v, file, _join(path, i)) for i, v in enumerate(node.value)]
    try:
        return _LOADER.construct_object(node)
    except (yaml.YAMLError, ValueError, KeyError, TypeError):  # e.g. `!!int abc`, an int of 5000 digits
        tag = node.tag.rsplit(":", 1)[-1]
        raise _fail(_loc(node, file), path, f"{_show(node)} is not a valid YAML {tag}") from None


def validate(model: type[BaseModel], data: Any, root: Node, file: str, prefix: tuple = ()) -> Any:
    """`model.model_validate(data)` of the data of node `root` (at key path `prefix` in its file); a failure is the
    ScenarioError of its first error in the file."""
    try:
        return model.model_validate(data)
    except ValidationError as e:
        raise error_of(e, root, file, model, prefix) from None


def _node_at(root: Node, loc: tuple) -> tuple[Node, Node | None, int]:
    """(the deepest node along `loc`, the key node of its last step if it is a mapping key, how many steps found)."""
    node, knode, n = root, None, 0
    for part in loc:
        if isinstance(part, int) and isinstance(node, SequenceNode) and part < len(node.value):
            node, knode = node.value[part], None
        elif isinstance(part, str) and isinstance(node, MappingNode):
            pair = next(((k, v) for k, v in node.value if k.value == part), None)
            if pair is None:
                break
            knode, node = pair
        else:
            break
        n += 1
    return node, knode, n


def error_of(e: ValidationError, root: Node, file: str, model: type[BaseModel] = config.ScenarioConfig,
             prefix: tuple = ()) -> ScenarioError:
    errors = e.errors(include_url=False)

    def where(err: dict) -> tuple:
        node, knode, n = _node_at(root, tuple(err["loc"]))
        # a missing key is reported after everything written in its mapping (an unknown key there is likelier the
        # cause: `trails:` for `trials:`)
        m = node.end_mark if err["type"] == "missing" and n < len(err["loc"]) else (knode or node).start_mark
        return (m.name.startswith("--set"), m.line, m.column)

    locs = [tuple(x["loc"]) for x in errors]  # an item's error, not its list's follow-on length error
    errors = [x for x in errors if not any(len(o) > len(x["loc"]) and o[:len(x["loc"])] == tuple(x["loc"])
                                           for o in locs)]
    return message(min(errors, key=where), root, file, model, prefix)


def _path(loc: tuple) -> str:
    path = ""
    for p in loc:
        path = _join(path, p)
    return path


def _field(model: type[BaseModel], loc: tuple, data_root: Node) -> Any:
    """The pydantic FieldInfo at `loc` (None where the models do not say: list items, registry-keyed blocks)."""
    from .registered import controller_model, trajectory_model

    cls: Any = model
    info = None
    node: Node | None = data_root
    keyed = None  # the annotation of a mapping's values, when the last field was a {key: value} mapping
    here: Any = model  # the annotation `cls` came from
    if issubclass(model, RootModel):  # a file that is one {key path: value} mapping (the environments' draws)
        here = model.model_fields["root"].annotation
        cls, keyed = _model_in(here), _mapping_values(here)
    for i, part in enumerate(loc):
        if isinstance(part, int):
            node = node.value[part] if isinstance(node, SequenceNode) and part < len(node.value) else None
            continue
        if keyed is not None:  # `part` is a key of a mapping (a sweep file's key paths): on to its value
            cls, here, keyed, info = _model_in(keyed), keyed, None, None
            node = _node_at(node, (part,))[0] if isinstance(node, MappingNode) else None
            continue
        if not (isinstance(cls, type) and issubclass(cls, BaseModel)):
            return None
        if cls is config.TrajectoryConfig or cls is config.ControllerConfig:
            kind_node = _node_at(node, ("kind",))[0] if isinstance(node, MappingNode) else None
            default = "hexagon" if cls is config.TrajectoryConfig else "proposed"
            kind = kind_node.value if isinstance(kind_node, ScalarNode) and kind_node is not node else default
            cls = (trajectory_model if cls is config.TrajectoryConfig else controller_model)(kind) or cls
        elif cls is config.CompareGainsConfig:
            cls = here = controller_model(part)
            info = None
            node = _node_at(node, (part,))[0] if isinstance(node, MappingNode) else None
            continue
        if part not in cls.model_fields:  # one of a union's models (a distribution, a profile): the one with `part`
            cls = next((m for m in _models_in(here) if part in m.model_fields), cls)
        info = cls.model_fields.get(part)
        if info is None:
            return None
        cls, here = _model_in(info.annotation), info.annotation
        keyed = _mapping_values(info.annotation)
        node = _node_at(node, (part,))[0] if isinstance(node, MappingNode) else None
    return info


def _models_in(ann: Any) -> list:
    """Every model class inside an annotation (the members of a union), in order."""
    if isinstance(ann, type) and issubclass(ann, BaseModel):
        return [ann]
    out = [m for a in getattr(ann, "__args__", ()) or () for m in _models_in(a)]
    origin = getattr(ann, "__origin__", None)
    if origin is not None and hasattr(ann, "__metadata__"):
        out += [m for m in _models_in(origin) if m not in out]
    return out


def _mapping_values(ann: Any) -> Any:
    """The value annotation of a ``dict[str, X]`` annotation (inside Annotated / Optional), else None."""
    while hasattr(ann, "__metadata__"):
        ann = ann.__origin__
    if getattr(ann, "__origin__", None) is dict:
        return ann.__args__[1]
    for a in getattr(ann, "__args__", ()) or ():
        if a is not type(None) and getattr(a, "__origin__", None) is dict:
            return a.__args__[1]
    return None


def _model_in(ann: Any) -> Any:
    """The model class inside an annotation (X, X | None, tuple[X, ...], Annotated[...]), else None."""
    if isinstance(ann, type) and issubclass(ann, BaseModel):
        return ann
    for a in getattr(ann, "__args__", ()) or ():
        m = _model_in(a)
        if m is not None:
            return m
    origin = getattr(ann, "__origin__", None)
    if origin is not None and hasattr(ann, "__metadata__"):
        return _model_in(origin)
    return None


def _keys_at(model: type[BaseModel], loc: tuple, root: Node) -> tuple[list[str], str]:
    """(the keys allowed in the mapping at `loc`, a label for messages)."""
    from .registered import controller_model, trajectory_model

    if not loc:
        return list(model.model_fields), ""
    info = _field(model, loc, root)
    cls = _model_in(info.annotation) if info is not None else None
    if cls is None:
        parent = _field(model, loc[:-1], root) if len(loc) > 1 else None
        pcls = _model_in(parent.annotation) if parent is not None else None
        if pcls is config.CompareGainsConfig:
            cls = controller_model(loc[-1])
    if cls is None and isinstance(loc[-1], int):
        parent = _field(model, loc[:-1], root)
        cls = _model_in(parent.annotation) if parent is not None else None
    node = _node_at(root, loc)[0]
    label = ""
    if cls in (config.TrajectoryConfig, config.ControllerConfig):
        kind_node, _, n = _node_at(node, ("kind",))
        default = "hexagon" if cls is config.TrajectoryConfig else "proposed"
        kind = kind_node.value if n == 1 and isinstance(kind_node, ScalarNode) else default
        sub = (trajectory_model if cls is config.TrajectoryConfig else controller_model)(kind)
        label = f" for {_path(loc)} kind {kind!r}"
        if sub is not None:
            return [k for k in sub.model_fields if k != "kind"], label
    if cls is None:
        return [], ""
    return list(cls.model_fields), label


def message(err: dict, root: Node, file: str, model: type[BaseModel] = config.ScenarioConfig,
            prefix: tuple = ()) -> ScenarioError:
    """The one-line ScenarioError of one pydantic error (`prefix`: the key path of `root` in its file)."""
    loc = tuple(err["loc"])
    kind = err["type"]
    ctx = err.get("ctx") or {}
    node, knode, n = _node_at(root, loc)
    found = n == len(loc)
    path = _path(prefix + loc[:len(loc) - int(ctx.get("name_up", 0))])  # name_up: named by its container's path
    show = _show(node) if found else repr(err.get("input"))
    at = _loc(node, file)

    def fail(text: str, at_key: bool = False) -> ScenarioError:
        return _fail(_loc(knode, file) if at_key and knode is not None else at, path, text)

    info = _field(model, loc, root) if found else None
    unit = ((info.json_schema_extra or {}).get("unit", "") if info is not None and isinstance(
        info.json_schema_extra, dict) else "")
    if not unit and isinstance(loc[-1] if loc else None, int):  # an item of a vector: its unit is the vector's
        parent = _field(model, loc[:-1], root)
        if parent is not None and isinstance(parent.json_schema_extra, dict):
            unit = parent.json_schema_extra.get("unit", "")
    if "{unit}" in unit:  # a key of a section whose unit is its group's (sensors.<group>)
        group = _field(model, tuple(p for p in loc[:-1] if not isinstance(p, int)), root)
        extra = getattr(group, "json_schema_extra", None)
        unit = unit.replace("{unit}", extra.get("unit", "") if isinstance(extra, dict) else "")
    if kind == "missing":
        return _fail(_loc(node, file), path, "required key is missing")
    if kind == "extra_forbidden":
        keys, label = _keys_at(model, loc[:-1], root)
        refused = _refused_at(model, loc[:-1], root)
        if loc[-1] in refused:
            return fail(refused[loc[-1]], at_key=True)
        hint = difflib.get_close_matches(str(loc[-1]), keys, 1)
        extra = f"; did you mean {hint[0]!r}?" if hint else f"; allowed: {', '.join(keys)}"
        return fail(f"unknown key{label}{extra}", at_key=True)
    if kind in ("float_type", "float_parsing"):
        v = err.get("input")
        huge = isinstance(v, int) and not isinstance(v, bool)  # an integer beyond the float range
        return fail(f"expected a finite number, got {show}" if huge else f"expected a number, got {show}")
    if kind == "profile":
        return fail(f"expected {err['msg']}")
    if kind == "refused":
        return fail(str(err["msg"]), at_key=True)
    if kind == "rule" and ctx.get("at_key"):  # a problem of a mapping's key (a sweep file's key path)
        return fail(str(err["msg"]), at_key=True)
    if kind == "expected":  # a value of the wrong shape, said in its own words
        return fail(f"expected {ctx['what']}, got {show}")
    if kind in ("int_type", "int_parsing", "int_from_float"):
        v = err.get("input")
        infinite = isinstance(v, float) and not math.isfinite(v)  # .inf, .nan, 1e400 where an integer belongs
        return fail(f"expected a finite number, got {show}" if infinite else f"expected an integer, got {show}")
    if kind == "finite_number":
        return fail(f"expected a finite number, got {show}")
    if kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        word = {"greater_than": ">", "greater_than_equal": ">=", "less_than": "<", "less_than_equal": "<="}[kind]
        bound = next(iter(ctx.values()))
        v = err.get("input")
        got = f"{v:g}" if isinstance(v, (int, float)) else show
        return fail(f"must be {word} {bound:g}{' ' + unit if unit else ''}, got {got}")
    if kind == "string_type":
        return fail(f"expected a string, got {show}")
    if kind == "bool_type":
        return fail(f"expected true or false, got {show}")
    if kind in ("model_type", "dict_type", "model_attributes_type"):
        return fail(f"expected a mapping, got {show}")
    if kind in ("tuple_type", "list_type"):
        fixed = _fixed_len(info)
        return fail(f"expected a list of {fixed} numbers, got {show}" if fixed else f"expected a list, got {show}")
    if kind in ("too_short", "too_long"):
        fixed = _fixed_len(info)
        got = ctx.get("actual_length")
        if fixed:
            return fail(f"expected a list of {fixed} numbers, got {got} items")
        return fail(f"expected at least {ctx.get('min_length')} items, got {got}")
    if kind == "literal_error" and not isinstance(err.get("input"), str):
        return fail(f"expected a string, got {show}")
    if kind == "literal_error":
        choices = re.findall(r"'((?:[^'\\]|\\.)*)'", str(ctx.get("expected", "")))
        return fail(_unknown(err.get("input"), choices))
    if kind == "choice":
        if ctx.get("at_key"):
            key_node = node.value[0][0] if isinstance(node, MappingNode) and node.value else node
            return _fail(_loc(key_node, file), path, _unknown(ctx["value"], list(ctx["choices"])))
        text = _unknown(ctx["value"], list(ctx["choices"]))
        return fail(text + (f"; {ctx['why']}" if ctx.get("why") else ""))
    if kind == "string_pattern_mismatch":
        what = (info.json_schema_extra or {}).get("pattern_what") if info is not None and isinstance(
            info.json_schema_extra, dict) else None
        what = what or _pattern_what(model, loc) or f"a string matching {ctx.get('pattern')}"
        return fail(f"expected {what}, got {show}")
    if kind == "value_error":
        return fail(str(err["msg"]).removeprefix("Value error, "))
    return fail(str(err["msg"]))


def _pattern_what(model: type[BaseModel], loc: tuple) -> str | None:
    if loc == ("name",):
        return config.NAME_WHAT
    return None


def _fixed_len(info: Any) -> int | None:
    if info is None:
        return None
    import annotated_types as at

    for m in (*info.metadata, *getattr(info.annotation, "__metadata__", ())):
        if isinstance(m, at.Len) and m.min_length == m.max_length:
            return m.min_length
    return None


def _refused_at(model: type[BaseModel], loc: tuple, root: Node) -> dict[str, str]:
    from .registered import trajectory_model

    info = _field(model, loc, root) if loc else None
    cls = _model_in(info.annotation) if info is not None else (model if not loc else None)
    if cls is config.TrajectoryConfig:
        kind_node, _, n = _node_at(_node_at(root, loc)[0], ("kind",))
        kind = kind_node.value if n == 1 and isinstance(kind_node, ScalarNode) else "hexagon"
        cls = trajectory_model(kind)
    return dict(getattr(cls, "REFUSED", {}) or {})


def _unknown(value: Any, choices: list[str]) -> str:
    hint = difflib.get_close_matches(str(value), choices, 1)
    extra = f"; did you mean {hint[0]!r}?" if hint else ""
    return f"unknown value {value!r}, expected one of {', '.join(choices)}{extra}"


__all__ = ["Loc", "error_of", "message", "to_data", "validate"]
