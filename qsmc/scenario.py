"""Scenario files: safe YAML loading with line numbers, a declarative schema, defaults, `--set` overrides.

Every problem raises `ScenarioError`, whose text is one line naming the file, line, column and key:
``scenarios/x.yaml:12:5: faults.rotor_speed[1].delta: expected a number, got 'abc'``.
No scenario string is ever evaluated: values are YAML scalars checked against the schema.
"""

from __future__ import annotations

import difflib
import math
import re
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from .airframes import LAYOUTS, PRESET_NAMES, PRESETS
from .rotor_faults import KINDS as ROTOR_FAULT_KINDS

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


MAX_FILE_BYTES = 1_000_000  # a scenario is a few kB; refuse anything that is not plausibly one
MAX_STEPS = 1_000_000  # physics steps per flight: the flight log holds every step (~3 kB each)
MIN_MASS, MIN_INERTIA = 1e-9, 1e-12  # kg, kg m^2: MuJoCo refuses bodies below mjMINVAL = 1e-15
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


class Bool(Spec):
    def __init__(self, default: Any = MISSING, doc: str = "") -> None:
        self.default, self.doc = default, doc

    what = "true or false"

    def check(self, node, path, ctx):
        v = ctx.scalar(node, path) if isinstance(node, ScalarNode) else None
        if not isinstance(v, bool):
            raise _fail(_loc(node, ctx.file), path, f"expected true or false, got {_show(node)}")
        return v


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


class Map(Spec):
    what = "a mapping"

    def __init__(self, fields: dict[str, Spec], doc: str = "", default_ok: bool = True, label: str = "") -> None:
        self.fields, self.doc, self.default_ok = fields, doc, default_ok
        self.label = label  # e.g. "trajectory kind 'hexagon'", named in unknown-key messages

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


class Tagged(Spec):
    """A mapping whose ``kind`` selects the schema of the rest."""

    what = "a mapping"

    def __init__(self, kinds: dict[str, dict[str, Spec]], default_kind: str | None, doc: str = "") -> None:
        self.kinds, self.default_kind, self.doc = kinds, default_kind, doc

    def make_default(self, path, ctx, loc=None):
        if self.default_kind is None:
            return super().make_default(path, ctx, loc)
        return {"kind": self.default_kind, **Map(self.kinds[self.default_kind]).make_default(path, ctx, loc)}

    def child(self, key):
        if key == "kind":
            return Str(choices=tuple(self.kinds))
        return next((kind[key] for kind in self.kinds.values() if key in kind), None)

    def check(self, node, path, ctx):
        if _is_null(node):
            return self.make_default(path, ctx, _loc(node, ctx.file))
        if not isinstance(node, MappingNode):
            raise _fail(_loc(node, ctx.file), path, f"expected a mapping, got {_show(node)}")
        kind_node = next((v for k, v in node.value if isinstance(k, ScalarNode) and k.value == "kind"), None)
        if kind_node is None:
            if self.default_kind is None:
                raise _fail(_loc(node, ctx.file), _join(path, "kind"), "required key is missing")
            kind = self.default_kind
        else:
            kind = Str(choices=tuple(self.kinds)).check(kind_node, _join(path, "kind"), ctx)
        rest = MappingNode(node.tag, [(k, v) for k, v in node.value if not (isinstance(k, ScalarNode) and k.value == "kind")],
                           node.start_mark, node.end_mark)
        return {"kind": kind, **Map(self.kinds[kind], label=f"{path or 'the'} kind {kind!r}").check(rest, path, ctx)}


class ProfileSpec(Spec):
    """A time profile: a number, or exactly one of constant / sine / window / sum."""

    SINE = Map({"amplitude": Num(), "omega": Num(None, nullable=True, unit="rad/s"),
                "frequency_hz": Num(None, nullable=True, unit="Hz"), "phase": Num(0.0), "offset": Num(0.0)})

    what = "a number or a profile"

    def __init__(self, default: Any = 0.0, doc: str = "") -> None:
        self.default, self.doc = default, doc

    def _parts(self) -> dict[str, Spec]:
        return {"constant": Num(), "sine": self.SINE,
                "window": Map({"start": Num(0.0, ge=0.0, unit="s"), "end": Num(math.inf, unit="s"),
                               "value": ProfileSpec(MISSING)}),
                "sum": ListOf(ProfileSpec(MISSING), min_len=1)}

    def child(self, key):
        return self._parts().get(key) if isinstance(key, str) else None

    def check(self, node, path, ctx):
        if isinstance(node, ScalarNode):
            return Num().check(node, path, ctx)
        if not isinstance(node, MappingNode) or len(node.value) != 1:
            raise _fail(_loc(node, ctx.file), path,
                        "expected a number or a mapping with exactly one of: constant, sine, window, sum")
        knode, vnode = node.value[0]
        parts = self._parts()
        kind = Str(choices=tuple(parts)).check(knode, path, ctx)
        sub = _join(path, kind)
        v = parts[kind].check(vnode, sub, ctx)
        if kind == "sine" and (v["omega"] is None) == (v["frequency_hz"] is None):
            raise _fail(_loc(vnode, ctx.file), sub, "give exactly one of omega (rad/s) or frequency_hz")
        if kind == "window" and v["end"] <= v["start"]:
            raise _fail(_loc(vnode, ctx.file), sub, "end must be after start")
        return {kind: v}


