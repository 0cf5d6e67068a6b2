"""The compiled plant with a Python controller: `_kernel.c` flies everything but the controller, which is Python's.

A controller the compiled loop cannot run (a plug-in, the `policy` controller, a user's subclass of a built-in, one
with per-rotor outputs or extra inputs: `controllers.base`) need not send the whole flight to the Python loop. Here
the kernel flies the plant — physics, motor lag, rotor faults, disturbance, wind, sensors, the trajectory, the crash
rule and the log rows — and pauses at each control step (`_kernel.step` returns `kernel.PAUSE`) with the
controller's inputs, the measured state and the reference, as tuples of floats. Python then runs what
`pyloop.flight_steps` runs at a control step, in the same order: the extended inputs if the controller declares
them, its `update`, the allocation (in C for a wrench through qsmc's allocator, `_kernel.command`, which returns
`Allocator.wrench(u)` and the saturation for `applied`; else in Python, `_kernel.rotors`), its `applied`; the next
`_kernel.step` takes its `euler_ref` and `telemetry` for the log rows and resumes the paused step. The fault
detector (fdi.RotorFDI) and the spinning-flight terms (rotor_effects.py) run in C; at each pause `step` also hands
over the detector's estimate, which becomes the controller's `inputs.fault` (an `fdi.FaultEstimate`, as
`pyloop.flight_steps` hands it). Every logged value is the Python loop's, bit for bit (tests/test_plantloop.py);
FlightLog.loop is "plant".

`plant_steps` is a generator, as `pyloop.flight_steps`: with `pauses` it yields (t, meas, ref) before each update,
with `data` at time t (the Gymnasium environments step it so, `qsmc.envs`), and returns (rows, crash).
"""

from __future__ import annotations

import math
from typing import Callable

import mujoco

from . import kernel, logstore
from .controllers import policy
from .controllers.base import ControlInputs, inputs_of, output_of, rotation_of
from .fdi import FaultEstimate
from .flightlog import ExitStatus, NumericError
from .flightsetup import Setup, euler_to_quat
from .pyloop import Crash, _per_rotor

LOOP = "plant"  # FlightLog.loop of a flight flown here
_new = tuple.__new__  # _new(FaultEstimate, fields): the estimate the C detector's fields make (once a control step)


