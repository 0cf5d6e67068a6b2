"""The compiled loop (qsmc/_kernel.c) against the Python loop: every logged bit, every crash, the fallbacks."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys

import numpy as np
import mujoco
import pytest
from pathlib import Path

from qsmc import kernel, scenario, sim, trajectories
from qsmc.controllers import registry
from qsmc.controllers.cascade import Cascade
from qsmc.controllers.proposed import Proposed
from qsmc.flightlog import FlightLog
from qsmc.disturbance import Disturbance
from qsmc.rotor_faults import RotorFaults
from tests import test_pinned


ROOT = Path(__file__).resolve().parent.parent
FAULT = ROOT / "scenarios" / "hexagon_fault.yaml"


def test_the_compiled_loop_is_built() -> None:
    """`pip install .` builds it wherever there is a C compiler; QSMC_LOOP=python is the way to test without."""
    if os.environ.get("QSMC_LOOP", "").lower() == "python":
        pytest.skip("QSMC_LOOP=python")
    assert kernel.unavailable() is None, kernel.unavailable()


def flights(path, overrides: list[str], kind: str = "proposed") -> tuple[FlightLog, FlightLog]:
    pinned = test_pinned.case_of(path, overrides, kind)
    if pinned is not None:  # the flights test_pinned flies (read-only): flown once for both modules
        return test_pinned.flight(pinned, "compiled"), test_pinned.flight(pinned, "python")
    sc = scenario.for_controller(scenario.load(path, overrides), kind)
    return sim.simulate(sim.setup(sc), loop="compiled"), sim.simulate(sim.setup(sc), loop="python")


def assert_identical(a: FlightLog, b: FlightLog) -> None:
    assert (a.loop, b.loop) == ("compiled", "python")
    assert (a.n, a.crash_time, a.crash_reason) == (b.n, b.crash_time, b.crash_reason)
    for name in FlightLog.SERIES:
        x, y = getattr(a, name)[: a.n], getattr(b, name)[: b.n]
        assert x.shape == y.shape and np.ascontiguousarray(x).tobytes() == np.ascontiguousarray(y).tobytes(), name
    for name in FlightLog.OPTIONAL_SERIES:  # the effects' columns: in both or in neither
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None), name
        if x is not None:
            assert x[: a.n].tobytes() == y[: b.n].tobytes(), name


needs_kernel = pytest.mark.skipif(kernel.unavailable() is not None, reason=str(kernel.unavailable()))

SCEN = {p.stem: p for p in (ROOT / "scenarios").glob("*.yaml")}
CASES = {  # name: (scenario, overrides, controller)
    **{f"hexagon_fault_{k}": ("hexagon_fault", ["duration=44"], k) for k in registry.paper_names()},  # the pins
    # the faults come earlier than in the shipped scenarios (t > 40 s), for the same paths in fewer steps
    "case0": ("case0_hexagon_nofault", ["duration=21"], "proposed"),  # past the yaw step at 20 s
    "spiral_fault": ("spiral_fault", ["duration=8", "faults.onset=4"], "proposed"),
    "noise": ("hexagon_noise", ["duration=8"], "proposed"),
    "noise_aibs_250hz": ("hexagon_noise", ["duration=12", "sim.control_rate_hz=250"], "aibs"),
    "spiral_btsmc_rk4": ("spiral_fault", ["duration=10", "sim.integrator=rk4"], "btsmc"),
    "waypoints_tsmc": ("case0_hexagon_nofault", [
        "trajectory={kind: waypoints, waypoints: [{t: 0, pos: [0, 0, 0.5]}, {t: 4, pos: [1, 0.5, 1], yaw: 0.3},"
        " {t: 7, pos: [0, 1, 0.6], yaw: -0.2}]}", "duration=9"], "tsmc"),
    "nested_profiles": ("hexagon_fault", [
        "duration=12", "faults.onset=3",
        "faults.rotor_speed=[{rotor: 2, delta: {window: {start: 4, end: 9, value: {sum: [-60, {sine: "
        "{amplitude: 30, omega: 7, phase: 0.2, offset: -5}}]}}}}, {rotor: 2, delta: -10}]",
        "disturbance.torque.z={sum: [0.001, {window: {start: 0, end: 1, value: {sine: {amplitude: 1, omega: 1e308}}}}]}",
    ], "proposed"),
    # the crash paths: each one has its own reason and its own rule for the last logged row
    "crash_tilt": ("hexagon_fault", ["controller.position_z.k=1e12", "duration=5"], "proposed"),
    "crash_mujoco": ("hexagon_fault", ["disturbance.force.x={window: {start: 0.5, value: 1e11}}", "duration=2"],
                     "proposed"),
    "crash_floor": ("hexagon_fault", ["duration=3", "faults.onset=1.0"]
                    + [f"faults.rotor_speed[{i}]={{rotor: {i + 1}, delta: -2000}}" for i in range(4)], "proposed"),
    "crash_pow_overflow": ("hexagon_fault", ["trajectory.speed=1e300", "duration=1"], "proposed"),
    "crash_sine_domain": ("hexagon_fault", ["disturbance.force.x={sine: {amplitude: 1, omega: 1e308}}",
                                            "duration=3"], "proposed"),
    "crash_round_inf": ("hexagon_noise", ["noise.yaw.profile={window: {start: 1.5, value: {sum: [1e308, 1e308]}}}",
                                          "duration=3"], "tsmc"),
    # the effects beyond the paper (docs/model.md), each alone and all together
    "motor_lag": ("hexagon_fault", ["duration=8", "faults.onset=4", "vehicle.motor_tau=0.0333333333333333"],
                  "proposed"),
    "motor_rate_limit": ("hexagon_fault", ["duration=6", "vehicle.motor_tau=0.02", "vehicle.motor_rate_max=20000"],
                         "aibs"),
    "motor_from_hover": ("case0_hexagon_nofault", ["duration=4", "initial.position=[0, 0, 0.5]",
                                                   "vehicle.motor_tau=0.05"], "btsmc"),
    "fault_library": ("hexagon_fault", [
        "duration=12", "faults.onset=2", "vehicle.motor_tau=0.02",
        "faults.rotors=[{rotor: 2, kind: loss_of_effectiveness, k: {sum: [0.3, {window: {start: 5, end: 6, value: 0.5}}]}},"
        " {rotor: 3, kind: stuck, start: 4, end: 5}, {rotor: 3, kind: stuck, start: 4.5, end: 7},"
        " {rotor: 4, kind: speed_offset, start: 3, end: 9, delta: {sine: {amplitude: -80, omega: 2}}},"
        " {rotor: 4, kind: total_loss, start: 10.5, end: 10.52}, {rotor: 1, kind: loss_of_effectiveness, k: 0.0}]"],
        "proposed"),
    "total_loss_crash": ("total_rotor_loss", ["duration=6", "faults.onset=4", "vehicle.motor_tau=0",  # flips at 4.18 s
                                              "vehicle.rotor_inertia=0", "vehicle.rotational_drag=[0, 0, 0]",
                                              "detector.kind=none", "trajectory.altitude=0.5"], "tsmc"),  # as before #24
    "wind_mean": ("hexagon_fault", ["duration=10", "wind.mean=[3, -1, 0.5]"], "btsmc"),
    "wind_turbulence": ("hexagon_fault", ["duration=10", "wind.mean=[2, 2, 0]", "wind.turbulence.intensity=severe",
                                          "sim.control_rate_hz=250"], "proposed"),
    "sensors_noise": ("hexagon_noise", ["duration=8", "sensors.position.std=0.005", "sensors.velocity.bias=[0.02, 0, 0]",
                                        "sensors.attitude.std=0.001", "sensors.body_rates.random_walk=1e-3"], "aibs"),
    "sensors_delay_250hz": ("hexagon_fault", ["duration=6", "sim.control_rate_hz=250", "sensors.delay_steps=2",
                                              "sensors.body_rates.std=0.002"], "tsmc"),
    "all_effects": ("rotor_loss_lag_wind", ["duration=12", "faults.onset=8"], "proposed"),  # flies on
    "all_effects_x_rk4": ("rotor_loss_lag_wind", ["duration=8", "vehicle.layout=x", "sim.integrator=rk4"], "btsmc"),
    # the spinning-flight terms (rotor_effects.py, issue #24), each alone and all three, with lag, wind and faults
    **{f"spin_{name}": ("hexagon_fault", ["duration=8", "faults.onset=4", *terms], kind) for name, terms, kind in [
        ("inertia", ["vehicle.motor_tau=0.0333333333333333", "vehicle.rotor_inertia=3e-6"], "proposed"),
        ("inertia_rate_limit", ["vehicle.motor_tau=0.02", "vehicle.motor_rate_max=20000",
                                "vehicle.rotor_inertia=5e-6"], "aibs"),
        ("rotational_drag", ["vehicle.rotational_drag=[2e-4, 3e-4, 1.2e-3]"], "btsmc"),
        ("rotor_drag", ["vehicle.rotor_drag={k_d: 1.19e-4, k_z: 2.32e-4}", "wind.mean=[2, -1, 0.3]",
                        "wind.turbulence.intensity=moderate"], "proposed"),
        ("all", ["vehicle.motor_tau=0.0333333333333333", "vehicle.rotor_inertia=3e-6",
                 "vehicle.rotational_drag=[1e-4, 1e-4, 1.2e-3]", "vehicle.rotor_drag={k_d: 1.19e-4, k_z: 2.32e-4}",
                 "wind.mean=[1, 1, 0]", "sensors.body_rates.std=0.002"], "proposed"),
        ("all_x_rk4_250hz", ["vehicle.layout=x", "sim.integrator=rk4", "sim.control_rate_hz=250",
                             "vehicle.motor_tau=0.02", "vehicle.rotor_inertia=3e-6",
                             "vehicle.rotational_drag=[0, 0, 1e-3]", "vehicle.rotor_drag={k_d: 1e-4, k_z: 2e-4}",
                             "faults.rotors=[{rotor: 3, kind: loss_of_effectiveness, k: 0.4}]"], "tsmc")]},
    # the fault detector (fdi.RotorFDI, issue #24.3) in C: its six logged values and its decision, with the terms in its
    # moment model (total_rotor_loss) or without them, the ideal rotor or the lag, the "+" rows or the general ones
    "detector_rotor_loss": ("total_rotor_loss", ["duration=14", "faults.onset=12"], "proposed"),  # decides, crashes
    "detector_x_rk4_250hz": ("rotor_loss_lag_wind", ["duration=9", "faults.onset=6", "vehicle.layout=x",
                                                    "sim.integrator=rk4", "sim.control_rate_hz=250",
                                                    "detector={kind: thrust_residual, start: 1.0}"], "btsmc"),
    "detector_ideal_rotor_sensors": ("hexagon_fault", [
        "duration=8", "detector={kind: thrust_residual, start: 1.0, threshold: 0.6}", "sensors.body_rates.std=0.002",
        "sensors.delay_steps=1", "faults.rotors=[{rotor: 3, kind: loss_of_effectiveness, k: 0.7, start: 4}]"], "aibs"),
    # a total loss with every term on: the rotor inertia of a stopped rotor, the spin-up of the others (it crashes)
    "spin_total_loss": ("total_rotor_loss", ["duration=7", "faults.onset=4", "detector.kind=none",
                                             "vehicle.rotor_drag={k_d: 1.19e-4, k_z: 2.32e-4}"], "proposed"),
}


@needs_kernel
@pytest.mark.parametrize("case", [pytest.param(c, marks=test_pinned.shares_flights)  # in the pins' xdist worker
                                  if test_pinned.case_of(SCEN[CASES[c][0]], *CASES[c][1:]) else c for c in sorted(CASES)])
def test_compiled_and_python_loops_fly_the_same_bits(case: str) -> None:
    name, overrides, kind = CASES[case]
    a, b = flights(SCEN[name], overrides, kind)
    assert_identical(a, b)
    if case.startswith("crash_"):
        assert a.crash_time is not None


@needs_kernel
def test_crash_reasons_name_the_failure_by_kind_in_both_loops() -> None:
    """Each numerical failure is reported by kind where Python raises, not as a NaN further down, and in the same
    words from both loops (no CPython or libc message text, which differs between platforms)."""
    reasons = {}
    for case in ("crash_pow_overflow", "crash_sine_domain", "crash_round_inf"):
        a, b = flights(SCEN[CASES[case][0]], CASES[case][1], CASES[case][2])
        assert a.crash_reason == b.crash_reason
        reasons[case] = a.crash_reason
    assert reasons == {
        "crash_pow_overflow": "numerical failure in the control loop: overflow",
        "crash_sine_domain": "numerical failure in the control loop: domain error",
        "crash_round_inf": "numerical failure in the control loop: non-finite to integer",
    }


def test_numeric_errors_are_classified_by_kind() -> None:
    import math

    from qsmc.flightlog import NumericError

    def kind(fn):
        try:
            fn()
        except (ArithmeticError, ValueError) as e:
            return NumericError.of(e)

    assert kind(lambda: 10.0 ** 400) is NumericError.OVERFLOW
    assert kind(lambda: math.sin(math.inf)) is NumericError.DOMAIN
    assert kind(lambda: round(math.inf)) is kind(lambda: round(math.nan)) is NumericError.NONFINITE_INT
    assert kind(lambda: 1.0 / 0.0) is NumericError.ZERO_DIVISION
    assert kind(lambda: int("x")) is None  # not a numerical failure: a user's controller keeps its own message


class Mine(Proposed):
    """A user's variant of a shipped controller: the compiled loop cannot know what it overrides."""

    def record(self) -> None:
        super().record()
        self.telemetry[0] *= 2.0