METRICS = (
    "rmse_pos", "max_pos_error", "rmse_x", "rmse_y", "rmse_z", "max_err_x", "max_err_y", "max_err_z",
    "rmse_att", "rmse_roll", "rmse_pitch", "rmse_yaw", "max_att_error", "max_yaw_error",
    "peak_omega_cmd", "saturation_fraction", "control_effort", "chattering_index", "recovery_time",
    "crash_time", "max_tilt",
)

ASSERTION = Map({
    "metric": Str(choices=METRICS + ("crashed",), doc="metric name, see docs/scenarios.md"),
    "after": Num(None, nullable=True, ge=0.0, unit="s", doc="evaluate on t >= after"),
    "before": Num(None, nullable=True, ge=0.0, unit="s", doc="evaluate on t < before"),
    "below": Num(None, nullable=True, doc="pass if value < below"),
    "above": Num(None, nullable=True, doc="pass if value > above"),
    "equals": Bool(None, doc="for 'crashed': pass if crashed == equals"),
    "controller": Str("proposed", doc="which controller the assertion is about (qsmc compare)"),
})

XY_GAINS = Map({  # [Z25] Table 2, position control on x and y
    "A": Num(7, integer=True, gt=0), "B": Num(5, integer=True, gt=0), "beta": Num(0.5, gt=0.0),
    "K": Num(1.0, ge=0.0), "eta": Num(1.0, ge=0.0), "boundary": Num(0.05, ge=0.0, unit="m"),
    "nu_max": Num(5.0, gt=0.0, unit="m/s^2"),
})
Z_GAINS = Map({  # [Z25] Table 2, position control on z
    "A": Num(5, integer=True, gt=0), "B": Num(3, integer=True, gt=0), "beta": Num(0.05, gt=0.0),
    "k": Num(100.0, ge=0.0), "eta": Num(150.0, ge=0.0), "boundary": Num(2.0, ge=0.0, unit="m"),
})
ATT_GAINS = Map({  # [Z25] Table 2, attitude control; K1, mu, eta_max, boundary, nu_max are qsmc's
    "A": Num(7, integer=True, gt=0), "B": Num(5, integer=True, gt=0), "beta": Num(0.05, gt=0.0),
    "K": Num(5.0, ge=0.0), "K1": Num(20.0, ge=0.0, unit="1/s"), "eta0": Num(5.0, ge=0.0),
    "a": Num(3.0, ge=0.0), "c": Num(0.01, doc="printed in Table 2; unused, see docs/controllers.md"),
    "beta0": Num(3.0, ge=0.0), "delta0": Num(2.0, ge=0.0), "mu": Num(0.05, ge=0.0, unit="rad/s"),
    "eta_max": Num(200.0, gt=0.0), "boundary": Num(0.05, ge=0.0, unit="rad/s"),
    "nu_max": Num(500.0, gt=0.0, unit="rad/s^2"),
})
SHAPING = Map({
    "max_tilt": Num(0.6, gt=0.0, lt=1.5, unit="rad"), "min_lift": Num(1.0, gt=0.0, unit="m/s^2"),
    "omega_n": Num(25.0, gt=0.0, unit="rad/s"), "zeta": Num(1.0, gt=0.0),
})

# Baselines of [Z25] Section 4 (docs/baselines.md). [Z25] gives no gains for them: A, B, beta come
# from the Table 2 row of the same role, switching gains cover the disturbances known before the
# fault (Tables 3-4), the linear gains are chosen on Case 0 only (scripts/tune_baselines.py: best of a grid,
# ties within 1 % go to the larger gains).
def _ntsm(beta: float, k: float, eta: float, boundary: float, unit: str, A: int = 7, B: int = 5) -> Map:
    """Gains of the NTSM law of eqs. 20-21 (TSMC baseline): s = e + (1/beta) sig(de)^(A/B)."""
    return Map({
        "A": Num(A, integer=True, gt=0), "B": Num(B, integer=True, gt=0), "beta": Num(beta, gt=0.0),
        "k": Num(k, ge=0.0, unit="1/s^2", doc="linear reaching gain on s"),
        "eta": Num(eta, ge=0.0, unit=f"{unit}/s^2", doc="switching gain"),
        "boundary": Num(boundary, ge=0.0, unit=unit, doc="0 = sgn (eq. 21)"),
    })


def _btsm(K1: float, k: float, eta: float, beta: float, unit: str) -> Map:
    """Gains of the backstepping integral-TSM law (BTSMC baseline): s = z2 + (1/beta) int sig(z2)^(A/B)."""
    return Map({
        "A": Num(7, integer=True, gt=0), "B": Num(5, integer=True, gt=0), "beta": Num(beta, gt=0.0),
        "K1": Num(K1, ge=0.0, unit="1/s", doc="backstepping gain, z2 = de + K1 e"),
        "k": Num(k, ge=0.0, unit="1/s", doc="linear reaching gain on s"),
        "eta": Num(eta, ge=0.0, unit=f"{unit}/s^2", doc="switching gain"),
        "boundary": Num(0.0, ge=0.0, unit=f"{unit}/s", doc="0 = sgn"),
    })


def _aibs(c1: float, c2: float, lam: float) -> Map:
    """Gains of the adaptive integral backstepping position law (AIBS, reconstruction of [J24])."""
    return Map({
        "c1": Num(c1, ge=0.0, unit="1/s"), "c2": Num(c2, ge=0.0, unit="1/s"),
        "lam": Num(lam, ge=0.0, unit="1/s^2", doc="integral gain"),
        "gamma": Num(2.0, ge=0.0, unit="1/s", doc="adaptation rate of the bound D_hat"),
        "sigma": Num(0.5, ge=0.0, unit="m/s", doc="sigma-leakage of D_hat"),
        "D0": Num(0.0, ge=0.0, unit="m/s^2"), "D_max": Num(5.0, ge=0.0, unit="m/s^2"),
        "boundary": Num(0.05, ge=0.0, unit="m/s"),
    })


