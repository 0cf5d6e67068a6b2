"""The compiled closed loop: `sim.simulate`'s loop in C (qsmc/_kernel.c), bit for bit the same flight.

`sim.simulate` uses it when the extension is built, matches the MuJoCo it runs with, and knows every
part of the flight: qsmc's own controllers, trajectories and profiles (exact types, so a subclass of
a shipped controller takes the Python loop). Everything else flies in the Python loop, which stays
the reference; tests/test_kernel.py flies both and compares every logged value. QSMC_LOOP=python in
the environment forces the Python loop.

The encoding below is the only contract with the C side: scalar parameters by name
(`_kernel.PARAM_NAMES`), and one table of doubles holding the profile programs, the yaw steps, the
waypoints, the inverse allocation matrix, the axis laws (parameters and states, in the orders of
`_LAWS`) and the telemetry picks.
"""

from __future__ import annotations

import copy
import ctypes
import os
from pathlib import Path
from typing import Callable

import mujoco
import numpy as np

from . import trajectories
from .controllers.aibs import AIBS, ABFNITSMAxis, AIBSAxis
from .controllers.btsmc import BTSMC, BTSMCAxis
from .controllers.command_filter import CommandFilter
from .controllers.proposed import Proposed
from .controllers.reference import AttitudeReference
from .controllers.stabatsmc import STABATSMCAxis
from .controllers.statsmc import STATSMCAxis
from .controllers.tsmc import TSMCAxis
from .controllers.tsmc_baseline import TSMC
from .plant import Constant, Profile, Sine, Sum, Window

try:
    from . import _kernel
except ImportError:  # not built (no C compiler at install time): the Python loop flies
    _kernel = None
    _IMPORT_ERROR = "the compiled loop is not built: `pip install .` builds it where a C compiler is found"
else:
    _IMPORT_ERROR = None

# law id in _kernel.c, parameter attributes, state attributes (the C side reads them in this order)
_LAWS: dict[type, tuple[int, tuple[str, ...], tuple[str, ...]]] = {
    TSMCAxis: (0, ("a_over_b", "beta", "k", "eta", "phi"), ("s",)),
    STATSMCAxis: (1, ("a_over_b", "beta", "K", "eta", "phi", "nu_max"), ("s", "nu")),
    STABATSMCAxis: (2, ("a_over_b", "inv_beta", "K", "K1", "boundary", "a", "mu", "beta0", "delta0", "eta_max",
                        "nu_max", "J"), ("eta", "integral", "s", "nu")),
    BTSMCAxis: (3, ("a_over_b", "inv_beta", "K1", "k", "eta", "phi"), ("integral", "s")),
    AIBSAxis: (4, ("c1", "c2", "lam", "gamma", "sigma", "d_max", "phi"), ("chi", "d_hat", "z2")),
    ABFNITSMAxis: (5, ("c1", "k1", "k2", "gam", "k3", "gamma_rho", "sigma", "rho_max", "phi", "J"),
                   ("integral", "rho", "s")),
}
# the axis laws each controller class runs: (position x, y, z), (attitude roll, pitch, yaw)
_CONTROLLERS: dict[type, tuple[tuple[type, ...], tuple[type, ...]]] = {
    Proposed: ((STATSMCAxis, STATSMCAxis, TSMCAxis), (STABATSMCAxis,) * 3),
    TSMC: ((TSMCAxis,) * 3, (TSMCAxis,) * 3),
    BTSMC: ((BTSMCAxis,) * 3, (BTSMCAxis,) * 3),
    AIBS: ((AIBSAxis,) * 3, (ABFNITSMAxis,) * 3),
}
_SLOTS = ("px", "py", "pz", "ax", "ay", "az")
_P_CONST, _P_SINE, _P_WINDOW, _P_SUM = 0.0, 1.0, 2.0, 3.0
# the crash codes of _kernel.c as sim's crash kinds; C_FATAL (6) raises mujoco.FatalError instead
_CRASHES = {1: "nonfinite", 2: "numeric", 3: "mujoco", 4: "floor", 5: "tilt"}
_FATAL = 6
_LOGGED_AFTER_STEP = ("mujoco", "floor", "tilt")  # found after mj_step: that step's row is in the log
# the error codes of _kernel.c: the exception the Python loop raises at the same point
_ERRORS = {1: "OverflowError: (34, 'Numerical result out of range')", 2: "ValueError: math domain error",
           3: "OverflowError: cannot convert float infinity to integer",
           4: "ValueError: cannot convert float NaN to integer", 5: "ZeroDivisionError: float division by zero"}


class Unsupported(Exception):
    """This flight has a part the compiled loop does not know; it flies in the Python loop."""


