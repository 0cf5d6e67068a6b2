"""Scenario files: safe YAML loading with line numbers, a declarative schema, defaults, `--set` overrides.

Every problem raises `ScenarioError`, whose text is one line naming the file, line, column and key:
``scenarios/x.yaml:12:5: faults.rotor_speed[1].delta: expected a number, got 'abc'``.
No scenario string is ever evaluated: values are YAML scalars checked against the schema.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from . import trajectories
from .airframes import LAYOUTS, PRESET_NAMES, PRESETS
from .controllers import registry
from .controllers.registry import Gain
from .rotor_faults import KINDS as ROTOR_FAULT_KINDS
from .spec import (  # noqa: F401  (re-exported: scenario.ScenarioError, scenario.Num, ... as before)
    _NULL_TAG, _STD_TAGS, MAX_DEPTH, MISSING, Bool, ListOf, Loc, Map, Num, ProfileSpec, ScenarioError, Spec, Str,
    Record, Tagged, Vec, _Ctx, freeze, _fail, _is_null, _join, _Loader, _loc, _Refused, _show, one_line,
)
from .vehicle import VehicleParams

_V = VehicleParams()  # the vehicle defaults are written once, in qsmc/vehicle.py

MAX_FILE_BYTES = 1_000_000  # a scenario is a few kB; refuse anything that is not plausibly one
MAX_STEPS = 1_000_000  # physics steps per control step or per logged row (a flight itself has no step cap)
MAX_FLIGHT_STEPS = 2**53  # the step counter is exact in a double up to here
NOISE_BYTES_PER_STEP = 160  # measurement noise is drawn up front: 3 Python floats in a list per control step
MIN_MASS, MIN_INERTIA = 1e-9, 1e-12  # kg, kg m^2: MuJoCo refuses bodies below mjMINVAL = 1e-15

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
    "controller": Str(None, nullable=True, doc="check only when this kind flies; default (or any): whatever flies"),
})

# --------------------------------------------------------------------------- controllers (from the registry)
def _gain_spec(g: Gain) -> Num:
    return Num(g.default, gt=g.gt, ge=g.ge, lt=g.lt, le=g.le, unit=g.unit, doc=g.doc, integer=g.integer)


_GAINS_CACHE: dict[int, dict[str, dict[str, Spec]]] = {}
GAINS_FILE_DOC = ("a gains file (qsmc tune's output) whose values replace these gains; relative to the scenario "
                  "file (to the current directory when given by --set); --set on a gain overrides it")
MAX_GAINS_FILE_BYTES = 100_000


def controller_gains() -> dict[str, dict[str, Spec]]:
    """{kind: {block: Map of its gains}} for every registered controller (qsmc.controllers.registry)."""
    version = registry.version()
    if version not in _GAINS_CACHE:
        _GAINS_CACHE.clear()
        maps: dict[int, Map] = {}  # one Map per gain block: kinds that share a block (e.g. shaping) share its spec

        def as_map(gains) -> Map:
            if id(gains) not in maps:
                maps[id(gains)] = Map({k: _gain_spec(g) for k, g in gains.items()})
            return maps[id(gains)]

        _GAINS_CACHE[version] = {name: {b: as_map(gains) for b, gains in e.gains.items()}
                                 for name, e in registry.entries().items()}
        _KEYS_CACHE.clear()
        _KEYS_CACHE[version] = {name: {**blocks, "gains_file": Str(None, nullable=True, doc=GAINS_FILE_DOC)}
                                for name, blocks in _GAINS_CACHE[version].items()}  # one spec per kind
    return _GAINS_CACHE[version]


_KEYS_CACHE: dict[int, dict[str, dict[str, Spec]]] = {}


def controller_keys() -> dict[str, dict[str, Spec]]:
    """{kind: keys of a gain block set}: the gain blocks of `controller_gains` plus ``gains_file``."""
    controller_gains()
    return _KEYS_CACHE[registry.version()]


class _Kind(Str):
    """A controller name: a registered kind (plus `extra` names), looked up when the file is read."""

    def __init__(self, default: Any = MISSING, extra: tuple[str, ...] = (), doc: str = "") -> None:
        self.extra = extra
        super().__init__(default, doc=doc)

    @property
    def choices(self) -> tuple[str, ...]:
        return registry.names() + self.extra

    @choices.setter
    def choices(self, _value) -> None:  # Str.__init__ assigns; the registry decides
        pass


class _ControllerBlock(Tagged):
    """`controller:`: `kind` selects a registered controller, whose gain blocks are the other keys."""

    def __init__(self, default_kind: str, doc: str = "") -> None:
        super().__init__({}, default_kind, doc, refused={"waypoints": {  # hexagon and spiral have yaw_steps
            "yaw_steps": "not used by waypoints, which set their own yaw: give each waypoint a yaw (rad) instead"}})

    @property
    def kinds(self) -> dict[str, dict[str, Spec]]:
        return controller_keys()

    @kinds.setter
    def kinds(self, _value) -> None:
        pass


class _GainsByKind(Map):
    """`compare.gains`: a block per registered controller."""

    def __init__(self, doc: str = "") -> None:
        super().__init__({}, doc)

    @property
    def fields(self) -> dict[str, Spec]:
        return {k: Map(v) for k, v in controller_keys().items()}

    @fields.setter
    def fields(self, _value) -> None:
        pass


PAPER_CONTROLLERS = registry.builtin_names()  # what qsmc compare flies by default
ASSERTION.fields["controller"] = _Kind(ASSERTION.fields["controller"].default, ("any",),
                                       ASSERTION.fields["controller"].doc)  # unknown names fail at load time

COMPARE_ASSERTION = Map({  # qsmc compare: a claim about `controller`'s flight, or a comparison with others'
    "metric": Str(choices=METRICS + ("crashed",), doc="metric name, see docs/scenarios.md"),
    "after": Num(None, nullable=True, ge=0.0, unit="s", doc="evaluate on t >= after"),
    "before": Num(None, nullable=True, ge=0.0, unit="s", doc="evaluate on t < before"),
    "controller": _Kind("proposed", doc="the controller the assertion is about"),
    "less_than": ListOf(_Kind(), default=(), doc="pass if its value < each of these'"),
    "greater_than": ListOf(_Kind(), default=(), doc="pass if its value > each of these'"),
    "below": Num(None, nullable=True, doc="a claim on its own flight: pass if its value < below"),
    "above": Num(None, nullable=True, doc="a claim on its own flight: pass if its value > above"),
    "equals": Bool(None, doc="for 'crashed': pass if it crashed == equals"),
}, default_ok=False)

_MOVED = "moved to metrics.{} (one setting for qsmc run, its assertions and qsmc compare)"
METRICS_SECTION = Map({  # how the metrics are defined, for qsmc run, the assertions and qsmc compare alike
    "settle": Num(10.0, ge=0.0, unit="s", doc="end of the take-off: the tracking and pre-fault windows start here"),
    "recovery": Map({
        "band": Num(0.1, gt=0.0, unit="m", doc="recovered: ‖e_p‖ stays below this after the fault ..."),
        "hold": Num(5.0, ge=0.0, unit="s", doc="... until the end, for at least this long (else: not recovered)"),
    }),
    "lost_band": Num(1.0, gt=0.0, unit="m", doc="'lost control' when ‖e_p‖ first exceeds this after settle"),
})

COMPARE = Map({  # qsmc compare (docs/baselines.md)
    "controllers": ListOf(_Kind(), default=PAPER_CONTROLLERS, min_len=1,
                          doc="the controllers qsmc compare flies (--controllers overrides)"),
    "gains": _GainsByKind(doc="gains of the kinds other than controller.kind (which uses the controller block)"),
    "assertions": ListOf(COMPARE_ASSERTION, default=()),
}, refused={"settle": _MOVED.format("settle"), "recovery_band": _MOVED.format("recovery.band"),
            "lost_band": _MOVED.format("lost_band")})

ROTOR_FAULT = Map({  # faults.rotors[]: qsmc/rotor_faults.py
    "rotor": Num(integer=True, ge=1, le=4),
    "kind": Str(choices=ROTOR_FAULT_KINDS),
    "start": Num(None, nullable=True, ge=0.0, unit="s", doc="acts for start < t < end; default faults.onset"),
    "end": Num(math.inf, unit="s"),
    "delta": ProfileSpec(None, doc="speed_offset: rad/s added to the rotor speed"),
    "k": ProfileSpec(None, doc="loss_of_effectiveness: thrust and drag torque x (1 - k), k in [0, 1]"),
}, default_ok=False)

class _TrajectoryBlock(Tagged):
    """`trajectory:`: `kind` selects a registered trajectory kind, whose keys are the other keys."""

    def __init__(self, default_kind: str, doc: str = "") -> None:
        super().__init__({}, default_kind, doc, refused={"waypoints": {  # hexagon and spiral have yaw_steps
            "yaw_steps": "not used by waypoints, which set their own yaw: give each waypoint a yaw (rad) instead"}})

    @property
    def kinds(self) -> dict[str, dict[str, Spec]]:
        return {n: k.fields for n, k in trajectories.kinds().items()}

    @kinds.setter
    def kinds(self, _value) -> None:
        pass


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
        "mass": Num(_V.mass, gt=0.0, unit="kg"),
        "inertia": Vec(3, _V.inertia, Num(gt=0.0, unit="kg m^2")),
        "arm_length": Num(_V.arm_length, gt=0.0, ge=1e-3, unit="m"),  # MuJoCo refuses arm geoms shorter than ~1e-15 m
        "c_t": Num(_V.c_t, gt=0.0, unit="N s^2"),
        "c_m": Num(_V.c_m, gt=0.0, unit="N m s^2"),
        "c_f": Num(_V.c_f, ge=0.0, unit="N s/m"),
        "omega_max": Num(_V.omega_max, gt=0.0, le=1e5, unit="rad/s"),  # omega_max**2 must stay far from overflow
        "gravity": Num(_V.gravity, gt=0.0, unit="m/s^2"),
        "layout": Str(_V.layout, choices=tuple(LAYOUTS), doc="rotor layout: + (the paper's) or x; M_c follows"),
        "motor_tau": Num(0.0, ge=0.0, le=10.0, unit="s", doc="rotor-speed lag dw/dt = (w_cmd - w)/tau; 0 = ideal"),
        "motor_rate_max": Num(None, nullable=True, gt=0.0, unit="rad/s^2", doc="limit on the rate of change of w (needs motor_tau > 0)"),
    }),
    "initial": Map({  # the state at t = 0; the default is [Z25] Section 4's: at rest on the floor at the origin
        "position": Vec(3, (0.0, 0.0, 0.0), Num(unit="m"), doc="world frame; z = 0 rests on the floor"),
        "velocity": Vec(3, (0.0, 0.0, 0.0), Num(unit="m/s"), doc="world frame"),
        "attitude": Vec(3, (0.0, 0.0, 0.0), Num(unit="rad"), doc="roll, pitch, yaw (ZYX)"),
        "rates": Vec(3, (0.0, 0.0, 0.0), Num(unit="rad/s"), doc="body rates p, q, r"),
    }, doc="a flight that starts above the take-off height is airborne from t = 0 (floor contact is a crash)"),
    "model_error": Map({  # [Z25] Table 4: added to the plant only
        "mass": Num(0.0, unit="kg"),
        "inertia": Vec(3, (0.0, 0.0, 0.0)),
    }),
    "trajectory": _TrajectoryBlock("hexagon", doc="a registered trajectory kind (qsmc.trajectories)"),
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
    "controller": _ControllerBlock("proposed",
                         doc="proposed = STATSMC-STABATSMC; tsmc, btsmc, aibs = the baselines (docs/baselines.md)"),
    "assertions": ListOf(ASSERTION, default=[]),
    "metrics": METRICS_SECTION,
    "compare": COMPARE,
    "output": Map({
        "rrd": Str(None, nullable=True, doc="default runs/<name>.rrd"),
        "log_rate_hz": Num(1000.0, gt=0.0, unit="Hz", doc="rate at which flight rows reach the .rrd (long series are then min/max-enveloped, see rerun_log.py)"),
    }),
})


# --------------------------------------------------------------------------- loading
@dataclass(frozen=True)
class Scenario:
    """A loaded scenario: `cfg` is the validated configuration, read-only (`spec.Record`), every
    default filled in (from the schema, where each default is written once)."""

    path: Path
    name: str
    text: str
    cfg: Record
    overrides: tuple[str, ...] = ()  # the --set items applied to `text`, in order


def for_controller(sc: Scenario, kind: str) -> Scenario:
    """`sc` flown by controller `kind`: its gains are the scenario's compare.gains.<kind> (registered
    defaults where the file gives none), or the controller block itself when `kind` is already the
    scenario's controller. Raises KeyError for a kind the registry does not know."""
    registry.get(kind)
    if kind == sc.cfg["controller"]["kind"]:
        return sc
    return dataclasses.replace(sc, cfg=sc.cfg.replace(controller={"kind": kind, **sc.cfg.compare.gains[kind]}))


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
    parent: Spec = SCHEMA
    for part in parts:  # first the schema: is this a key path at all?
        parent = spec
        sub = spec.child(part)
        if sub is None:
            if isinstance(part, int):
                raise ScenarioError(f"{label}: {path}: is {spec.what}, not a list, so it has no item [{part}]")
            if isinstance(spec, Map) and part in spec.refused:
                raise ScenarioError(f"{label}: {_join(path, part)}: {spec.refused[part]}")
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
            switch = part == "kind" and isinstance(parent, Tagged)
            if switch:  # a new kind: the file's keys of the old kind go, but for those both kinds share
                was = _get_child(node, "kind")
                old = parent.kinds.get(was.value if isinstance(was, ScalarNode) else parent.default_kind, {})
            _put_child(node, part, vnode, label, path)
            if switch and isinstance(vnode, ScalarNode) and vnode.value in parent.kinds:
                shared = {k for k, spec in parent.kinds[vnode.value].items() if old.get(k) is spec}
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


