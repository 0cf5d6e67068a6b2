"""The compiled closed loop: `sim.simulate`'s loop in C (qsmc/_kernel.c), bit for bit the same flight.

`sim.simulate` uses it when the extension is built, matches the MuJoCo it runs with and the layout
declared here, and knows every part of the flight exactly: by exact type and with no field it does
not encode (`ENCODED`), for the faults, disturbance, allocator, noise, vehicle, profiles,
trajectory, shaping, controller and axis laws. Everything else flies in the Python loop, which
stays the reference and says why (FlightLog.loop_note); tests/test_kernel.py flies both and
compares every logged value. QSMC_LOOP=python in the environment forces the Python loop.

The encoding below is the only contract with the C side (its layout: `kernel_layout`, re-exported here): the scalar parameter block (`PARAMS`),
and one table of doubles holding the profile programs, the trajectory's parameters, the yaw steps, the
inverse allocation matrix, the axis laws (parameters and states in the orders each law class declares),
the telemetry picks and the fault records. Each kind of a part declares its own code and parameters
(a law's `LAW_ID`, `PARAMS`, `STATE`; a profile term's or trajectory's `KERNEL_ID`, `KERNEL_PARAMS`; a fault
kind's `rotor_faults.FaultKind.code`, the fault record's `RotorFault.KERNEL_PARAMS`), and one generic encoder
reads them. `layout_header()` writes every index and code the C side uses into qsmc/_kernel_layout.h
(`python -m qsmc.kernel --write-header`; docs/loop.md). `implemented()` asks the built extension which codes
its switches implement; a part with any other code flies in the Python loop, which says why.
"""

from __future__ import annotations

import ctypes
import functools
import numbers
import os
from pathlib import Path
from typing import Callable

import mujoco
import numpy as np

from . import _build, logstore, trajectories
from .controllers import policy
from .controllers.cascade import Cascade
from .controllers.command_filter import CommandFilter
from .controllers.shaping import AttitudeReference
from .flightlog import ExitStatus, NumericError
from .kernel_layout import (DETECTOR_STATE, DETECTOR_TABLE, FATAL, HEADER, MAX_CODE, MAX_DELAY, MAX_FAULTS, PARAMS,  # noqa: F401
                            PAUSE, ROTOR_EFFECTS_TABLE,  # (re-exported)
                            UNIMPLEMENTED, _c_name, _define, _encodables, _params_block, compiled_controller,
                            compiled_controllers, compiled_laws, layout_digest, layout_header, profile_terms,
                            trajectory_kinds)
from .plant import Allocator, VehicleParams
from .motor import MotorLag
from .disturbance import Disturbance
from .profiles import Profile
from .fdi import RotorFDI
from .rotor_effects import RotorEffects
from .rotor_faults import FAULTS, FaultSet, RotorFault, RotorFaults
from .sensors import AttitudeNoise
from .sensors import Sensors
from .wind import Wind

# What the compiled loop knows, by exact type, and every field of it that it reads or knows it may ignore. An
# instance with a field not listed (a subclass, or a class that has grown one) flies in the Python loop, which says
# why; tests/test_kernel.py's tripwires compare these lists with the classes' own declared fields.
ENCODED: dict[type, tuple[str, ...]] = {
    RotorFaults: ("onset", "delta", "omega_max"),
    Disturbance: ("force", "torque"),
    AttitudeNoise: ("samples", "profile", "start"),
    Allocator: ("mc", "minv", "hi", "t_max"),  # mc: only for Controller.applied's wrench, which Cascade ignores
    # c_f is the loop's drag; the rest is in the MuJoCo model (both loops fly the same model) or the controller
    VehicleParams: ("mass", "inertia", "arm_length", "c_t", "c_m", "c_f", "omega_max", "gravity", "layout"),
    trajectories.YawSteps: ("times", "values"),
    AttitudeReference: ("m", "g", "tan_tilt", "min_lift", "f_roll", "f_pitch", "f_yaw"),
    CommandFilter: ("wn2", "two_zeta_wn", "x", "v", "a"),
    # the effects beyond the paper (sim.EFFECTS)
    MotorLag: ("tau", "rate_max", "dt", "decay", "max_step", "omega"),  # tau, rate_max, dt: as decay and max_step
    FaultSet: ("faults", "omega_max", "by_rotor", "frozen", "state", "effectiveness", "overridden"),  # state: per step
    RotorFault: RotorFault.KERNEL_PARAMS,
    Wind: ("mean", "turbulent", "table"),
    Sensors: ("table", "delay"),
    RotorEffects: ("rotor_inertia", "sigma", "k_p", "k_q", "k_r", "k_d", "k_z", "rotors", "inv_dt", "gyro", "drag",
                   "hforce", "second"),
}  # and every profile term and trajectory class that declares KERNEL_ID: its KERNEL_PARAMS + KERNEL_DERIVED
# fdi.RotorFDI's fields (an instance's __dict__): the constants `update` reads (k, plus, mc3, w, norm, cross, drag,
# u_hover, threshold, persistence, start: encoded), those it keeps for the docs and the constructor (m, g, jx, jy, jz,
# dt, a_f, a_m, filter_tau, motor_tau, i_r, sigma, has_drag: as their copies in k), and its state, which both loops
# reset before the first step (primed, state, rotor, detected, t_detect, below_since, candidate, estimate, values)
DETECTOR_FIELDS = ("k", "plus", "mc3", "w", "norm", "cross", "drag", "u_hover", "threshold", "persistence", "start",
                   "m", "g", "jx", "jy", "jz", "dt", "a_f", "a_m", "filter_tau", "motor_tau", "i_r", "sigma", "has_drag",
                   "primed", "state", "rotor", "detected", "t_detect", "below_since", "candidate", "estimate", "values")
