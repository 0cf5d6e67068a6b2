"""The typed sections of a scenario: pydantic v2 models, frozen, one class per section.

These classes are the scenario schema: each key's type, default, unit (``Field(json_schema_extra={"unit": ...})``),
bounds and note are written here once; docs/scenarios.md and docs/scenario.schema.json are generated from them
(``python -m qsmc.scenario --update-docs``). `qsmc.scenario` composes the YAML safely, validates the plain data
with `ScenarioConfig.model_validate` and maps each pydantic error back to its YAML node (`scenario/validating.py`),
so every problem is still one line naming the file, line, column and key. Cross-field rules that need several
sections are `scenario/semantics.py`'s.

The sections whose keys come from a registry (the controller block and its gain blocks, ``compare.gains``, the
trajectory kinds) are open classes (`GainBlock`, `ControllerGainsConfig`, `ControllerConfig`,
`CompareGainsConfig`, `TrajectoryConfig`): their validator checks the block against a model built from the
registry (`KEYS`, filled in by `qsmc.scenario.registered`) and keeps the checked values as attributes.

Every section also reads like the read-only mapping it replaces (``cfg["vehicle"]["mass"]``, ``.items()``,
``dict(section)``, ``.replace(key=value)``, ``.thaw()``), so the code that reads a scenario did not change.
The building blocks (the scalar types, `key`, `rule`, `Section`, the time profiles) are `qsmc.sections`', re-exported
here.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Callable, ClassVar, Literal

import annotated_types as at
from pydantic import ConfigDict, Field, ValidationError, model_validator
from pydantic_core import PydanticCustomError

from .airframes import LAYOUTS, PRESET_NAMES
from .rotor_faults import KINDS as ROTOR_FAULT_KINDS
from .vehicle import VehicleParams

_V = VehicleParams()  # the vehicle defaults are written once, in qsmc/vehicle.py

METRICS = (
    "rmse_pos", "max_pos_error", "rmse_x", "rmse_y", "rmse_z", "max_err_x", "max_err_y", "max_err_z",
    "rmse_att", "rmse_roll", "rmse_pitch", "rmse_yaw", "max_att_error", "max_yaw_error",
    "peak_omega_cmd", "saturation_fraction", "control_effort", "chattering_index", "recovery_time",
    "crash_time", "max_tilt",
)
# The detector's decision (qsmc/fdi.py): in the assertions and a sweep's rows, not in the pinned fingerprints
DETECTOR_METRICS = ("detection_time", "detection_delay", "isolated_rotor")

from .sections import (  # noqa: F401  (config.Section, config.key, ... as before: the building blocks)
    Float, _integral, Int, Bool, Str, Vec3, Vec2, NAME_PATTERN, NAME_WHAT, key, rule, error_at, Section, _is_list,
    _is_fixed_len, thaw, plain, is_profile, as_input, SineConfig, WindowConfig, ConstantProfile, SineProfile,
    WindowProfile, SumProfile, PROFILE_PARTS, PROFILE_WHAT, _profile, PlainValidator, TypeAdapter, WithJsonSchema,
    _FLOAT, ProfileConfig,
)


# --------------------------------------------------------------------------- registry-keyed sections
# Filled in by qsmc.scenario.registered: {"gains": f(kind) -> model of a controller's block (its gain blocks, options
# and gains_file), "controllers": f() -> names, "trajectory": f(kind) -> model of a trajectory kind's block}
KEYS: dict[str, Callable[..., Any]] = {}


def _choice_error(value: Any, choices: tuple[str, ...], what: str = "") -> ValidationError:
    return error_at(("kind",), PydanticCustomError("choice", "unknown value {value!r}",
                                                   {"value": value, "choices": choices, "why": what}), value)


class GainBlock(Section):
    """A block of a controller's gains, from the controller registry (qsmc/controllers/registry.py): gain name ->
    value. Its keys are the registry's; the checked values are attributes."""

    model_config = ConfigDict(extra="allow")


class ShapingConfig(GainBlock):
    """The thrust and attitude reference shaping every built-in controller shares (qsmc/controllers/shaping.py)."""


class ControllerGainsConfig(Section):
    """A controller's gains: one `GainBlock` per name the registry gives it, its options, and ``gains_file``."""

    model_config = ConfigDict(extra="allow")

    gains_file: Str | None = key(None, "a gains file (qsmc tune's output) whose values replace these gains; "
                                 "relative to the scenario file (to the current directory when given by --set); "
                                 "--set on a gain overrides it")