def load(path: str | Path, overrides: list[str] = ()) -> Scenario:
    """Read, check and complete a scenario file; raises ScenarioError with a one-line message."""
    path = Path(path)
    return loads(read_text(path), str(path), overrides, path)


def read_text(path: Path, what: str = "scenario") -> str:
    """The text of a small UTF-8 YAML file (a `what` file); every problem is a one-line ScenarioError."""
    file = str(path)
    too_big = f"{file}: the file is larger than {MAX_FILE_BYTES // 1000} kB; a {what} is a small YAML file"
    try:
        st = path.stat()  # follows symlinks: a link to a directory is a directory
        if stat.S_ISDIR(st.st_mode):
            raise ScenarioError(f"{file}: is a directory, expected a {what} .yaml file")
        if not stat.S_ISREG(st.st_mode):  # a FIFO would block, /dev/zero would never end
            raise ScenarioError(f"{file}: is not a regular file (a device, pipe or socket); expected a {what} .yaml file")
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
    return text


def loads(text: str, file: str = "<scenario>", overrides: list[str] = (), path: Path | None = None) -> Scenario:
    return resolve(compose(text, file), text, file, overrides, path)


def compose(text: str, file: str = "<scenario>") -> MappingNode:
    """The YAML tree of a scenario's text, checked for what a scenario may contain (not yet for the schema)."""
    if not text.strip():
        raise ScenarioError(f"{file}: the file is empty; expected a mapping of scenario keys")
    return _compose(text, file)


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


