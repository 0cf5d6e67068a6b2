"""The compiled loop's layout: what qsmc/_kernel_layout.h declares, generated from qsmc's declarations.

The scalar parameter block (`PARAMS`), the limits and codes (`MAX_CODE`, `UNIMPLEMENTED`, `FATAL`, `PAUSE`), the
kinds the kernel knows (`profile_terms`, `trajectory_kinds`, `compiled_controllers`, `compiled_laws`: found from
each class's own `KERNEL_ID` / `LAW_ID` declarations), and `layout_header()`, the header's text
(`python -m qsmc.kernel --write-header`; docs/loop.md, "The layout, declared in Python"). `kernel` encodes and flies
a flight in this layout and re-exports these names.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import pkgutil
from pathlib import Path

from . import controllers, fdi, profiles, trajectories
from .controllers import policy
from .controllers.cascade import Cascade
from .flightlog import EXTRA_LAYOUT, ROW_LAYOUT, ROW_WIDTH, ExitStatus, NumericError
from .profiles import Profile
from .rotor_faults import FAULTS, RotorFault

MAX_FAULTS = 64  # rotor faults the compiled loop holds (their stuck speeds live in its state)
MAX_DELAY = 1000  # sensors.delay_steps, as the schema bounds it

# The C side's layout, generated from these declarations into qsmc/_kernel_layout.h (layout_header()):
PARAMS = (  # the scalar parameter block, by name (offsets point into the table of doubles)
    "n_steps", "every", "dt_ctrl", "takeoff", "cos_crash", "c_f", "body", "has_force", "has_torque",
    "traj_kind", "traj_off", "yaw_n", "yaw_off",
    "mass", "gravity", "tan_tilt", "min_lift", "wn2", "two_zeta_wn", "yaw0", "jx", "jy", "jz", "gx", "gy", "gz",
    "hi", "t_max", "minv_off", "onset", "omega_max", "fault0", "fault1", "fault2", "fault3",
    "force0", "force1", "force2", "torque0", "torque1", "torque2", "noisy", "noise_start", "noise0", "noise1", "noise2",
    "axes_off", "tel_n", "tel_off",
    "extra", "motor_on", "motor_decay", "motor_max_step", "motor_off", "fs_on", "fs_n", "fs_off",
    "wind_on", "wind_off", "sens_on", "sens_off", "sens_delay",
    "py_ctrl", "mc_off",  # a Python controller on the compiled plant (qsmc/plantloop.py); M_c for its applied()
    # policy.ActionController's update in C (the policy in Python at a pause, every act_hold control steps)
    "act_kind", "act_hold", "act_t_hover", "act_half_omega", "act_rate_max", "act_kp", "act_ki", "act_i_lim",
    "act_w_hi", "act_off",
    # the spinning-flight terms (rotor_effects.RotorEffects): which are on, their constants; re_off: the table's
    # ROTOR_EFFECTS_TABLE (sigma per rotor, the hubs, their second moments)
    "re_on", "re_gyro", "re_drag", "re_hforce", "re_ir", "re_inv_dt", "re_kp", "re_kq", "re_kr", "re_kd", "re_kz",
    "re_off",
    # the fault detector (fdi.RotorFDI): on or off; det_off: its constants in the table (DETECTOR_TABLE)
    "det_on", "det_off",
)
# the table block of the spinning-flight terms at re_off (rotor_effects.RotorEffects' fields, in this order): (name,
# number of doubles); RE_T_<NAME> is each one's offset in the block
ROTOR_EFFECTS_TABLE = (("sigma", 4), ("rotors", 12), ("second", 24))
# the table block of the fault detector at det_off (fdi.RotorFDI's constants, as `update` reads them): (name, number of
# doubles); DET_T_<NAME> is each one's offset in the block
DETECTOR_TABLE = (("a_f", 1), ("a_m", 1), ("lag", 1), ("g", 1), ("mass", 1), ("jx", 1), ("jy", 1), ("jz", 1),
                  ("i_r", 1), ("sigma", 4), ("has_drag", 1), ("kp", 1), ("kq", 1), ("u_hover", 1), ("threshold", 1),
                  ("persistence", 1), ("start", 1), ("plus_on", 1), ("plus", 6), ("mc3", 12), ("w", 12), ("norm", 4),
                  ("cross", 16))
DETECTOR_STATE = 18  # the floats of fdi.RotorFDI.state (the C side holds them: kernel.py checks an instance's)
UNIMPLEMENTED = 99  # ERR_UNIMPLEMENTED: a switch of _kernel.c met a code it does not implement (its default:)
MAX_CODE = 64  # the codes implemented() probes: LAW_ID, KERNEL_ID and FaultKind.code stay below it
FATAL = 100  # advance()'s code for a mju_error inside mj_step: raised as mujoco.FatalError, as the bindings do
PAUSE = 101  # step()'s code at a control step of a Python controller (qsmc/plantloop.py)
HEADER = Path(__file__).with_name("_kernel_layout.h")

def _encodables(module) -> list[type]:
    """The classes of `module` that declare KERNEL_ID themselves, by KERNEL_ID: the profile terms or the
    trajectory kinds the compiled loop knows."""
    found = {c for c in vars(module).values() if isinstance(c, type) and "KERNEL_ID" in vars(c)}
    if module is profiles:  # terms defined elsewhere are not qsmc's
        found = {c for c in found if issubclass(c, Profile)}
    return sorted(found, key=lambda c: c.KERNEL_ID)


def profile_terms() -> list[type]:
    """The profile terms the compiled loop knows (PROFILE_<NAME>)."""
    return _encodables(profiles)


def trajectory_kinds() -> list[type]:
    """The trajectory classes the compiled loop knows (TRAJ_<NAME>)."""
    return _encodables(trajectories)

def _c_name(law: type) -> str:
    return law.__name__.removesuffix("Axis").upper()


def _define(name: str, value: object) -> str:
    return f"#define {name} {value}"


def _params_block(kind: type, size: bool = True) -> list[str]:
    """X_P_name for each of a class's KERNEL_PARAMS, and (for what the C side walks past: a profile program, a fault
    record) X_SIZE, their count; what follows them is the last one's items."""
    c = kind.__name__.upper()
    return [_define(f"{c}_P_{n}", i) for i, n in enumerate(kind.KERNEL_PARAMS)] + \
        ([_define(f"{c}_SIZE", len(kind.KERNEL_PARAMS))] if size else [])