@needs_kernel
def test_what_the_compiled_loop_does_not_know_flies_in_python() -> None:
    sc = scenario.load(FAULT, ["duration=2"])
    s = sim.setup(sc)
    c = sc.cfg["controller"]
    s.controller = Mine(s.nominal, c["position_xy"], c["position_z"], c["attitude"], c["shaping"])
    log = sim.simulate(s)
    assert (log.loop, log.loop_note) == ("plant", "controller Mine")  # its update in Python, the plant in C
    with pytest.raises(kernel.Unsupported, match="controller Mine"):
        sim.simulate(s, loop="compiled")

    s = sim.setup(sc)
    s.trajectory = lambda t: trajectories.Hexagon()(t)  # a user's trajectory function
    assert sim.simulate(s).loop_note == "trajectory function"


@needs_kernel
def test_qsmc_loop_python_forces_the_python_loop(monkeypatch) -> None:
    monkeypatch.setenv("QSMC_LOOP", "python")
    log = sim.simulate(sim.setup(scenario.load(FAULT, ["duration=0.5"])))
    assert (log.loop, log.loop_note) == ("python", "QSMC_LOOP=python")


_LOOP_OF = ("import hashlib, sys; from qsmc import kernel, scenario, sim; "
            "log = sim.simulate(sim.setup(scenario.load(sys.argv[1], ['duration=0.5']))); "
            "print(log.loop, kernel._kernel.__file__ if kernel._kernel else '-', log.loop_note or '', "
            "hashlib.sha256(log.pos.tobytes() + log.omega_cmd.tobytes()).hexdigest(), sep='|')")