def plant_steps(s: Setup, data: mujoco.MjData, body: int, width: int, takeoff: float, cos_crash: float,
                progress: Callable[[float], None] | None, out: logstore.Rows | None = None, encoded=None,
                pauses: bool = False, hold: int | None = None):
    """Fly `s` on `data` with its Python controller on the compiled plant; returns (rows, crash) as the Python loop
    does (a generator: see the module docstring). `encoded`: `kernel._encode(..., python=None or True)`'s result;
    raises kernel.Unsupported (before the first step) for a flight whose plant the kernel does not know.

    qsmc's action controller (`policy.ActionController`, `PolicyController`: `kernel.action_hold`) runs in C: the loop
    pauses only every `hold` control steps (the environment's; a PolicyController's from its rate), where Python sets
    the action (the environment's agent, or the policy of the observation), and yields there with `pauses`."""
    model = s.model
    encoded = encoded if encoded is not None else kernel._encode(s, model, body, takeoff, cos_crash, python=True,
                                                                 hold=hold)
    n_steps = int(encoded[0]["n_steps"])
    out = out if out is not None else logstore.Rows(n_steps, width)
    f = kernel.Flight(encoded, model, data, width, out)
    ck = kernel._kernel
    address = f.address
    telemetry_buffer = kernel.np.zeros(max(1, len(s.controller.telemetry_names)))
    ck.set_python(address, telemetry_buffer.ctypes.data)
    ck.set_hooks(address, 0, f.timer)  # the timer hook off while stepping; the GIL is held (warnings go straight)
    ctrl, alloc = s.controller, s.allocator
    update, applied = ctrl.update, ctrl.applied
    dt_ctrl = model.opt.timestep * s.control_every
    per_rotor = _per_rotor(output_of(ctrl), s.nominal)
    wants = inputs_of(ctrl)
    inputs = ControlInputs() if wants else None
    c_alloc = inputs is None and kernel.compiled_allocation(s)  # (extra inputs need omega_cmd: Python allocates)
    true_attitude = s.noise is None and s.sensors is None  # the measured quaternion is then the true one
    higher = getattr(s.trajectory, "derivatives", None) if "reference" in wants else None
    omega_cmd = (0.0, 0.0, 0.0, 0.0)
    step, command, rotors, set_action = ck.step, ck.command, ck.rotors, ck.set_action
    act = encoded[0]["act_kind"] != 0.0  # the action controller in C: Python only sets its action
    learned = type(ctrl) is policy.PolicyController
    qpos = data.qpos
    progress_every = max(1, n_steps // 200) if progress is not None else n_steps
    mark = progress_every  # the next step at which the progress line is shown
    k, code, err, t, fatal = 0, 0, 0, 0.0, ""
    euler_ref = telemetry = None  # the controller's, after its last update: handed to the next step() for the rows
    crash: Crash | None = None
    PAUSE = kernel.PAUSE
    target = min(f.k_stop, mark)  # where step() returns at the latest: the chunk's end or the progress line
    try:
        while True:
            k, code, err, t, fatal, m, ref, fault = step(address, target, euler_ref, telemetry)
            if code == PAUSE and act:  # the action's turn; ActionController.update runs in C
                if pauses:
                    yield t, m, ref
                try:
                    if learned:  # PolicyController.update: the policy's action of the observation
                        ctrl.action = ctrl.act(policy.observe(m, ref))
                    a0, a1, a2, a3 = a = policy.clip_action(ctrl.action)
                    set_action(address, a)
                except (ArithmeticError, ValueError) as e:
                    kind = NumericError.of(e)
                    crash = (t, ExitStatus.NUMERIC, kind.text if kind is not None else f"{type(e).__name__}: {e}")
                    break
                continue
            if code == PAUSE:  # the controller's turn: sim's loop from `update` to `applied`
                if pauses:
                    yield t, m, ref
                try:
                    if inputs is None:  # the classic contract: (t, meas, ref, dt) -> wrench
                        cmd = update(t, m, ref, dt_ctrl)
                    else:  # base.ControlInputs, as pyloop.flight_steps fills it
                        inputs.quat = tuple(qpos[3:7].tolist()) if true_attitude else euler_to_quat(*m[6:9])
                        inputs.rotation = rotation_of(*inputs.quat)
                        inputs.rates = m[9:12]
                        if higher is not None:
                            inputs.ref_higher = higher(t)
                        if fault is not None:  # the detector's estimate, updated in C before this pause
                            inputs.fault = _new(FaultEstimate, fault)
                        inputs.omega_cmd = omega_cmd
                        cmd = update(t, m, ref, dt_ctrl, inputs)
                    done = command(address, cmd) if c_alloc else None
                    if done is not None:
                        applied(done[0], done[1])
                    else:
                        if per_rotor is None:
                            u, sat = alloc.allocate(*cmd)
                        else:  # per-rotor speeds or thrusts: the allocator is bypassed; the log holds their wrench
                            u, sat = per_rotor(cmd)
                            cmd = alloc.wrench(u)
                        applied(alloc.wrench(u), sat)
                        omega = [math.sqrt(w) for w in u]
                        rotors(address, omega, cmd, sat)
                        omega_cmd = tuple(omega)
                except (ArithmeticError, ValueError) as e:  # overflow, math domain error: the loop diverged
                    kind = NumericError.of(e)
                    crash = (t, ExitStatus.NUMERIC, kind.text if kind is not None else f"{type(e).__name__}: {e}")
                    break
                euler_ref, telemetry = ctrl.euler_ref, ctrl.telemetry
                continue
            euler_ref = telemetry = None
            if code or k >= n_steps:
                break
            if k == f.k_stop:
                f.next_chunk(k)
            if k == mark:
                if progress is not None:
                    progress(data.time)
                mark += progress_every
            target = min(f.k_stop, mark)
    except BaseException:
        out.abort()
        raise
    if crash is not None:  # the controller failed at step k: its row is not logged, as in the Python loop
        return out.finish(k), crash
    return f.end(k, code, err, t, fatal)