def resolve(root: MappingNode, text: str, file: str = "<scenario>", overrides: list[str] | tuple[str, ...] = (),
            path: Path | None = None, applied: tuple[str, ...] = ()) -> Scenario:
    """The scenario of a composed tree (`compose`) with `overrides` applied; `root` itself is not changed, so
    one composed file serves many resolutions (qsmc sweep). `applied`: the overrides already applied to
    `root` (`apply_overrides`), recorded before `overrides` in the Scenario."""
    root = apply_overrides(root, overrides)
    overrides = (*applied, *overrides)
    ctx = _Ctx(file, root.start_mark.line + 1)
    _apply_preset(root, ctx)
    cfg = SCHEMA.check(root, "", ctx)
    path = path or Path(file)
    name = cfg["name"] or path.stem
    cfg["name"] = name
    _apply_gains_files(cfg, root, file, path)
    _check_semantics(cfg, root, file)
    return Scenario(path=path, name=name, text=text, cfg=freeze(cfg), overrides=tuple(overrides))


def with_overrides(sc: Scenario, overrides: list[str] | tuple[str, ...]) -> Scenario:
    """`sc` with more ``--set`` items, validated as if given on the command line after its own."""
    return loads(sc.text, str(sc.path), (*sc.overrides, *overrides), sc.path)


