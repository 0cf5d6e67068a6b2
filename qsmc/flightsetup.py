"""A flight's set-up: everything one flight needs (`Setup`), built from a scenario's typed sections (`setup`).

Each part is made by a `from_config` beside its class; the MJCF is compiled through `plant.build_model`. Both
closed loops (`pyloop`, the Python one; `kernel`, the compiled one) fly a `Setup`; `sim` re-exports these names.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco

from . import controllers, trajectories
from .controllers.base import inputs_of, output_of
from .disturbance import Disturbance
from .fdi import RotorFDI
from .motor import MotorLag
from .plant import ROTOR_SPIN, Allocator, VehicleParams, allocation_matrix, build_model, rotor_positions
from .rotor_effects import RotorEffects
from .rotor_faults import FaultSet, RotorFaults
from .scenario import Scenario, ScenarioError
from .sensors import AttitudeNoise, Sensors
from .wind import Wind

if TYPE_CHECKING:
    from .config import InitialStateConfig, ScenarioConfig

TAKEOFF_HEIGHT = 0.05  # m above the start: from here on, floor contact is a crash
MAX_TILT_CRASH = math.radians(80.0)


def vehicle_params(cfg: ScenarioConfig) -> tuple[VehicleParams, VehicleParams]:
    """(nominal, true) vehicle parameters of a scenario: the plant carries the model error of Table 4."""
    return VehicleParams.from_config(cfg.vehicle), VehicleParams.from_config(cfg.vehicle, cfg.model_error)


@dataclass
class Setup:
    """Everything one flight needs, built from a scenario."""

    model: mujoco.MjModel
    nominal: VehicleParams
    plant: VehicleParams
    allocator: Allocator
    controller: controllers.Controller
    trajectory: trajectories.Trajectory
    faults: RotorFaults
    disturbance: Disturbance
    noise: AttitudeNoise | None
    duration: float
    control_every: int
    initial: InitialState = None  # type: ignore[assignment]  # at rest at the origin when None
    # Effects beyond the paper (docs/model.md); None = off, and then the loop pays nothing for them.
    motors: MotorLag | None = None  # rotor-speed lag (vehicle.motor_tau > 0)
    rotor_faults: FaultSet | None = None  # the fault library; replaces `faults` when faults.rotors is used
    wind: Wind | None = None  # mean wind + Dryden turbulence in the drag
    sensors: Sensors | None = None  # noise, bias, random walk and delay on every measured state
    detector: object | None = None  # fault detection and isolation (qsmc/fdi.py); its estimate goes to the controller
    rotor_effects: RotorEffects | None = None  # rotor inertia, body rotational drag, rotor drag (spinning flight)

    def __post_init__(self) -> None:
        if self.initial is None:
            self.initial = InitialState()

    @property
    def telemetry_names(self) -> tuple[str, ...]:
        """The logged internals: the controller's, then the detector's (fdi.NAMES) when there is one."""
        names = tuple(self.controller.telemetry_names)
        return names if self.detector is None else names + tuple(self.detector.names)

    @property
    def effects(self) -> tuple[str, ...]:
        """The optional plant effects this flight uses (a loop that does not know one must refuse the flight)."""
        return tuple(name for name in EFFECTS if getattr(self, name) is not None)

    @property
    def fault_onset(self) -> float | None:
        """When the first fault acts (None: no fault)."""
        if self.rotor_faults is not None:
            return min((f.start for f in self.rotor_faults.faults), default=None)
        return self.faults.onset if any(getattr(d, "terms", ()) for d in self.faults.delta) else None


EFFECTS = ("motors", "rotor_faults", "wind", "sensors", "detector", "rotor_effects")  # the Setup fields that hold them


@dataclass(frozen=True)
class InitialState:
    """The state at t = 0 (scenario key `initial`): world position and velocity, ZYX attitude, body rates."""

    position: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m/s
    attitude: tuple[float, float, float] = (0.0, 0.0, 0.0)  # rad: roll, pitch, yaw
    rates: tuple[float, float, float] = (0.0, 0.0, 0.0)  # rad/s: p, q, r

    @classmethod
    def from_config(cls, initial: InitialStateConfig) -> InitialState:
        """The `initial` section of a scenario."""
        return cls(initial.position, initial.velocity, initial.attitude, initial.rates)

    @property
    def airborne(self) -> bool:
        """Above the take-off height at t = 0: floor contact from then on is a crash."""
        return self.position[2] > TAKEOFF_HEIGHT

    def apply(self, data: mujoco.MjData) -> None:
        """Set the free joint's qpos/qvel (MuJoCo: linear velocity in the world frame, angular in the body frame)."""
        if self == InitialState():
            return  # MjData's own initial state, untouched (the pinned flights start from it)
        data.qpos[:3] = self.position
        data.qpos[3:7] = euler_to_quat(*self.attitude)
        data.qvel[:3] = self.velocity
        data.qvel[3:6] = self.rates