class ControllerConfig(ControllerGainsConfig):
    """`controller:`: `kind` selects a registered controller, whose gain blocks are the other keys."""

    kind: Str = key("proposed", "proposed = STATSMC-STABATSMC; tsmc, btsmc, aibs = the baselines "
                    "(docs/baselines.md)")

    @model_validator(mode="wrap")
    @classmethod
    def _by_kind(cls, data: Any, handler: Any) -> Any:
        if isinstance(data, ControllerConfig):
            return data
        if data is None:
            data = {}
        if not isinstance(data, dict):
            return handler(data)
        kind = data.get("kind", "proposed")
        model = KEYS["gains"](kind)
        if model is None:
            raise _choice_error(kind, KEYS["controllers"](), KEYS["controller_failure"](kind))
        checked = model.model_validate({k: v for k, v in data.items() if k != "kind"})
        return cls.model_construct(kind=kind, **{k: KEYS["opened"](checked[k]) for k in checked.keys()})


class CompareGainsConfig(Section):
    """`compare.gains`: the gains of the controllers other than `controller.kind`, one `ControllerGainsConfig`
    per registered controller name."""

    model_config = ConfigDict(extra="allow")

    @model_validator(mode="wrap")
    @classmethod
    def _by_registry(cls, data: Any, handler: Any) -> Any:
        if isinstance(data, CompareGainsConfig):
            return data
        if data is None:
            data = {}
        if not isinstance(data, dict):
            return handler(data)
        return cls.model_construct(**KEYS["compare_gains"]().model_validate(data))


class TrajectoryConfig(Section):
    """`trajectory:`: `kind` selects a registered trajectory kind (qsmc.trajectories), whose keys are the
    other keys; the built-in kinds have classes of their own (qsmc/trajectories.py), a plug-in's block loads as
    this class with its keys as attributes."""

    model_config = ConfigDict(extra="allow")

    kind: Str = key("hexagon", "a registered trajectory kind (qsmc.trajectories)")

    @model_validator(mode="wrap")
    @classmethod
    def _by_kind(cls, data: Any, handler: Any) -> Any:
        if isinstance(data, TrajectoryConfig):
            return data
        if cls is not TrajectoryConfig:
            return handler(data)  # a kind's own class
        if data is None:
            data = {}
        if not isinstance(data, dict):
            return handler(data)
        kind = data.get("kind", "hexagon")
        model = KEYS["trajectory"](kind)
        if model is None:
            raise _choice_error(kind, KEYS["trajectories"](), KEYS["trajectory_failure"](kind))
        return model.model_validate(data if "kind" in data else {"kind": kind, **data})


# --------------------------------------------------------------------------- the static sections
ControllerName = Annotated[Str, Field(json_schema_extra={"registry": "controllers"})]  # checked against the registry


class SimConfig(Section):
    timestep: Float = key(0.001, unit="s", gt=0.0, le=0.05)
    integrator: Literal["euler", "rk4", "implicit", "implicitfast"] = key("euler")
    control_rate_hz: Float | None = key(None, "default: every physics step", unit="Hz", gt=0.0)


class RotorDragConfig(Section):
    """rotor drag / blade flapping H_i = -w_i diag(k_d, k_d, k_z) v_i at each hub, as RotorPy models it"""

    k_d: Float = key(0.0, "in-plane rotor drag (RotorPy k_d)", unit="N s/m per rad/s", ge=0.0)
    k_z: Float = key(0.0, "induced inflow (RotorPy k_z)", unit="N s/m per rad/s", ge=0.0)