# A Cascade controller's own fields besides its axis laws (Cascade.AXES), and sim.Setup's fields
CASCADE_FIELDS = ("jx", "jy", "jz", "gx", "gy", "gz", "shaper", "hold_pos", "hold_att", "euler_ref", "telemetry")
SETUP_FIELDS = ("model", "nominal", "plant", "allocator", "controller", "trajectory", "faults", "disturbance", "noise",
                "duration", "control_every",
                "initial",  # applied to MjData by sim before either loop flies; its take-off rule comes as `takeoff`
                "motors", "rotor_faults", "wind", "sensors", "detector", "rotor_effects")  # sim.EFFECTS: refused unless in _EFFECTS
_SLOTS = Cascade.AXES



class Unsupported(Exception):
    """This flight has a part the compiled loop does not know; it flies in the Python loop."""


class KernelError(RuntimeError):
    """The compiled loop met a code its C does not implement after all (implemented() said otherwise): a bug."""


def _known(kind: type) -> tuple[str, ...] | None:
    """The fields of `kind` the compiled loop knows (reads or may ignore), or None for a type it does not know."""
    known = ENCODED.get(kind)
    if known is None and "KERNEL_ID" in vars(kind):
        known = kind.KERNEL_PARAMS + getattr(kind, "KERNEL_DERIVED", ())
    return known


@functools.lru_cache(maxsize=1)
def implemented() -> dict[str, frozenset[int]]:
    """The codes each switch of the built _kernel.c implements (it runs them): {"position_law", "attitude_law",
    "profile", "trajectory", "fault"}: codes}. Empty without the extension."""
    if _kernel is None or not hasattr(_kernel, "implemented"):
        return {}
    return {k: frozenset(v) for k, v in _kernel.implemented().items()}


# the encodable classes' entries, from their own declarations
ENCODED.update({c: _known(c) for c in profile_terms() + trajectory_kinds()})

_SWITCHES = {"position_law": "position_law()", "attitude_law": "attitude_law()", "profile": "profile()",
             "trajectory": "trajectory()", "fault": "fault_step()"}


def _require(switch: str, code: int, what: str, c_name: str) -> None:
    """Unsupported unless the switch `switch` of _kernel.c implements `code` (`c_name` is its name there)."""
    if code not in implemented().get(switch, ()):
        raise Unsupported(f"{what}: {c_name} = {code} is declared, but _kernel.c's {_SWITCHES[switch]} does not "
                          "implement it")


def unavailable() -> str | None:
    """Why the compiled loop cannot be used at all, or None."""
    if os.environ.get("QSMC_LOOP", "").lower() == "python":
        return "QSMC_LOOP=python"
    if _kernel is None:
        return _IMPORT_ERROR
    return None


def _load() -> tuple[object, str | None]:
    """The compiled loop for this MuJoCo and these declarations (qsmc._build: the installed extension when it
    matches, else one compiled for the running MuJoCo), or (None, why not)."""
    module, why = _build.load(layout_digest())
    here = Path(__file__).resolve().parent
    if module is None and (here.parent / "setup.py").is_file():  # imported from a checkout
        if HEADER.read_text() != layout_header():
            why += " (the generated header is stale: run `python -m qsmc.kernel --write-header`)"
        else:
            why += (f" (qsmc was imported from the source tree {here}, the current directory or PYTHONPATH coming "
                    "first: `pip install -e .` builds the loop there, or run from another directory)")
    return module, why


