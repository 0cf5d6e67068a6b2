"""The sections whose keys come from a registry, as pydantic models built from it: each controller's block (its gain
blocks from `registry.Gain`, its options, ``gains_file``), ``compare.gains`` (one block per registered controller)
and the trajectory kinds (`trajectories.Kind.model`). Built once per registry version; `bind` hands them to
`qsmc.config`'s open sections (`config.KEYS`)."""

from __future__ import annotations

from typing import Any

from pydantic import ValidationError, create_model

from .. import config, trajectories
from ..config import ControllerGainsConfig, Float, GainBlock, Int, Section, ShapingConfig, key
from ..controllers import registry
from ..controllers.registry import Gain
from ..controllers.shaping import SHAPING

_CACHE: dict[str, Any] = {"version": None}


def gain_key(g: Gain) -> tuple[Any, Any]:
    """(annotation, Field) of one registered gain: its default, unit, bounds and note."""
    bounds = {b: getattr(g, b) for b in ("gt", "ge", "lt", "le") if getattr(g, b) is not None}
    default = int(g.default) if g.integer else g.default  # an integer gain's default is an integer, however written
    return (Int if g.integer else Float), key(default, g.doc, unit=g.unit, **bounds)


def _block_model(name: str, gains: dict[str, Gain]) -> type[Section]:
    """The model of one gain block; its checked values load as `open_class` (GainBlock or ShapingConfig)."""
    m = create_model(name, __base__=Section, **{k: gain_key(g) for k, g in gains.items()})
    m.OPEN = ShapingConfig if gains is SHAPING else GainBlock  # type: ignore[attr-defined]
    return m


def _refresh() -> dict[str, Any]:
    version = registry.version()
    if _CACHE["version"] != version:
        _CACHE.update(version=version, controllers={}, blocks={}, defaults={}, names=registry.names())
    return _CACHE


def _block(kind: str, b: str, gains: dict[str, Gain]) -> type[Section]:
    blocks = _refresh()["blocks"]
    if id(gains) not in blocks:  # kinds that share a block (the shaping) share its model
        blocks[id(gains)] = _block_model("ShapingGains" if gains is SHAPING else f"{kind}_{b}_gains", gains)
    return blocks[id(gains)]


def controller_model(kind: str) -> type[Section] | None:
    """The model of controller `kind`'s block (without ``kind``), or None for a kind the registry does not know.
    Built when a scenario first names the kind (a model costs ~1 ms to build; most scenarios name one or two)."""
    models = _refresh()["controllers"]
    if kind not in models:
        e = registry.entries().get(kind)
        if e is None:
            return None
        fields: dict[str, Any] = {b: (_block(kind, b, gains), key(_block(kind, b, gains)))
                                  for b, gains in e.gains.items()}
        fields.update(e.options)
        fields["gains_file"] = (ControllerGainsConfig.model_fields["gains_file"].annotation,
                                ControllerGainsConfig.model_fields["gains_file"])
        models[kind] = create_model(f"{kind}_block", __base__=Section, **fields)
    return models[kind]


def controller_models() -> dict[str, type[Section]]:
    """{kind: model of its block} of every registered controller (the docs and --set paths)."""
    return {n: controller_model(n) for n in _refresh()["names"]}


def controller_gains() -> dict[str, dict[str, type[Section]]]:
    """{kind: {block: model of its gains}} for every registered controller (scenario.controller_gains, as before)."""
    return {n: {b: f.annotation for b, f in m.model_fields.items() if getattr(f.annotation, "OPEN", None)}
            for n, m in controller_models().items()}


def compare_model() -> type[Section]:
    """compare.gains as one model (for the JSON Schema): a block per registered controller."""
    return create_model("CompareGains", __base__=Section, **{n: (m, key(m)) for n, m in controller_models().items()})


def controller_defaults(kind: str) -> ControllerGainsConfig:
    """Controller `kind`'s block with every key at its registered default (what compare.gains holds for a kind the
    scenario does not write), built without validation: the defaults are the registry's own."""
    defaults = _refresh()["defaults"]
    if kind not in defaults:
        e = registry.get(kind)
        blocks = {b: (ShapingConfig if gains is SHAPING else GainBlock).model_construct(
            **{k: (int(g.default) if g.integer else g.default) for k, g in gains.items()})
            for b, gains in e.gains.items()}
        options = {k: f.default for k, (_, f) in e.options.items()}
        defaults[kind] = ControllerGainsConfig.model_construct(gains_file=None, **blocks, **options)
    return defaults[kind]


def opened(value: Any) -> Any:
    """A checked gain block as its open class (`GainBlock`, `ShapingConfig`); any other value as it is."""
    cls = getattr(type(value), "OPEN", None)
    return cls.model_construct(**dict(value.items())) if cls is not None else value


class _CompareGains:
    """compare.gains: each block the scenario writes checked against its controller's model, the others the
    registered defaults; one ControllerGainsConfig per registered controller."""

    @staticmethod
    def model_validate(data: dict) -> dict:
        from ..config import error_at
        from pydantic_core import PydanticCustomError

        names = _refresh()["names"]
        for k in data:
            if k not in names:
                raise error_at((k,), PydanticCustomError("extra_forbidden", "Extra inputs are not permitted"), data[k])
        out = {}
        errors = []
        for k in names:
            if k in data:
                try:
                    m = controller_model(k).model_validate(data[k])
                except ValidationError as e:
                    errors += [{**x, "loc": (k, *x["loc"])} for x in e.errors()]
                    continue
                out[k] = ControllerGainsConfig.model_construct(**{b: opened(v) for b, v in m.items()})
            else:
                out[k] = controller_defaults(k)
        if errors:
            raise ValidationError.from_exception_data("compare.gains", [
                {"type": PydanticCustomError(x["type"], x["msg"].replace("{", "{{").replace("}", "}}"),
                                             x.get("ctx") or {}), "loc": x["loc"], "input": x.get("input")}
                for x in errors])
        return out


def trajectory_model(kind: str) -> type[config.TrajectoryConfig] | None:
    k = trajectories.kinds().get(kind)
    return None if k is None else k.model


def bind() -> None:
    """Hand the registries' models to qsmc.config's open sections."""
    config.KEYS.update(
        gains=controller_model, controllers=lambda: _refresh()["names"], compare_gains=lambda: _CompareGains,
        controller_failure=registry.plugin_failure, trajectory=trajectory_model,
        trajectories=lambda: tuple(trajectories.kinds()), trajectory_failure=trajectories.plugin_failure,
        opened=opened, paper=registry.paper_names)