class VehicleConfig(Section):
    """nominal values, what the controller is told ([Z25] Table 1)"""

    preset: Literal[PRESET_NAMES] = key(  # type: ignore[valid-type]
        "paper", "fills every vehicle key not given here (qsmc/airframes.py); crazyflie2 also the gains not given "
        "(tuned/crazyflie2/, docs/model.md)")
    mass: Float = key(_V.mass, unit="kg", gt=0.0)
    inertia: Annotated[tuple[Annotated[Float, at.Gt(0.0)], ...], at.Len(3, 3)] = key(_V.inertia, unit="kg m^2")
    arm_length: Float = key(_V.arm_length, unit="m", gt=0.0, ge=1e-3)  # MuJoCo refuses arm geoms shorter than ~1e-15 m
    c_t: Float = key(_V.c_t, unit="N s^2", gt=0.0)
    c_m: Float = key(_V.c_m, unit="N m s^2", gt=0.0)
    c_f: Float = key(_V.c_f, unit="N s/m", ge=0.0)
    omega_max: Float = key(_V.omega_max, unit="rad/s", gt=0.0, le=1e5)  # omega_max**2 must stay far from overflow
    gravity: Float = key(_V.gravity, unit="m/s^2", gt=0.0)
    layout: Literal[tuple(LAYOUTS)] = key(_V.layout, "rotor layout: + (the paper's) or x; M_c follows")  # type: ignore[valid-type]
    motor_tau: Float = key(0.0, "rotor-speed lag dw/dt = (w_cmd - w)/tau; 0 = ideal", unit="s", ge=0.0, le=10.0)
    motor_rate_max: Float | None = key(None, "limit on the rate of change of w (needs motor_tau > 0)",
                                       unit="rad/s^2", gt=0.0)
    # spinning flight (qsmc/rotor_effects.py, docs/model.md); 0 = off
    rotor_inertia: Float = key(0.0, "I_r of each rotor: gyroscopic moment and reaction to rotor acceleration "
                               "(needs motor_tau > 0)", unit="kg m^2", ge=0.0, le=1.0)
    rotational_drag: Annotated[tuple[Annotated[Float, at.Ge(0.0)], ...], at.Len(3, 3)] = key(
        (0.0, 0.0, 0.0), "body rotational drag tau = -(k_p p, k_q q, k_r r) (Mueller & D'Andrea 2014)",
        unit="N m s/rad")
    rotor_drag: RotorDragConfig = key(RotorDragConfig)


class InitialStateConfig(Section):
    """a flight that starts above the take-off height is airborne from t = 0 (floor contact is a crash)"""

    position: Vec3 = key((0.0, 0.0, 0.0), "world frame; z = 0 rests on the floor", unit="m")
    velocity: Vec3 = key((0.0, 0.0, 0.0), "world frame", unit="m/s")
    attitude: Vec3 = key((0.0, 0.0, 0.0), "roll, pitch, yaw (ZYX)", unit="rad")
    rates: Vec3 = key((0.0, 0.0, 0.0), "body rates p, q, r", unit="rad/s")


class ModelErrorConfig(Section):
    """[Z25] Table 4: added to the plant only"""

    mass: Float = key(0.0, unit="kg")
    inertia: Vec3 = key((0.0, 0.0, 0.0))


class ForceConfig(Section):
    """world frame, N"""

    x: ProfileConfig = key(0.0, "disturbance force x", unit="N")
    y: ProfileConfig = key(0.0, "disturbance force y", unit="N")
    z: ProfileConfig = key(0.0, "disturbance force z", unit="N")


class TorqueConfig(Section):
    """body frame, N m"""

    x: ProfileConfig = key(0.0, "disturbance torque x", unit="N m")
    y: ProfileConfig = key(0.0, "disturbance torque y", unit="N m")
    z: ProfileConfig = key(0.0, "disturbance torque z", unit="N m")


class DisturbanceConfig(Section):
    """[Z25] Table 3"""

    force: ForceConfig = key(ForceConfig)
    torque: TorqueConfig = key(TorqueConfig)


class RotorSpeedFaultConfig(Section):
    rotor: Int = key(..., ge=1, le=4)
    delta: ProfileConfig = key(..., "rotor speed offset", unit="rad/s")


class RotorFaultConfig(Section):
    """faults.rotors[]: qsmc/rotor_faults.py"""

    rotor: Int = key(..., ge=1, le=4)
    kind: Literal[ROTOR_FAULT_KINDS] = key()  # type: ignore[valid-type]
    start: Float | None = key(None, "acts for start < t < end; default faults.onset", unit="s", ge=0.0)
    end: Float = key(math.inf, unit="s")
    delta: ProfileConfig | None = key(None, "speed_offset: rad/s added to the rotor speed", unit="rad/s")
    k: ProfileConfig | None = key(None, "loss_of_effectiveness: thrust and drag torque x (1 - k), k in [0, 1]")


class FaultsConfig(Section):
    """[Z25] Table 5"""

    onset: Float = key(40.0, "faults act for t > onset", unit="s", ge=0.0)
    rotor_speed: tuple[RotorSpeedFaultConfig, ...] = key(())
    rotors: tuple[RotorFaultConfig, ...] = key((), "the fault library (docs/model.md): per rotor, own window")


class TurbulenceConfig(Section):
    intensity: Literal["none", "light", "moderate", "severe"] = key("none", "MIL-F-8785C W20 = 15, 30, 45 knots")
    w20: Float | None = key(None, "wind speed at 20 ft; overrides intensity", unit="m/s", gt=0.0)
    altitude: Float = key(3.048, "Dryden low-altitude form: 10-1000 ft", unit="m", ge=3.048, le=304.8)
    airspeed: Float | None = key(None, "V of the Dryden spectra; default |mean|", unit="m/s", gt=0.0)


