"""The typed sections of a scenario: which class each mapping of the schema loads as, and the text of
qsmc/config.py, the module that defines those classes (written by ``python -m qsmc.scenario --update-docs``).

Each `Map` of the schema is a section; its class is named by `Map.type_name`, or from its key when it has
none (``wind.turbulence`` -> ``TurbulenceConfig``; list items need a name of their own). Tagged blocks get
a class for the block (``TrajectoryConfig``, ``ControllerConfig``) and, for the built-in trajectory kinds,
one per kind. Sections whose keys come from the controller registry are open classes (``GainBlock``,
``ControllerGainsConfig``, ``CompareGainsConfig``), except the shaping block every built-in controller
shares (``ShapingConfig``). Nothing but names is written in qsmc/config.py: the defaults, units and
bounds stay in the schema, and the field comments are generated from it.
"""

from __future__ import annotations

import json
import textwrap
from dataclasses import dataclass, field

from .. import config, trajectories
from ..controllers.shaping import SHAPING
from ..spec import RECORD_TYPES, Bool, ListOf, Map, Num, ProfileSpec, Record, Spec, Str, Tagged, Vec
from . import schema


@dataclass
class Section:
    name: str  # the class name
    path: str  # where it is in a scenario, e.g. "faults.rotors[]"
    fields: dict[str, Spec]  # its declared keys
    doc: str
    base: str = "Record"
    more: str = ""  # what its other keys are, for a section whose keys (also) come from a registry
    specs: list[Spec] = field(default_factory=list)  # the specs whose records it holds
    paths: list[str] = field(default_factory=list)  # every place it is used (several: one class, same keys)


def _camel(key: str) -> str:
    return "".join(part[:1].upper() + part[1:] for part in key.split("_"))


def name_sections(spec: Spec = schema.SCHEMA, path: str = "") -> None:
    """Give every Map of the static schema its class name (`type_name`), from its key where it has none."""
    if isinstance(spec, Map) and not isinstance(spec, schema._GainsByKind):
        if not spec.type_name:
            key = path.rsplit(".", 1)[-1]
            if not key or key.endswith("[]"):
                raise ValueError(f"the mapping at {path or '<top>'} needs a type_name (list items and the top)")
            spec.type_name = _camel(key) + "Config"
        for k, s in spec.fields.items():
            name_sections(s, f"{path}.{k}" if path else k)
    elif isinstance(spec, ListOf):
        name_sections(spec.item, path + "[]")


def _builtin_trajectories() -> dict[str, trajectories.Kind]:
    return {n: k for n, k in trajectories.kinds().items()
            if getattr(k.factory, "__module__", "") == trajectories.__name__}


