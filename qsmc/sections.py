"""The building blocks of qsmc's typed configuration (pydantic v2): the scalar types as YAML's safe loader constructs
them (no coercion: a quoted '80' is not a number; finite numbers), `key` (a field with its default, note, unit and
bounds), `rule` / `error_at` (one-line errors the adapter in `scenario/validating.py` maps to their YAML node),
`Section` (a frozen model that also reads as the read-only mapping it replaced), `thaw` / `plain` / `as_input`,
and the time-profile models. `qsmc.config` builds the scenario's sections from them; sweep and training files
and plug-ins declare their own keys with them. A leaf: it imports nothing from qsmc.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, ClassVar, Iterator, Union

import annotated_types as at
from pydantic import (AllowInfNan, BaseModel, BeforeValidator, ConfigDict, Field, Strict, ValidationError, model_validator)
from pydantic_core import PydanticCustomError

# YAML scalars as the safe loader constructs them: no coercion (a quoted '80' is not a number), finite numbers
Float = Annotated[float, Strict(), AllowInfNan(False)]
def _integral(v: Any) -> Any:
    return int(v) if isinstance(v, float) and math.isfinite(v) and v.is_integer() else v  # 7.0 is the integer 7


Int = Annotated[int, Strict(), BeforeValidator(_integral)]
Bool = Annotated[bool, Strict()]
Str = Annotated[str, Strict()]
Vec3 = Annotated[tuple[Float, ...], at.Len(3, 3)]
Vec2 = Annotated[tuple[Float, ...], at.Len(2, 2)]
NAME_PATTERN = r"^[A-Za-z0-9_][A-Za-z0-9_.-]{0,99}$"
NAME_WHAT = "a name of letters, digits, '_', '-' and '.' (it names the .rrd file)"


def key(default: Any = ..., doc: str = "", *, unit: str = "", **kw: Any) -> Any:
    """A key of a section: its default (``...`` = required), note, unit and pydantic bounds (gt, ge, lt, le, ...)."""
    extra = dict(kw.pop("json_schema_extra", None) or {})
    if unit:
        extra["unit"] = unit
    desc = " ".join(w for w in (doc, f"[{unit}]" if unit else "") if w)
    if callable(default) and isinstance(default, type):
        cls = default
        return Field(default_factory=lambda: cls.model_validate({}), description=desc or None,
                     json_schema_extra=extra or None, **kw)
    return Field(default, description=desc or None, json_schema_extra=extra or None, **kw)


def rule(message: str, **ctx: Any) -> PydanticCustomError:
    """A cross-field rule's error: `message` is the one-line text (its key is where the error's location is).
    pydantic-core fills in only ``{name}`` of a `ctx` key, so other braces in `message` stay as they are."""
    return PydanticCustomError("rule", message, ctx)


def error_at(loc: tuple, err: PydanticCustomError, value: Any = None) -> ValidationError:
    """A validation error at `loc` inside the value being validated (pydantic prefixes the outer location)."""
    return ValidationError.from_exception_data("qsmc scenario", [{"type": err, "loc": loc, "input": value}])


class Section(BaseModel):
    """A section of a scenario: frozen, unknown keys refused, and readable as a read-only mapping."""

    model_config = ConfigDict(frozen=True, extra="forbid", validate_default=False, revalidate_instances="never",
                              protected_namespaces=())

    _NULL_IS_EMPTY: ClassVar[frozenset[str]] = frozenset()  # fields where YAML null means {} or []
    NULL_IS_EMPTY: ClassVar[tuple[str, ...]] = ()  # lists where null is [] too, though required or None by default

    @model_validator(mode="before")
    @classmethod
    def _null_is_empty(cls, data: Any) -> Any:
        if data is None:
            return {}
        if isinstance(data, dict) and cls._NULL_IS_EMPTY:
            nulls = [k for k in cls._NULL_IS_EMPTY if k in data and data[k] is None]
            if nulls:
                data = dict(data)
                for k in nulls:
                    data[k] = () if _is_list(cls.model_fields[k].annotation) else {}
        return data

    @classmethod
    def __pydantic_init_subclass__(cls, **kw: Any) -> None:
        super().__pydantic_init_subclass__(**kw)
        empty = set()
        for name, f in cls.model_fields.items():
            ann = f.annotation
            if _is_list(ann) and not f.is_required() and f.default is not None and not _is_fixed_len(f):
                empty.add(name)
            elif isinstance(ann, type) and issubclass(ann, Section):
                empty.add(name)
        cls._NULL_IS_EMPTY = frozenset(empty) | frozenset(cls.NULL_IS_EMPTY)

    # ----- the read-only mapping the sections were (scenario code reads them as dicts)
    def keys(self) -> list[str]:
        return [*type(self).model_fields, *(self.__pydantic_extra__ or {})]

    def __getitem__(self, name: str) -> Any:
        try:
            return getattr(self, name)
        except AttributeError:
            raise KeyError(name) from None

    def __getattr__(self, name: str) -> Any:
        try:
            return super().__getattr__(name)  # type: ignore[misc]  # pydantic's: the extra keys of an open section
        except AttributeError:
            if name.startswith("_"):
                raise
            raise AttributeError(f"no key {name!r} here; keys: {', '.join(self.keys())}") from None

    def get(self, name: str, default: Any = None) -> Any:
        return self[name] if name in self.keys() else default

    def __contains__(self, name: object) -> bool:
        return name in self.keys()

    def __iter__(self) -> Iterator[str]:  # type: ignore[override]  # a mapping's keys, as the dict it replaces
        return iter(self.keys())

    def __len__(self) -> int:
        return len(self.keys())

    def items(self) -> list[tuple[str, Any]]:
        return [(k, self[k]) for k in self.keys()]

    def values(self) -> list[Any]:
        return [self[k] for k in self.keys()]

    def __setitem__(self, name: str, value: Any) -> None:
        raise TypeError("a scenario's configuration is read-only: use .replace(key=value), "
                        "scenario.with_overrides(sc, ['a.b=value']) or a --set override")

    def __setattr__(self, name: str, value: Any) -> None:
        self.__setitem__(name, value)

    __delitem__ = __delattr__ = __setitem__  # type: ignore[assignment]

    def __or__(self, other: Any) -> dict:  # as a dict's: a plain, merged dict
        return {**dict(self.items()), **dict(other.items())}

    def __ror__(self, other: Any) -> dict:
        return {**dict(other.items()), **dict(self.items())}

    def replace(self, **changes: Any) -> "Section":
        """A copy with `changes`, validated as when loaded (plain dicts and lists become their sections' classes)."""
        unknown = set(changes) - set(self.keys())
        if unknown:
            raise KeyError(f"no such key: {', '.join(sorted(unknown))}")
        data = {k: self[k] for k in self.keys()}
        new = type(self).model_validate({**data, **as_input(changes)})  # the unchanged sections pass as they are
        data.update({k: new[k] for k in changes})
        return type(self).model_construct(**data)  # the unchanged sections are the same objects

    def thaw(self) -> dict:
        """A plain, mutable deep copy (dicts and lists)."""
        return thaw(self)

    def __str__(self) -> str:
        return self.__repr__()

    def __copy__(self) -> "Section":
        return self

    def __deepcopy__(self, memo: Any = None) -> "Section":
        return self  # immutable all the way down

    def __repr__(self) -> str:
        return f"{type(self).__name__}({ {k: self[k] for k in self.keys()}!r})"

    def __eq__(self, other: object) -> bool:
        if isinstance(other, Section):
            return type(self) is type(other) and self.items() == other.items()
        if isinstance(other, dict):
            return thaw(self) == thaw(other)
        return NotImplemented

    def __hash__(self) -> int:
        return hash(tuple(self.keys()))


def _is_list(ann: Any) -> bool:
    return getattr(ann, "__origin__", None) is tuple or str(ann).startswith(("tuple[", "typing.Annotated[tuple"))


def _is_fixed_len(f: Any) -> bool:
    return any(isinstance(m, at.Len) for m in f.metadata)


def thaw(value: Any) -> Any:
    """Sections and mappings become dicts, tuples lists, recursively."""
    if isinstance(value, Section):
        return {k: thaw(v) for k, v in value.items()}
    if isinstance(value, dict):
        return {k: thaw(v) for k, v in value.items()}
    if isinstance(value, (tuple, list)):
        return [thaw(v) for v in value]
    return value


def plain(value: Any) -> Any:
    """Sections as dicts, recursively; tuples stay tuples (what the cross-field rules read)."""
    if isinstance(value, (Section, dict)):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, (tuple, list)):
        return tuple(plain(v) for v in value)
    return value


