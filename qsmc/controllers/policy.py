"""Learned controllers: the observation and action conventions, and an ONNX policy as a qsmc controller.

This module is the one definition of what a learned policy sees and commands. The Gymnasium environments
(`qsmc.envs`) and the `policy` controller (``controller: {kind: policy, path: policy.onnx}``) both use it, so
that a policy trained in the environment flies in `qsmc run`, `compare` and `sweep` on exactly the
observations and actions it was trained on (docs/learning.md).

Observation (`OBSERVATION`, 18 float32 values, SI units), from the *measured* state the loop hands the
controller (`Meas`: noise, bias, random walk and delay of the scenario's sensors applied) and the reference::

    e_p = p - p_ref (3, m)   e_v = v - v_ref (3, m/s)   roll, pitch, wrap(yaw - yaw_ref) (3, rad)
    p, q, r (3, rad/s, body)  v_ref (3, m/s)   a_ref (3, m/s^2)

Actions (`ACTIONS`), each a float32 vector in [-1, 1]^4, clipped there before use:

- ``rates``: collective thrust and body rates. T = T_hover (1 + a_0), T_hover = m g of the nominal vehicle;
  the body-rate reference is ω_ref = RATE_MAX a_{1..3}; a PI rate loop with gyroscopic feed-forward (as a flight
  controller's inner loop, e.g. PX4's) turns it into moments, per axis and with the nominal J:
      e = ω_ref - ω,   I += e dt (|K_I I| <= I_MAX: anti-windup),   M = J (K_P e + K_I I) + ω × J ω
  at the scenario's control rate. The wrench goes through qsmc's allocator (eq. 56) as any controller's does.
- ``rotors``: normalised rotor speeds, ω_i = ω_max (a_i + 1) / 2 (nominal ω_max), sent to the rotors as they are
  (the controller interface's ``OUTPUT = "rotor_speeds"``, `controllers.base`): no allocator.

Everything on the flight path is plain Python arithmetic on floats (no numpy BLAS or ufuncs); the policy itself
runs in onnxruntime with one thread (`session`).
"""

from __future__ import annotations

import math
import os
import stat
from dataclasses import dataclass

from ..vehicle import VehicleParams
from .base import ROTOR_SPEEDS, WRENCH, Meas, Wrench
from .command_filter import wrap_near
from .registry import Entry, LazyOptions, register

OBSERVATION = ("e_x", "e_y", "e_z", "e_vx", "e_vy", "e_vz", "roll", "pitch", "e_yaw", "p", "q", "r",
               "vx_ref", "vy_ref", "vz_ref", "ax_ref", "ay_ref", "az_ref")
OBS_DIM = len(OBSERVATION)
ACT_DIM = 4
ACTIONS = ("rates", "rotors")
RATE_MAX = 4.0  # rad/s: the body-rate reference at |a| = 1 (action `rates`)
K_P, K_I = 40.0, 400.0  # 1/s, 1/s^2: the rate loop's gains (s^2 + K_P s + K_I: 20 rad/s, damping 1; action `rates`)
I_MAX = 100.0  # rad/s^2: the integral's share of the angular acceleration, at most (anti-windup)
META_ACTION = "qsmc.action"  # ONNX metadata keys written by `write_metadata` and read by `PolicyController`
META_OBSERVATION = "qsmc.observation"
META_RATE = "qsmc.policy_rate_hz"  # how often the policy acts (Hz); default: every control step
OBS_VERSION = "v1"  # the layout of OBSERVATION; a change of it is a new version
MAX_POLICY_BYTES = 64 << 20  # a policy larger than this is refused at load time


def observe(meas: Meas, ref: tuple[float, ...]) -> list[float]:
    """The observation (`OBSERVATION`) of a measured state and the reference (trajectories.Ref)."""
    x, y, z, vx, vy, vz, roll, pitch, yaw, p, q, r = meas
    yaw_ref = ref[9]
    return [x - ref[0], y - ref[1], z - ref[2], vx - ref[3], vy - ref[4], vz - ref[5],
            roll, pitch, wrap_near(yaw, yaw_ref) - yaw_ref, p, q, r, ref[3], ref[4], ref[5], ref[6], ref[7], ref[8]]