TSMC_GAINS = {
    "position_xy": _ntsm(0.5, 10.0, 0.5, 0.0, "m"), "position_z": Z_GAINS,
    "attitude": _ntsm(15.0, 10000.0, 2.0, 0.0, "rad"), "shaping": SHAPING,
}
BTSMC_GAINS = {
    "position_xy": _btsm(4.0, 2.0, 0.5, 0.5, "m"), "position_z": _btsm(4.0, 2.0, 1.0, 0.5, "m"),
    "attitude": _btsm(20.0, 10.0, 2.0, 0.05, "rad"), "shaping": SHAPING,
}
AIBS_GAINS = {
    "position_xy": _aibs(4.0, 8.0, 4.0), "position_z": _aibs(8.0, 4.0, 16.0),
    "attitude": Map({  # ABFNITSM (reconstruction of [J24])
        "c1": Num(20.0, ge=0.0, unit="1/s", doc="backstepping gain, z2 = de + c1 e"),
        "k1": Num(10.0, ge=0.0, unit="1/s", doc="linear term of the integral surface"),
        "k2": Num(5.0, ge=0.0, doc="fractional term of the integral surface"),
        "gamma_exp": Num(0.7, gt=0.0, lt=1.0, doc="exponent of the fractional term"),
        "k3": Num(10.0, ge=0.0, unit="1/s", doc="linear reaching gain on s"),
        "rho0": Num(0.0, ge=0.0, unit="rad/s^2"), "gamma_rho": Num(50.0, ge=0.0, doc="adaptation rate of rho"),
        "sigma": Num(0.5, ge=0.0, unit="rad/s", doc="sigma-leakage of rho"),
        "rho_max": Num(50.0, ge=0.0, unit="rad/s^2"), "boundary": Num(0.05, ge=0.0, unit="rad/s"),
    }),
    "shaping": SHAPING,
}
PROPOSED_GAINS = {"position_xy": XY_GAINS, "position_z": Z_GAINS, "attitude": ATT_GAINS, "shaping": SHAPING}
CONTROLLER_GAINS = {"proposed": PROPOSED_GAINS, "tsmc": TSMC_GAINS, "btsmc": BTSMC_GAINS, "aibs": AIBS_GAINS}
CONTROLLER_KINDS = tuple(CONTROLLER_GAINS)
ASSERTION.fields["controller"].choices = CONTROLLER_KINDS + ("any",)  # reject unknown names at load time

COMPARE_ASSERTION = Map({  # qsmc compare: `controller`'s value is lower (higher) than each listed one's
    "metric": Str(choices=METRICS, doc="metric name, see docs/scenarios.md"),
    "after": Num(None, nullable=True, ge=0.0, unit="s", doc="evaluate on t >= after"),
    "before": Num(None, nullable=True, ge=0.0, unit="s", doc="evaluate on t < before"),
    "controller": Str("proposed", choices=CONTROLLER_KINDS, doc="the controller the assertion is about"),
    "less_than": ListOf(Str(choices=CONTROLLER_KINDS), default=(), doc="pass if its value < each of these'"),
    "greater_than": ListOf(Str(choices=CONTROLLER_KINDS), default=(), doc="pass if its value > each of these'"),
}, default_ok=False)

COMPARE = Map({  # qsmc compare (docs/baselines.md)
    "controllers": ListOf(Str(choices=CONTROLLER_KINDS), default=CONTROLLER_KINDS, min_len=1,
                          doc="the controllers qsmc compare flies (--controllers overrides)"),
    "gains": Map({k: Map(v) for k, v in CONTROLLER_GAINS.items()},
                 doc="gains of the kinds other than controller.kind (which uses the controller block)"),
    "settle": Num(10.0, ge=0.0, unit="s", doc="the pre-fault window and the attitude RMSE start here"),
    "recovery_band": Num(0.1, gt=0.0, unit="m", doc="recovery: |e_p| stays below this after the fault"),
    "lost_band": Num(1.0, gt=0.0, unit="m", doc="'lost control' when |e_p| first exceeds this after settle"),
    "assertions": ListOf(COMPARE_ASSERTION, default=()),
})

ROTOR_FAULT = Map({  # faults.rotors[]: qsmc/rotor_faults.py
    "rotor": Num(integer=True, ge=1, le=4),
    "kind": Str(choices=ROTOR_FAULT_KINDS),
    "start": Num(None, nullable=True, ge=0.0, unit="s", doc="acts for start < t < end; default faults.onset"),
    "end": Num(math.inf, unit="s"),
    "delta": ProfileSpec(None, doc="speed_offset: rad/s added to the rotor speed"),
    "k": ProfileSpec(None, doc="loss_of_effectiveness: thrust and drag torque x (1 - k), k in [0, 1]"),
}, default_ok=False)

WAYPOINT = Map({"t": Num(ge=0.0, unit="s"), "pos": Vec(3), "yaw": Num(0.0, unit="rad")}, default_ok=False)
YAW_STEPS = ListOf(Vec(2), default=[(0.0, 0.0), (20.0, 0.5), (60.0, 0.0)], min_len=1)

