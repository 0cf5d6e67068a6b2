"""The closed loop in Python: the reference for the compiled loop (qsmc/_kernel.c mirrors it line by line).

`flight_steps` is the one place of the Python physics step (as a generator that can pause before each controller
update: the Gymnasium environments step it so); `_python_loop` runs it to the end. The crash vocabulary both loops
share (`Crash`, `_crash_reason`) and MuJoCo's warnings (`_mujoco_warnings`) live here too.
"""

from __future__ import annotations

import collections
import contextlib
import math
from array import array
from typing import Callable, Iterator

import mujoco
import numpy as np

from . import logstore
from .controllers.base import ROTOR_SPEEDS, ROTOR_THRUSTS, WRENCH, ControlInputs, inputs_of, output_of, rotation_of
from .flightlog import EXTRA_WIDTH, ROW_WIDTH, ExitStatus, NumericError
from .flightsetup import MAX_TILT_CRASH, TAKEOFF_HEIGHT, Setup, euler_to_quat
from .plant import VehicleParams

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