def sections() -> list[Section]:
    """Every section class, bases before the classes derived from them."""
    name_sections()
    out: dict[str, Section] = {}

    def add(sec: Section, spec: Spec | None) -> None:
        have = out.setdefault(sec.name, sec)
        if list(have.fields) != list(sec.fields):
            raise ValueError(f"{sec.name} names two sections with different keys: {have.path} and {sec.path}")
        have.paths.append(sec.path)
        if have is not sec:
            for k, s in sec.fields.items():
                have.fields[k] = [*_as_list(have.fields[k]), s]  # type: ignore[assignment]  # one key, several specs
        if spec is not None:
            have.specs.append(spec)

    gains_doc = "Its other keys are the controller's gain blocks (`GainBlock`), from the controller registry."
    add(Section("GainBlock", "controller.<block>", {}, "A block of a controller's gains, from the controller "
                "registry (qsmc/controllers/registry.py): gain name -> value."), None)
    add(Section("ShapingConfig", "controller.shaping", {k: schema._gain_spec(g) for k, g in SHAPING.items()},
                "The thrust and attitude reference shaping every built-in controller shares "
                "(qsmc/controllers/shaping.py).", base="GainBlock"), None)
    add(Section("ControllerGainsConfig", "compare.gains.<kind>",
                {"gains_file": schema.GAINS_FILE},
                "A controller's gains: one block per name the registry gives it.", more=gains_doc), None)

    def walk(spec: Spec, path: str) -> None:
        if isinstance(spec, schema._GainsByKind):
            add(Section(spec.type_name, path, {}, "The gains of the controllers other than `controller.kind`: "
                        "one `ControllerGainsConfig` per registered controller name."), spec)
        elif isinstance(spec, Map):
            add(Section(spec.type_name, path, dict(spec.fields), spec.doc), spec)
            for k, s in spec.fields.items():
                walk(s, f"{path}.{k}" if path else k)
        elif isinstance(spec, ListOf):
            walk(spec.item, path + "[]")
        elif isinstance(spec, schema._ControllerBlock):
            add(Section(spec.type_name, path, {"kind": schema._Kind()}, spec.doc, base="ControllerGainsConfig",
                        more=gains_doc), spec)
        elif isinstance(spec, Tagged):
            add(Section(spec.type_name, path, {"kind": Str()}, spec.doc,
                        more="Its other keys are the kind's; the built-in kinds have classes of their own."), spec)
            for kind, k in _builtin_trajectories().items():
                add(Section(_camel(kind) + "Config", path, {"kind": Str(choices=(kind,)), **k.fields},
                            f"kind `{kind}`, {k.doc}" if k.doc else f"kind `{kind}`", base=spec.type_name), None)
                for key, s in k.fields.items():
                    walk(s, f"{path}.{key}")

    walk(schema.SCHEMA, "")
    order: list[Section] = []
    done = {"Record"}
    pending = list(out.values())
    while pending:  # bases first, else in the order of the schema
        sec = next(s for s in pending if s.base in done)
        pending.remove(sec)
        order.append(sec)
        done.add(sec.name)
    return order


# --------------------------------------------------------------------------- binding the classes to the schema
def bind() -> None:
    """Make the schema's sections load as qsmc.config's classes (`RECORD_TYPES`, `Record._spec`)."""
    name_sections()
    classes = {n: c for n, c in vars(config).items()
               if isinstance(c, type) and issubclass(c, Record) and c.__module__ == config.__name__}
    RECORD_TYPES.update(classes)

    def walk(spec: Spec) -> None:
        if isinstance(spec, (Map, Tagged)) and spec.type_name in classes and classes[spec.type_name]._spec is None:
            classes[spec.type_name]._spec = spec  # `replace` re-freezes through it
        if isinstance(spec, Map) and not isinstance(spec, schema._GainsByKind):
            for s in spec.fields.values():
                walk(s)
        elif isinstance(spec, ListOf):
            walk(spec.item)

    walk(schema.SCHEMA)
    walk(trajectories.WAYPOINT)
    traj = schema.SCHEMA.fields["trajectory"]
    traj.kind_types = dict(getattr(config, "TRAJECTORY_KINDS", {}))


# --------------------------------------------------------------------------- generating qsmc/config.py
def _annotation(spec: Spec) -> str:
    if isinstance(spec, Num):
        t = "int" if spec.integer else "float"
    elif isinstance(spec, Bool):
        t = "bool"
    elif isinstance(spec, Str):
        choices = None if isinstance(spec, schema._Kind) else spec.choices
        t = f"Literal[{', '.join(json.dumps(c) for c in choices)}]" if choices else "str"
    elif isinstance(spec, Vec):
        t = f"tuple[{_annotation(spec.elem)}, ...]"
    elif isinstance(spec, ListOf):
        t = f"tuple[{_annotation(spec.item)}, ...]"
    elif isinstance(spec, ProfileSpec):
        t = "ProfileConfig"
    elif isinstance(spec, (Map, Tagged)):
        t = spec.type_name or "Record"
    else:
        t = "object"
    nullable = getattr(spec, "nullable", False) or (spec.default is None and not isinstance(spec, (Map, Tagged)))
    return f"{t} | None" if nullable else t


