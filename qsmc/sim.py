"""The closed loop: MuJoCo plant, controller, trajectory, faults, disturbances and noise in one loop."""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import importlib
import math
import threading
from array import array
import sys
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Iterable, Iterator

import mujoco
import numpy as np

from . import controllers, logstore, trajectories
from .flightlog import BOOL_FIELDS, EXTRA_LAYOUT, EXTRA_WIDTH, ROW_LAYOUT, ROW_WIDTH, ExitStatus, FlightLog, NumericError
from .disturbance import Disturbance
from .motor import MotorLag
from .plant import BODY, ROTOR_SPIN, Allocator, VehicleParams, allocation_matrix, build_model, rotor_positions
from .fdi import RotorFDI
from .rotor_effects import RotorEffects
from .rotor_faults import FaultSet, RotorFaults
from .sensors import AttitudeNoise, Sensors
from .wind import Wind
from .scenario import Scenario, ScenarioError
from .controllers.base import WRENCH, ROTOR_SPEEDS, ROTOR_THRUSTS, ControlInputs, inputs_of, output_of, rotation_of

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


# MuJoCo warnings after which it has reset the state (auto-reset): the flight cannot go on.
_UNSTABLE = (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQACC)


@contextlib.contextmanager
def _mujoco_warnings() -> Iterator[list[str]]:
    """Collect MuJoCo's warnings for the crash report, instead of its printing them and writing MUJOCO_LOG.TXT."""
    messages: list[str] = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(messages.append)
    try:
        yield messages
    finally:
        mujoco.set_mju_user_warning(previous)


Crash = tuple[float, ExitStatus, str]  # (t of the last good state, how, detail): what either loop reports


def _crash_reason(status: ExitStatus, detail: str, mj_messages: list[str]) -> str:
    if status is ExitStatus.NUMERIC:  # detail: a NumericError's text (or a user's own exception, Python loop only)
        return f"{status.reason}: {detail}"
    if status is ExitStatus.MUJOCO:
        what = _short(mj_messages[-1]) if mj_messages else "bad qpos, qvel or qacc"
        return f"{status.reason}: {what}"
    return status.reason


def _short(mj_message: str) -> str:
    """'Nan, Inf or huge value in QACC at DOF 0. The simulation is unstable. Time = 2.0010.' -> its first sentence."""
    return mj_message.split(". ")[0].rstrip(".")