def _exact_node(root: Node, parts: list[str]) -> Node | None:
    node: Node | None = root
    for p in parts:
        if not isinstance(node, MappingNode):
            return None
        node = next((v for k, v in node.value if k.value == p), None)
    return node


def _apply_gains_files(cfg: dict, root: Node, file: str, path: Path) -> None:
    """Fill each gain block that names a ``gains_file`` with the file's values (those a --set gave stay).

    Precedence, lowest first: the registered defaults, the keys written in the scenario, the gains file,
    --set. A gains file is YAML: ``kind`` (which controller), ``gains`` ({block: {gain: value}}, checked
    against the registry as the scenario's own gains), and an optional free-text ``source``.
    """
    blocks = [(cfg["controller"]["kind"], cfg["controller"], ["controller"])]
    blocks += [(k, g, ["compare", "gains", k]) for k, g in cfg["compare"]["gains"].items()]
    for kind, gains, where in blocks:
        ref = gains.get("gains_file")
        if ref is None:
            continue
        node = _exact_node(root, where + ["gains_file"])
        from_set = node is not None and node.start_mark.name.startswith("--set")
        loc = _loc(node, file) if node is not None else Loc(file, 0, 0)
        key = ".".join(where + ["gains_file"])
        gpath = Path(ref) if from_set or Path(ref).is_absolute() else path.parent / ref
        values = _read_gains_file(gpath, kind, f"{loc}: {key}")
        for (b, k), v in values.items():
            g = _exact_node(root, where + [b, k])
            if g is None or not g.start_mark.name.startswith("--set"):
                gains[b][k] = v
        gains["gains_file"] = str(gpath)