def clip_action(action) -> list[float]:
    """The action as four Python floats in [-1, 1] (NaN becomes 0)."""
    out = []
    for a in action:
        a = float(a)
        out.append(0.0 if a != a else 1.0 if a > 1.0 else -1.0 if a < -1.0 else a)
    return out


_I_LIM = I_MAX / K_I  # rad


def _windup(i: float) -> float:
    return _I_LIM if i > _I_LIM else -_I_LIM if i < -_I_LIM else i


class ActionController:
    """A controller that flies a given action (`self.action`, set before each update): the environment sets it
    from the agent, `PolicyController` from its policy. Its OUTPUT is a wrench (action `rates`) or the rotor speeds
    (action `rotors`), by the controller interface of `controllers.base`.

    On the compiled plant (`plantloop.plant_steps`, the environment's `loop == "plant"`) its rate loop runs in C
    from this object's action and integrals as constructed: the flight (its log, the environment's observations) is
    bit-identical to the Python loop's, but this object's own ``ix``, ``iy``, ``iz`` and ``telemetry`` are not
    updated as it flies (the log's ``a_0..a_3`` columns hold the telemetry; docs/learning.md)."""

    name = "policy"
    telemetry_names = ("a_0", "a_1", "a_2", "a_3")  # the clipped action of the last update

    def __init__(self, vehicle: VehicleParams, action: str = "rates", yaw0: float = 0.0) -> None:
        if action not in ACTIONS:
            raise ValueError(f"action must be one of {ACTIONS}, not {action!r}")
        self.space = action
        self.OUTPUT = ROTOR_SPEEDS if action == "rotors" else WRENCH
        self.half_omega = 0.5 * vehicle.omega_max  # rad/s (action `rotors`)
        self.jx, self.jy, self.jz = vehicle.inertia
        self.t_hover = vehicle.mass * vehicle.gravity  # N
        self.action = [0.0, 0.0, 0.0, 0.0]
        self.ix = self.iy = self.iz = 0.0  # rad: the rate errors' integrals
        self.telemetry = [0.0, 0.0, 0.0, 0.0]
        self.euler_ref = (0.0, 0.0, yaw0)

    def update(self, t: float, meas: Meas, ref: tuple[float, ...], dt: float) -> Wrench:
        a0, a1, a2, a3 = a = clip_action(self.action)
        self.telemetry[:] = a
        self.euler_ref = (0.0, 0.0, ref[9])  # no attitude reference: the action commands rates or rotors
        if self.OUTPUT is ROTOR_SPEEDS:
            h = self.half_omega
            return h * (a0 + 1.0), h * (a1 + 1.0), h * (a2 + 1.0), h * (a3 + 1.0)
        p, q, r = meas[9], meas[10], meas[11]
        ex, ey, ez = RATE_MAX * a1 - p, RATE_MAX * a2 - q, RATE_MAX * a3 - r
        self.ix, self.iy, self.iz = ix, iy, iz = _windup(self.ix + ex * dt), _windup(self.iy + ey * dt), \
            _windup(self.iz + ez * dt)
        jx, jy, jz = self.jx, self.jy, self.jz
        mx = jx * (K_P * ex + K_I * ix) + (jz - jy) * q * r  # M = J (K_P e + K_I I) + ω × J ω
        my = jy * (K_P * ey + K_I * iy) + (jx - jz) * p * r
        mz = jz * (K_P * ez + K_I * iz) + (jy - jx) * p * q
        return self.t_hover * (1.0 + a0), mx, my, mz

    def applied(self, wrench: Wrench, saturated: bool) -> None:
        pass


# --------------------------------------------------------------------------- ONNX policies
class PolicyError(ValueError):
    """An ONNX file that is not a usable policy (the message is one line)."""


@dataclass(frozen=True)
class PolicyInfo:
    path: str
    action: str
    input_name: str
    output_name: str
    rate_hz: float | None  # None: every control step


_CHECKED: dict[tuple, PolicyInfo] = {}  # (path, size, mtime) -> what `check` found


def _ort():
    try:
        import onnxruntime
    except ImportError:
        raise PolicyError("the policy controller needs onnxruntime (pip install 'qsmc[rl]')") from None
    return onnxruntime