def layout_header() -> str:
    """The text of qsmc/_kernel_layout.h: the C side's names for qsmc's declared layout (see docs/loop.md)."""
    laws = compiled_laws()
    codes = [law.LAW_ID for law in laws] + [c.KERNEL_ID for c in profile_terms() + trajectory_kinds()] \
        + [k.code for k in FAULTS.values()]
    if not all(0 <= c < MAX_CODE for c in codes):  # implemented() probes only these
        raise ValueError(f"a LAW_ID, KERNEL_ID or FaultKind.code outside [0, {MAX_CODE}): {sorted(codes)}")
    out = ["/* Generated by `python -m qsmc.kernel --write-header` from qsmc's declarations: do not edit.",
           " * tests/test_kernel.py checks that it is fresh; docs/loop.md says where each part comes from. */",
           "#ifndef QSMC_KERNEL_LAYOUT_H", "#define QSMC_KERNEL_LAYOUT_H", "",
           "/* the scalar parameter block, in order (kernel.PARAMS) */", "#define QSMC_PARAMS(X) \\"]
    for i in range(0, len(PARAMS), 8):
        end = " \\" if i + 8 < len(PARAMS) else ""
        out.append("  " + " ".join(f"X({n})" for n in PARAMS[i:i + 8]) + end)
    out += ["", "/* the columns of a log row (flightlog.ROW_LAYOUT); the controller's telemetry follows */"]
    col = 0
    for name, width in ROW_LAYOUT:
        out.append(_define(f"COL_{name.upper()}", col) + (f" /* {width} values */" if width > 1 else ""))
        col += width
    out += [_define("COL_TELEMETRY", ROW_WIDTH), "",
            "/* with an effect beyond the paper: these columns follow the telemetry (flightlog.EXTRA_LAYOUT) */"]
    col = 0
    for name, width in EXTRA_LAYOUT:
        out.append(_define(f"XCOL_{name.upper()}", col) + (f" /* {width} values */" if width > 1 else ""))
        col += width
    out += ["", "/* the spinning-flight terms' table block at re_off (kernel_layout.ROTOR_EFFECTS_TABLE) */"]
    off = 0
    for name, n in ROTOR_EFFECTS_TABLE:
        out.append(_define(f"RE_T_{name.upper()}", off) + f" /* {n} values */")
        off += n
    out += ["", "/* the fault detector's table block at det_off (kernel_layout.DETECTOR_TABLE) */"]
    off = 0
    for name, n in DETECTOR_TABLE:
        out.append(_define(f"DET_T_{name.upper()}", off) + (f" /* {n} values */" if n > 1 else ""))
        off += n
    out += [_define("DET_NAMES", len(fdi.NAMES)) + " /* the detector's logged values (fdi.NAMES), after the telemetry */",
            _define("DET_STATE", DETECTOR_STATE) + " /* the floats of its filters' state (fdi.RotorFDI.state) */"]
    out += ["", "/* rotor fault kinds (rotor_faults.FAULTS: FaultKind.code) and the fault record (RotorFault's "
            "KERNEL_PARAMS) */"]
    out += [_define(f"FAULT_{k.name.upper()}", k.code) for k in FAULTS.values()]
    out += _params_block(RotorFault)
    out += ["", "/* the compiled loop's limits; ERR_UNIMPLEMENTED: a code a switch does not implement (default:) */",
            _define("MAX_FAULTS", MAX_FAULTS), _define("MAX_DELAY", MAX_DELAY), _define("MAX_CODE", MAX_CODE),
            _define("ERR_UNIMPLEMENTED", UNIMPLEMENTED), "",
            "/* how a flight ends (flightlog.ExitStatus); KERNEL_FATAL: mju_error inside mj_step */"]
    out += [_define(f"EXIT_{e.name}", e.value) for e in ExitStatus] + [_define("KERNEL_FATAL", FATAL)]
    out += [_define("KERNEL_PAUSE", PAUSE) + " /* step(): a Python controller's turn (qsmc/plantloop.py) */", ""]
    out += ["/* the action controller's action spaces (policy.ACTIONS, from 1; 0: none) */"]
    out += [_define(f"ACTION_{a.upper()}", i + 1) for i, a in enumerate(policy.ACTIONS)] + [""]
    out += ["/* numerical failures in the control loop, by kind (flightlog.NumericError) */", _define("ERR_NONE", 0)]
    out += [_define(f"ERR_{e.name}", e.value) for e in NumericError] + [""]
    out += ["/* profile terms (qsmc.profiles): PROFILE_X is the term's KERNEL_ID; X_P_name indexes its KERNEL_PARAMS "
            "after the op, X_SIZE of them */"]
    for c in profile_terms():
        out += [_define(f"PROFILE_{c.__name__.upper()}", c.KERNEL_ID)] + _params_block(c)
    out += ["", "/* trajectory kinds (qsmc.trajectories): TRAJ_X is the class's KERNEL_ID; X_P_name indexes its "
            "KERNEL_PARAMS at traj_off */"]
    for c in trajectory_kinds():
        out += [_define(f"TRAJ_{c.__name__.upper()}", c.KERNEL_ID)] + _params_block(c, size=False)
    out += [""]
    out += ["/* axis laws: LAW_X is the class's LAW_ID; X_P_name and X_S_name index its PARAMS and STATE */",
            _define("AXIS_P", max(len(law.PARAMS) for law in laws)),
            _define("AXIS_S", max(len(law.STATE) for law in laws))]
    for law in laws:
        c = _c_name(law)
        out += [f"/* {law.__module__}.{law.__qualname__} */", _define(f"LAW_{c}", law.LAW_ID)]
        out += [_define(f"{c}_P_{n}", i) for i, n in enumerate(law.PARAMS)]
        out += [_define(f"{c}_S_{n}", i) for i, n in enumerate(law.STATE)]
    body = "\n".join(out) + "\n"
    digest = hashlib.sha256(body.encode()).hexdigest()[:16]
    return body + f'\n/* checked at import against the declarations (kernel.unavailable) */\n' \
                  f'#define QSMC_LAYOUT "{digest}"\n\n#endif\n'


