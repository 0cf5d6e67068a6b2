"""What is generated from the models (qsmc/config.py and the registries' blocks): the key table of
docs/scenarios.md and docs/scenario.schema.json."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from pydantic_core import PydanticUndefined

from .. import config, trajectories
from ..spec import _join
from .overrides import SCHEMA, Key
from .validating import _fixed_len
from .registered import compare_model, controller_models


def reference_table() -> str:
    """Markdown table of every scenario key with its default and unit (docs/scenarios.md embeds it)."""
    rows = ["| key | default | unit / allowed | note |", "|---|---|---|---|"]

    def fmt(v: Any) -> str:
        if v is PydanticUndefined:
            return "required"
        if isinstance(v, float) and math.isinf(v):
            return "inf"
        return "null" if v is None else f"`{v}`".replace("|", "\\|")

    def walk(k: Key, path: str, group_unit: str = "") -> None:
        kinds = k.kinds()
        if kinds is not None:
            default = k.model.model_fields["kind"].default
            rows.append(f"| `{path}.kind` | `{default}` | {', '.join(kinds)} | selects the fields below |")
            for kind, fields in kinds.items():
                for name, f in fields.items():
                    walk(Key(f.annotation, f), f"{path}.{name}" if len(kinds) == 1 else f"{path}.{name} ({kind})")
            return
        if k.model is config.CompareGainsConfig:
            rows.append(f"| `{path}.<kind>` | | mapping | {k.doc}: a controller's gain blocks, as `controller` |")
            return
        if k.model is not None and not k._profile():
            for name, f in k.model.model_fields.items():
                walk(Key(f.annotation, f), _join(path, name), k.unit)
            return
        item = k._seq()
        from .validating import _model_in

        item_model = _model_in(item) if item is not None else None
        default = k.info.get_default(call_default_factory=True) if k.info is not None else PydanticUndefined
        if isinstance(default, tuple) and not _fixed_len(k.info):
            default = list(default)  # a list of any length (a fixed-length vector stays a tuple)
        if item_model is not None:
            rows.append(f"| `{path}` | {fmt(default)} | list | {k.doc} |")
            for name, f in item_model.model_fields.items():
                walk(Key(f.annotation, f), f"{path}[].{name}")
            return
        unit = k.unit.replace("{unit}", group_unit)
        choices = _choices(k.ann)
        if choices:
            unit = ", ".join(choices) if len(choices) < 8 else "see metrics list"
        if k._profile():
            unit = f"profile, {unit}" if unit else "profile"
        rows.append(f"| `{path}` | {fmt(default)} | {unit} | {k.doc} |")

    walk(SCHEMA, "")
    return "\n".join(rows) + "\n"


def _choices(ann: Any) -> tuple[str, ...]:
    import typing

    if typing.get_origin(ann) is typing.Literal:
        return typing.get_args(ann)
    for a in typing.get_args(ann):
        c = _choices(a)
        if c:
            return c
    return ()


DOC_BEGIN, DOC_END = "<!-- BEGIN KEYS (python -m qsmc.scenario --update-docs) -->", "<!-- END KEYS -->"


def update_doc(path: Path) -> bool:
    """Rewrite the key table between the markers of docs/scenarios.md; True if it changed."""
    from ..output import update_between

    return update_between(path, DOC_BEGIN, DOC_END, reference_table())


def json_schema() -> dict:
    """The scenario models as one JSON Schema (draft 2020-12): `model_json_schema` of each, the registry-keyed
    blocks (controllers, compare.gains, trajectory kinds) put in place of their open sections."""
    from pydantic.json_schema import models_json_schema

    reg = {"controllers": controller_models(), "compare": compare_model()}
    kinds = {n: k.model for n, k in trajectories.kinds().items()}
    models = [config.ScenarioConfig, *kinds.values(), *reg["controllers"].values(), reg["compare"],
              *config.PROFILE_PARTS.values()]
    refs, top = models_json_schema([(m, "validation") for m in models], ref_template="#/$defs/{model}")
    defs = top["$defs"]

    def name(m) -> str:
        return refs[(m, "validation")]["$ref"].rsplit("/", 1)[-1]

    variants = []
    for kind, m in kinds.items():
        d = defs[name(m)]
        if kind != "hexagon":
            d["required"] = ["kind", *[r for r in d.get("required", []) if r != "kind"]]
        variants.append({"$ref": f"#/$defs/{name(m)}"})
    defs["TrajectoryConfig"] = {"description": config.TrajectoryConfig.__doc__.split("\n")[0], "oneOf": variants}
    variants = []
    for kind, m in reg["controllers"].items():
        d = defs[name(m)]
        d["properties"] = {"kind": {"const": kind}, **d["properties"]}
        if kind != "proposed":
            d["required"] = ["kind", *d.get("required", [])]
        variants.append({"$ref": f"#/$defs/{name(m)}"})
    defs["ControllerConfig"] = {"description": "a registered controller: kind, its gain blocks", "oneOf": variants}
    defs["CompareGainsConfig"] = {"$ref": f"#/$defs/{name(reg['compare'])}"}
    defs["profile"] = {"description": config.PROFILE_WHAT,
                       "anyOf": [{"type": "number"}, *({"$ref": f"#/$defs/{name(m)}"}
                                                      for m in config.PROFILE_PARTS.values())]}
    out = {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": "qsmc scenario",
           **defs.pop(name(config.ScenarioConfig)), "$defs": defs}
    out["title"] = "qsmc scenario"
    for k in ("trajectory", "controller"):  # their default is their default kind's, said by its variant
        out["properties"][k].pop("default", None)
    return _finite(out)


def _finite(v: Any) -> Any:
    """JSON has no inf: an infinite default is left out; a time profile refers to its one definition."""
    if isinstance(v, dict) and v.get("x-profile"):
        return {"$ref": "#/$defs/profile", **{k: x for k, x in v.items() if k in ("description", "default")}}
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items() if not (k == "default" and isinstance(x, float) and math.isinf(x))}
    if isinstance(v, list):
        return [_finite(x) for x in v]
    return v


def json_schema_text() -> str:
    """The scenario schema as JSON Schema (docs/scenario.schema.json): editors complete scenario files with it."""
    return json.dumps(json_schema(), indent=1, sort_keys=False, allow_nan=False) + "\n"