def session(path: str):
    """An onnxruntime session of `path` on one thread, sequential (the flight's numbers must not depend on
    thread counts); raises PolicyError for a file onnxruntime cannot read."""
    ort = _ort()
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    opts.inter_op_num_threads = 1
    opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    opts.log_severity_level = 4  # its own messages would be a second line; the error says what failed
    try:
        return ort.InferenceSession(path, sess_options=opts, providers=["CPUExecutionProvider"])
    except Exception as e:  # noqa: BLE001 (onnxruntime raises its own classes for a malformed file)
        text = " ".join(str(e).split())
        raise PolicyError(f"not a readable ONNX model ({text[:200]})") from None


def check(path: str) -> PolicyInfo:
    """What the policy at `path` is, checked: a regular file, a readable ONNX model with one float input of shape
    [batch, OBS_DIM] and a float output of shape [batch, ACT_DIM], and the `qsmc.action` metadata naming an action
    of `ACTIONS` (and `qsmc.observation` = OBS_VERSION when given). Raises PolicyError (one line)."""
    try:
        st = os.stat(path)
    except (FileNotFoundError, NotADirectoryError):
        raise PolicyError("no such file") from None
    except OSError as e:
        raise PolicyError(e.strerror or str(e)) from None
    if not stat.S_ISREG(st.st_mode):
        raise PolicyError("not a regular file")
    if st.st_size > MAX_POLICY_BYTES:
        raise PolicyError(f"larger than {MAX_POLICY_BYTES >> 20} MB")
    key = (os.path.abspath(path), st.st_size, st.st_mtime_ns)
    if key in _CHECKED:
        return _CHECKED[key]
    sess = session(path)
    ins, outs = sess.get_inputs(), sess.get_outputs()
    if len(ins) != 1:
        raise PolicyError(f"expected one input (the observation), the model has {len(ins)}")
    for what, arg, dim in (("input", ins[0], OBS_DIM), ("output", outs[0], ACT_DIM)):
        shape = list(arg.shape)
        if arg.type != "tensor(float)":
            raise PolicyError(f"{what} {arg.name!r} is {arg.type}, expected tensor(float)")
        if len(shape) != 2 or not (isinstance(shape[1], int) and shape[1] == dim) \
                or (isinstance(shape[0], int) and shape[0] != 1):
            raise PolicyError(f"{what} {arg.name!r} has shape {_shape(shape)}, expected [batch, {dim}]"
                              f" ({'the observation, docs/learning.md' if what == 'input' else 'the action'})")
    meta = sess.get_modelmeta().custom_metadata_map
    action = meta.get(META_ACTION)
    if action is None:
        raise PolicyError(f"no {META_ACTION} metadata (one of {', '.join(ACTIONS)}; qsmc.controllers.policy."
                          "write_metadata adds it)")
    if action not in ACTIONS:
        raise PolicyError(f"{META_ACTION} is {action!r}, expected one of {', '.join(ACTIONS)}")
    obs = meta.get(META_OBSERVATION, OBS_VERSION)
    if obs != OBS_VERSION:
        raise PolicyError(f"{META_OBSERVATION} is {obs!r}; this qsmc observes {OBS_VERSION}")
    rate = meta.get(META_RATE)
    if rate is not None:
        try:
            rate = float(rate)
        except ValueError:
            rate = math.nan
        if not (math.isfinite(rate) and rate > 0.0):
            raise PolicyError(f"{META_RATE} is {meta[META_RATE]!r}, expected a rate in Hz > 0")
    info = _CHECKED[key] = PolicyInfo(os.path.abspath(path), action, ins[0].name, outs[0].name, rate)
    return info


def _shape(shape: list) -> str:
    return "[" + ", ".join(str(d) if isinstance(d, int) else (d or "?") for d in shape) + "]"


def write_metadata(model, action: str, rate_hz: float | None = None) -> None:
    """Mark an `onnx.ModelProto` as a qsmc policy: its action space, observation version and the rate at which
    it acts (None: every control step)."""
    if action not in ACTIONS:
        raise ValueError(f"action must be one of {ACTIONS}")
    items = [(META_ACTION, action), (META_OBSERVATION, OBS_VERSION)]
    if rate_hz is not None:
        items.append((META_RATE, repr(float(rate_hz))))
    for k, v in items:
        entry = next((p for p in model.metadata_props if p.key == k), None) or model.metadata_props.add()
        entry.key, entry.value = k, v