@functools.lru_cache(maxsize=1)
def _mujoco_addresses() -> tuple[int, int, int, int]:
    """mj_step and the mju_user_error, mju_user_warning and mjcb_time hooks of the MuJoCo library the bindings
    loaded (dlopen: same handle)."""
    pkg = Path(mujoco.__file__).parent
    libs = sorted(pkg.glob("libmujoco.so*")) + sorted(pkg.glob("libmujoco*.dylib")) + sorted(pkg.glob("mujoco.dll"))
    if not libs:
        raise Unsupported("the MuJoCo shared library was not found beside the bindings")
    lib = ctypes.CDLL(str(libs[0]))
    return (ctypes.cast(lib["mj_step"], ctypes.c_void_p).value,
            ctypes.addressof(ctypes.c_void_p.in_dll(lib, "mju_user_error")),
            ctypes.addressof(ctypes.c_void_p.in_dll(lib, "mju_user_warning")),
            ctypes.addressof(ctypes.c_void_p.in_dll(lib, "mjcb_time")))


def fields_of(obj: object) -> set[str]:
    """The attributes an instance holds: its __dict__ and the __slots__ of its classes that are set."""
    names = set(getattr(obj, "__dict__", ()))
    for c in type(obj).__mro__:
        slots = getattr(c, "__slots__", ())
        names.update(n for n in ((slots,) if isinstance(slots, str) else slots) if hasattr(obj, n))
    return names


def _check(obj: object, what: str, known: tuple[str, ...] | None = None) -> None:
    """Raise Unsupported unless `obj` is of a type the compiled loop knows exactly, with no field it does not know."""
    kind = type(obj)
    if known is None:
        known = _known(kind)
        if known is None:
            raise Unsupported(f"{what} {kind.__name__}")
    extra = fields_of(obj) - set(known)
    if extra:
        raise Unsupported(f"{what} {kind.__name__} has {', '.join(sorted(extra))}, "
                          "which the compiled loop does not know")


def law_of(axis: object) -> type:
    """The class of an axis law the compiled loop knows (one that declares LAW_ID itself), or Unsupported."""
    kind = type(axis)
    if "LAW_ID" not in vars(kind):
        raise Unsupported(f"axis law {kind.__name__}")
    _check(axis, "axis law", kind.PARAMS + kind.STATE)
    return kind


def _params(obj: object, convert: dict[str, Callable[[object], float]] | None = None) -> list[float]:
    """The values of `obj`'s KERNEL_PARAMS as doubles, in order: a number as itself; only the last may be more: a
    profile term (its program's length, then the program), None (length 0), or a sequence (its length, then its
    items: programs of terms, numbers, or rows of numbers, flattened)."""
    names, out = type(obj).KERNEL_PARAMS, []
    for i, name in enumerate(names):
        v = getattr(obj, name)
        if convert and name in convert:
            v = convert[name](v)
        if isinstance(v, numbers.Real):
            out.append(float(v))
            continue
        if i != len(names) - 1:
            raise AssertionError(f"{type(obj).__name__}.{name}: only the last of KERNEL_PARAMS may be a sequence")
        if v is None:
            out.append(0.0)
        elif isinstance(v, Profile):
            prog = _program(v)
            out += [float(len(prog)), *prog]
        else:
            out.append(float(len(v)))
            for item in v:
                if isinstance(item, Profile):
                    out += _program(item)
                elif isinstance(item, numbers.Real):
                    out.append(float(item))
                else:
                    out.extend(float(x) for x in item)
    return out


def _program(p: Profile) -> list[float]:
    """A profile as the C side's prefix program: its KERNEL_ID, then its KERNEL_PARAMS (profile() in _kernel.c)."""
    _check(p, "profile")
    kind = type(p)
    if "KERNEL_ID" not in vars(kind):
        raise Unsupported(f"profile {kind.__name__}")
    _require("profile", kind.KERNEL_ID, f"profile {kind.__name__}", f"PROFILE_{kind.__name__.upper()}")
    return [float(kind.KERNEL_ID), *_params(p)]


class _Table:
    def __init__(self) -> None:
        self.values: list[float] = []
        self.arrays: list[tuple[str, np.ndarray]] = []  # (parameter naming its offset, big table): after the values

    def add(self, values: list[float]) -> float:
        """Append values; returns their offset (as a double, for the parameter block)."""
        off = len(self.values)
        self.values.extend(float(v) for v in values)
        return float(off)


