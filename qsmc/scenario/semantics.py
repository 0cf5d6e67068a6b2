"""Cross-field checks the schema cannot express: physics a drone can fly, ordered waypoints, windows."""

from __future__ import annotations

import math

from yaml.nodes import MappingNode, Node, SequenceNode

from ..airframes import default_gains_problem
from ..controllers import registry
from ..spec import (  # noqa: F401  (re-exported: scenario.ScenarioError, scenario.Num, ... as before)
    _NULL_TAG, _STD_TAGS, MAX_DEPTH, MISSING, Bool, ListOf, Loc, Map, Num, ProfileSpec, ScenarioError, Spec, Str,
    Record, Tagged, Vec, _Ctx, freeze, _fail, _is_null, _join, _Loader, _loc, _Refused, _show, one_line,
)

from .schema import MAX_STEPS, MAX_FLIGHT_STEPS, NOISE_BYTES_PER_STEP, MIN_MASS, MIN_INERTIA


def _node_at(root: Node, parts: list[str | int]) -> Node:
    node = root
    for p in parts:
        if isinstance(p, int) and isinstance(node, SequenceNode) and p < len(node.value):
            node = node.value[p]
        elif isinstance(p, str) and isinstance(node, MappingNode):
            nxt = next((v for k, v in node.value if k.value == p), None)
            if nxt is None:
                return node
            node = nxt
        else:
            return node
    return node


def controller_problem(cfg, kind: str, gains: bool = True) -> tuple[str, str] | None:
    """Why controller `kind` cannot fly on the scenario `cfg` (its block: the controller block, or compare.gains.<kind>
    for another kind), as (key in the block or "", message); None when it can. A controller's own keys (the
    policy's path, `registry.Entry.options`) must be given, and its `validate` must pass; on a preset that the
    default gains crash, its gains must not be the defaults (`airframes.default_gains_problem`; `gains=False`
    leaves that out: the loader checks it for ``controller.kind``, the commands for what they fly)."""
    entry = registry.get(kind)
    block = cfg["controller"] if kind == cfg["controller"]["kind"] else cfg["compare"]["gains"][kind]
    crashes = default_gains_problem(cfg["vehicle"]["preset"], kind, block, entry.gains) if gains else None
    if crashes is not None:  # the same refusal as the loader's for controller.kind, for every block that flies
        return "", crashes
    if not entry.options and entry.validate is None:
        return None
    for key in entry.options:
        if block.get(key) is None:
            return "", f"controller {kind} needs {key} (docs/learning.md)"
    return entry.validate(cfg, block) if entry.validate is not None else None