def unavailable() -> str | None:
    """Why the compiled loop cannot be used at all, or None."""
    if os.environ.get("QSMC_LOOP", "").lower() == "python":
        return "QSMC_LOOP=python"
    if _kernel is None:
        return _IMPORT_ERROR
    if _kernel.MJ_VERSION_HEADER != mujoco.mj_version():
        return (f"the compiled loop was built against MuJoCo {_kernel.MJ_VERSION_HEADER}, "
                f"this is {mujoco.mj_version()}; reinstall qsmc")
    return None


def _mujoco_addresses() -> tuple[int, int]:
    """mj_step and the mju_user_error hook of the MuJoCo library the bindings loaded (dlopen: same handle)."""
    pkg = Path(mujoco.__file__).parent
    libs = sorted(pkg.glob("libmujoco.so*")) + sorted(pkg.glob("libmujoco*.dylib")) + sorted(pkg.glob("mujoco.dll"))
    if not libs:
        raise Unsupported("the MuJoCo shared library was not found beside the bindings")
    lib = ctypes.CDLL(str(libs[0]))
    return (ctypes.cast(lib["mj_step"], ctypes.c_void_p).value,
            ctypes.addressof(ctypes.c_void_p.in_dll(lib, "mju_user_error")))


def _program(p: Profile) -> list[float]:
    """A profile as the C side's prefix program (see profile() in _kernel.c)."""
    kind = type(p)
    if kind is Constant:
        return [_P_CONST, p.value]
    if kind is Sine:
        return [_P_SINE, p.amplitude, p.omega, p.phase, p.offset]
    if kind is Window:
        child = _program(p.value)
        return [_P_WINDOW, p.start, p.end, float(len(child)), *child]
    if kind is Sum:
        out = [_P_SUM, float(len(p.terms))]
        for term in p.terms:
            out += _program(term)
        return out
    raise Unsupported(f"profile {kind.__name__}")


class _Table:
    def __init__(self) -> None:
        self.values: list[float] = []

    def add(self, values: list[float]) -> float:
        """Append values; returns their offset (as a double, for the parameter block)."""
        off = len(self.values)
        self.values.extend(float(v) for v in values)
        return float(off)


def _telemetry_picks(ctrl) -> list[tuple[int, int]]:
    """(slot, state index) of each telemetry value, found by running ctrl.record() on marked states."""
    probe = copy.deepcopy(ctrl)
    marks: dict[float, tuple[int, int]] = {}
    for slot, attr in enumerate(_SLOTS):
        axis = getattr(probe, attr)
        for i, name in enumerate(_LAWS[type(axis)][2]):
            mark = 1e300 * (1.0 + 0.001 * (8 * slot + i))
            setattr(axis, name, mark)
            marks[mark] = (slot, i)
    probe.record()
    picks = [marks.get(v) for v in probe.telemetry]
    if None in picks or len(picks) != len(ctrl.telemetry_names):
        raise Unsupported(f"telemetry of {type(ctrl).__name__}")
    return picks  # type: ignore[return-value]


# The optional plant effects (sim.Setup.effects) this loop encodes; any other one makes it refuse the flight.
_EFFECTS: frozenset[str] = frozenset()
_EFFECT_NAMES = {"motors": "motor dynamics (vehicle.motor_tau)", "rotor_faults": "the rotor fault library (faults.rotors)",
                 "wind": "wind (wind.mean, wind.turbulence)", "sensors": "sensor noise and delay (sensors)"}