@functools.lru_cache(maxsize=1)
def layout_digest() -> str:
    return layout_header().rsplit('QSMC_LAYOUT "', 1)[1].split('"', 1)[0]

def compiled_controller(kind: type) -> bool:
    """A controller class the compiled loop flies: one of qsmc's own Cascades that declares its LAWS and TELEMETRY
    itself, with Cascade's update, applied and record (its position/attitude hooks only adapt the laws' signatures:
    _kernel.c's position_law and attitude_law mirror them per law)."""
    return (issubclass(kind, Cascade) and "LAWS" in vars(kind) and len(kind.LAWS) == len(Cascade.AXES)
            and "TELEMETRY" in vars(kind) and kind.record is Cascade.record and kind.update is Cascade.update
            and kind.applied is Cascade.applied and kind.__module__.startswith(controllers.__name__ + "."))


def compiled_controllers() -> list[type]:
    """Every controller class the compiled loop flies (importing every module of qsmc.controllers)."""
    for mod in pkgutil.iter_modules(controllers.__path__):
        importlib.import_module(f"{controllers.__name__}.{mod.name}")
    found, todo = [], [Cascade]
    while todo:
        for sub in todo.pop().__subclasses__():
            todo.append(sub)
            if compiled_controller(sub) and sub not in found:
                found.append(sub)
    return sorted(found, key=lambda c: (c.__module__, c.__name__))


def compiled_laws() -> list[type]:
    """Every axis law class the compiled controllers run, by LAW_ID."""
    laws = {law for c in compiled_controllers() for law in c.LAWS}
    return sorted(laws, key=lambda law: law.LAW_ID)