def _telemetry_picks(ctrl) -> list[tuple[int, int]]:
    """(slot, state index) of each telemetry value, from the controller class's TELEMETRY ({name: "axis.state"})."""
    kind, picks = type(ctrl), []
    for path in kind.TELEMETRY.values():
        slot, _, state = path.partition(".")
        if slot not in _SLOTS or state not in kind.LAWS[_SLOTS.index(slot)].STATE:
            raise Unsupported(f"telemetry {path!r} of {kind.__name__}")
        picks.append((_SLOTS.index(slot), kind.LAWS[_SLOTS.index(slot)].STATE.index(state)))
    return picks


# The optional plant effects (sim.Setup.effects) this loop encodes (all of sim.EFFECTS: the detector and the
# spinning-flight terms since #24); any other one makes it refuse the flight, named by _EFFECT_NAMES.
_EFFECTS: frozenset[str] = frozenset({"motors", "rotor_faults", "wind", "sensors", "rotor_effects", "detector"})
_EFFECT_NAMES = {"motors": "motor dynamics (vehicle.motor_tau)", "rotor_faults": "the rotor fault library (faults.rotors)",
                 "wind": "wind (wind.mean, wind.turbulence)", "sensors": "sensor noise and delay (sensors)",
                 "detector": "fault detection (detector)",
                 "rotor_effects": "spinning-flight physics (vehicle.rotor_inertia, rotational_drag, rotor_drag)"}


def _controller(s, p: dict[str, float], tab: "_Table") -> None:
    """The compiled controller's part of the encoding (gains, states, shaping, telemetry picks), or Unsupported with
    the reason the compiled loop cannot run this controller (it may still fly on the compiled plant: plantloop)."""
    ctrl = s.controller
    if getattr(ctrl, "OUTPUT", "wrench") != "wrench" or getattr(ctrl, "INPUTS", ()) or hasattr(ctrl, "make_allocator"):
        raise Unsupported(f"controller {type(ctrl).__name__} uses the extended interface (per-rotor commands, its own "
                          "allocator or extra inputs: controllers.base), which only a Python controller has")
    if not compiled_controller(type(ctrl)):
        raise Unsupported(f"controller {type(ctrl).__name__}")
    _check(ctrl, "controller", CASCADE_FIELDS + _SLOTS)
    if tuple(law_of(getattr(ctrl, a)) for a in _SLOTS) != type(ctrl).LAWS:
        raise Unsupported("axis laws")
    for i, law in enumerate(type(ctrl).LAWS):  # the switch of _kernel.c that runs the slot's law
        switch = "position_law" if i < 3 else "attitude_law"
        _require(switch, law.LAW_ID, f"axis law {law.__name__} ({_SLOTS[i]})", f"LAW_{_c_name(law)}")
    sh = ctrl.shaper
    filters = (sh.f_roll, sh.f_pitch, sh.f_yaw)
    _check(sh, "reference shaping")
    for f in filters:
        _check(f, "command filter")
    if len({(f.wn2, f.two_zeta_wn) for f in filters}) != 1 or any(f.v or f.a for f in filters) \
            or filters[0].x or filters[1].x:
        raise Unsupported("command filter state")
    if ctrl.hold_pos or ctrl.hold_att or ctrl.euler_ref != (0.0, 0.0, filters[2].x):
        raise Unsupported("a controller that has flown already")
    f = filters[0]
    p.update(mass=sh.m, gravity=sh.g, tan_tilt=sh.tan_tilt, min_lift=sh.min_lift, wn2=f.wn2, two_zeta_wn=f.two_zeta_wn,
             yaw0=filters[2].x, jx=ctrl.jx, jy=ctrl.jy, jz=ctrl.jz, gx=ctrl.gx, gy=ctrl.gy, gz=ctrl.gz, py_ctrl=0.0)
    axes: list[float] = []
    for attr in _SLOTS:
        axis = getattr(ctrl, attr)
        law = type(axis)
        params = [getattr(axis, n) for n in law.PARAMS]
        states = [getattr(axis, n) for n in law.STATE]
        axes += [float(law.LAW_ID)] + params + [0.0] * (_kernel.AXIS_P - len(params)) \
            + states + [0.0] * (_kernel.AXIS_S - len(states))
    p["axes_off"] = tab.add(axes)
    picks = _telemetry_picks(ctrl)
    p.update(tel_n=float(len(picks)), tel_off=tab.add([v for pick in picks for v in pick]))


# policy.ActionController's and PolicyController's fields (what the C side reads, or knows it may ignore)
ACTION_FIELDS = ("space", "OUTPUT", "half_omega", "jx", "jy", "jz", "t_hover", "action", "ix", "iy", "iz", "telemetry",
                 "euler_ref")