def euler_to_quat(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """Unit quaternion (w, x, y, z) body-to-world of ZYX Euler angles; inverse of `quat_to_euler`."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def setup(scenario: Scenario, controller: controllers.Controller | None = None) -> Setup:
    """Everything one flight of `scenario` needs: each part built from its typed section of `scenario.cfg`."""
    cfg = scenario.cfg
    nominal, plant = vehicle_params(cfg)  # what the controller is told; what flies ([Z25] Table 4)
    dt = cfg.sim.timestep
    every = 1 if cfg.sim.control_rate_hz is None else round(1.0 / (cfg.sim.control_rate_hz * dt))
    n_steps = int(round(cfg.duration / dt))
    n_control = n_steps // every + 1
    model, allocator = _build(scenario, nominal, plant)
    traj = trajectories.from_config(cfg.trajectory)
    ctrl = controller or controllers.make(cfg.controller, nominal, yaw0=traj(0.0)[9])
    try:
        output_of(ctrl), inputs_of(ctrl)
    except ValueError as e:
        raise ScenarioError(f"{scenario.path}: controller: {e}") from None
    mc = allocator.mc  # the nominal M_c (the detector's model), whatever allocates
    if hasattr(ctrl, "make_allocator"):  # a controller that brings its own allocation (controllers.base)
        allocator = ctrl.make_allocator(allocator)
    initial = InitialState.from_config(cfg.initial)
    omega0 = plant.hover_omega if initial.airborne else 0.0  # a flight that starts in the air: rotors at hover
    return Setup(model, nominal, plant, allocator, ctrl, traj,
                 faults=RotorFaults.from_config(cfg.faults, plant.omega_max),
                 disturbance=Disturbance.from_config(cfg.disturbance),
                 noise=AttitudeNoise.from_config(cfg.noise, n_control, cfg.seed),
                 duration=cfg.duration, control_every=every, initial=initial,
                 motors=MotorLag.from_config(cfg.vehicle, dt, omega0),
                 rotor_faults=FaultSet.from_config(cfg.faults, plant.omega_max),
                 wind=Wind.from_config(cfg.wind, n_steps, dt, cfg.seed),
                 sensors=Sensors.from_config(cfg.sensors, n_control, dt * every, cfg.seed),
                 rotor_effects=RotorEffects.from_config(cfg.vehicle, rotor_positions(model), ROTOR_SPIN, dt),
                 detector=RotorFDI.from_config(cfg.detector, nominal, mc, dt * every, cfg.vehicle.motor_tau,
                                               cfg.vehicle.rotor_inertia, tuple(cfg.vehicle.rotational_drag)))


def _build(scenario: Scenario, nominal: VehicleParams, plant: VehicleParams) -> tuple[mujoco.MjModel, Allocator]:
    """The compiled plant and the allocation of the nominal vehicle (M_c read off its own compiled model)."""
    sim = scenario.cfg.sim
    try:  # the schema keeps MuJoCo's own limits; this turns anything it still refuses into bad input
        model = build_model(plant, sim.timestep, sim.integrator)
        allocator = Allocator(allocation_matrix(build_model(nominal, sim.timestep, sim.integrator)), nominal.omega_max)
    except (ValueError, OverflowError) as e:  # MuJoCo compile errors are ValueError, so is LinAlgError
        raise ScenarioError(f"{scenario.path}: vehicle: MuJoCo cannot build this vehicle: "
                            f"{str(e).replace('Error: ', '').splitlines()[0]}") from None
    return model, allocator