SCHEMA = Map({
    "name": Str(None, nullable=True, doc="defaults to the file name",
                pattern=(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,99}", "a name of letters, digits, '_', '-' and '.' "
                         "(it names the .rrd file)")),
    "description": Str(""),
    "seed": Num(0, integer=True, ge=0),
    "duration": Num(80.0, gt=0.0, unit="s"),
    "sim": Map({
        "timestep": Num(0.001, gt=0.0, le=0.05, unit="s"),
        "integrator": Str("euler", choices=("euler", "rk4", "implicit", "implicitfast")),
        "control_rate_hz": Num(None, nullable=True, gt=0.0, unit="Hz", doc="default: every physics step"),
    }),
    "vehicle": Map({  # nominal values, what the controller is told ([Z25] Table 1)
        "preset": Str("paper", choices=PRESET_NAMES, doc="fills every vehicle key not given here (qsmc/airframes.py)"),
        "mass": Num(0.41, gt=0.0, unit="kg"),
        "inertia": Vec(3, (1.45e-3, 1.45e-3, 2.52e-3), Num(gt=0.0, unit="kg m^2")),
        "arm_length": Num(0.145, gt=0.0, ge=1e-3, unit="m"),  # MuJoCo refuses arm geoms shorter than ~1e-15 m
        "c_t": Num(1.9e-6, gt=0.0, unit="N s^2"),
        "c_m": Num(1.92e-8, gt=0.0, unit="N m s^2"),
        "c_f": Num(5.6e-4, ge=0.0, unit="N s/m"),
        "omega_max": Num(1200.0, gt=0.0, le=1e5, unit="rad/s"),  # omega_max**2 must stay far from overflow
        "gravity": Num(9.78, gt=0.0, unit="m/s^2"),
        "layout": Str("+", choices=tuple(LAYOUTS), doc="rotor layout: + (the paper's) or x; M_c follows"),
        "motor_tau": Num(0.0, ge=0.0, le=10.0, unit="s", doc="rotor-speed lag dw/dt = (w_cmd - w)/tau; 0 = ideal"),
        "motor_rate_max": Num(None, nullable=True, gt=0.0, unit="rad/s^2", doc="limit on |dw/dt| (needs motor_tau > 0)"),
    }),
    "model_error": Map({  # [Z25] Table 4: added to the plant only
        "mass": Num(0.0, unit="kg"),
        "inertia": Vec(3, (0.0, 0.0, 0.0)),
    }),
    "trajectory": Tagged({
        "hexagon": {"speed": Num(0.05, gt=0.0, unit="m/s"), "altitude": Num(0.5, unit="m"), "yaw_steps": YAW_STEPS},
        "spiral": {"radius": Num(0.5, gt=0.0, unit="m"), "omega": Num(0.5, gt=0.0, unit="rad/s"),
                   "climb_rate": Num(0.025, unit="m/s"), "yaw_steps": YAW_STEPS},
        "waypoints": {"waypoints": ListOf(WAYPOINT, min_len=1), "yaw_steps": YAW_STEPS},
    }, default_kind="hexagon"),
    "disturbance": Map({  # [Z25] Table 3
        "force": Map({"x": ProfileSpec(), "y": ProfileSpec(), "z": ProfileSpec()}, doc="world frame, N"),
        "torque": Map({"x": ProfileSpec(), "y": ProfileSpec(), "z": ProfileSpec()}, doc="body frame, N m"),
    }),
    "faults": Map({  # [Z25] Table 5
        "onset": Num(40.0, ge=0.0, unit="s", doc="faults act for t > onset"),
        "rotor_speed": ListOf(Map({"rotor": Num(integer=True, ge=1, le=4), "delta": ProfileSpec(MISSING)},
                                  default_ok=False), default=[]),
        "rotors": ListOf(ROTOR_FAULT, default=[], doc="the fault library (docs/model.md): per rotor, own window"),
    }),
    "wind": Map({  # mean wind + Dryden turbulence, through the drag on the air-relative velocity (qsmc/wind.py)
        "mean": Vec(3, (0.0, 0.0, 0.0), Num(unit="m/s"), doc="world frame, m/s"),
        "turbulence": Map({
            "intensity": Str("none", choices=("none", "light", "moderate", "severe"),
                             doc="MIL-F-8785C W20 = 15, 30, 45 knots"),
            "w20": Num(None, nullable=True, gt=0.0, unit="m/s", doc="wind speed at 20 ft; overrides intensity"),
            "altitude": Num(3.048, ge=3.048, le=304.8, unit="m", doc="Dryden low-altitude form: 10-1000 ft"),
            "airspeed": Num(None, nullable=True, gt=0.0, unit="m/s", doc="V of the Dryden spectra; default |mean|"),
        }),
    }),
    "sensors": Map({  # what the controller measures (qsmc/sensors.py); the paper's attitude noise is `noise`
        "delay_steps": Num(0, integer=True, ge=0, le=1000, doc="measurement delay, control steps"),
        **{group: Map({"std": Num(0.0, ge=0.0, unit=unit, doc="white Gaussian, per control step"),
                       "bias": Vec(3, (0.0, 0.0, 0.0), Num(unit=unit)),
                       "random_walk": Num(0.0, ge=0.0, unit=f"{unit}/sqrt(s)", doc="random-walk bias")})
           for group, unit in (("position", "m"), ("velocity", "m/s"), ("attitude", "rad"), ("body_rates", "rad/s"))},
    }),
    "noise": Map({  # [Z25] Case 3, on the attitude the controller measures
        "start": Num(0.0, ge=0.0, unit="s"),
        **{axis: Map({"mean": Num(0.0, unit="rad"), "variance": Num(0.0, ge=0.0, unit="rad^2"),
                      "profile": ProfileSpec()}) for axis in ("roll", "pitch", "yaw")},
    }),
    "controller": Tagged(CONTROLLER_GAINS, default_kind="proposed",
                         doc="proposed = STATSMC-STABATSMC; tsmc, btsmc, aibs = the baselines (docs/baselines.md)"),
    "assertions": ListOf(ASSERTION, default=[]),
    "compare": COMPARE,
    "output": Map({
        "rrd": Str(None, nullable=True, doc="default runs/<name>.rrd"),
        "log_rate_hz": Num(1000.0, gt=0.0, unit="Hz", doc="rate at which flight rows reach the .rrd (long series are then min/max-enveloped, see rerun_log.py)"),
    }),
})