class PolicyController(ActionController):
    """An ONNX policy flown as a controller: every `hold` control steps (its `qsmc.policy_rate_hz`), observation
    -> policy -> action by `observe`; at every control step, action -> wrench by `ActionController.update`: as the
    environment steps it (`qsmc.envs`)."""

    def __init__(self, vehicle: VehicleParams, path: str, yaw0: float = 0.0) -> None:
        try:
            info = check(path)
        except PolicyError as e:
            raise PolicyError(f"{path}: {e}") from None
        super().__init__(vehicle, info.action, yaw0)
        import numpy as np

        self._np = np
        self._session = session(info.path)
        self._run = self._session.run
        self._names = [info.output_name]
        self._input = info.input_name
        self.path, self.rate_hz = info.path, info.rate_hz
        self.hold = 0  # control steps per action: known at the first update (its dt)
        self._k = 0

    def act(self, obs: list[float]) -> list[float]:
        """The policy's action of an observation, as float32 values turned into Python floats."""
        x = self._np.array([obs], dtype=self._np.float32)
        return self._run(self._names, {self._input: x})[0][0].tolist()

    def update(self, t: float, meas: Meas, ref: tuple[float, ...], dt: float) -> Wrench:
        if self._k == 0 and self.hold == 0:
            self.hold = hold_steps(self.rate_hz, dt)
        if self._k % self.hold == 0:
            self.action = self.act(observe(meas, ref))
        self._k += 1
        return super().update(t, meas, ref, dt)


def hold_steps(rate_hz: float | None, dt_ctrl: float) -> int:
    """Control steps per policy action at `rate_hz` (None: 1); the rate must divide the control rate."""
    if rate_hz is None:
        return 1
    hold = round(1.0 / (rate_hz * dt_ctrl))
    if hold < 1 or abs(hold * dt_ctrl * rate_hz - 1.0) > 1e-9:
        raise PolicyError(f"the policy acts at {rate_hz:g} Hz, which does not divide the control rate "
                          f"{1.0 / dt_ctrl:g} Hz (sim.control_rate_hz)")
    return hold


def _factory(vehicle: VehicleParams, gains: dict, yaw0: float = 0.0) -> PolicyController:
    if gains["path"] is None:
        raise PolicyError("the policy controller needs path: an ONNX file")
    return PolicyController(vehicle, gains["path"], yaw0)


def _path_key():
    """`controller.path`: checked when the scenario is read, so that a bad policy is one line naming the file,
    line and key (exit 2), never a failure mid-campaign. A relative path is the scenario file's (the loader
    resolves keys marked ``file``; the current directory's when given by --set); the value kept is absolute."""
    from typing import Annotated

    from pydantic import AfterValidator
    from pydantic_core import PydanticCustomError

    from ..config import Str, key

    def checked(full: str) -> str:
        try:
            return check(full).path
        except PolicyError as e:
            raise PydanticCustomError("rule", "{full}: {e}", {"full": full, "e": str(e)}) from None

    return (Annotated[Str, AfterValidator(checked)] | None,
            key(None, "the ONNX policy (docs/learning.md); relative to the scenario file (to the current directory "
                "when given by --set)", json_schema_extra={"file": True, "shipped": "policy"}))


def _validate(cfg, block) -> tuple[str, str] | None:
    """The policy's rate must divide the scenario's control rate (checked when the scenario is read)."""
    sim = cfg["sim"]
    dt_ctrl = sim["timestep"] * (1 if sim["control_rate_hz"] is None else
                                 round(1.0 / (sim["control_rate_hz"] * sim["timestep"])))
    try:
        hold_steps(check(block["path"]).rate_hz, dt_ctrl)
    except PolicyError as e:
        return "path", str(e)
    return None


ENTRY = register(Entry(
    name="policy", title="a learned policy (ONNX, docs/learning.md)", factory=_factory, gains={},
    options=LazyOptions(lambda: {"path": _path_key()}), validate=_validate, doc="an ONNX policy trained in qsmc.envs, flown through onnxruntime",
))
