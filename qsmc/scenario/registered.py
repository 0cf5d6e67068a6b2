"""The sections whose keys come from a registry, as pydantic models built from it: each controller's block (its gain
blocks from `registry.Gain`, its options, ``gains_file``), ``compare.gains`` (one block per registered controller)
and the trajectory kinds (`trajectories.Kind.model`). Built once per registry version; `bind` hands them to
`qsmc.config`'s open sections (`config.KEYS`)."""

from __future__ import annotations

from typing import Any

from pydantic import create_model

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
    if _CACHE["version"] == version:
        return _CACHE
    blocks: dict[int, type[Section]] = {}

    def block(kind: str, b: str, gains) -> type[Section]:
        if id(gains) not in blocks:
            blocks[id(gains)] = _block_model("ShapingGains" if gains is SHAPING else f"{kind}_{b}_gains", gains)
        return blocks[id(gains)]

    models: dict[str, type[Section]] = {}
    for name, e in registry.entries().items():
        fields: dict[str, Any] = {b: (block(name, b, gains), key(block(name, b, gains)))
                                  for b, gains in e.gains.items()}
        fields.update(e.options)
        fields["gains_file"] = (ControllerGainsConfig.model_fields["gains_file"].annotation,
                                ControllerGainsConfig.model_fields["gains_file"])
        models[name] = create_model(f"{name}_block", __base__=Section, **fields)
    compare = create_model("CompareGains", __base__=Section,
                           **{n: (m, key(m)) for n, m in models.items()})
    _CACHE.update(version=version, controllers=models, compare=compare, names=registry.names())
    return _CACHE


def controller_model(kind: str) -> type[Section] | None:
    """The model of controller `kind`'s block (without ``kind``), or None for a kind the registry does not know."""
    return _refresh()["controllers"].get(kind)


def opened(value: Any) -> Any:
    """A checked gain block as its open class (`GainBlock`, `ShapingConfig`); any other value as it is."""
    cls = getattr(type(value), "OPEN", None)
    return cls.model_construct(**dict(value.items())) if cls is not None else value


def _controller_gains(kind: str, checked: Section) -> ControllerGainsConfig:
    return ControllerGainsConfig.model_construct(**{k: opened(v) for k, v in checked.items()})


class _CompareGains:
    """compare.gains: validate against the registry's blocks, keep each as a ControllerGainsConfig."""

    @staticmethod
    def model_validate(data: dict) -> Section:
        m = _refresh()["compare"].model_validate(data)
        return _Checked({k: _controller_gains(k, v) for k, v in m.items()})


class _Checked(dict):
    def keys(self):  # type: ignore[override]
        return list(super().keys())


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
