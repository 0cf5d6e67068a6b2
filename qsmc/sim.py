"""The closed loop: MuJoCo plant, controller, trajectory, faults, disturbances and noise in one loop."""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import math
from array import array
import sys
from dataclasses import dataclass
from typing import Callable, Iterator

import mujoco
import numpy as np

from . import controllers, trajectories
from .flightlog import BOOL_FIELDS, EXTRA_LAYOUT, EXTRA_WIDTH, ROW_LAYOUT, ROW_WIDTH, ExitStatus, FlightLog, NumericError
from .disturbance import Disturbance
from .motor import MotorLag
from .plant import BODY, ROTOR_SPIN, Allocator, VehicleParams, allocation_matrix, build_model, rotor_positions
from .profiles import Constant, profile_from_config
from .rotor_faults import SPEED_OFFSET, FaultSet, RotorFault, RotorFaults
from .sensors import AttitudeNoise, Sensors
from .sensors import any_on as sensors_on
from .wind import INTENSITY_W20, Wind
from .scenario import Scenario, ScenarioError

TAKEOFF_HEIGHT = 0.05  # m above the start: from here on, floor contact is a crash
MAX_TILT_CRASH = math.radians(80.0)


def vehicle_params(cfg: dict) -> tuple[VehicleParams, VehicleParams]:
    """(nominal, true) vehicle parameters of a scenario: the plant carries the model error of Table 4."""
    v = cfg["vehicle"]
    nominal = VehicleParams(mass=v["mass"], inertia=tuple(v["inertia"]), arm_length=v["arm_length"], c_t=v["c_t"],
                            c_m=v["c_m"], c_f=v["c_f"], omega_max=v["omega_max"], gravity=v["gravity"],
                            layout=v["layout"])
    me = cfg["model_error"]
    return nominal, nominal.with_error(me["mass"], tuple(me["inertia"]))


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

    def __post_init__(self) -> None:
        if self.initial is None:
            self.initial = InitialState()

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


EFFECTS = ("motors", "rotor_faults", "wind", "sensors")  # the Setup fields that hold them