def _encode(s, model: mujoco.MjModel, body: int, takeoff: float,
            cos_crash: float) -> tuple[dict[str, float], _Table, np.ndarray | None]:
    unknown = [e for e in s.effects if e not in _EFFECTS]
    if unknown:
        raise Unsupported(f"{', '.join(_EFFECT_NAMES.get(e, e) for e in unknown)}: not in the compiled loop yet")
    ctrl, traj, tab = s.controller, s.trajectory, _Table()
    laws = _CONTROLLERS.get(type(ctrl))
    if laws is None:
        raise Unsupported(f"controller {type(ctrl).__name__}")
    if tuple(type(getattr(ctrl, a)) for a in _SLOTS) != laws[0] + laws[1]:
        raise Unsupported("axis laws")
    sh = ctrl.shaper
    filters = (sh.f_roll, sh.f_pitch, sh.f_yaw)
    if type(sh) is not AttitudeReference or any(type(f) is not CommandFilter for f in filters):
        raise Unsupported("reference shaping")
    if len({(f.wn2, f.two_zeta_wn) for f in filters}) != 1 or any(f.v or f.a for f in filters) \
            or filters[0].x or filters[1].x:
        raise Unsupported("command filter state")
    if ctrl.hold_pos or ctrl.hold_att or ctrl.euler_ref != (0.0, 0.0, filters[2].x):
        raise Unsupported("a controller that has flown already")

    p: dict[str, float] = {}
    if type(traj) is trajectories.Hexagon:
        p.update(traj_kind=0.0, traj_a=traj.speed, traj_b=traj.altitude, traj_c=0.0)
    elif type(traj) is trajectories.Spiral:
        p.update(traj_kind=1.0, traj_a=traj.radius, traj_b=traj.omega, traj_c=traj.climb_rate)
    elif type(traj) is trajectories.Waypoints:
        p.update(traj_kind=2.0, traj_a=0.0, traj_b=0.0, traj_c=0.0)
    else:
        raise Unsupported(f"trajectory {type(traj).__name__}")
    if type(traj) is trajectories.Waypoints:
        p.update(yaw_n=0.0, yaw_off=0.0, wp_n=float(len(traj.points)),
                 wp_off=tab.add([v for pt in traj.points for v in pt]))
    else:
        if type(traj.yaw) is not trajectories.YawSteps:
            raise Unsupported("yaw reference")
        p.update(yaw_n=float(len(traj.yaw.times)), yaw_off=tab.add(traj.yaw.times + traj.yaw.values),
                 wp_n=0.0, wp_off=0.0)

    dist, faults, noise = s.disturbance, s.faults, s.noise
    has_torque, has_force = dist.has_torque, dist.has_force
    f = filters[0]
    p.update(
        n_steps=float(int(round(s.duration / model.opt.timestep))), every=float(s.control_every),
        dt_ctrl=model.opt.timestep * s.control_every, takeoff=takeoff, cos_crash=cos_crash,
        c_f=s.plant.c_f, body=float(body), has_force=float(has_force), has_torque=float(has_torque),
        mass=sh.m, gravity=sh.g, tan_tilt=sh.tan_tilt, min_lift=sh.min_lift, wn2=f.wn2, two_zeta_wn=f.two_zeta_wn,
        yaw0=filters[2].x, jx=ctrl.jx, jy=ctrl.jy, jz=ctrl.jz, gx=ctrl.gx, gy=ctrl.gy, gz=ctrl.gz,
        hi=s.allocator.hi, t_max=s.allocator.t_max, minv_off=tab.add([v for row in s.allocator.minv for v in row]),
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

    axes: list[float] = []
    for attr in _SLOTS:
        axis = getattr(ctrl, attr)
        law, pnames, snames = _LAWS[type(axis)]
        params = [getattr(axis, n) for n in pnames]
        states = [getattr(axis, n) for n in snames]
        axes += [float(law)] + params + [0.0] * (_kernel.AXIS_P - len(params)) \
            + states + [0.0] * (_kernel.AXIS_S - len(states))
    p["axes_off"] = tab.add(axes)
    picks = _telemetry_picks(ctrl)
    p.update(tel_n=float(len(picks)), tel_off=tab.add([v for pick in picks for v in pick]))
    samples = np.ascontiguousarray(noise.samples, dtype=float) if noise is not None else None
    return p, tab, samples


def simulate(s, data: mujoco.MjData, body: int, width: int, takeoff: float, cos_crash: float,
             progress: Callable[[float], None] | None) -> tuple[np.ndarray, tuple[float, str, str] | None]:
    """Fly `s` on `data`; returns (log rows, crash) exactly as `sim._python_loop` does.

    `takeoff` (m above the start) and `cos_crash` (cosine of the tilt limit) are sim's crash limits.
    Raises Unsupported (before touching `data`) when the flight needs the Python loop.
    """
    model = s.model
    params, tab, samples = _encode(s, model, body, takeoff, cos_crash)
    block = np.array([params[name] for name in _kernel.PARAM_NAMES], dtype=float)
    table = np.array(tab.values if tab.values else [0.0], dtype=float)
    n_steps = int(params["n_steps"])
    rows = np.empty((n_steps, width), dtype=float)
    flight = np.zeros(_kernel.FLIGHT_SIZE, dtype=np.uint8)
    noise_addr = samples.ctypes.data if samples is not None else 0
    _kernel.init(flight.ctypes.data, block.ctypes.data, len(block), table.ctypes.data, noise_addr, rows.ctypes.data,
                 width, model._address, data._address, *_mujoco_addresses())
    chunk = max(1, n_steps // 200)
    k, code, err, t, fatal = 0, 0, 0, 0.0, ""
    while k < n_steps:  # in chunks, so that progress shows and Ctrl-C is seen between them
        k, code, err, t, fatal = _kernel.advance(flight.ctypes.data, min(n_steps, k + chunk))
        if code:
            break
        if progress is not None:
            progress(data.time)
    del samples, table, block  # kept alive until here: the kernel reads them through raw pointers
    if not code:
        return rows, None
    if code == _FATAL:  # as mujoco.mj_step raises it in the Python loop
        raise mujoco.FatalError(fatal)
    kind = _CRASHES[code]
    n = k + 1 if kind in _LOGGED_AFTER_STEP else k
    return rows[:n], (t, kind, _ERRORS[err] if kind == "numeric" else "")