POLICY_FIELDS = ACTION_FIELDS + ("_np", "_session", "_run", "_names", "_input", "path", "rate_hz", "hold", "_k")


def action_hold(s, hold: int | None = None) -> int | None:
    """Control steps per action when `s`'s controller is qsmc's action controller (policy.ActionController: the
    environments' and `policy`'s) and the kernel runs its update: Python sets the action every that many control
    steps (`hold`, the environment's; a PolicyController's from its rate; 1 otherwise). None: not one."""
    ctrl, kind = s.controller, type(s.controller)
    if kind not in (policy.ActionController, policy.PolicyController) or ctrl.space not in policy.ACTIONS \
            or type(s.allocator) is not Allocator:
        return None
    try:
        _check(ctrl, "controller", ACTION_FIELDS if kind is policy.ActionController else POLICY_FIELDS)
        _check(s.allocator, "allocator")
        if kind is policy.PolicyController:
            if ctrl._k or ctrl.hold:
                return None  # it has flown already
            hold = policy.hold_steps(ctrl.rate_hz, s.model.opt.timestep * s.control_every)
    except (Unsupported, policy.PolicyError):
        return None
    return hold or 1


def _python_controller(s, p: dict[str, float], tab: "_Table", hold: int | None = None) -> None:
    """A Python controller on the compiled plant (plantloop): no gains in C; its telemetry comes from Python, or, for
    qsmc's action controller (`action_hold`), its update runs in C and Python sets the action every `hold` steps."""
    p.update({name: 0.0 for name in ("mass", "gravity", "tan_tilt", "min_lift", "wn2", "two_zeta_wn", "yaw0",
                                     "jx", "jy", "jz", "gx", "gy", "gz", "tel_off", "act_kind", "act_hold",
                                     "act_t_hover", "act_half_omega", "act_rate_max", "act_kp", "act_ki", "act_i_lim",
                                     "act_w_hi", "act_off")})
    p.update(py_ctrl=1.0, tel_n=float(len(s.controller.telemetry_names)),
             axes_off=tab.add([0.0] * (len(_SLOTS) * (1 + _kernel.AXIS_P + _kernel.AXIS_S))))
    hold = action_hold(s, hold)
    if hold is not None:
        c = s.controller
        p.update(act_kind=float(policy.ACTIONS.index(c.space) + 1), act_hold=float(hold), act_t_hover=c.t_hover,
                 act_half_omega=c.half_omega, act_rate_max=policy.RATE_MAX, act_kp=policy.K_P, act_ki=policy.K_I,
                 act_i_lim=policy._I_LIM, act_w_hi=s.nominal.omega_max, jx=c.jx, jy=c.jy, jz=c.jz,
                 act_off=tab.add([*c.action, c.ix, c.iy, c.iz]))


def compiled_allocation(s) -> bool:
    """Whether the compiled plant allocates a Python controller's command itself: a wrench (OUTPUT) through qsmc's
    own allocator, known exactly (not the controller's make_allocator)."""
    if getattr(s.controller, "OUTPUT", "wrench") != "wrench" or type(s.allocator) is not Allocator:
        return False
    try:
        _check(s.allocator, "allocator")
    except Unsupported:
        return False
    return [len(row) for row in s.allocator.minv] == [4] * 4