def quat_to_euler(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """ZYX Euler angles (roll, pitch, yaw) of a unit quaternion body-to-world."""
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = 2.0 * (w * y - z * x)
    pitch = math.asin(1.0 if s > 1.0 else -1.0 if s < -1.0 else s)
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


LOOPS = ("auto", "compiled", "python")


LOG_MEMORY = 1 << 30  # bytes: a flight whose log needs more is not kept in memory (QSMC_LOG_MEMORY_MB overrides)


def log_fits_in_memory(n_steps: int, telemetry: int) -> bool:
    """Whether a flight of n_steps steps, with `telemetry` values per row, keeps its whole log in memory
    (keep="auto"): its rows and the FlightLog made of them (`flightlog.bytes_per_step`) must fit in LOG_MEMORY
    (QSMC_LOG_MEMORY_MB) and in half the memory available."""
    import os

    from .flightlog import bytes_per_step
    from .scenario import available_memory

    need = n_steps * bytes_per_step(telemetry)
    limit = int(float(os.environ.get("QSMC_LOG_MEMORY_MB", LOG_MEMORY / 2**20)) * 2**20)
    free = available_memory()
    return need <= limit and (free is None or need <= free // 2)


def simulate(s: Setup, progress: Callable[[float], None] | None = None, loop: str = "auto", *, keep: str = "auto",
             on_chunk: Callable[[FlightLog], None] | None = None, chunk: int | None = None,
             spill_dir: str | None = None, chunk_views: bool = False, taper: int | None = None) -> FlightLog:
    """Fly the scenario; stops early at a crash (floor hit after take-off, tilt > 80°, divergence).

    ``loop``: "auto" flies the compiled loop (`kernel`) when it can and the Python loop otherwise;
    "python" forces the Python loop; "compiled" raises `kernel.Unsupported` where it cannot be used.
    Both loops give bit-identical flights.

    ``keep``: what the returned FlightLog holds (docs/long_flights.md). "memory": every row, in memory;
    "file": every row, in a temporary file (`spill_dir`, default the system's) mapped read-only (np.memmap
    columns: file-backed access to a flight too long for memory); "none": no rows (n = 0; `rows_flown` and
    `t_end` say how far it flew), for a caller that takes the chunks; "auto": memory if the log fits
    (`log_fits_in_memory`), else file.
    ``on_chunk(log)``: each block of `chunk` consecutive rows as they are flown, as a FlightLog of its own
    rows (its arrays are its own, or with `chunk_views` views of the loop's buffer valid only during the call;
    crash_time is not known yet); with `taper`, the compiled loop's last blocks shrink by halves down to `taper`
    rows (`logstore.Rows`), so that little is left to consume when the loop ends. While the compiled loop flies it
    is called from a worker thread (the loop runs without the GIL meanwhile); an exception in it ends the flight.
    """
    from . import kernel, logstore

    if loop not in LOOPS:
        raise ValueError(f"loop must be one of {LOOPS}, not {loop!r}")
    model = s.model
    data = mujoco.MjData(model)
    s.initial.apply(data)
    takeoff = -math.inf if s.initial.airborne else TAKEOFF_HEIGHT  # airborne from the first step
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, BODY)
    width = ROW_WIDTH + len(s.telemetry_names) + (EXTRA_WIDTH if s.effects else 0)
    n_steps = int(round(s.duration / model.opt.timestep))
    if keep == "auto":
        keep = "memory" if log_fits_in_memory(n_steps, len(s.telemetry_names)) else "file"
    if keep == "file":
        why = logstore.spill_check(n_steps, width, spill_dir)
        if why is not None:
            raise ScenarioError(f"duration: {why}")
    consume = None
    columns = _Columns(n_steps, width, s.controller, s, model) if keep == "memory" else None
    if columns is not None:  # the log's fields are filled while flying; a chunk is their rows
        def consume(rows: np.ndarray, k0: int) -> None:
            with np.errstate(over="ignore", invalid="ignore"):  # a diverged flight's values are ±inf, as in the batch
                part = columns.fill(rows, k0)
                if on_chunk is not None:
                    on_chunk(part if chunk_views else _pick(part, np.arange(part.n)))
    elif on_chunk is not None:
        decode = _decoder(s, model, copy=not chunk_views)
        def consume(rows: np.ndarray, k0: int) -> None:
            with np.errstate(over="ignore", invalid="ignore"):  # a diverged flight's values are ±inf, as in the batch
                on_chunk(decode(rows))
    # kept in memory, the fields are the log (`columns`): the loop's rows pass through two chunk buffers
    kept = columns is not None
    out = logstore.Rows(n_steps, width, keep="none" if kept else keep,
                        chunk=chunk or (MEMORY_CHUNK if kept else logstore.CHUNK_ROWS), consume=consume,
                        threaded=True, spill_dir=spill_dir, taper=taper or (MEMORY_TAPER if kept else None))
    with _mujoco_warnings() as mj_messages:
        why = "loop=python" if loop == "python" else kernel.unavailable()
        flown = None
        try:
            if why is None:
                try:
                    flown = kernel.simulate(s, data, body, width, takeoff, math.cos(MAX_TILT_CRASH), progress, out)
                except kernel.Unsupported as e:  # raised before the first step
                    why = str(e)
            if flown is None:
                if loop == "compiled":
                    raise kernel.Unsupported(why)
                flown = _python_loop(s, data, body, progress, takeoff, out)
        except BaseException:  # an interrupt, a fatal error, an exception in on_chunk: the consumer stops
            out.abort()
            raise
    rows, crash = flown
    crash_time = crash_reason = None
    if crash is not None:
        crash_time, crash_reason = crash[0], _crash_reason(crash[1], crash[2], mj_messages)
    for msg in dict.fromkeys(_short(m) for m in mj_messages):
        if crash_reason is None or msg not in crash_reason:
            print(f"qsmc: MuJoCo warning: {msg}", file=sys.stderr)
    if rows is None:  # keep="none"
        rows = np.zeros((0, width))
    if columns is not None:
        log = columns.log(out.emitted, crash_time, crash_reason)
    else:
        log = _to_log(rows, s.controller, s, crash_time, crash_reason, model, copy=False)
    log.loop, log.loop_note = ("compiled", "") if why is None else ("python", why)
    log.rows_flown, log.t_end = out.emitted, out.t_end
    log.crash_kind = None if crash is None else crash[1].name.lower()  # ExitStatus as a word: tilt, floor, ...
    return log


# a log kept in memory is filled in while flying, from two buffers of MEMORY_CHUNK rows (4.6 MB each at 70 columns),
# but for at most MEMORY_TAPER rows after the loop has ended
MEMORY_CHUNK, MEMORY_TAPER = 8192, 2048


def _decoder(s: Setup, model: mujoco.MjModel, copy: bool = True) -> Callable[[np.ndarray], FlightLog]:
    """Rows (k, width) to a FlightLog of its own arrays, or of views of `rows` (a chunk of the flight)."""
    return lambda rows: _to_log(rows, s.controller, s, None, None, model, copy=copy)


def python_loop_reason(sc: Scenario) -> str | None:
    """Why `simulate` ("auto") flies `sc` in the Python loop, in the words its `FlightLog.loop_note` gets (the
    kernel's: `kernel.unavailable`, or the `kernel.Unsupported` its encoder raises before the first step), or None
    where it flies the compiled loop. Builds the set-up, flies nothing (tests/test_loops.py checks it against
    flown notes)."""
    from . import kernel

    why = kernel.unavailable()
    if why is not None:
        return why
    s = setup(sc)
    try:
        kernel._encode(s, s.model, 0, 0.0, 1.0)  # what kernel.simulate asks first; no MjData is touched
    except kernel.Unsupported as e:
        return str(e)
    return None


def loop_lines(flown: Iterable[tuple[str, str | None]], why: Callable[[str], str | None]) -> list[str]:
    """What `qsmc compare`, `compare --seeds`, `sweep` and `tune` say about the loops, from (controller, loop) per
    flight (`FlightLog.loop`, a row's ``loop``; None for a flight that raised): one line per controller of which a
    flight flew the Python loop, with `why(controller)` (the kernel's reason), then one naming the controllers that
    flew the compiled loop (docs/loop.md, "What the Python loop costs": its measured cost per step)."""
    counts: dict[str, list[int]] = {}
    for kind, loop in flown:
        if loop is not None:
            c = counts.setdefault(kind, [0, 0])
            c[0] += loop == "python"
            c[1] += 1
    lines = []
    for kind, (n_py, n) in counts.items():
        if n_py:
            some = "" if n_py == n else f" in {n_py} of its {n} flights"
            lines.append(f"{kind}: Python loop{some}, an order of magnitude slower per step than the compiled "
                         f"loop: {why(kind) or 'see FlightLog.loop_note'} (docs/loop.md)")
    compiled = [k for k, (n_py, n) in counts.items() if n_py < n]
    if compiled:
        lines.append(f"compiled loop: {', '.join(compiled)}")
    return lines


def _python_loop(s: Setup, data: mujoco.MjData, body: int, progress: Callable[[float], None] | None,
                 takeoff: float = TAKEOFF_HEIGHT, out: logstore.Rows | None = None) -> tuple[np.ndarray | None,
                                                                                            Crash | None]:
    """The closed loop in Python: the reference for `kernel` (qsmc/_kernel.c mirrors it line by line).

    The rows go to `out` in blocks of `out.chunk` rows (by default all kept in memory); returns what it kept."""
    steps = flight_steps(s, data, body, progress, takeoff, out)
    try:
        while True:
            next(steps)  # pauses=False: runs to the end at once
    except StopIteration as end:
        return end.value


def flight_steps(s: Setup, data: mujoco.MjData, body: int, progress: Callable[[float], None] | None,
                 takeoff: float = TAKEOFF_HEIGHT, out: logstore.Rows | None = None, pauses: bool = False):
    """`_python_loop` as a generator, the one place of the Python physics step: with `pauses`, it yields
    ``(t, meas, ref)`` at each control step, before the controller's update, with `data` at time t (the
    Gymnasium environments, `qsmc.envs`, step it so); it returns (rows, crash) as `_python_loop` does."""
    model = s.model
    ctrl, alloc, traj, faults, dist, noise = s.controller, s.allocator, s.trajectory, s.faults, s.disturbance, s.noise
    step = mujoco.mj_step
    dt = model.opt.timestep
    dt_ctrl = dt * s.control_every
    n_steps = int(round(s.duration / dt))
    xfrc = data.xfrc_applied[body]
    c_f = s.plant.c_f
    cos_crash = math.cos(MAX_TILT_CRASH)
    w_qpos, w_qvel, w_qacc = (data.warning[w] for w in _UNSTABLE)  # MuJoCo resets the state after these
    has_torque, has_force = dist.has_torque, dist.has_force
    fx = fy = fz = tx = ty = tz = mx = my = mz = 0.0  # disturbance force (world), torque (world; body: m*)
    z0 = data.qpos[2]
    airborne = False
    crash: Crash | None = None
    width = ROW_WIDTH + len(s.telemetry_names) + (EXTRA_WIDTH if s.effects else 0)  # the effects' columns last
    out = out if out is not None else logstore.Rows(n_steps, width)
    block_end = out.chunk
    rows = array("d")  # one flat row of floats per step; 8 bytes a value, handed to `out` every out.chunk rows
    log_row = rows.extend
    every = s.control_every
    omega_cmd = [0.0, 0.0, 0.0, 0.0]
    cmd = (0.0, 0.0, 0.0, 0.0)
    sat = False
    ref = traj(0.0)
    meas_eul = (0.0, 0.0, 0.0)
    progress_every = max(1, n_steps // 200)
    # the effects beyond the paper: each one costs the loop one `is None` test when it is off
    motors, fault_set, wind, sensors = s.motors, s.rotor_faults, s.wind, s.sensors
    extra = bool(s.effects)  # the effects' columns: any effect on (sim.EFFECTS)
    extra_rows = array("d")  # flightlog.EXTRA_LAYOUT per step, only when some effect is on
    log_extra = extra_rows.extend
    delayed = collections.deque(maxlen=sensors.delay + 1) if sensors is not None and sensors.delay else None
    meas = None
    wx = wy = wz = 0.0
    wind_rows = wind.table.tolist() if wind is not None else None  # lists of floats: the fastest reads in Python
    sensor_rows = sensors.table.tolist() if sensors is not None else None
    if fault_set is not None:
        fault_set.reset()
    fault_state, effectiveness = (0.0,) * 4, (1.0,) * 4
    # the controller interface beyond the wrench (controllers.base): None for a classic controller
    per_rotor = _per_rotor(output_of(ctrl), s.nominal)
    wants = inputs_of(ctrl)
    inputs = ControlInputs() if wants else None
    true_attitude = noise is None and sensors is None  # the measured quaternion is then the true one
    higher = getattr(traj, "derivatives", None) if "reference" in wants else None
    detector = s.detector
    spin = s.rotor_effects
    estimate = None
    if detector is not None:
        detector.reset()

    for k in range(n_steps):
        if k == block_end:
            out.append(_block(rows, extra_rows if extra else None, width))
            rows, extra_rows = array("d"), array("d")
            log_row, log_extra = rows.extend, extra_rows.extend
            block_end += out.chunk
        t = data.time
        x, y, z, qw, qx, qy, qz = data.qpos.tolist()
        vx, vy, vz, p, q, r = data.qvel.tolist()
        if not math.isfinite(x + y + z + qw + qx + qy + qz + vx + vy + vz + p + q + r):
            crash = (t, ExitStatus.NONFINITE, "")
            break
        if not airborne and z > z0 + takeoff:
            airborne = True
        try:
            roll, pitch, yaw = quat_to_euler(qw, qx, qy, qz)

            if k % every == 0:
                ref = traj(t)
                if noise is not None:
                    nr, npi, ny = noise(k // every, t)
                    meas_eul = (roll + nr, pitch + npi, yaw + ny)
                else:
                    meas_eul = (roll, pitch, yaw)
                if sensors is None:
                    m = (x, y, z, vx, vy, vz, *meas_eul, p, q, r)
                else:  # every measured state with its noise, bias and random walk; then the delay
                    e = sensor_rows[k // every]
                    meas = (x + e[0], y + e[1], z + e[2], vx + e[3], vy + e[4], vz + e[5], meas_eul[0] + e[6],
                            meas_eul[1] + e[7], meas_eul[2] + e[8], p + e[9], q + e[10], r + e[11])
                    if delayed is not None:
                        delayed.append(meas)
                        meas = delayed[0]
                    meas_eul = meas[6:9]
                    m = meas
                if detector is not None:  # the fault estimate from the measured state and the last command
                    estimate = detector.update(t, m, omega_cmd, dt_ctrl)
                if pauses:  # qsmc.envs: the agent sees what the controller is about to see
                    yield t, m, ref
                if inputs is None:  # the classic contract: (t, meas, ref, dt) -> wrench
                    cmd = ctrl.update(t, m, ref, dt_ctrl)
                else:  # base.ControlInputs for a controller that declares INPUTS
                    if true_attitude:
                        inputs.quat = (qw, qx, qy, qz)
                    else:
                        inputs.quat = euler_to_quat(*meas_eul)
                    inputs.rotation = rotation_of(*inputs.quat)
                    inputs.rates = m[9:12]
                    if higher is not None:
                        inputs.ref_higher = higher(t)
                    if detector is not None:
                        inputs.fault = estimate
                    inputs.omega_cmd = tuple(omega_cmd)
                    cmd = ctrl.update(t, m, ref, dt_ctrl, inputs)
                if per_rotor is None:
                    u, sat = alloc.allocate(*cmd)
                else:  # per-rotor speeds or thrusts: the allocator is bypassed; the log holds their nominal wrench
                    u, sat = per_rotor(cmd)
                    cmd = alloc.wrench(u)
                ctrl.applied(alloc.wrench(u), sat)
                omega_cmd = [math.sqrt(w) for w in u]

            omega_m = omega_cmd if motors is None else motors.step(omega_cmd)
            if fault_set is None:
                omega = faults.apply(t, omega_m)
                u_act = [w * w for w in omega]
            else:
                omega, u_act = fault_set.apply(t, omega_m)
                if motors is not None:
                    for i in range(4):
                        if fault_set.overridden[i]:  # a stuck or lost rotor: the motor is held there
                            motors.set(i, omega[i])
                fault_state, effectiveness = tuple(fault_set.state), tuple(fault_set.effectiveness)
            data.ctrl[:] = u_act
            if has_force:
                fx, fy, fz, mx, my, mz = dist(t)
                tx, ty, tz = _rotate(qw, qx, qy, qz, mx, my, mz) if has_torque else (mx, my, mz)  # body to world
            if wind is None:
                drag = (-c_f * vx, -c_f * vy, -c_f * vz)  # eq. 7
            else:  # eq. 7 on the air-relative velocity
                wx, wy, wz = wind_rows[k]
                drag = (-c_f * (vx - wx), -c_f * (vy - wy), -c_f * (vz - wz))
            if spin is None:
                xfrc[:] = (fx + drag[0], fy + drag[1], fz + drag[2], tx, ty, tz)
            else:  # rotor inertia, rotational drag, rotor drag (rotor_effects.py): body axes, turned to the world's
                bfx, bfy, bfz, btx, bty, btz = spin.wrench(_rotate(qw, -qx, -qy, -qz, vx - wx, vy - wy, vz - wz),
                                                          p, q, r, omega, motors.omega if motors is not None else None)
                sfx, sfy, sfz = _rotate(qw, qx, qy, qz, bfx, bfy, bfz)
                stx, sty, stz = _rotate(qw, qx, qy, qz, btx, bty, btz)
                xfrc[:] = (fx + drag[0] + sfx, fy + drag[1] + sfy, fz + drag[2] + sfz, tx + stx, ty + sty, tz + stz)
        except (ArithmeticError, ValueError) as e:  # overflow, math domain error: the loop diverged
            kind = NumericError.of(e)
            crash = (t, ExitStatus.NUMERIC, kind.text if kind is not None else f"{type(e).__name__}: {e}")
            break

        log_row((t, x, y, z, vx, vy, vz, qw, qx, qy, qz, roll, pitch, yaw, *meas_eul, ref[0], ref[1], ref[2],
                 *ctrl.euler_ref, *omega_cmd, *omega, *cmd, sat, fx, fy, fz, mx, my, mz, *drag,
                 *ctrl.telemetry))  # flightlog.ROW_LAYOUT
        if detector is not None:  # its estimate beside the controller's telemetry (fdi.NAMES)
            log_row(detector.values)
        if extra:
            if meas is None:
                log_extra((wx, wy, wz, p, q, r, x, y, z, vx, vy, vz, p, q, r, *fault_state, *effectiveness))
            else:
                log_extra((wx, wy, wz, p, q, r, *meas[0:6], *meas[9:12], *fault_state, *effectiveness))

        step(model, data)

        # Each crash is dated t, the time of the last logged row: the state that failed.
        if w_qacc.number or w_qvel.number or w_qpos.number:  # MuJoCo has already reset data: log nothing more
            crash = (t, ExitStatus.MUJOCO, "")
            break
        if airborne and data.ncon > 0:  # mj_step found the contacts at the state of time t
            crash = (t, ExitStatus.FLOOR, "")
            break
        if 1.0 - 2.0 * (qx * qx + qy * qy) < cos_crash:
            crash = (t, ExitStatus.TILT, "")
            break
        if progress is not None and k % progress_every == 0:
            progress(t)
    out.append(_block(rows, extra_rows if extra else None, width))
    return out.finish(out.emitted), crash


def _per_rotor(output: str, nominal: VehicleParams) -> Callable[[tuple], tuple[list[float], bool]] | None:
    """For a controller whose OUTPUT is per rotor: its command to (ω² per rotor in [0, ω_max²], saturated)."""
    if output == WRENCH:
        return None
    hi, w_hi, c_t = nominal.omega_max ** 2, nominal.omega_max, nominal.c_t

    if output == ROTOR_SPEEDS:
        def command(cmd: tuple) -> tuple[list[float], bool]:
            if len(cmd) != 4:
                raise ValueError(f"a controller with OUTPUT = {ROTOR_SPEEDS!r} returns 4 rotor speeds, not {len(cmd)}")
            w = [0.0 if c < 0.0 else w_hi if c > w_hi else c for c in cmd]  # NaN: 0 below
            w = [c if c == c else 0.0 for c in w]
            return [c * c for c in w], any(a != b for a, b in zip(w, cmd))
    else:
        def command(cmd: tuple) -> tuple[list[float], bool]:
            if len(cmd) != 4:
                raise ValueError(f"a controller with OUTPUT = {ROTOR_THRUSTS!r} returns 4 rotor thrusts, not {len(cmd)}")
            u = [f / c_t for f in cmd]
            v = [0.0 if c < 0.0 else hi if c > hi else c for c in u]
            v = [c if c == c else 0.0 for c in v]
            return v, any(a != b for a, b in zip(u, v))
    return command


def _block(rows: array, extra_rows: array | None, width: int) -> np.ndarray:
    """The Python loop's rows as (k, width): the row and telemetry, then the effects' columns if any are on."""
    if extra_rows is None:
        return np.frombuffer(rows, dtype=float).reshape(-1, width)
    a = np.frombuffer(rows, dtype=float).reshape(-1, width - EXTRA_WIDTH)
    return np.hstack([a, np.frombuffer(extra_rows, dtype=float).reshape(-1, EXTRA_WIDTH)])


def _rotate(w: float, x: float, y: float, z: float, vx: float, vy: float, vz: float) -> tuple[float, float, float]:
    """Rotate vector v by the unit quaternion (w, x, y, z)."""
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return (vx + w * tx + y * tz - z * ty, vy + w * ty + z * tx - x * tz, vz + w * tz + x * ty - y * tx)


def _fields(a: np.ndarray, ctrl: controllers.Controller, s: Setup) -> dict[str, np.ndarray]:
    """Views of the rows `a` by FlightLog field: flightlog.ROW_LAYOUT, the telemetry, then flightlog.EXTRA_LAYOUT
    when the flight has plant effects."""
    fields, col = {}, 0
    for name, width in ROW_LAYOUT:
        fields[name] = a[:, col] if width == 1 else a[:, col:col + width]
        col += width
    fields["telemetry"] = a[:, col:col + len(s.telemetry_names)]
    col += len(s.telemetry_names)
    if s.effects:
        for name, width in EXTRA_LAYOUT:
            fields[name] = a[:, col:col + width]
            col += width
    return fields


def _wrench_act(fields: dict[str, np.ndarray], mc: np.ndarray) -> np.ndarray:
    """What the rotors produce: M_c @ (effectiveness * omega_act^2), row by row, one rotor after the other in
    elementwise numpy: no BLAS call, whose threads would spin on the cores the loop and the .rrd writer use, and
    whose sums differ with the number of rows (a chunk's rows would not equal the same rows of the whole flight)."""
    eff = fields["rotor_effectiveness"] if "rotor_effectiveness" in fields else 1.0
    u = eff * fields["omega_act"] ** 2
    w = np.multiply.outer(u[:, 0], mc[:, 0])
    for j in range(1, mc.shape[1]):
        w += np.multiply.outer(u[:, j], mc[:, j])
    return w


def _log_of(fields: dict[str, np.ndarray], n: int, ctrl: controllers.Controller, s: Setup, crash_time: float | None,
            crash_reason: str | None, model: mujoco.MjModel, rotors: np.ndarray | None = None) -> FlightLog:
    return FlightLog(**fields, telemetry_names=s.telemetry_names, n=n, fault_onset=s.fault_onset,
                     crash_time=crash_time, crash_reason=crash_reason, controller=ctrl.name,
                     rotor_positions=rotor_positions(model) if rotors is None else rotors, rotor_spin=ROTOR_SPIN)


def _to_log(a: np.ndarray, ctrl: controllers.Controller, s: Setup, crash_time: float | None,
            crash_reason: str | None, model: mujoco.MjModel, copy: bool = True) -> FlightLog:
    """The FlightLog of rows `a`: each field a copy (metrics are faster on them), or with copy=False (a log spilled
    to a file) a view of its columns."""
    fields = {name: (v.astype(bool) if name in BOOL_FIELDS else v.copy() if copy else v)
              for name, v in _fields(a, ctrl, s).items()}
    fields["wrench_act"] = _wrench_act(fields, allocation_matrix(model))
    return _log_of(fields, len(a), ctrl, s, crash_time, crash_reason, model)


class _Columns:
    """A flight's FlightLog fields as their own arrays, filled block by block as the loop hands its rows over: in
    the consumer thread, while the compiled loop flies, so that no copy of the whole log is left for after the
    flight. Each field and value is what `_to_log` gives of the same rows."""

    def __init__(self, n_steps: int, width: int, ctrl: controllers.Controller, s: Setup,
                 model: mujoco.MjModel) -> None:
        self.ctrl, self.s, self.model = ctrl, s, model
        self.mc, self.rotors = allocation_matrix(model), rotor_positions(model)
        self.arrays = {name: np.empty((n_steps,) + v.shape[1:], dtype=bool if name in BOOL_FIELDS else float)
                       for name, v in _fields(np.empty((0, width)), ctrl, s).items()}
        self.arrays["wrench_act"] = np.empty((n_steps, self.mc.shape[0]))

    def fill(self, rows: np.ndarray, k0: int) -> FlightLog:
        """Rows k0 <= k < k0 + len(rows); returns them as a FlightLog (of views of the fields' arrays)."""
        k = k0 + len(rows)
        for name, v in _fields(rows, self.ctrl, self.s).items():
            self.arrays[name][k0:k] = v
        part = {name: a[k0:k] for name, a in self.arrays.items()}
        part["wrench_act"][...] = _wrench_act(part, self.mc)
        return _log_of(part, len(rows), self.ctrl, self.s, None, None, self.model, self.rotors)

    def log(self, n: int, crash_time: float | None, crash_reason: str | None) -> FlightLog:
        """The first n rows (all that were filled)."""
        return _log_of({name: a[:n] for name, a in self.arrays.items()}, n, self.ctrl, self.s, crash_time,
                       crash_reason, self.model, self.rotors)


def progress_printer(duration: float, stream=sys.stderr) -> Callable[[float], None]:
    def show(t: float) -> None:
        stream.write(f"\r  simulating  t = {t:6.2f} / {duration:.1f} s  [{100.0 * t / duration:3.0f}%]")
        stream.flush()
    return show


@dataclass
class RunResult:
    scenario: Scenario
    log: FlightLog
    assertions: list  # list[metrics.AssertionResult]
    rrd_path: str | None
    wall_time: float  # s, simulation only (with the .rrd streamed meanwhile)
    plant: VehicleParams

    skipped: list = dataclasses.field(default_factory=list)  # the scenario's assertions for other controllers
    # where the metrics come from (`metrics.summarize(log, settings, result.metrics)`): running.RunningMetrics for a
    # log not kept, else metrics.Windows over the log (its error arrays computed once for the assertions and table)
    metrics: object = None
    rrd_error: BaseException | None = None  # why the .rrd could not be written (run(defer_rrd_error=True))
    _summary: object = dataclasses.field(default=None, repr=False)

    @property
    def summary(self):
        """The table `qsmc run` prints (`metrics.summarize`); a run that writes an .rrd computes it meanwhile."""
        if self._summary is None:
            from . import metrics

            self._summary = metrics.summarize(self.log, metrics.Settings.of(self.scenario.cfg), self.metrics)
        return self._summary

    @property
    def applied(self) -> int:
        """How many of the scenario's assertions applied to this flight (were checked)."""
        return len(self.assertions)

    @property
    def status(self) -> str:
        """"passed", "failed", or "unchecked" when no assertion applied (nothing was checked)."""
        if not self.assertions:
            return "unchecked"
        return "passed" if all(a.passed for a in self.assertions) else "failed"

    @property
    def passed(self) -> bool:
        """True only if at least one assertion applied and every one held: zero checks is not a pass."""
        return self.status == "passed"


def flat_params(cfg: dict, prefix: str = "") -> dict[str, object]:
    """The resolved scenario as dotted keys, for the parameter table in the .rrd."""
    out: dict[str, object] = {}
    for k, v in cfg.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and k not in ("delta",):
            out.update(flat_params(v, key + "."))
        elif k not in ("assertions",):
            out[key] = v
    return out


def run(scenario: Scenario, rrd_path: str | None, controller: controllers.Controller | None = None,
        progress: Callable[[float], None] | None = None, loop: str = "auto", *, keep: str = "auto",
        defer_rrd_error: bool = False) -> RunResult:
    """Fly, check the scenario's assertions, and write the .rrd when `rrd_path` is given.

    The .rrd is streamed while the flight flies (`rerun_log.RrdWriter`, fed from the loop's chunks) and written
    atomically (`qsmc.output`): nothing is left under the name on failure. Raises `output.OutputError` before
    flying if no file can be created at `rrd_path` (e.g. its directory does not exist), and after the flight if
    the .rrd cannot be written, or with `defer_rrd_error` keeps it in `result.rrd_error` (the metrics are still
    good). ``keep``: "auto" keeps the log in memory when it fits (`log_fits_in_memory`; the metrics are the
    batch ones, bit for bit, from `metrics.Windows` in `result.metrics`), else "none": no rows are kept, the metrics
    are accumulated while flying (`running.RunningMetrics`, in `result.metrics`) and `result.log` holds the flight's
    end but no rows.
    """
    import time

    from . import metrics, output, running

    if rrd_path is not None:
        output.check_target(rrd_path)
        # Rerun takes a second or more to import: load it beside the set-up and the flight (the compiled loop
        # runs without the GIL), not before or after them
        threading.Thread(target=importlib.import_module, args=("qsmc.rerun_log",), daemon=True).start()
    s = setup(scenario, controller)
    cfg = scenario.cfg
    settings = metrics.Settings.of(cfg)
    asserted = [a for a in cfg.assertions if metrics.applies(a, s.controller.name)]  # the rest: other kinds' (skipped)
    n_steps = int(round(s.duration / s.model.opt.timestep))
    if keep == "auto":
        keep = "memory" if log_fits_in_memory(n_steps, len(s.telemetry_names)) else "none"
    onset = s.fault_onset
    acc = running.RunningMetrics(running.windows_of(settings, asserted), onset, settings) \
        if keep != "memory" else None
    stream = _RrdStream(scenario, s, rrd_path, n_steps, keep) if rrd_path is not None else None
    sinks = [f for f in (acc.add if acc else None, stream.add if stream else None) if f is not None]

    def on_chunk(c: FlightLog) -> None:
        for f in sinks:
            f(c)

    t0 = time.perf_counter()
    try:
        log = simulate(s, progress, loop, keep=keep, on_chunk=on_chunk if sinks else None,
                       chunk=stream.chunk if stream else None, chunk_views=True,
                       taper=stream.taper if stream else None)
    except BaseException:
        if stream is not None:
            stream.abort()
        raise
    wall = time.perf_counter() - t0
    if acc is not None:
        acc.finish(log.crash_time)
    windows = acc if acc is not None else metrics.Windows(log, settings)  # the assertions and the summary share it
    result = RunResult(scenario, log, [], None, wall, s.plant,
                       [a for a in cfg.assertions if not metrics.applies(a, log.controller)], windows)

    def judge(summary: bool) -> None:
        result.assertions = metrics.check_assertions(log, asserted, settings, windows)
        if summary:
            result.summary  # noqa: B018 (computed now, beside the .rrd's end)

    early = keep == "memory" and log.n < n_steps  # ended early: the .rrd is decimated by the rows it has
    judging = None
    if stream is None or early:
        judge(summary=False)
    else:  # the assertions and the summary are computed in a thread of their own while the file's end is written
        judging = _Background(lambda: judge(summary=True))  # here (Rerun's flush, the fsyncs and the rename wait
        # without the GIL); an interrupt still stops the file here
    if stream is not None:
        failed = None
        try:
            if early:
                stream.abort()
                write_rrd(result, rrd_path)
            else:
                with np.errstate(over="ignore", invalid="ignore"):  # a diverged flight's huge values go in as ±inf
                    stream.close(log, metrics.lost_time(log, settings) if keep == "memory" else None)
                result.rrd_path = rrd_path
        except Exception as e:  # noqa: BLE001 (an output failure: the flight and its metrics are good)
            failed = e
        finally:
            if judging is not None:
                judging.join()
        if failed is not None:
            if not defer_rrd_error:
                raise failed
            result.rrd_error = failed
    return result


class _Background(threading.Thread):
    """fn() in a thread of its own; `join` waits for it and re-raises what it raised."""

    def __init__(self, fn: Callable[[], object]) -> None:
        super().__init__(name="qsmc-background", daemon=True)
        self.fn, self.error = fn, None
        self.start()

    def run(self) -> None:
        try:
            self.fn()
        except BaseException as e:  # noqa: BLE001 (re-raised by join, in the flight's thread)
            self.error = e

    def join(self, timeout: float | None = None) -> None:
        super().join(timeout)
        if self.error is not None:
            raise self.error


def _rrd_params(sc: Scenario, plant: VehicleParams, controller: str) -> dict:
    params = flat_params(sc.cfg)
    params.update({"plant.mass": plant.mass, "plant.inertia": plant.inertia,
                   "plant.hover_omega": round(plant.hover_omega, 2), "controller.name": controller})
    return params


def _log_every(sc: Scenario) -> int:
    """Steps per row sent to the .rrd (output.log_rate_hz)."""
    return max(1, round(1.0 / (sc.cfg.output.log_rate_hz * sc.cfg.sim.timestep)))


def _pick(log: FlightLog, idx: np.ndarray) -> FlightLog:
    """The rows idx of a chunk."""
    kw = {k: getattr(log, k) for k in log.__dataclass_fields__}
    for k in log.SERIES + log.OPTIONAL_SERIES:
        if kw[k] is not None:
            kw[k] = kw[k][:log.n][idx]
    kw["n"] = len(idx)
    return FlightLog(**kw)


class _RrdStream:
    """The .rrd of one flight, fed its chunks while it flies: every `every`-th row (output.log_rate_hz) and the
    last, as `write_rrd` sends `log.decimated(every)`. A failure stops the stream (its temporary file removed) and
    is raised by `close`; the flight goes on."""

    # steps per chunk: big ones (each costs about 10 ms of Rerun calls whatever its size), shrinking by halves
    # towards the flight's end down to TAPER steps, so that little is left to write after the flight ends
    TARGET_CHUNK = {"memory": 16_384, "file": 32_768, "none": 32_768}
    TAPER = 2048

    def __init__(self, sc: Scenario, s: Setup, path: str, n_steps: int, keep: str) -> None:
        from . import decimate

        self.name = s.controller.name
        self.every = every = _log_every(sc)
        self.planned = -(-n_steps // every) + (1 if n_steps and (n_steps - 1) % every else 0)
        self._open = (path, sc, _rrd_params(sc, s.plant, self.name))
        self.writer = None  # made by the first chunk, in the consumer thread (Rerun loads while the loop flies)
        unit = every * decimate.bucket(self.planned)  # chunks of whole buckets are sent without a copy
        self.chunk = unit * max(1, round(self.TARGET_CHUNK[keep] / unit))
        self.taper = unit * max(1, round(self.TAPER / unit))
        self.wait = keep != "memory"  # back-pressure for a long flight; a log that fits makes a bounded .rrd anyway
        self.k = 0  # rows seen
        self.last: FlightLog | None = None  # the last row seen, if it was not sent
        self.error: BaseException | None = None

    def _writer(self):
        if self.writer is None:
            from . import rerun_log

            path, sc, params = self._open
            self.writer = rerun_log.RrdWriter(path, {self.name: self.planned}, scenario_name=sc.name,
                                              scenario_text=sc.text, params=params)
        return self.writer

    def add(self, c: FlightLog) -> None:
        if self.error is not None or c.n == 0:
            return
        try:
            first = -self.k % self.every
            sel = c if self.every == 1 else _pick(c, np.arange(first, c.n, self.every))
            self._writer().add(self.name, sel, wait=self.wait)
            self.last = None if (self.k + c.n - 1) % self.every == 0 else _pick(c, np.array([c.n - 1]))  # a copy
            self.k += c.n
        except Exception as e:  # noqa: BLE001 (raised by close, after the flight)
            self.error = e
            self.abort()

    def close(self, log: FlightLog, lost: float | None = None) -> None:
        if self.error is not None:
            raise self.error
        w = self._writer()
        if self.last is not None:
            w.add(self.name, self.last)
        w.close({self.name: log}, {self.name: lost})  # lost: when it lost control, marked in the viewer

    def abort(self) -> None:
        if self.writer is not None:
            self.writer.abort()


def write_rrd(result: RunResult, rrd_path: str) -> None:
    """Write the flight of `result` as a Rerun .rrd, atomically (`qsmc.output`): on failure, nothing is left
    under the name and `output.OutputError` is raised."""
    from . import metrics, rerun_log

    sc, log = result.scenario, result.log
    lost = {log.controller: metrics.lost_time(log, metrics.Settings.of(sc.cfg))} if log.n else None
    with np.errstate(over="ignore", invalid="ignore"):  # a diverged flight's huge values go in as ±inf
        rerun_log.write_rrd(rrd_path, {log.controller: log.decimated(_log_every(sc))}, scenario_name=sc.name,
                            scenario_text=sc.text, params=_rrd_params(sc, result.plant, log.controller), lost=lost)
    result.rrd_path = rrd_path