class WindConfig(Section):
    """mean wind + Dryden turbulence, through the drag on the air-relative velocity (qsmc/wind.py)"""

    mean: Vec3 = key((0.0, 0.0, 0.0), "world frame, m/s", unit="m/s")
    turbulence: TurbulenceConfig = key(TurbulenceConfig)


class SensorChannelConfig(Section):
    """one measured group; its unit is the group's (m, m/s, rad, rad/s for position, velocity, attitude,
    body_rates: ``{unit}`` below)"""

    std: Float = key(0.0, "white Gaussian, per control step", unit="{unit}", ge=0.0)
    bias: Vec3 = key((0.0, 0.0, 0.0), unit="{unit}")
    random_walk: Float = key(0.0, "random-walk bias", unit="{unit}/sqrt(s)", ge=0.0)


class SensorsConfig(Section):
    """what the controller measures (qsmc/sensors.py); the paper's attitude noise is `noise`"""

    delay_steps: Int = key(0, "measurement delay, control steps", ge=0, le=1000)
    position: SensorChannelConfig = key(SensorChannelConfig, unit="m")
    velocity: SensorChannelConfig = key(SensorChannelConfig, unit="m/s")
    attitude: SensorChannelConfig = key(SensorChannelConfig, unit="rad")
    body_rates: SensorChannelConfig = key(SensorChannelConfig, unit="rad/s")


class NoiseAxisConfig(Section):
    mean: Float = key(0.0, unit="rad")
    variance: Float = key(0.0, unit="rad^2", ge=0.0)
    profile: ProfileConfig = key(0.0)


class AttitudeNoiseConfig(Section):
    """[Z25] Case 3, on the attitude the controller measures"""

    start: Float = key(0.0, unit="s", ge=0.0)
    roll: NoiseAxisConfig = key(NoiseAxisConfig)
    pitch: NoiseAxisConfig = key(NoiseAxisConfig)
    yaw: NoiseAxisConfig = key(NoiseAxisConfig)


class DetectorConfig(Section):
    """fault detection and isolation (qsmc/fdi.py, docs/active_ftc.md)"""

    kind: Literal["none", "thrust_residual"] = key("none", "none: no detector (controllers get fault = None)")
    start: Float = key(5.0, "decides only after this (not during take-off or floor contact)", unit="s", ge=0.0)
    filter_tau: Float = key(0.01, "low-pass on the measured velocity, rates and the model", unit="s", gt=0.0, le=1.0)
    threshold: Float = key(0.5, "a rotor is faulty below this thrust fraction (chosen against the noise)",
                           gt=0.0, lt=1.0)
    persistence: Float = key(0.005, "... continuously for this long", unit="s", ge=0.0)


MetricName = Literal[METRICS + DETECTOR_METRICS + ("crashed",)]  # type: ignore[valid-type]


class AssertionConfig(Section):
    metric: MetricName = key(..., "metric name, see docs/scenarios.md")
    after: Float | None = key(None, "evaluate on t >= after", unit="s", ge=0.0)
    before: Float | None = key(None, "evaluate on t < before", unit="s", ge=0.0)
    below: Float | None = key(None, "pass if value < below")
    above: Float | None = key(None, "pass if value > above")
    equals: Bool | None = key(None, "for 'crashed': pass if crashed == equals")
    controller: ControllerName | None = key(None, "check only when this kind flies; default (or any): whatever flies")

    @model_validator(mode="after")
    def _known(self) -> "AssertionConfig":
        if self.controller != "any":
            _known_names(self, ("controller",) if self.controller is not None else (), (), ("any",))
        return self


class RecoveryConfig(Section):
    band: Float = key(0.1, "recovered: ‖e_p‖ stays below this after the fault ...", unit="m", gt=0.0)
    hold: Float = key(5.0, "... until the end, for at least this long (else: not recovered)", unit="s", ge=0.0)


class MetricsConfig(Section):
    """how the metrics are defined, for qsmc run, the assertions and qsmc compare alike"""

    settle: Float = key(10.0, "end of the take-off: the tracking and pre-fault windows start here", unit="s", ge=0.0)
    recovery: RecoveryConfig = key(RecoveryConfig)
    lost_band: Float = key(1.0, "'lost control' when ‖e_p‖ first exceeds this after settle", unit="m", gt=0.0)