def is_profile(ann: Any) -> bool:
    """Whether an annotation is a time profile's (`ProfileConfig`, optional or not)."""
    while hasattr(ann, "__metadata__"):
        ann = ann.__origin__
    args = getattr(ann, "__args__", ()) or ()
    return ConstantProfile in args or any(hasattr(a, "__metadata__") and is_profile(a) for a in args)


def as_input(value: Any) -> Any:
    """A checked value as input to validate again: `thaw`, without the infinite defaults (no key may be given inf)."""
    if isinstance(value, (Section, dict)):
        return {k: as_input(v) for k, v in value.items() if not (isinstance(v, float) and math.isinf(v))}
    if isinstance(value, (tuple, list)):
        return [as_input(v) for v in value]
    return value


# --------------------------------------------------------------------------- time profiles (qsmc/profiles.py)
class SineConfig(Section):
    amplitude: Float = key()
    omega: Float | None = key(None, unit="rad/s")
    frequency_hz: Float | None = key(None, unit="Hz")
    phase: Float = key(0.0)
    offset: Float = key(0.0)

    @model_validator(mode="after")
    def _one_rate(self) -> "SineConfig":
        if (self.omega is None) == (self.frequency_hz is None):
            raise rule("give exactly one of omega (rad/s) or frequency_hz")
        return self