def _encode(s, model: mujoco.MjModel, body: int, takeoff: float, cos_crash: float,
            python: bool | None = False, hold: int | None = None) -> tuple[dict[str, float], _Table, np.ndarray | None, str | None]:
    """The flight `s` as the C side reads it: (parameters, table, noise samples, why the controller is Python's).

    ``python``: False: the controller must be compiled (else Unsupported, its reason); None: a controller the
    compiled loop cannot run flies as Python on the compiled plant, its reason the last item; True: the controller is
    Python's whatever it is (its reason: "python controller forced"). ``hold``: the environment's control steps per
    action, for qsmc's action controller (`action_hold`). Unsupported for any other part it does not
    know: that flight flies the Python loop."""
    unknown = [e for e in s.effects if e not in _EFFECTS]
    if unknown:
        raise Unsupported(f"{', '.join(_EFFECT_NAMES.get(e, e) for e in unknown)}: not in the compiled loop yet")
    traj, tab = s.trajectory, _Table()
    _check(s, "setup", SETUP_FIELDS)
    p: dict[str, float] = {name: 0.0 for name in PARAMS if name.startswith("act_")}  # no action controller in C
    note = None
    if python:
        note = "a Python controller on the compiled plant (loop=\"plant\")"
    else:
        try:
            _controller(s, p, tab)
        except Unsupported as e:
            if python is False:
                raise
            note = str(e)
    if note is not None:
        p.clear()
        _python_controller(s, p, tab, hold)
    c_alloc = note is None or compiled_allocation(s) or p["act_kind"] != 0.0

    kind = type(traj)
    if kind in trajectory_kinds():
        _check(traj, "trajectory")
        _require("trajectory", kind.KERNEL_ID, f"trajectory {kind.__name__}", f"TRAJ_{kind.__name__.upper()}")
    else:
        raise Unsupported(f"trajectory {kind.__name__}")
    p.update(traj_kind=float(kind.KERNEL_ID), traj_off=tab.add(_params(traj)), yaw_n=0.0, yaw_off=0.0)
    if "yaw" in _known(kind):  # its yaw reference: the yaw steps
        if type(traj.yaw) is not trajectories.YawSteps:
            raise Unsupported("yaw reference")
        _check(traj.yaw, "yaw reference")
        p.update(yaw_n=float(len(traj.yaw.times)), yaw_off=tab.add(traj.yaw.times + traj.yaw.values))

    dist, faults, noise, alloc = s.disturbance, s.faults, s.noise, s.allocator
    _check(dist, "disturbance")
    _check(faults, "faults")
    if c_alloc:
        _check(alloc, "allocator")
    _check(s.plant, "vehicle")
    if noise is not None:
        _check(noise, "noise")
    n_steps = int(round(s.duration / model.opt.timestep))
    n_samples = (n_steps - 1) // s.control_every + 1  # the noise rows the flight reads
    if len(faults.delta) != 4 or len(dist.force) != 3 or len(dist.torque) != 3 \
            or c_alloc and [len(row) for row in alloc.minv] != [4] * 4 \
            or noise is not None and (len(noise.profile) != 3 or len(noise.samples) < n_samples):
        raise Unsupported("the sizes of faults, disturbance, allocator or noise")
    has_torque, has_force = dist.has_torque, dist.has_force
    p.update(
        n_steps=float(n_steps), every=float(s.control_every),
        dt_ctrl=model.opt.timestep * s.control_every, takeoff=takeoff, cos_crash=cos_crash,
        c_f=s.plant.c_f, body=float(body), has_force=float(has_force), has_torque=float(has_torque),
        hi=alloc.hi if c_alloc else 0.0, t_max=alloc.t_max if c_alloc else 0.0,
        minv_off=tab.add([v for row in alloc.minv for v in row]) if c_alloc else 0.0,
        mc_off=tab.add([v for row in alloc.mc for v in row]) if c_alloc else 0.0,
        onset=faults.onset, omega_max=faults.omega_max,
        noisy=float(noise is not None), noise_start=noise.start if noise is not None else 0.0,
    )
    for i, d in enumerate(faults.delta):
        p[f"fault{i}"] = tab.add(_program(d))
    for i, q in enumerate(dist.force):
        p[f"force{i}"] = tab.add(_program(q))
    for i, q in enumerate(dist.torque):
        p[f"torque{i}"] = tab.add(_program(q))
    for i in range(3):
        p[f"noise{i}"] = tab.add(_program(noise.profile[i])) if noise is not None else 0.0

    _encode_effects(s, p, tab, n_steps, n_samples)
    samples = np.ascontiguousarray(noise.samples, dtype=float) if noise is not None else None
    return p, tab, samples, note