def _read_gains_file(gpath: Path, kind: str, who: str) -> dict[tuple[str, str], float]:
    """The values of a gains file for controller `kind`; one-line ScenarioError naming the file and key."""
    g = str(gpath)
    try:
        st = gpath.stat()
        if not stat.S_ISREG(st.st_mode):
            raise ScenarioError(f"{who}: {g} is not a regular file")
        if st.st_size > MAX_GAINS_FILE_BYTES:
            raise ScenarioError(f"{who}: {g} is larger than {MAX_GAINS_FILE_BYTES // 1000} kB; a gains file is small")
        text = gpath.read_bytes().decode("utf-8")
    except (FileNotFoundError, NotADirectoryError):
        raise ScenarioError(f"{who}: {g}: no such file") from None
    except PermissionError:
        raise ScenarioError(f"{who}: {g}: cannot read: permission denied") from None
    except UnicodeDecodeError:
        raise ScenarioError(f"{g}: the file is not valid UTF-8 text") from None
    except OSError as e:
        raise ScenarioError(f"{who}: {g}: cannot read: {e.strerror or e}") from None
    root = _compose(text, g)
    ctx = _Ctx(g, root.start_mark.line + 1)
    top = {k.value: (k, v) for k, v in root.value}
    for k, _ in top.values():
        if k.value not in ("kind", "gains", "source"):
            raise _fail(_loc(k, g), k.value, "unknown key; allowed: kind, gains, source")
    for need in ("kind", "gains"):
        if need not in top:
            raise ScenarioError(f"{g}: {need}: required key is missing")
    have = Str().check(top["kind"][1], "kind", ctx)
    if have != kind:
        raise _fail(_loc(top["kind"][1], g), "kind", f"the file holds gains of {have!r}, but it is named for "
                    f"controller {kind!r} ({who.rsplit(': ', 1)[-1]})")
    if "source" in top:
        Str().check(top["source"][1], "source", ctx)
    spec = controller_gains()[kind]
    gnode = top["gains"][1]
    if not isinstance(gnode, MappingNode):
        raise _fail(_loc(gnode, g), "gains", f"expected a mapping of gain blocks, got {_show(gnode)}")
    out: dict[tuple[str, str], float] = {}
    blocks = list(spec)
    for bk, bv in gnode.value:
        bpath = _join("gains", bk.value)
        if bk.value not in blocks:
            hint = difflib.get_close_matches(bk.value, blocks, 1)
            raise _fail(_loc(bk, g), bpath, f"no gain block {bk.value!r} for {kind}"
                        + (f"; did you mean {hint[0]!r}?" if hint else f"; allowed: {', '.join(blocks)}"))
        if not isinstance(bv, MappingNode):
            raise _fail(_loc(bv, g), bpath, f"expected a mapping of gains, got {_show(bv)}")
        fields = spec[bk.value].fields
        for gk, gv in bv.value:
            kpath = _join(bpath, gk.value)
            if gk.value not in fields:
                hint = difflib.get_close_matches(gk.value, list(fields), 1)
                raise _fail(_loc(gk, g), kpath, "unknown gain"
                            + (f"; did you mean {hint[0]!r}?" if hint else f"; allowed: {', '.join(fields)}"))
            out[(bk.value, gk.value)] = fields[gk.value].check(gv, kpath, ctx)
    return out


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
            shown = f"{hover:.0f}" if hover < 1e9 else f"{hover:.3g}"
            raise err(["vehicle", "omega_max"], f"omega_max = {v['omega_max']:g} rad/s is below the {label} "
                      f"hover speed {shown} rad/s: the drone cannot lift itself")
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
    if cfg["duration"] < sim["timestep"]:
        raise err(["duration"], f"duration = {cfg['duration']:g} s is shorter than one timestep "
                  f"({sim['timestep']:g} s): nothing would be flown")
    steps = cfg["duration"] / sim["timestep"]
    if steps > MAX_FLIGHT_STEPS:
        raise err(["duration"], f"duration / timestep = {steps:.3g} steps; at most {MAX_FLIGHT_STEPS:.3g}")
    # A long flight's log and .rrd are streamed (memory flat in the duration, see docs/long_flights.md); what
    # still grows with it is held in memory for the whole flight: the measurement noise, drawn up front.
    nz = cfg["noise"]
    if any(nz[a]["mean"] or nz[a]["variance"] or nz[a]["profile"] != 0.0 for a in ("roll", "pitch", "yaw")):
        every = 1.0 if sim["control_rate_hz"] is None else 1.0 / (sim["control_rate_hz"] * sim["timestep"])
        need, free = steps / every * NOISE_BYTES_PER_STEP, available_memory()
        if free is not None and need > free:
            raise err(["duration"], f"{steps / every:.3g} control steps of measurement noise (drawn up front) need "
                      f"about {_size(need)} of memory; {_size(free)} are available")
    if not 1.0 / (cfg["output"]["log_rate_hz"] * sim["timestep"]) <= MAX_STEPS:
        raise err(["output", "log_rate_hz"], f"log_rate_hz = {cfg['output']['log_rate_hz']:g} Hz is less than "
                  f"one row per {MAX_STEPS:g} physics steps")
    ini = cfg["initial"]
    if ini["position"][2] < 0.0:
        raise err(["initial", "position"], f"z = {ini['position'][2]:g} m is below the floor (z = 0 rests on it)")
    if abs(ini["attitude"][1]) >= math.pi / 2:
        raise err(["initial", "attitude"], "pitch must lie in (-pi/2, pi/2) for ZYX angles")
    tr = cfg["trajectory"]
    if tr["kind"] == "waypoints":
        times = [w["t"] for w in tr["waypoints"]]
        for i in range(1, len(times)):
            if times[i] <= times[i - 1]:
                raise err(["trajectory", "waypoints", i, "t"], f"waypoint times must increase: {times[i]:g} s "
                          f"follows {times[i - 1]:g} s")
    steps = [s[0] for s in tr.get("yaw_steps", ())]  # a plug-in kind may have none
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
                integral = block in registry.get(kind).integral_surface
                lo = 0.0 if integral else 1.0
                if not (lo < g["A"] / g["B"] < 2.0):
                    raise err(where + [block, "A"], f"A/B must lie in ({lo:g}, 2), got {g['A']}/{g['B']}")
    own = _node_at(root, ["compare", "gains", ctl["kind"]])
    if own is not _node_at(root, ["compare", "gains"]):
        raise err(["compare", "gains", ctl["kind"]], f"{ctl['kind']} is this scenario's controller.kind: "
                  "its gains are the controller block; remove them here")
    for i, a in enumerate(cmp["assertions"]):
        where = ["compare", "assertions", i]
        comparison = bool(a["less_than"] or a["greater_than"])
        claim = a["below"] is not None or a["above"] is not None or a["equals"] is not None
        if comparison == claim:
            raise err(where, "a compare assertion needs either less_than / greater_than (a list of controllers) "
                      f"or a bound on {a['controller']}'s own flight (below / above, or equals for crashed)"
                      if not comparison else "give either less_than / greater_than or below / above / equals, not both")
        if claim:
            _check_bounds(a, where, err)
        elif a["metric"] == "crashed":
            raise err(where, "'crashed' is not compared between controllers; compare crash_time, or give equals")
        if a["controller"] in a["less_than"] or a["controller"] in a["greater_than"]:
            raise err(["compare", "assertions", i], f"{a['controller']} is compared with itself")
        if a["after"] is not None and a["before"] is not None and a["before"] <= a["after"]:
            raise err(["compare", "assertions", i, "before"], f"the window is empty: before = {a['before']:g} s "
                      f"is not after after = {a['after']:g} s")
    for i, a in enumerate(cfg["assertions"]):
        _check_bounds(a, ["assertions", i], err)