class WindowConfig(Section):
    start: Float = key(0.0, unit="s", ge=0.0)
    end: Float = key(math.inf, unit="s")
    value: "ProfileConfig" = key()

    @model_validator(mode="after")
    def _ordered(self) -> "WindowConfig":
        if self.end <= self.start:
            raise rule("end must be after start")
        return self


class ConstantProfile(Section):
    constant: Float = key()


class SineProfile(Section):
    sine: SineConfig = key()


class WindowProfile(Section):
    window: WindowConfig = key()


class SumProfile(Section):
    sum: Annotated[tuple["ProfileConfig", ...], at.MinLen(1)] = key()


PROFILE_PARTS: dict[str, type[Section]] = {"constant": ConstantProfile, "sine": SineProfile,
                                          "window": WindowProfile, "sum": SumProfile}
PROFILE_WHAT = "a number or a mapping with exactly one of: constant, sine, window, sum"


def _profile(value: Any) -> Any:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return _FLOAT.validate_python(value)
    if isinstance(value, Section) and type(value) in PROFILE_PARTS.values():
        return value
    if not isinstance(value, dict) or len(value) != 1:
        raise PydanticCustomError("profile", PROFILE_WHAT)
    (part, _), = value.items()
    if part not in PROFILE_PARTS:
        raise error_at((), PydanticCustomError("choice", "unknown value {value!r}",
                                               {"value": part, "choices": tuple(PROFILE_PARTS), "at_key": True}), part)
    return PROFILE_PARTS[part].model_validate(value)


from pydantic import PlainValidator, TypeAdapter, WithJsonSchema  # noqa: E402

_FLOAT = TypeAdapter(Float)
ProfileConfig = Annotated[Union[float, ConstantProfile, SineProfile, WindowProfile, SumProfile],
                          PlainValidator(_profile), WithJsonSchema({"x-profile": True})]
for _m in (WindowConfig, SumProfile):
    _m.model_rebuild()