# --------------------------------------------------------------------------- loading
@dataclass
class Scenario:
    path: Path
    name: str
    text: str
    cfg: dict[str, Any]


def _compose_yaml(text: str, file: str, at_line: bool = True) -> Node | None:
    """Compose one YAML document with `_Loader`; every failure is a one-line ScenarioError."""

    def where(line: int, col: int) -> str:
        return f"{file}:{line + 1}:{col + 1}" if at_line else file

    try:
        return yaml.compose(text, Loader=_Loader)
    except _Refused as e:
        raise ScenarioError(f"{where(e.mark.line, e.mark.column)}: {e.path + ': ' if e.path else ''}{e.msg}") from None
    except yaml.reader.ReaderError as e:  # a character YAML does not allow, e.g. NUL or another control code
        line = text.count("\n", 0, e.position)
        col = e.position - (text.rfind("\n", 0, e.position) + 1)
        ch = e.character if isinstance(e.character, int) else ord(e.character[:1] or "\0")
        raise ScenarioError(f"{where(line, col)}: YAML syntax error: the control character U+{ch:04X} "
                            "is not allowed in a YAML file") from None
    except yaml.MarkedYAMLError as e:
        m = e.problem_mark or e.context_mark
        what = e.problem or e.context or "invalid YAML"
        if e.context and e.problem:
            what = f"{e.context}, {e.problem}" if e.problem.startswith("but ") else f"{e.problem} ({e.context})"
        if "'\\t'" in what:
            what += "; indent YAML with spaces, not tabs"
        raise ScenarioError(f"{where(m.line, m.column) if m else file}: YAML syntax error: {what}") from None
    except yaml.YAMLError as e:
        raise ScenarioError(f"{file}: YAML error: {str(e).splitlines()[0]}") from None
    except RecursionError:  # not expected with MAX_DEPTH, kept as a guard
        raise ScenarioError(f"{file}: the YAML is nested too deeply") from None


def _compose(text: str, file: str) -> Node:
    node = _compose_yaml(text, file)
    if node is None or (isinstance(node, ScalarNode) and node.tag == _NULL_TAG and node.value == ""):  # e.g. "---"
        raise ScenarioError(f"{file}: the file is empty; expected a mapping of scenario keys")
    _check_tree(node, file)
    if not isinstance(node, MappingNode):
        raise ScenarioError(f"{file}:{node.start_mark.line + 1}:{node.start_mark.column + 1}: "
                            f"the top level must be a mapping of scenario keys, got {_show(node)}")
    return node


def _check_tree(node: Node, file: str, path: str = "") -> None:
    """Refuse non-standard tags (e.g. !!python/object), anchors to mappings merged oddly, and duplicates."""
    tag = node.tag.replace("tag:yaml.org,2002:", "!!")
    if node.tag not in _STD_TAGS:
        raise _fail(_loc(node, file), path, f"YAML tag {tag!r} is not allowed in a scenario")
    kind = MappingNode if tag == "!!map" else SequenceNode if tag == "!!seq" else ScalarNode
    if not isinstance(node, kind):
        raise _fail(_loc(node, file), path, f"YAML tag {tag!r} does not fit {_show(node)}")
    if isinstance(node, MappingNode):
        seen: dict[str, Loc] = {}
        for k, v in node.value:
            if k.tag == "tag:yaml.org,2002:merge":
                raise _fail(_loc(k, file), path, "YAML merge keys (<<) are not supported")
            if not isinstance(k, ScalarNode):
                raise _fail(_loc(k, file), path, "keys must be plain strings")
            if k.tag not in _STD_TAGS:
                raise _fail(_loc(k, file), path, f"YAML tag {k.tag.replace('tag:yaml.org,2002:', '!!')!r} "
                            "is not allowed in a scenario")
            kp = _join(path, k.value)
            if k.value in seen:
                first = f" (first defined at line {seen[k.value].line})" if seen[k.value].line else ""
                raise _fail(_loc(k, file), kp, f"duplicate key{first}")
            seen[k.value] = _loc(k, file)
            _check_tree(v, file, kp)
    elif isinstance(node, SequenceNode):
        for i, c in enumerate(node.value):
            _check_tree(c, file, _join(path, i))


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