def _check_bounds(a: dict, where: list[str | int], err) -> None:
    """An assertion with a bound (per flight, or a compare claim on one controller's flight)."""
    if a["metric"] == "crashed":
        if a["equals"] is None:
            raise err(where, "a 'crashed' assertion needs equals: true or false")
        for key in ("below", "above", "after", "before"):
            if a[key] is not None:
                raise err(where + [key], f"a 'crashed' assertion takes only equals, not {key}")
    else:
        if a["below"] is None and a["above"] is None:
            raise err(where, f"assertion on {a['metric']} needs 'below' or 'above'")
        if a["equals"] is not None:
            raise err(where + ["equals"], f"equals is only for 'crashed'; give below or above for {a['metric']}")
    if a["after"] is not None and a["before"] is not None and a["before"] <= a["after"]:
        raise err(where + ["before"], f"the window is empty: before = {a['before']:g} s is not after "
                  f"after = {a['after']:g} s")


def _check_plant_effects(cfg: dict, err) -> None:
    """The fault library and the wind: what the schema alone cannot check."""
    from .profiles import profile_from_config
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


def json_schema_text() -> str:
    """The scenario schema as JSON Schema (docs/scenario.schema.json): editors complete scenario files with it."""
    import json

    from .spec import json_schema

    return json.dumps(json_schema(SCHEMA, "qsmc scenario"), indent=1, sort_keys=False, allow_nan=False) + "\n"


if __name__ == "__main__":
    import sys

    docs = Path(__file__).resolve().parent.parent / "docs"
    if sys.argv[1:] == ["--update-docs"]:
        doc = docs / "scenarios.md"
        print(f"{doc}: {'updated' if update_doc(doc) else 'up to date'}")
        js = docs / "scenario.schema.json"
        new = json_schema_text()
        if not js.exists() or js.read_text(encoding="utf-8") != new:
            js.write_text(new, encoding="utf-8")
            print(f"{js}: updated")
    elif sys.argv[1:] == ["--json-schema"]:
        print(json_schema_text(), end="")
    else:
        print(reference_table(), end="")


def available_memory() -> int | None:
    """Bytes of memory available to a new process (Linux MemAvailable), or None where it cannot be read."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def _size(n: float) -> str:
    """A byte count for a message: 1.6 GB, 250 MB, 12 kB."""
    for unit, k in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= k:
            return f"{n / k:.3g} {unit}"
    return f"{n:.0f} B"