def _loop_in_a_fresh_process(tmp_path, **env):
    """(loop, the compiled loop's file or '-', the loop note, a digest of the flight) of a 0.5 s flight."""
    done = subprocess.run([sys.executable, "-c", _LOOP_OF, str(FAULT)], capture_output=True, text=True, timeout=300,
                          env={**os.environ, "QSMC_CACHE_DIR": str(tmp_path / "cache"), **env}, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    return done.stdout.strip().split("|")


@needs_kernel
@pytest.mark.slow
def test_a_kernel_not_built_for_this_mujoco_is_compiled_for_it_once(tmp_path) -> None:
    """The installed extension is used only if it matches the running MuJoCo; else _kernel.c is compiled against the
    running MuJoCo's headers into the cache (here forced: QSMC_KERNEL_BUILD=always), and flies the same bits."""
    loop, path, note, digest = _loop_in_a_fresh_process(tmp_path, QSMC_KERNEL_BUILD="always")
    assert loop == "compiled" and path.startswith(str(tmp_path / "cache")), (loop, path, note)
    built = sorted((tmp_path / "cache").iterdir())
    assert [p.name.startswith(f"_kernel-mj{mujoco.mj_version()}-") for p in built] == [True]
    mtime = built[0].stat().st_mtime_ns
    assert _loop_in_a_fresh_process(tmp_path, QSMC_KERNEL_BUILD="always") == [loop, path, note, digest]  # cached
    assert built[0].stat().st_mtime_ns == mtime
    here = sim.simulate(sim.setup(scenario.load(FAULT, ["duration=0.5"])))  # the installed extension
    assert here.loop == "compiled" and kernel._kernel.__file__ != path
    assert digest == hashlib.sha256(here.pos.tobytes() + here.omega_cmd.tobytes()).hexdigest()


@needs_kernel
def test_without_a_working_compiler_a_kernel_for_another_mujoco_flies_python_and_says_why(tmp_path) -> None:
    loop, path, note, _ = _loop_in_a_fresh_process(tmp_path, QSMC_KERNEL_BUILD="always", CC="/bin/false")
    assert (loop, path) == ("python", "-")
    assert "building it for this MuJoCo failed: /bin/false failed" in note
    assert not (tmp_path / "cache").exists() or not any(p.suffix == ".so" for p in (tmp_path / "cache").iterdir())


@needs_kernel
def test_telemetry_picks_follow_record() -> None:
    s = sim.setup(scenario.load(FAULT))
    picks = kernel._telemetry_picks(s.controller)
    names = [f"{kernel._SLOTS[slot]}.{type(getattr(s.controller, kernel._SLOTS[slot])).STATE[i]}"
             for slot, i in picks]
    assert names == ["px.s", "py.s", "pz.s", "px.nu", "py.nu", "ax.s", "ay.s", "az.s", "ax.nu", "ay.nu", "az.nu",
                     "ax.eta", "ay.eta", "az.eta"]


@needs_kernel
def test_a_mujoco_fatal_error_is_the_same_exception_in_both_loops(tmp_path, monkeypatch) -> None:
    """mju_error inside mj_step: the Python bindings raise FatalError; the compiled loop must not exit the process."""
    import mujoco

    monkeypatch.chdir(tmp_path)  # MuJoCo's own handlers (the direct mj_step below) write MUJOCO_LOG.TXT here

    # mj_step's own check of the integrator: mju_error("invalid integrator") in every MuJoCo release (an arena too
    # small for the first contact stopped failing in MuJoCo 4.2)
    small = mujoco.MjSpec.from_file(str(ROOT / "models" / "scene.xml")).compile()
    small.opt.integrator = 99
    sc = scenario.load(FAULT, ["duration=1"])
    messages = []
    for loop in ("python", "compiled"):
        s = sim.setup(sc)
        s.model = small
        with pytest.raises(mujoco.FatalError) as e:
            sim.simulate(s, loop=loop)
        messages.append(str(e.value))
    assert messages[0] == messages[1] and "invalid integrator" in messages[0]
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()  # qsmc's flights report, MuJoCo writes nothing
    with pytest.raises(mujoco.FatalError):  # the bindings' own error hook is back in place
        mujoco.mj_step(small, mujoco.MjData(small))
    assert sim.simulate(sim.setup(sc)).loop == "compiled"


# --------------------------------------------------------------------------- what the compiled loop knows (issue 9.6)
class StuckRotor(RotorFaults):
    """Rotor 2 stuck at 400 rad/s after the onset: a fault the compiled loop does not know."""

    def apply(self, t, omega_cmd):
        out = super().apply(t, omega_cmd)
        if t > self.onset:
            out[1] = 400.0
        return out


class Gust(Disturbance):
    """The scenario's disturbance plus a 5 N gust along x from t = 1 s."""

    def __call__(self, t):
        fx, *rest = super().__call__(t)
        return (fx + (5.0 if t >= 1.0 else 0.0), *rest)


@needs_kernel
def test_a_stuck_rotor_subclass_flies_its_own_physics_in_both_loops() -> None:
    def fly(loop):
        s = sim.setup(scenario.load(FAULT, ["duration=6", "faults.onset=1"]))
        s.faults = StuckRotor(s.faults.onset, s.faults.delta, s.faults.omega_max)
        return sim.simulate(s, loop=loop)

    auto, python = fly("auto"), fly("python")
    assert python.crash_reason == "tilt over 80 degrees"  # what this fault does to the vehicle
    assert (auto.loop, auto.loop_note) == ("python", "faults StuckRotor")
    for name in FlightLog.SERIES:
        assert getattr(auto, name)[: auto.n].tobytes() == getattr(python, name)[: python.n].tobytes(), name
    assert (auto.n, auto.crash_time, auto.crash_reason) == (python.n, python.crash_time, python.crash_reason)
    with pytest.raises(kernel.Unsupported, match="faults StuckRotor"):
        fly("compiled")


@needs_kernel
def test_a_gust_disturbance_subclass_is_not_ignored() -> None:
    sc = scenario.load(FAULT, ["duration=3"])
    plain = sim.simulate(sim.setup(sc))
    s = sim.setup(sc)
    s.disturbance = Gust(s.disturbance.force, s.disturbance.torque)
    gust = sim.simulate(s)
    assert plain.loop == "compiled" and (gust.loop, gust.loop_note) == ("python", "disturbance Gust")
    n = plain.t.searchsorted(2.0)
    assert gust.pos[n, 0] - plain.pos[n, 0] > 0.5 * 5.0 / 0.4 * 0.5 ** 2 * 0.5  # 5 N on 0.44 kg for ~1 s moves it


@needs_kernel
def test_a_field_the_kernel_does_not_encode_sends_the_flight_to_python() -> None:
    """The run-time tripwire: an instance of a known class with an attribute the kernel does not read."""
    sc = scenario.load(FAULT, ["duration=0.2"])
    for part, attr in [("faults", None), ("disturbance", None), ("allocator", None), ("noise", None),
                       ("controller", None), ("controller", "px"), ("trajectory", None)]:
        s = sim.setup(scenario.load(ROOT / "scenarios" / "hexagon_noise.yaml", ["duration=0.2"])) \
            if part == "noise" else sim.setup(sc)
        obj = getattr(s, part) if attr is None else getattr(getattr(s, part), attr)
        if attr is None and part in ("allocator", "noise"):  # __slots__: the class itself has to grow the field
            continue
        if part == "controller" and attr == "px":  # a law's __slots__ are PARAMS + STATE: no stray field is possible
            assert not hasattr(obj, "__dict__")
            continue
        obj.stuck_rotor = 2
        log = sim.simulate(s)
        assert log.loop == ("plant" if part == "controller" else "python")  # a controller: Python's, on the C plant
        assert log.loop_note.endswith("has stuck_rotor, which the compiled loop does not know")


def _instances(s) -> list[object]:
    """Every object of a flight's setup that the compiled loop encodes (the plant parts, profiles, controller, ...)."""
    out, todo = [], [s.faults, s.disturbance, s.allocator, s.plant, s.trajectory, s.controller]
    if s.noise is not None:
        todo.append(s.noise)
    while todo:
        obj = todo.pop()
        out.append(obj)
        for name in kernel.fields_of(obj):
            v = getattr(obj, name)
            for x in (v if isinstance(v, tuple) else (v,)):
                if type(x) in kernel.ENCODED or hasattr(type(x), "LAW_ID"):
                    todo.append(x)
    return out


def _declared_fields(cls: type) -> set[str]:
    """What a class declares it holds: its dataclass fields or the __slots__ of its own and its bases."""
    import dataclasses

    if dataclasses.is_dataclass(cls):
        return {f.name for f in dataclasses.fields(cls)}
    return {n for c in cls.__mro__ for n in getattr(c, "__slots__", ())}


def test_tripwire_every_plant_class_field_is_one_the_kernel_encodes() -> None:
    """Fails when RotorFaults, Disturbance, AttitudeNoise, Allocator, a profile, a trajectory, the reference shaping
    or the vehicle gains a field that kernel.ENCODED does not list (then _kernel.c has to learn it too)."""
    for cls, known in kernel.ENCODED.items():
        declared = _declared_fields(cls)
        assert declared == set(known), f"{cls.__name__}: declares {sorted(declared)}, the kernel knows {sorted(known)}"
    import dataclasses

    assert {f.name for f in dataclasses.fields(sim.Setup)} == set(kernel.SETUP_FIELDS)
    seen = set()
    for path in SCEN.values():
        for kind in (c.name for c in kernel.compiled_controllers()):
            s = sim.setup(scenario.for_controller(scenario.load(path), kind))
            for obj in _instances(s):
                cls = type(obj)
                seen.add(cls)
                if hasattr(cls, "LAW_ID"):
                    known = cls.PARAMS + cls.STATE
                elif isinstance(obj, Cascade):
                    known = kernel.CASCADE_FIELDS + Cascade.AXES
                else:
                    known = kernel.ENCODED[cls]
                assert kernel.fields_of(obj) == set(known), cls.__name__
    from qsmc.plant import Allocator, VehicleParams
    from qsmc.profiles import Constant, Sine, Sum
    from qsmc.sensors import AttitudeNoise

    assert {RotorFaults, Disturbance, AttitudeNoise, Allocator, VehicleParams, Constant, Sine, Sum} <= seen


def test_tripwire_every_axis_law_and_controller_declares_its_layout() -> None:
    """Each compiled law declares LAW_ID, PARAMS and STATE, and holds exactly those; each compiled controller
    declares its LAWS, and the laws it builds are those."""
    laws = kernel.compiled_laws()
    assert sorted(law.LAW_ID for law in laws) == list(range(len(laws)))  # unique ids, none missing
    for law in laws:
        assert set(law.__slots__) == set(law.PARAMS + law.STATE) and not set(law.PARAMS) & set(law.STATE)
    ctrls = kernel.compiled_controllers()
    assert set(registry.paper_names()) <= {c.name for c in ctrls} <= set(registry.builtin_names())
    for c in ctrls:
        s = sim.setup(scenario.for_controller(scenario.load(FAULT), c.name))
        assert type(s.controller) is c
        assert tuple(type(getattr(s.controller, a)) for a in Cascade.AXES) == c.LAWS
        assert kernel.fields_of(s.controller) == set(kernel.CASCADE_FIELDS + Cascade.AXES)


# --------------------------------------------------------------------------- the layout comes from declarations (14.3)
def test_the_generated_layout_header_is_fresh() -> None:
    assert kernel.HEADER.read_text() == kernel.layout_header(), "run: python -m qsmc.kernel --write-header"


def test_every_declared_index_is_used_by_the_c_side() -> None:
    """A law parameter or state, a log column, an exit or error code that _kernel.c never names is a part the
    compiled loop ignores: add it to _kernel.c, or drop the declaration."""
    import re

    source = (ROOT / "qsmc" / "_kernel.c").read_text()
    header = kernel.layout_header()
    names = re.findall(r"^#define (\w+) ", header, re.M)
    unused = [n for n in names if n not in ("QSMC_KERNEL_LAYOUT_H", "QSMC_LAYOUT", "QSMC_PARAMS", "ERR_NONE")
              and not re.search(rf"\b{n}\b", source)]
    assert not unused, unused
    assert not re.search(r"\b[ps]t?\[\d+\]", source.split("control laws", 1)[1].split("the flight */", 1)[0])
    params = set(re.findall(r"P->(\w+)|F->P\.(\w+)", source))
    used = {a or b for a, b in params}
    unread = set(kernel.PARAMS) - used
    assert unread <= {"axes_off", "tel_n", "tel_off", "yaw0", "n_steps"}, unread


@needs_kernel
def test_a_kernel_built_from_another_layout_is_not_used(monkeypatch, tmp_path) -> None:
    """Declarations changed but the header not regenerated: neither the installed extension nor one compiled now from
    the stale header matches; the Python loop flies and the note says how to mend it."""
    monkeypatch.setenv("QSMC_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(kernel, "layout_digest", lambda: "0" * 16)
    monkeypatch.setattr(kernel, "layout_header", lambda: "/* declarations changed */")
    module, why = kernel._load()
    assert module is None
    assert "another layout" in why and "--write-header" in why
    monkeypatch.setattr(kernel, "_kernel", None)
    monkeypatch.setattr(kernel, "_IMPORT_ERROR", why)
    log = sim.simulate(sim.setup(scenario.load(FAULT, ["duration=0.5"])))
    assert log.loop == "python" and "--write-header" in log.loop_note


def test_crash_kinds_are_one_enum_for_both_loops() -> None:
    from qsmc.flightlog import ExitStatus

    header = kernel.layout_header()
    for e in ExitStatus:
        assert f"#define EXIT_{e.name} {e.value}\n" in header
    assert kernel.FATAL not in {e.value for e in ExitStatus}


# --------------------------------------------------------------------------- the applied disturbance is logged (9.8)
@pytest.mark.parametrize("loop", ["compiled", "python"])
def test_the_applied_disturbance_and_drag_are_logged(loop) -> None:
    if loop == "compiled" and kernel.unavailable() is not None:
        pytest.skip(kernel.unavailable())
    sc = scenario.load(FAULT, ["duration=2", "disturbance.torque.z={window: {start: 0.5, value: 0.002}}"])
    s = sim.setup(sc)
    log = sim.simulate(s, loop=loop)
    assert log.loop == loop
    n = log.n
    force = [[p(t) for p in s.disturbance.force] for t in log.t[:n]]
    torque = [[p(t) for p in s.disturbance.torque] for t in log.t[:n]]
    assert log.dist_force[:n].tolist() == force  # world frame, N: Table 3's sine in x and y
    assert log.dist_torque[:n].tolist() == torque  # body frame, N m, as prescribed
    assert log.dist_force[:n, 0].any() and log.dist_torque[:n, 2].any()
    assert (log.drag_force[:n] == -s.plant.c_f * log.vel[:n]).all() and log.drag_force[:n].any()


def test_telemetry_is_declared_once_and_record_logs_it() -> None:
    """TELEMETRY gives the names, the values record() writes (Python loop) and the compiled loop's picks."""
    for c in kernel.compiled_controllers():
        ctrl = sim.setup(scenario.for_controller(scenario.load(FAULT), c.name)).controller
        assert ctrl.telemetry_names == tuple(c.TELEMETRY) and len(ctrl.telemetry) == len(c.TELEMETRY)
        for k, slot in enumerate(Cascade.AXES):
            axis = getattr(ctrl, slot)
            for i, name in enumerate(type(axis).STATE):
                setattr(axis, name, float(100 * k + i))
        ctrl.record()
        assert ctrl.telemetry == [float(100 * slot + i) for slot, i in kernel._telemetry_picks(ctrl)]
        assert ctrl.telemetry == [float(100 * Cascade.AXES.index(p.split(".")[0])
                                        + type(getattr(ctrl, p.split(".")[0])).STATE.index(p.split(".")[1]))
                                  for p in c.TELEMETRY.values()]


# The effects beyond the paper: _kernel.c encodes them all (parity cases above). A loop that does not know one
# must refuse the flight, naming it, and "auto" flies it in the Python loop: never one flown while ignored.
EFFECT_SETS = {
    "motors": ["vehicle.motor_tau=0.03"],
    "rotor_faults": ["faults.rotors=[{rotor: 2, kind: stuck, start: 1}]"],
    "wind": ["wind.mean=[2, 0, 0]"],
    "sensors": ["sensors.delay_steps=1"],
    "rotor_effects": ["vehicle.rotational_drag=[0, 0, 1e-3]"],
    "detector": ["detector.kind=thrust_residual"],
}


@needs_kernel
@pytest.mark.parametrize("case", sorted(EFFECT_SETS))
def test_an_effect_the_compiled_loop_does_not_know_is_refused(case: str, monkeypatch) -> None:
    sc = scenario.load(FAULT, ["duration=0.5", *EFFECT_SETS[case]])
    assert sim.setup(sc).effects == (case,)
    assert sim.simulate(sim.setup(sc)).loop == "compiled"
    monkeypatch.setattr(kernel, "_EFFECTS", kernel._EFFECTS - {case})
    with pytest.raises(kernel.Unsupported, match="not in the compiled loop"):
        sim.simulate(sim.setup(sc), loop="compiled")
    log = sim.simulate(sim.setup(sc))
    assert log.loop == "python" and kernel._EFFECT_NAMES[case] in log.loop_note


@needs_kernel
def test_the_effects_columns_are_the_python_ones_in_the_compiled_loop() -> None:
    a, b = flights(SCEN["rotor_loss_lag_wind"], ["duration=3"])
    for name in FlightLog.OPTIONAL_SERIES:
        x, y = getattr(a, name), getattr(b, name)
        assert x is not None and x[: a.n].tobytes() == y[: b.n].tobytes(), name


def test_every_setup_field_is_known_to_the_compiled_loop() -> None:
    """A new Setup field is either read by kernel._encode or declared an effect (which it then refuses)."""
    import dataclasses

    encoded = {"model", "nominal", "plant", "allocator", "controller", "trajectory", "faults", "disturbance",
               "noise", "duration", "control_every", "initial"}
    fields = {f.name for f in dataclasses.fields(sim.Setup)}
    assert fields == encoded | set(sim.EFFECTS)
    assert set(kernel._EFFECT_NAMES) == set(sim.EFFECTS)


def test_the_timer_hook_is_off_while_flying_and_restored_after(monkeypatch) -> None:
    """The bindings' mjcb_time reads the clock about 16 times per mj_step and only feeds mjData.timer: the compiled
    loop turns it off while it flies (a tenth of its time) and puts back whatever was set."""
    import ctypes

    import mujoco

    hook = ctypes.c_void_p.from_address(kernel._mujoco_addresses()[3])
    before = hook.value
    assert before, "the Python bindings no longer set mjcb_time: the loop has nothing to turn off"
    made = []
    real = mujoco.MjData
    monkeypatch.setattr(mujoco, "MjData", lambda m: made.append(real(m)) or made[-1])
    log = sim.simulate(sim.setup(scenario.load(FAULT, ["duration=0.5"])))
    monkeypatch.undo()
    step = made[0].timer[mujoco.mjtTimer.mjTIMER_STEP]
    assert log.loop == "compiled" and step.number == 500 and step.duration == 0.0  # counted, never timed
    assert hook.value == before  # and the bindings' own stepping is timed again:
    s = sim.setup(scenario.load(FAULT))
    data = mujoco.MjData(s.model)
    mujoco.mj_step(s.model, data)
    assert data.timer[mujoco.mjtTimer.mjTIMER_STEP].duration > 0.0


# --------------------------------------------------------------------------- the detector in C (issue #24.3)
@needs_kernel
@pytest.mark.parametrize("case", ["detector_rotor_loss", "detector_x_rk4_250hz", "detector_ideal_rotor_sensors"])
def test_the_detector_decides_at_the_same_instant_in_both_loops(case: str) -> None:
    """Not only the same bits: the decision is there to compare (it fires, names the lost rotor, after the onset)."""
    name, overrides, kind = CASES[case]
    a, b = flights(SCEN[name], overrides, kind)
    assert_identical(a, b)
    i = a.telemetry_names.index("fdi_detected")
    fired = np.flatnonzero(a.telemetry[: a.n, i])
    assert len(fired) and fired[0] == np.flatnonzero(b.telemetry[: b.n, i])[0]
    onset = sim.setup(scenario.load(SCEN[name], overrides)).fault_onset
    assert onset < a.t[fired[0]] < onset + 0.5  # (a parity check: the detector's delays are test_fdi's claims)
    lost = {"detector_rotor_loss": 2, "detector_x_rk4_250hz": None, "detector_ideal_rotor_sensors": 3}[case]
    if lost is not None:
        assert a.telemetry[fired[0], i - 1] == lost


def test_tripwire_the_detector_holds_the_fields_the_kernel_knows() -> None:
    """fdi.RotorFDI grows a field: the compiled loop refuses the detector (flies in Python) until kernel.py encodes it."""
    s = sim.setup(scenario.load(SCEN["total_rotor_loss"], ["duration=1"]))
    assert kernel.fields_of(s.detector) == set(kernel.DETECTOR_FIELDS)