class CompareAssertionConfig(Section):
    """qsmc compare: a claim about `controller`'s flight, or a comparison with others'"""

    metric: MetricName = key(..., "metric name, see docs/scenarios.md")
    after: Float | None = key(None, "evaluate on t >= after", unit="s", ge=0.0)
    before: Float | None = key(None, "evaluate on t < before", unit="s", ge=0.0)
    controller: ControllerName = key("proposed", "the controller the assertion is about")
    less_than: tuple[ControllerName, ...] = key((), "pass if its value < each of these'")
    greater_than: tuple[ControllerName, ...] = key((), "pass if its value > each of these'")
    below: Float | None = key(None, "a claim on its own flight: pass if its value < below")
    above: Float | None = key(None, "a claim on its own flight: pass if its value > above")
    equals: Bool | None = key(None, "for 'crashed': pass if it crashed == equals")

    @model_validator(mode="after")
    def _known(self) -> "CompareAssertionConfig":
        _known_names(self, ("controller",), ("less_than", "greater_than"))
        return self


def _known_names(section: Section, single: tuple[str, ...], lists: tuple[str, ...], extra: tuple = ()) -> None:
    """The controller names of `section`'s keys `single` and lists `lists` must be registered ones (or `extra`)."""
    if "controllers" not in KEYS:
        return
    known = (*KEYS["controllers"](), *extra)
    bad = [((k,), section[k]) for k in single if section[k] not in known]
    bad += [((k, i), n) for k in lists for i, n in enumerate(section[k]) if n not in known]
    if bad:
        loc, value = bad[0]
        raise error_at(loc, PydanticCustomError("choice", "unknown value {value!r}",
                                                {"value": value, "choices": known}), value)


_MOVED = "moved to metrics.{} (one setting for qsmc run, its assertions and qsmc compare)"


class CompareConfig(Section):
    """qsmc compare (docs/baselines.md)"""

    REFUSED: ClassVar[dict[str, str]] = {"settle": _MOVED.format("settle"),
                                         "recovery_band": _MOVED.format("recovery.band"),
                                         "lost_band": _MOVED.format("lost_band")}

    controllers: Annotated[tuple[ControllerName, ...], at.MinLen(1)] = Field(
        default_factory=lambda: KEYS["paper"](), description="the controllers qsmc compare flies (--controllers "
        "overrides); default: the paper's four (controllers.registry.paper_names)")
    gains: CompareGainsConfig = key(CompareGainsConfig, "gains of the kinds other than controller.kind (which uses "
                                    "the controller block)")
    assertions: tuple[CompareAssertionConfig, ...] = key(())

    @model_validator(mode="before")
    @classmethod
    def _moved(cls, data: Any) -> Any:
        if isinstance(data, dict):
            for k in data:
                if k in cls.REFUSED:
                    raise error_at((k,), PydanticCustomError("refused", cls.REFUSED[k]), data[k])
        return data

    @model_validator(mode="after")
    def _known(self) -> "CompareConfig":
        _known_names(self, (), ("controllers",))
        return self


class OutputConfig(Section):
    rrd: Str | None = key(None, "default runs/<name>.rrd")
    log_rate_hz: Float = key(1000.0, "rate at which flight rows reach the .rrd (long series are then "
                             "min/max-enveloped, see rerun_log.py)", unit="Hz", gt=0.0)


class ScenarioConfig(Section):
    """A whole scenario (`scenario.load(...).cfg`)."""

    name: Annotated[Str, Field(pattern=NAME_PATTERN, json_schema_extra={"pattern_what": NAME_WHAT})] | None = key(
        None, "defaults to the file name")
    description: Str = key("")
    seed: Int = key(0, ge=0)
    duration: Float = key(80.0, unit="s", gt=0.0)
    sim: SimConfig = key(SimConfig)
    vehicle: VehicleConfig = key(VehicleConfig)
    initial: InitialStateConfig = key(InitialStateConfig)
    model_error: ModelErrorConfig = key(ModelErrorConfig)
    trajectory: TrajectoryConfig = key(None, "a registered trajectory kind (qsmc.trajectories)", validate_default=True)
    disturbance: DisturbanceConfig = key(DisturbanceConfig)
    faults: FaultsConfig = key(FaultsConfig)
    wind: WindConfig = key(WindConfig)
    sensors: SensorsConfig = key(SensorsConfig)
    noise: AttitudeNoiseConfig = key(AttitudeNoiseConfig)
    detector: DetectorConfig = key(DetectorConfig)
    controller: ControllerConfig = key(None, "proposed = STATSMC-STABATSMC; tsmc, btsmc, aibs = the baselines "
                                       "(docs/baselines.md)", validate_default=True)
    assertions: tuple[AssertionConfig, ...] = key(())
    metrics: MetricsConfig = key(MetricsConfig)
    compare: CompareConfig = key(CompareConfig)
    output: OutputConfig = key(OutputConfig)