def _encode_effects(s, p: dict[str, float], tab: "_Table", n_steps: int, n_samples: int) -> None:
    """The effects beyond the paper: scalars into `p`, fault programs into the table, the wind and sensor tables
    after it (tab.arrays)."""
    motors, fs, wind, sensors, spin = s.motors, s.rotor_faults, s.wind, s.sensors, s.rotor_effects
    p.update(extra=float(bool(s.effects)), motor_on=0.0, motor_decay=0.0, motor_max_step=0.0, motor_off=0.0,
             fs_on=0.0, fs_n=0.0, fs_off=0.0, wind_on=0.0, wind_off=0.0, sens_on=0.0, sens_off=0.0, sens_delay=0.0)
    p.update({name: 0.0 for name in PARAMS if name.startswith(("re_", "det_"))})
    det = s.detector
    if det is not None:
        if type(det) is not RotorFDI:
            raise Unsupported(f"detector {type(det).__name__}")
        _check(det, "detector", DETECTOR_FIELDS)
        if len(det.k) != 14 or len(det.drag) != 3 or [len(row) for row in det.mc3] != [4] * 3 \
                or [len(row) for row in det.w] != [3] * 4 or len(det.norm) != 4 \
                or [len(row) for row in det.cross] != [4] * 4 or det.plus is not None and len(det.plus) != 6 \
                or len(det.state) != DETECTOR_STATE:
            raise Unsupported("the sizes of the detector")
        a_f, a_m, lag, g, mass, jx, jy, jz, i_r, s0, s1, s2, s3, has_drag = det.k
        block = {"a_f": a_f, "a_m": a_m, "lag": float(lag), "g": g, "mass": mass, "jx": jx, "jy": jy, "jz": jz,
                 "i_r": i_r, "sigma": (s0, s1, s2, s3), "has_drag": float(has_drag), "kp": det.drag[0],
                 "kq": det.drag[1], "u_hover": det.u_hover, "threshold": det.threshold,
                 "persistence": det.persistence, "start": det.start, "plus_on": float(det.plus is not None),
                 "plus": det.plus if det.plus is not None else (0.0,) * 6,
                 "mc3": [v for row in det.mc3 for v in row], "w": [v for row in det.w for v in row], "norm": det.norm,
                 "cross": [v for row in det.cross for v in row]}
        values: list[float] = []
        for name, n in DETECTOR_TABLE:  # in the layout's order
            v = block[name]
            values += [float(x) for x in v] if n > 1 else [float(v)]
        p.update(det_on=1.0, det_off=tab.add(values))
    if spin is not None:
        _check(spin, "spinning-flight terms")
        if len(spin.sigma) != 4 or len(spin.rotors) != 4 or any(len(r) != 3 for r in spin.rotors):
            raise Unsupported("the sizes of the spinning-flight terms")
        p.update(re_on=1.0, re_gyro=float(spin.gyro), re_drag=float(spin.drag), re_hforce=float(spin.hforce),
                 re_ir=spin.rotor_inertia, re_inv_dt=spin.inv_dt, re_kp=spin.k_p, re_kq=spin.k_q, re_kr=spin.k_r,
                 re_kd=spin.k_d, re_kz=spin.k_z,
                 re_off=tab.add([*spin.sigma, *(c for r in spin.rotors for c in r),
                                 *(c for m in spin.second for c in m)]))
    if motors is not None:
        _check(motors, "motor model")
        if len(motors.omega) != 4:
            raise Unsupported("the sizes of the motor model")
        p.update(motor_on=1.0, motor_decay=motors.decay, motor_max_step=motors.max_step,
                 motor_off=tab.add(motors.omega))
    if fs is not None:
        _check(fs, "rotor faults")
        if len(fs.faults) > MAX_FAULTS or any(v is not None for v in fs.frozen):
            raise Unsupported(f"more than {MAX_FAULTS} rotor faults, or a fault set that has flown already")
        prog: list[float] = []
        for f in fs.faults:
            _check(f, "rotor fault")
            if f.kind not in FAULTS or not 0 <= f.rotor < 4:
                raise Unsupported(f"rotor fault {f.kind!r} on rotor {f.rotor}")
            _require("fault", FAULTS[f.kind].code, f"rotor fault {f.kind}", f"FAULT_{f.kind.upper()}")
            prog += _params(f, {"kind": lambda k: FAULTS[k].code})
        p.update(fs_on=1.0, fs_n=float(len(fs.faults)), fs_off=tab.add(prog))
    if wind is not None:
        _check(wind, "wind")
        if wind.table.shape != (n_steps + 1, 3):
            raise Unsupported("the size of the wind table")
        p["wind_on"] = 1.0
        tab.arrays.append(("wind_off", wind.table))
    if sensors is not None:
        _check(sensors, "sensors")
        if sensors.table.shape[1] != 12 or len(sensors.table) < n_samples or not 0 <= sensors.delay <= MAX_DELAY:
            raise Unsupported("the size of the sensor table or its delay")
        p.update(sens_on=1.0, sens_delay=float(sensors.delay))
        tab.arrays.append(("sens_off", sensors.table))


STRIDE = 65_536  # steps per advance() without a progress line: Ctrl-C is seen within about 0.3 s