def _apply_set(root: MappingNode, item: str) -> None:
    """Apply one ``--set path.to.key=value`` to the composed file, following the schema along the path.

    Missing mappings on the way are created, ``[n]`` may replace item n or append at n = length, and
    the value is YAML checked like the file (safe tags only, no aliases) and later by the schema.
    """
    parts, value = _parse_set(item)
    label = f"--set {item}"
    spec: Spec = SCHEMA
    path = ""
    for part in parts:  # first the schema: is this a key path at all?
        sub = spec.child(part)
        if sub is None:
            if isinstance(part, int):
                raise ScenarioError(f"{label}: {path}: is {spec.what}, not a list, so it has no item [{part}]")
            if isinstance(spec, Map):
                keys = list(spec.fields)
            elif isinstance(spec, Tagged):
                keys = ["kind", *dict.fromkeys(k for kind in spec.kinds.values() for k in kind)]
            elif isinstance(spec, ProfileSpec):
                keys = list(spec._parts())
            else:
                raise ScenarioError(f"{label}: {path}: is {spec.what}, not a mapping, so it has no key {part!r}")
            hint = difflib.get_close_matches(part, keys, 1)
            extra = f"; did you mean {hint[0]!r}?" if hint else f"; allowed: {', '.join(keys)}"
            raise ScenarioError(f"{label}: {_join(path, part)}: no such key{extra}")
        spec, path = sub, _join(path, part)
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
            _put_child(node, part, vnode, label, path)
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