@dataclass(frozen=True)
class InitialState:
    """The state at t = 0 (scenario key `initial`): world position and velocity, ZYX attitude, body rates."""

    position: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m/s
    attitude: tuple[float, float, float] = (0.0, 0.0, 0.0)  # rad: roll, pitch, yaw
    rates: tuple[float, float, float] = (0.0, 0.0, 0.0)  # rad/s: p, q, r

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
    cfg = scenario.cfg
    nominal, plant = vehicle_params(cfg)
    sim = cfg["sim"]
    dt = sim["timestep"]
    try:  # the schema keeps MuJoCo's own limits; this turns anything it still refuses into bad input
        model = build_model(plant, dt, sim["integrator"])
        allocator = Allocator(allocation_matrix(build_model(nominal, dt, sim["integrator"])), nominal.omega_max)
    except (ValueError, OverflowError) as e:  # MuJoCo compile errors are ValueError, so is LinAlgError
        raise ScenarioError(f"{scenario.path}: vehicle: MuJoCo cannot build this vehicle: "
                            f"{str(e).replace('Error: ', '').splitlines()[0]}") from None
    traj = trajectories.from_config(cfg["trajectory"])
    ctrl = controller or controllers.make(cfg["controller"], nominal, yaw0=traj(0.0)[9])
    f = cfg["faults"]
    delta = [[] for _ in range(4)]
    for entry in f["rotor_speed"]:
        delta[entry["rotor"] - 1].append(entry["delta"])
    faults = RotorFaults(f["onset"], tuple(profile_from_config({"sum": d} if d else 0.0) for d in delta),
                         plant.omega_max)
    fault_set = None
    if f["rotors"]:  # the library: the paper's faults become its first speed offsets (same arithmetic)
        lib = [RotorFault(i, SPEED_OFFSET, f["onset"], math.inf, p) for i, p in enumerate(faults.delta)
               if delta[i]]
        for r in f["rotors"]:
            value = r["delta"] if r["delta"] is not None else r["k"]
            lib.append(RotorFault(r["rotor"] - 1, r["kind"], f["onset"] if r["start"] is None else r["start"],
                                  r["end"], None if value is None else profile_from_config(value)))
        fault_set = FaultSet(lib, plant.omega_max)
        faults = RotorFaults(f["onset"], (Constant(0.0),) * 4, plant.omega_max)
    d = cfg["disturbance"]
    dist = Disturbance(tuple(profile_from_config(d["force"][a]) for a in "xyz"),
                       tuple(profile_from_config(d["torque"][a]) for a in "xyz"))
    every = 1 if sim["control_rate_hz"] is None else round(1.0 / (sim["control_rate_hz"] * dt))
    n_steps = int(round(cfg["duration"] / dt))
    nz = cfg["noise"]
    axes = [nz[a] for a in ("roll", "pitch", "yaw")]
    noisy = any(a["mean"] or a["variance"] or a["profile"] != 0.0 for a in axes)
    noise = AttitudeNoise(tuple(a["mean"] for a in axes), tuple(a["variance"] for a in axes),
                          tuple(profile_from_config(a["profile"]) for a in axes), nz["start"],
                          n_steps // every + 1, cfg["seed"]) if noisy else None
    ini = cfg["initial"]
    initial = InitialState(ini["position"], ini["velocity"], ini["attitude"], ini["rates"])
    v = cfg["vehicle"]
    motors = None
    if v["motor_tau"] > 0.0:  # a flight that starts in the air starts with its rotors at the plant's hover speed
        motors = MotorLag(v["motor_tau"], dt, v["motor_rate_max"], plant.hover_omega if initial.airborne else 0.0)
    w = cfg["wind"]
    tb = w["turbulence"]
    w20 = tb["w20"] if tb["w20"] is not None else INTENSITY_W20.get(tb["intensity"])
    turbulence = None if w20 is None else {
        "w20": w20, "altitude": tb["altitude"],
        "airspeed": tb["airspeed"] if tb["airspeed"] is not None else math.sqrt(sum(c * c for c in w["mean"]))}
    wind = Wind(w["mean"], n_steps, dt, turbulence, cfg["seed"]) if turbulence or any(w["mean"]) else None
    sensors = Sensors(cfg["sensors"], n_steps // every + 1, dt * every, cfg["seed"]) \
        if sensors_on(cfg["sensors"]) else None
    return Setup(model, nominal, plant, allocator, ctrl, traj, faults, dist, noise, cfg["duration"], every, initial,
                 motors=motors, rotor_faults=fault_set, wind=wind, sensors=sensors)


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


def simulate(s: Setup, progress: Callable[[float], None] | None = None, loop: str = "auto") -> FlightLog:
    """Fly the scenario; stops early at a crash (floor hit after take-off, tilt > 80°, divergence).

    ``loop``: "auto" flies the compiled loop (`kernel`) when it can and the Python loop otherwise;
    "python" forces the Python loop; "compiled" raises `kernel.Unsupported` where it cannot be used.
    Both loops give bit-identical flights.
    """
    from . import kernel

    if loop not in LOOPS:
        raise ValueError(f"loop must be one of {LOOPS}, not {loop!r}")
    model = s.model
    data = mujoco.MjData(model)
    s.initial.apply(data)
    takeoff = -math.inf if s.initial.airborne else TAKEOFF_HEIGHT  # airborne from the first step
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, BODY)
    width = ROW_WIDTH + len(s.controller.telemetry_names) + (EXTRA_WIDTH if s.effects else 0)
    with _mujoco_warnings() as mj_messages:
        why = "loop=python" if loop == "python" else kernel.unavailable()
        flown = None
        if why is None:
            try:
                flown = kernel.simulate(s, data, body, width, takeoff, math.cos(MAX_TILT_CRASH), progress)
            except kernel.Unsupported as e:  # raised before the first step
                why = str(e)
        if flown is None:
            if loop == "compiled":
                raise kernel.Unsupported(why)
            flown = _python_loop(s, data, body, progress, takeoff)
    rows, crash = flown
    crash_time = crash_reason = None
    if crash is not None:
        crash_time, crash_reason = crash[0], _crash_reason(crash[1], crash[2], mj_messages)
    for msg in dict.fromkeys(_short(m) for m in mj_messages):
        if crash_reason is None or msg not in crash_reason:
            print(f"qsmc: MuJoCo warning: {msg}", file=sys.stderr)
    log = _to_log(rows, s.controller, s, crash_time, crash_reason, model)
    log.loop, log.loop_note = ("compiled", "") if why is None else ("python", why)
    log.crash_kind = None if crash is None else crash[1].name.lower()  # ExitStatus as a word: tilt, floor, ...
    return log


def _python_loop(s: Setup, data: mujoco.MjData, body: int, progress: Callable[[float], None] | None,
                 takeoff: float = TAKEOFF_HEIGHT) -> tuple[np.ndarray, Crash | None]:
    """The closed loop in Python: the reference for `kernel` (qsmc/_kernel.c mirrors it line by line)."""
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
    rows = array("d")  # one flat row of floats per step; 8 bytes a value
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
    extra = motors is not None or fault_set is not None or wind is not None or sensors is not None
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

    for k in range(n_steps):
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
                    cmd = ctrl.update(t, (x, y, z, vx, vy, vz, *meas_eul, p, q, r), ref, dt_ctrl)
                else:  # every measured state with its noise, bias and random walk; then the delay
                    e = sensor_rows[k // every]
                    meas = (x + e[0], y + e[1], z + e[2], vx + e[3], vy + e[4], vz + e[5], meas_eul[0] + e[6],
                            meas_eul[1] + e[7], meas_eul[2] + e[8], p + e[9], q + e[10], r + e[11])
                    if delayed is not None:
                        delayed.append(meas)
                        meas = delayed[0]
                    meas_eul = meas[6:9]
                    cmd = ctrl.update(t, meas, ref, dt_ctrl)
                u, sat = alloc.allocate(*cmd)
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
            xfrc[:] = (fx + drag[0], fy + drag[1], fz + drag[2], tx, ty, tz)
        except (ArithmeticError, ValueError) as e:  # overflow, math domain error: the loop diverged
            kind = NumericError.of(e)
            crash = (t, ExitStatus.NUMERIC, kind.text if kind is not None else f"{type(e).__name__}: {e}")
            break

        log_row((t, x, y, z, vx, vy, vz, qw, qx, qy, qz, roll, pitch, yaw, *meas_eul, ref[0], ref[1], ref[2],
                 *ctrl.euler_ref, *omega_cmd, *omega, *cmd, sat, fx, fy, fz, mx, my, mz, *drag,
                 *ctrl.telemetry))  # flightlog.ROW_LAYOUT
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
    width = ROW_WIDTH + len(ctrl.telemetry_names)
    a = np.frombuffer(rows, dtype=float).reshape(-1, width)
    if extra:  # the effects' columns go after the row (the compiled loop refuses these flights)
        a = np.hstack([a, np.frombuffer(extra_rows, dtype=float).reshape(-1, EXTRA_WIDTH)])
    return a, crash


def _rotate(w: float, x: float, y: float, z: float, vx: float, vy: float, vz: float) -> tuple[float, float, float]:
    """Rotate vector v by the unit quaternion (w, x, y, z)."""
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return (vx + w * tx + y * tz - z * ty, vy + w * ty + z * tx - x * tz, vz + w * tz + x * ty - y * tx)


def _to_log(a: np.ndarray, ctrl: controllers.Controller, s: Setup, crash_time: float | None,
            crash_reason: str | None, model: mujoco.MjModel) -> FlightLog:
    fields, col = {}, 0
    for name, width in ROW_LAYOUT:  # copies, not views: metrics are faster on them
        v = (a[:, col] if width == 1 else a[:, col:col + width]).copy()
        fields[name] = v.astype(bool) if name in BOOL_FIELDS else v
        col += width
    telemetry = a[:, col:col + len(ctrl.telemetry_names)].copy()
    col += len(ctrl.telemetry_names)
    extra = {}
    if s.effects:  # the columns of flightlog.EXTRA_LAYOUT follow the telemetry
        for name, width in EXTRA_LAYOUT:
            extra[name] = a[:, col:col + width].copy()
            col += width
    eff = extra["rotor_effectiveness"] if extra else 1.0
    wrench_act = (eff * fields["omega_act"] ** 2) @ allocation_matrix(model).T  # what the rotors produce
    return FlightLog(
        **fields, **extra, wrench_act=wrench_act, telemetry=telemetry,
        telemetry_names=tuple(ctrl.telemetry_names), n=len(a),
        fault_onset=s.fault_onset,
        crash_time=crash_time, crash_reason=crash_reason, controller=ctrl.name,
        rotor_positions=rotor_positions(model), rotor_spin=ROTOR_SPIN,
    )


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
    wall_time: float  # s, simulation only
    plant: VehicleParams

    skipped: list = dataclasses.field(default_factory=list)  # the scenario's assertions for other controllers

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
        progress: Callable[[float], None] | None = None, loop: str = "auto") -> RunResult:
    """Fly, check the scenario's assertions, and write the .rrd (atomically) when `rrd_path` is given.

    Raises `output.OutputError` before flying if no file can be created at `rrd_path` (e.g. its directory does
    not exist), and after the flight if the .rrd cannot be written (nothing is then left under its name)."""
    import time

    from . import metrics, output

    if rrd_path is not None:
        output.check_target(rrd_path)
    s = setup(scenario, controller)
    t0 = time.perf_counter()
    log = simulate(s, progress, loop)
    wall = time.perf_counter() - t0
    cfg = scenario.cfg
    mine = [a for a in cfg["assertions"] if metrics.applies(a, log.controller)]  # the rest: other kinds'
    results = metrics.check_assertions(log, mine, metrics.Settings.of(cfg))
    result = RunResult(scenario, log, results, None, wall, s.plant,
                       [a for a in cfg["assertions"] if not metrics.applies(a, log.controller)])
    if rrd_path is not None:
        write_rrd(result, rrd_path)
    return result


def write_rrd(result: RunResult, rrd_path: str) -> None:
    """Write the flight of `result` as a Rerun .rrd, atomically (`qsmc.output`): on failure, nothing is left
    under the name and `output.OutputError` is raised."""
    from . import rerun_log

    sc, log = result.scenario, result.log
    params = flat_params(sc.cfg)
    params.update({"plant.mass": result.plant.mass, "plant.inertia": result.plant.inertia,
                   "plant.hover_omega": round(result.plant.hover_omega, 2), "controller.name": log.controller})
    every = max(1, round(1.0 / (sc.cfg["output"]["log_rate_hz"] * sc.cfg["sim"]["timestep"])))
    with np.errstate(over="ignore", invalid="ignore"):  # a diverged flight's huge values go in as ±inf (float32)
        rerun_log.write_rrd(rrd_path, {log.controller: log.decimated(every)}, scenario_name=sc.name,
                            scenario_text=sc.text, params=params)
    result.rrd_path = rrd_path