def _check_semantics(cfg: dict, root: Node, file: str) -> None:
    """Cross-field checks the schema cannot express: physics a drone can fly, ordered waypoints."""

    def err(parts: list[str | int], msg: str) -> ScenarioError:
        path = ""
        for p in parts:
            path = _join(path, p)
        return _fail(_loc(_node_at(root, parts), file), path, msg)

    v, me = cfg["vehicle"], cfg["model_error"]
    for label, mass, inertia in (("nominal", v["mass"], v["inertia"]),
                                 ("plant", v["mass"] + me["mass"], tuple(a + b for a, b in zip(v["inertia"], me["inertia"])))):
        where = ["vehicle"] if label == "nominal" else ["model_error"]
        if mass < MIN_MASS:
            tiny = f" (and at least {MIN_MASS:g} kg for MuJoCo)" if mass > 0 else ""
            raise err(where + ["mass"], f"the {label} mass must be > 0 kg{tiny}, got {mass:g}")
        if min(inertia) < MIN_INERTIA:
            tiny = f" (and at least {MIN_INERTIA:g} kg m^2 for MuJoCo)" if min(inertia) > 0 else ""
            raise err(where + ["inertia"], f"the {label} inertia must be > 0{tiny}, got {inertia}")
        a, b, c = inertia
        if a + b < c or a + c < b or b + c < a:
            raise err(where + ["inertia"], f"the {label} inertia {inertia} violates the triangle inequality "
                      "(Jxx + Jyy >= Jzz and permutations); no rigid body has it")
        hover = math.sqrt(mass * v["gravity"] / (4.0 * v["c_t"]))
        if v["omega_max"] <= hover:
            shown = f"{hover:.0f}" if hover < 1e9 else f"{hover:.3g}"
            raise err(["vehicle", "omega_max"], f"omega_max = {v['omega_max']:g} rad/s is below the {label} "
                      f"hover speed {shown} rad/s: the drone cannot lift itself")
    if v["motor_rate_max"] is not None and v["motor_tau"] == 0.0:
        raise err(["vehicle", "motor_rate_max"], "a rate limit needs motor dynamics: set vehicle.motor_tau > 0")
    if v["rotor_inertia"] > 0.0 and v["motor_tau"] == 0.0:
        raise err(["vehicle", "rotor_inertia"], "the reaction to rotor acceleration needs the motor lag's dw/dt: "
                  "set vehicle.motor_tau > 0")
    _check_plant_effects(cfg, err)
    sim = cfg["sim"]
    if sim["control_rate_hz"] is not None:
        ratio = 1.0 / (sim["control_rate_hz"] * sim["timestep"])
        if not ratio <= MAX_STEPS:
            raise err(["sim", "control_rate_hz"], f"control_rate_hz = {sim['control_rate_hz']:g} Hz is less than "
                      f"one control step per {MAX_STEPS:g} physics steps")
        if ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
            raise err(["sim", "control_rate_hz"], f"the physics rate {1 / sim['timestep']:g} Hz must be a "
                      "whole multiple of control_rate_hz")
    if cfg["duration"] < sim["timestep"]:
        raise err(["duration"], f"duration = {cfg['duration']:g} s is shorter than one timestep "
                  f"({sim['timestep']:g} s): nothing would be flown")
    steps = cfg["duration"] / sim["timestep"]
    if steps > MAX_FLIGHT_STEPS:
        raise err(["duration"], f"duration / timestep = {steps:.3g} steps; at most {MAX_FLIGHT_STEPS:.3g}")
    # A long flight's log and .rrd are streamed (memory flat in the duration, see docs/long_flights.md); what
    # still grows with it is held in memory for the whole flight: the measurement noise, drawn up front.
    nz = cfg["noise"]
    if any(nz[a]["mean"] or nz[a]["variance"] or nz[a]["profile"] != 0.0 for a in ("roll", "pitch", "yaw")):
        every = 1.0 if sim["control_rate_hz"] is None else 1.0 / (sim["control_rate_hz"] * sim["timestep"])
        need, free = steps / every * NOISE_BYTES_PER_STEP, available_memory()
        if free is not None and need > free:
            raise err(["duration"], f"{steps / every:.3g} control steps of measurement noise (drawn up front) need "
                      f"about {_size(need)} of memory; {_size(free)} are available")
    if not 1.0 / (cfg["output"]["log_rate_hz"] * sim["timestep"]) <= MAX_STEPS:
        raise err(["output", "log_rate_hz"], f"log_rate_hz = {cfg['output']['log_rate_hz']:g} Hz is less than "
                  f"one row per {MAX_STEPS:g} physics steps")
    ini = cfg["initial"]
    if ini["position"][2] < 0.0:
        raise err(["initial", "position"], f"z = {ini['position'][2]:g} m is below the floor (z = 0 rests on it)")
    if abs(ini["attitude"][1]) >= math.pi / 2:
        raise err(["initial", "attitude"], "pitch must lie in (-pi/2, pi/2) for ZYX angles")
    tr = cfg["trajectory"]
    if tr["kind"] == "waypoints":
        times = [w["t"] for w in tr["waypoints"]]
        for i in range(1, len(times)):
            if times[i] <= times[i - 1]:
                raise err(["trajectory", "waypoints", i, "t"], f"waypoint times must increase: {times[i]:g} s "
                          f"follows {times[i - 1]:g} s")
    steps = [s[0] for s in tr.get("yaw_steps", ())]  # a plug-in kind may have none
    if any(b <= a for a, b in zip(steps, steps[1:])):
        raise err(["trajectory", "yaw_steps"], "yaw step times must increase")
    ctl = cfg["controller"]
    cmp = cfg["compare"]
    for kind in dict.fromkeys((ctl["kind"], *cmp["controllers"])):
        problem = controller_problem(cfg, kind, gains=False)  # a scenario that names them need not fly them all
        if problem is not None:
            where = ["controller"] if kind == ctl["kind"] else ["compare", "gains", kind]
            raise err(where + ([problem[0]] if problem[0] else []), problem[1])
    for kind, gains, where in ((ctl["kind"], ctl, ["controller"]),
                               *((k, g, ["compare", "gains", k]) for k, g in cmp["gains"].items())):
        for block in ("position_xy", "position_z", "attitude"):
            g = gains.get(block)
            if g and "A" in g:
                if g["A"] % 2 == 0 or g["B"] % 2 == 0:
                    raise err(where + [block, "A"], "A and B must be odd integers")
                # integral surfaces (eq. 46) take any 0 < A/B < 2; the NTSM surface (eqs. 20, 35) needs A/B > 1
                integral = block in registry.get(kind).integral_surface
                lo = 0.0 if integral else 1.0
                if not (lo < g["A"] / g["B"] < 2.0):
                    raise err(where + [block, "A"], f"A/B must lie in ({lo:g}, 2), got {g['A']}/{g['B']}")
    own = _node_at(root, ["compare", "gains", ctl["kind"]])
    if own is not _node_at(root, ["compare", "gains"]):
        raise err(["compare", "gains", ctl["kind"]], f"{ctl['kind']} is this scenario's controller.kind: "
                  "its gains are the controller block; remove them here")
    for i, a in enumerate(cmp["assertions"]):
        where = ["compare", "assertions", i]
        comparison = bool(a["less_than"] or a["greater_than"])
        claim = a["below"] is not None or a["above"] is not None or a["equals"] is not None
        if comparison == claim:
            raise err(where, "a compare assertion needs either less_than / greater_than (a list of controllers) "
                      f"or a bound on {a['controller']}'s own flight (below / above, or equals for crashed)"
                      if not comparison else "give either less_than / greater_than or below / above / equals, not both")
        if claim:
            _check_bounds(a, where, err)
        elif a["metric"] == "crashed":
            raise err(where, "'crashed' is not compared between controllers; compare crash_time, or give equals")
        if a["controller"] in a["less_than"] or a["controller"] in a["greater_than"]:
            raise err(["compare", "assertions", i], f"{a['controller']} is compared with itself")
        if a["after"] is not None and a["before"] is not None and a["before"] <= a["after"]:
            raise err(["compare", "assertions", i, "before"], f"the window is empty: before = {a['before']:g} s "
                      f"is not after after = {a['after']:g} s")
    for i, a in enumerate(cfg["assertions"]):
        _check_bounds(a, ["assertions", i], err)