def _as_list(spec) -> list[Spec]:
    return spec if isinstance(spec, list) else [spec]


def _comment(specs: Spec | list[Spec]) -> str:
    """'[unit] doc' of a key; of a key that several sections share: '[unit | unit | ...] doc'."""
    specs = _as_list(specs)
    units = list(dict.fromkeys(getattr(s, "unit", "") or getattr(getattr(s, "elem", None), "unit", "") for s in specs))
    docs = list(dict.fromkeys(s.doc for s in specs))
    words = ([f"[{' | '.join(units)}]"] if any(units) else []) + ([" | ".join(docs)] if any(docs) else [])
    return " ".join(words)


def _wrap_field(key: str, ann: str, comment: str) -> list[str]:
    line = f"    {key}: {ann}"
    if len(line) > 110 and ann.startswith("Literal["):  # a long choice list: one line per few choices
        inner = ann[len("Literal["):-1]
        body = textwrap.wrap(inner, 100, break_long_words=False, break_on_hyphens=False)
        lines = [f"    {key}: Literal[", *(f"        {b}" for b in body), "    ]"]
        return lines[:-1] + [lines[-1] + (f"  # {comment}" if comment else "")]
    if comment:
        full = f"{line}  # {comment}"
        if len(full) <= 120:
            return [full]
        return [f"    # {c}" for c in textwrap.wrap(comment, 112)] + [line]
    return [line]


HEADER = '''"""The typed sections of a scenario: the classes of what `qsmc.scenario.load(...).cfg` holds.

GENERATED by `python -m qsmc.scenario --update-docs` from the scenario schema (qsmc/scenario/schema.py),
the controller registry's shaping block and the built-in trajectory kinds (qsmc/scenario/classes.py
writes it): do not edit by hand; tests/test_typed_config.py fails while it is stale.

Each class is a read-only `qsmc.spec.Record` (a dict with attribute access) that declares its keys for
editors and type checkers. The defaults, units and bounds are the schema's (docs/scenarios.md lists
them); the comments repeat each key's unit and note.
"""

from __future__ import annotations

from typing import Literal

from .spec import Record

ProfileConfig = float | Record  # a time profile: a number, or one of {constant, sine, window, sum} (qsmc.profiles)'''


def module_text() -> str:
    """The text of qsmc/config.py."""
    out = [HEADER]
    secs = sections()
    for sec in secs:
        paths = list(dict.fromkeys(sec.paths))
        where = ", ".join(f"`{p}`" for p in paths)
        words = f"The {where} section{'s' if len(paths) > 1 else ''} of a scenario" if sec.path else \
            "A whole scenario (`scenario.load(...).cfg`)"
        words += f": {sec.doc.rstrip('.')}." if sec.doc else "."
        if sec.more:
            words += f" {sec.more}"
        lines = textwrap.wrap(words, 112)
        body = ['    """' + lines[0], *(f"    {x}" for x in lines[1:])]
        body[-1] += '"""' if len(body) == 1 else ""
        if len(body) > 1:
            body.append('    """')
        out += ["", "", f"class {sec.name}({sec.base}):", *body, "", "    __slots__ = ()"]
        if sec.fields:
            out.append("")
        for key, spec in sec.fields.items():
            out += _wrap_field(key, _annotation(_as_list(spec)[0]), _comment(spec))
    kinds = [s for s in secs if s.base == schema.SCHEMA.fields["trajectory"].type_name]
    out += ["", "", "# the trajectory kinds that have a class of their own (others load as TrajectoryConfig)",
            "TRAJECTORY_KINDS = {" + ", ".join(f"{s.fields['kind'].choices[0]!r}: {s.name!r}" for s in kinds) + "}"]
    return "\n".join(out) + "\n"