class Flight:
    """One flight set up in the C side (`_kernel.init`): its Flight struct and the arrays the kernel reads through raw
    pointers (kept alive here), the encoded parameters and why its controller is Python's (None: compiled)."""

    def __init__(self, encoded, model: mujoco.MjModel, data: mujoco.MjData, width: int, out: logstore.Rows) -> None:
        params, tab, samples, self.python = encoded
        assert set(params) == set(PARAMS), set(params) ^ set(PARAMS)
        parts, off = [np.array(tab.values if tab.values else [0.0], dtype=float)], max(1, len(tab.values))
        for name, arr in tab.arrays:  # the wind and sensor tables, as they are (no list of floats on the way)
            params[name] = float(off)
            parts.append(np.ascontiguousarray(arr, dtype=float).ravel())
            off += arr.size
        self.params = params
        self.block = np.array([params[name] for name in PARAMS], dtype=float)
        self.table = np.concatenate(parts) if len(parts) > 1 else parts[0]
        self.samples = samples
        self.n_steps = int(params["n_steps"])
        self.buffer = np.zeros(_kernel.FLIGHT_SIZE, dtype=np.uint8)
        self.address = self.buffer.ctypes.data
        noise_addr = samples.ctypes.data if samples is not None else 0
        step, on_error, self.on_warning, self.timer = _mujoco_addresses()
        self.out = out
        buf, k0, self.k_stop = out.start()
        _kernel.init(self.address, self.block.ctypes.data, len(self.block), self.table.ctypes.data, noise_addr,
                     buf.ctypes.data, width, model._address, data._address, step, on_error)
        _kernel.set_out(self.address, buf.ctypes.data, k0)

    def next_chunk(self, k: int) -> None:
        """Row k ends the output chunk: the rows from k on go to the next one."""
        buf, k0, self.k_stop = self.out.filled(k)
        _kernel.set_out(self.address, buf.ctypes.data, k0)

    def end(self, k: int, code: int, err: int, t: float, fatal: str):
        """(rows, crash) of a flight that stopped at step k with `code` (0: flown to the end), as sim's loops return
        them; a mju_error is raised as mujoco.FatalError, an unimplemented code as KernelError."""
        out = self.out
        if not code:
            return out.finish(self.n_steps), None
        if code == FATAL:  # as mujoco.mj_step raises it in the Python loop
            out.abort()
            raise mujoco.FatalError(fatal)
        if err == UNIMPLEMENTED:  # implemented() vouched for every code of this flight: a bug, never a result
            out.abort()
            raise KernelError("the compiled loop met a code that _kernel.c does not implement")
        status = ExitStatus(code)
        n = k + 1 if status.after_step else k
        return out.finish(n), (t, status, NumericError(err).text if status is ExitStatus.NUMERIC else "")


def simulate(s, data: mujoco.MjData, body: int, width: int, takeoff: float, cos_crash: float,
             progress: Callable[[float], None] | None,
             out: logstore.Rows | None = None, encoded=None) -> tuple[np.ndarray | None, tuple[float, str, str] | None]:
    """Fly `s` on `data`; returns (log rows, crash) exactly as `sim._python_loop` does.

    `takeoff` (m above the start) and `cos_crash` (cosine of the tilt limit) are sim's crash limits. The rows go
    to `out` (by default all of them kept in memory), whose buffers the C side writes into directly; advance()
    runs with the GIL released, so `out`'s consumer thread works meanwhile. `encoded`: `_encode`'s result, if the
    caller has it (with a compiled controller).
    Raises Unsupported (before touching `data`) when the flight needs the Python loop.
    """
    model = s.model
    encoded = encoded if encoded is not None else _encode(s, model, body, takeoff, cos_crash)
    n_steps = int(encoded[0]["n_steps"])
    out = out if out is not None else logstore.Rows(n_steps, width)
    f = Flight(encoded, model, data, width, out)
    address = f.address
    _kernel.set_hooks(address, f.on_warning, f.timer)
    # advance() returns to Python, which needs the GIL back from the consumer thread, at each chunk's end, and
    # between them every 1/200 of the flight for the progress line, or every STRIDE steps to see Ctrl-C
    every = max(1, n_steps // 200) if progress is not None else STRIDE
    k, code, err, t, fatal = 0, 0, 0, 0.0, ""
    try:
        while k < n_steps:
            k, code, err, t, fatal = _kernel.advance(address, min(f.k_stop, k + every))
            if code:
                break
            if k == f.k_stop and k < n_steps:
                f.next_chunk(k)
            if progress is not None:
                progress(data.time)
    except BaseException:
        out.abort()
        raise
    return f.end(k, code, err, t, fatal)


if __name__ != "__main__":  # (python -m qsmc.kernel --write-header needs no compiled loop)
    _kernel, _IMPORT_ERROR = _load()
else:
    import sys

    if sys.argv[1:] == ["--write-header"]:
        HEADER.write_text(layout_header())
        print(f"wrote {HEADER}; now rebuild the extension: pip install -e .")
    else:
        print("usage: python -m qsmc.kernel --write-header", file=sys.stderr)
        sys.exit(2)