def _check_bounds(a: dict, where: list[str | int], err) -> None:
    """An assertion with a bound (per flight, or a compare claim on one controller's flight)."""
    if a["metric"] == "crashed":
        if a["equals"] is None:
            raise err(where, "a 'crashed' assertion needs equals: true or false")
        for key in ("below", "above", "after", "before"):
            if a[key] is not None:
                raise err(where + [key], f"a 'crashed' assertion takes only equals, not {key}")
    else:
        if a["below"] is None and a["above"] is None:
            raise err(where, f"assertion on {a['metric']} needs 'below' or 'above'")
        if a["equals"] is not None:
            raise err(where + ["equals"], f"equals is only for 'crashed'; give below or above for {a['metric']}")
    if a["after"] is not None and a["before"] is not None and a["before"] <= a["after"]:
        raise err(where + ["before"], f"the window is empty: before = {a['before']:g} s is not after "
                  f"after = {a['after']:g} s")


def _check_plant_effects(cfg: dict, err) -> None:
    """The fault library and the wind: what the schema alone cannot check."""
    from ..profiles import profile_from_config
    from ..rotor_faults import FAULTS, bounds

    f = cfg["faults"]
    for i, r in enumerate(f["rotors"]):
        where = ["faults", "rotors", i]
        start = f["onset"] if r["start"] is None else r["start"]
        if r["end"] <= start:
            raise err(where + ["end"], f"the fault window is empty: end = {r['end']:g} s is not after "
                      f"start = {start:g} s{' (faults.onset)' if r['start'] is None else ''}")
        kind = FAULTS[r["kind"]]  # its key rules (rotor_faults.FaultKind)
        wants = kind.value
        for key in dict.fromkeys(k.value for k in FAULTS.values() if k.value):
            if key != wants and r[key] is not None:
                raise err(where + [key], f"a {r['kind']} fault takes no {key}"
                          + (f" (only {wants})" if wants else ""))
        if wants and r[wants] is None:
            raise err(where, f"a {r['kind']} fault needs {wants}")
        if kind.value_range is not None:
            lo, hi = bounds(profile_from_config(r[wants]))
            if lo < kind.value_range[0] or hi > kind.value_range[1]:
                raise err(where + [wants], f"{wants} must stay in [{kind.value_range[0]:g}, {kind.value_range[1]:g}]"
                          f"{kind.range_doc}; this profile can reach [{lo:g}, {hi:g}]")
    w = cfg["wind"]
    tb = w["turbulence"]
    if (tb["intensity"] != "none" or tb["w20"] is not None) and tb["airspeed"] is None \
            and math.hypot(*w["mean"]) == 0.0:
        raise err(["wind", "turbulence"], "turbulence needs an airspeed for its spectra: give wind.mean or "
                  "wind.turbulence.airspeed")


def available_memory() -> int | None:
    """Bytes of memory available to a new process (Linux MemAvailable), or None where it cannot be read."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def _size(n: float) -> str:
    """A byte count for a message: 1.6 GB, 250 MB, 12 kB."""
    for unit, k in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= k:
            return f"{n / k:.3g} {unit}"
    return f"{n:.0f} B"