def load(path: str | Path, overrides: list[str] = ()) -> Scenario:
    """Read, check and complete a scenario file; raises ScenarioError with a one-line message."""
    path = Path(path)
    file = str(path)
    too_big = f"{file}: the file is larger than {MAX_FILE_BYTES // 1000} kB; a scenario is a small YAML file"
    try:
        st = path.stat()  # follows symlinks: a link to a directory is a directory
        if stat.S_ISDIR(st.st_mode):
            raise ScenarioError(f"{file}: is a directory, expected a scenario .yaml file")
        if not stat.S_ISREG(st.st_mode):  # a FIFO would block, /dev/zero would never end
            raise ScenarioError(f"{file}: is not a regular file (a device, pipe or socket); expected a scenario .yaml file")
        if st.st_size > MAX_FILE_BYTES:
            raise ScenarioError(too_big)
        with open(path, "rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except (FileNotFoundError, NotADirectoryError):
        broken = " (a symbolic link to nothing)" if path.is_symlink() else ""
        raise ScenarioError(f"{file}: no such file{broken}") from None
    except PermissionError:
        raise ScenarioError(f"{file}: cannot read: permission denied") from None
    except OSError as e:
        raise ScenarioError(f"{file}: cannot read: {e.strerror or e}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise ScenarioError(too_big)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        line = raw.count(b"\n", 0, e.start) + 1
        col = e.start - (raw.rfind(b"\n", 0, e.start) + 1) + 1
        raise ScenarioError(f"{file}:{line}:{col}: the file is not valid UTF-8 text (byte 0x{raw[e.start]:02x}); "
                            "save it as UTF-8") from None
    return loads(text, file, overrides, path)


def loads(text: str, file: str = "<scenario>", overrides: list[str] = (), path: Path | None = None) -> Scenario:
    if not text.strip():
        raise ScenarioError(f"{file}: the file is empty; expected a mapping of scenario keys")
    root = _compose(text, file)
    for item in overrides:
        _apply_set(root, item)
    ctx = _Ctx(file, root.start_mark.line + 1)
    _apply_preset(root, ctx)
    cfg = SCHEMA.check(root, "", ctx)
    path = path or Path(file)
    name = cfg["name"] or path.stem
    cfg["name"] = name
    _check_semantics(cfg, root, file)
    return Scenario(path=path, name=name, text=text, cfg=cfg)


def _apply_preset(root: MappingNode, ctx: _Ctx) -> None:
    """``vehicle.preset: name`` fills in every vehicle key the file (or --set) does not give, from airframes.PRESETS.

    Done on the composed file before the schema check, so a preset value is checked like a written one
    and every message still names a line (the preset's)."""
    vehicle = _get_child(root, "vehicle")
    if not isinstance(vehicle, MappingNode):
        return
    pnode = _get_child(vehicle, "preset")
    if pnode is None:
        return
    name = SCHEMA.fields["vehicle"].fields["preset"].check(pnode, "vehicle.preset", ctx)
    mark = pnode.start_mark
    given = {k.value for k, _ in vehicle.value}

    def node(v: object) -> Node:
        if isinstance(v, tuple):
            return SequenceNode("tag:yaml.org,2002:seq", [node(x) for x in v], mark, mark)
        if isinstance(v, str):
            return ScalarNode("tag:yaml.org,2002:str", v, mark, mark)
        return ScalarNode("tag:yaml.org,2002:float", repr(float(v)), mark, mark)

    for key, value in PRESETS[name].items():
        if key not in given:
            vehicle.value.append((ScalarNode("tag:yaml.org,2002:str", key, mark, mark), node(value)))


def _node_at(root: Node, parts: list[str | int]) -> Node:
    node = root
    for p in parts:
        if isinstance(p, int) and isinstance(node, SequenceNode) and p < len(node.value):
            node = node.value[p]
        elif isinstance(p, str) and isinstance(node, MappingNode):
            nxt = next((v for k, v in node.value if k.value == p), None)
            if nxt is None:
                return node
            node = nxt
        else:
            return node
    return node


def _check_semantics(cfg: dict, root: Node, file: str) -> None:
    """Cross-field checks the schema cannot express: physics a drone can fly, ordered waypoints."""

    def err(parts: list[str | int], msg: str) -> ScenarioError:
        path = ""
        for p in parts:
            path = _join(path, p)
        return _fail(_loc(_node_at(root, parts), file), path, msg)

    v, me = cfg["vehicle"], cfg["model_error"]
    for label, mass, inertia in (("nominal", v["mass"], v["inertia"]),
                                 ("plant", v["mass"] + me["mass"], tuple(a + b for a, b in zip(v["inertia"], me["inertia"])))):
        where = ["vehicle"] if label == "nominal" else ["model_error"]
        if mass < MIN_MASS:
            tiny = f" (and at least {MIN_MASS:g} kg for MuJoCo)" if mass > 0 else ""
            raise err(where + ["mass"], f"the {label} mass must be > 0 kg{tiny}, got {mass:g}")
        if min(inertia) < MIN_INERTIA:
            tiny = f" (and at least {MIN_INERTIA:g} kg m^2 for MuJoCo)" if min(inertia) > 0 else ""
            raise err(where + ["inertia"], f"the {label} inertia must be > 0{tiny}, got {inertia}")
        a, b, c = inertia
        if a + b < c or a + c < b or b + c < a:
            raise err(where + ["inertia"], f"the {label} inertia {inertia} violates the triangle inequality "
                      "(Jxx + Jyy >= Jzz and permutations); no rigid body has it")
        hover = math.sqrt(mass * v["gravity"] / (4.0 * v["c_t"]))
        if v["omega_max"] <= hover:
            raise err(["vehicle", "omega_max"], f"omega_max = {v['omega_max']:g} rad/s is below the {label} "
                      f"hover speed {hover:.0f} rad/s: the drone cannot lift itself")
    if v["motor_rate_max"] is not None and v["motor_tau"] == 0.0:
        raise err(["vehicle", "motor_rate_max"], "a rate limit needs motor dynamics: set vehicle.motor_tau > 0")
    _check_plant_effects(cfg, err)
    sim = cfg["sim"]
    if sim["control_rate_hz"] is not None:
        ratio = 1.0 / (sim["control_rate_hz"] * sim["timestep"])
        if not ratio <= MAX_STEPS:
            raise err(["sim", "control_rate_hz"], f"control_rate_hz = {sim['control_rate_hz']:g} Hz is less than "
                      f"one control step per {MAX_STEPS:g} physics steps")
        if ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
            raise err(["sim", "control_rate_hz"], f"the physics rate {1 / sim['timestep']:g} Hz must be a "
                      "whole multiple of control_rate_hz")
    if cfg["duration"] / sim["timestep"] > MAX_STEPS:
        raise err(["duration"], f"duration / timestep = {cfg['duration'] / sim['timestep']:.3g} steps; at most "
                  f"{MAX_STEPS:g} (the flight log needs about 3 kB per step)")
    if not 1.0 / (cfg["output"]["log_rate_hz"] * sim["timestep"]) <= MAX_STEPS:
        raise err(["output", "log_rate_hz"], f"log_rate_hz = {cfg['output']['log_rate_hz']:g} Hz is less than "
                  f"one row per {MAX_STEPS:g} physics steps")
    tr = cfg["trajectory"]
    if tr["kind"] == "waypoints":
        times = [w["t"] for w in tr["waypoints"]]
        for i in range(1, len(times)):
            if times[i] <= times[i - 1]:
                raise err(["trajectory", "waypoints", i, "t"], f"waypoint times must increase: {times[i]:g} s "
                          f"follows {times[i - 1]:g} s")
    steps = [s[0] for s in tr["yaw_steps"]]
    if any(b <= a for a, b in zip(steps, steps[1:])):
        raise err(["trajectory", "yaw_steps"], "yaw step times must increase")
    ctl = cfg["controller"]
    cmp = cfg["compare"]
    for kind, gains, where in ((ctl["kind"], ctl, ["controller"]),
                               *((k, g, ["compare", "gains", k]) for k, g in cmp["gains"].items())):
        for block in ("position_xy", "position_z", "attitude"):
            g = gains.get(block)
            if g and "A" in g:
                if g["A"] % 2 == 0 or g["B"] % 2 == 0:
                    raise err(where + [block, "A"], "A and B must be odd integers")
                # integral surfaces (eq. 46) take any 0 < A/B < 2; the NTSM surface (eqs. 20, 35) needs A/B > 1
                integral = kind == "btsmc" or (kind == "proposed" and block == "attitude")
                lo = 0.0 if integral else 1.0
                if not (lo < g["A"] / g["B"] < 2.0):
                    raise err(where + [block, "A"], f"A/B must lie in ({lo:g}, 2), got {g['A']}/{g['B']}")
    own = _node_at(root, ["compare", "gains", ctl["kind"]])
    if own is not _node_at(root, ["compare", "gains"]):
        raise err(["compare", "gains", ctl["kind"]], f"{ctl['kind']} is this scenario's controller.kind: "
                  "its gains are the controller block; remove them here")
    for i, a in enumerate(cmp["assertions"]):
        if not a["less_than"] and not a["greater_than"]:
            raise err(["compare", "assertions", i], "a comparison needs less_than or greater_than "
                      "(a list of controllers)")
        if a["controller"] in a["less_than"] or a["controller"] in a["greater_than"]:
            raise err(["compare", "assertions", i], f"{a['controller']} is compared with itself")
        if a["after"] is not None and a["before"] is not None and a["before"] <= a["after"]:
            raise err(["compare", "assertions", i, "before"], f"the window is empty: before = {a['before']:g} s "
                      f"is not after after = {a['after']:g} s")
    for i, a in enumerate(cfg["assertions"]):
        if a["metric"] == "crashed":
            if a["equals"] is None:
                raise err(["assertions", i], "a 'crashed' assertion needs equals: true or false")
            for key in ("below", "above", "after", "before"):
                if a[key] is not None:
                    raise err(["assertions", i, key], f"a 'crashed' assertion takes only equals, not {key}")
        else:
            if a["below"] is None and a["above"] is None:
                raise err(["assertions", i], f"assertion on {a['metric']} needs 'below' or 'above'")
            if a["equals"] is not None:
                raise err(["assertions", i, "equals"], f"equals is only for 'crashed'; give below or above for {a['metric']}")
        if a["after"] is not None and a["before"] is not None and a["before"] <= a["after"]:
            raise err(["assertions", i, "before"], f"the window is empty: before = {a['before']:g} s is not after "
                      f"after = {a['after']:g} s")


def _check_plant_effects(cfg: dict, err) -> None:
    """The fault library and the wind: what the schema alone cannot check."""
    from .plant import profile_from_config
    from .rotor_faults import LOSS_OF_EFFECTIVENESS, SPEED_OFFSET, bounds

    f = cfg["faults"]
    for i, r in enumerate(f["rotors"]):
        where = ["faults", "rotors", i]
        start = f["onset"] if r["start"] is None else r["start"]
        if r["end"] <= start:
            raise err(where + ["end"], f"the fault window is empty: end = {r['end']:g} s is not after "
                      f"start = {start:g} s{' (faults.onset)' if r['start'] is None else ''}")
        wants = {SPEED_OFFSET: "delta", LOSS_OF_EFFECTIVENESS: "k"}.get(r["kind"])
        for key in ("delta", "k"):
            if key != wants and r[key] is not None:
                raise err(where + [key], f"a {r['kind']} fault takes no {key}"
                          + (f" (only {wants})" if wants else ""))
        if wants and r[wants] is None:
            raise err(where, f"a {r['kind']} fault needs {wants}")
        if r["kind"] == LOSS_OF_EFFECTIVENESS:
            lo, hi = bounds(profile_from_config(r["k"]))
            if lo < 0.0 or hi > 1.0:
                raise err(where + ["k"], f"k must stay in [0, 1] (0 = healthy, 1 = no thrust); this profile "
                          f"can reach [{lo:g}, {hi:g}]")
    w = cfg["wind"]
    tb = w["turbulence"]
    if (tb["intensity"] != "none" or tb["w20"] is not None) and tb["airspeed"] is None \
            and math.hypot(*w["mean"]) == 0.0:
        raise err(["wind", "turbulence"], "turbulence needs an airspeed for its spectra: give wind.mean or "
                  "wind.turbulence.airspeed")


def reference_table() -> str:
    """Markdown table of every scenario key with its default and unit (docs/scenarios.md embeds it)."""
    rows = ["| key | default | unit / allowed | note |", "|---|---|---|---|"]

    def fmt(v: Any) -> str:
        if v is MISSING:
            return "required"
        if isinstance(v, float) and math.isinf(v):
            return "inf"
        return "null" if v is None else f"`{v}`".replace("|", "\\|")

    def walk(spec: Spec, path: str) -> None:
        if isinstance(spec, Map):
            for k, s in spec.fields.items():
                walk(s, _join(path, k))
        elif isinstance(spec, Tagged):
            rows.append(f"| `{path}.kind` | `{spec.default_kind}` | {', '.join(spec.kinds)} | selects the fields below |")
            for kind, fields in spec.kinds.items():
                for k, s in fields.items():
                    walk(s, f"{path}.{k}" if len(spec.kinds) == 1 else f"{path}.{k} ({kind})")
        elif isinstance(spec, ListOf) and isinstance(spec.item, Map):
            rows.append(f"| `{path}` | {fmt(spec.default)} | list | {spec.doc} |")
            for k, s in spec.item.fields.items():
                walk(s, f"{path}[].{k}")
        else:
            unit = getattr(spec, "unit", "") or getattr(getattr(spec, "elem", None), "unit", "")
            if isinstance(spec, Str) and spec.choices:
                unit = ", ".join(spec.choices) if len(spec.choices) < 8 else "see metrics list"
            if isinstance(spec, ProfileSpec):
                unit = "profile"
            rows.append(f"| `{path}` | {fmt(spec.default)} | {unit} | {spec.doc} |")

    walk(SCHEMA, "")
    return "\n".join(rows) + "\n"


DOC_BEGIN, DOC_END = "<!-- BEGIN KEYS (python -m qsmc.scenario --update-docs) -->", "<!-- END KEYS -->"


def update_doc(path: Path) -> bool:
    """Rewrite the key table between the markers of docs/scenarios.md; True if it changed."""
    text = path.read_text(encoding="utf-8")
    head, rest = text.split(DOC_BEGIN, 1)
    _, tail = rest.split(DOC_END, 1)
    new = f"{head}{DOC_BEGIN}\n{reference_table()}{DOC_END}{tail}"
    if new != text:
        path.write_text(new, encoding="utf-8")
    return new != text


if __name__ == "__main__":
    import sys

    if sys.argv[1:] == ["--update-docs"]:
        doc = Path(__file__).resolve().parent.parent / "docs" / "scenarios.md"
        print(f"{doc}: {'updated' if update_doc(doc) else 'up to date'}")
    else:
        print(reference_table(), end="")
