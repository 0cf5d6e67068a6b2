"""The compiled plant with a Python controller (qsmc/plantloop.py, issue #22.6): the kernel flies the plant and
pauses for the controller's update at each control step. Every logged bit is the Python loop's, for built-in
controllers flown as Python, a plug-in, a subclass of a built-in, per-rotor outputs, an own allocator, extra inputs,
commands of numpy floats, and every way a flight ends; the reason line says which loop flew."""

import math

import numpy as np
import pytest

from qsmc import kernel, plantloop, scenario, sim
from qsmc.controllers import controller_template, registry
from tests import test_controller_interface as ci
from tests.test_kernel import CASES, SCEN, FlightLog, Mine

needs_kernel = pytest.mark.skipif(kernel.unavailable() is not None, reason=str(kernel.unavailable()))
pytestmark = needs_kernel


def assert_identical(a: FlightLog, b: FlightLog) -> None:
    assert (a.loop, b.loop) == ("plant", "python"), (a.loop, a.loop_note, b.loop_note)
    assert (a.n, a.crash_time, a.crash_reason) == (b.n, b.crash_time, b.crash_reason)
    assert a.telemetry_names == b.telemetry_names
    for name in FlightLog.SERIES + FlightLog.OPTIONAL_SERIES:
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None), name
        if x is not None:
            x, y = np.ascontiguousarray(x[: a.n]), np.ascontiguousarray(y[: b.n])
            assert x.shape == y.shape and x.tobytes() == y.tobytes(), name


def both(sc, make=None, loop="plant") -> tuple[FlightLog, FlightLog]:
    """The same flight on the compiled plant (the controller in Python) and in the Python loop."""
    fly = lambda lp: sim.simulate(sim.setup(sc, make() if make else None), loop=lp)  # noqa: E731
    return fly(loop), fly("python")


# test_kernel's parity cases, shortened, with the built-in controller flown as a Python controller (loop="plant")
PLANT_CASES = {
    "hexagon_fault_proposed": ("hexagon_fault", ["duration=6", "faults.onset=3"], "proposed"),
    "noise_aibs_250hz": ("hexagon_noise", ["duration=5", "sim.control_rate_hz=250"], "aibs"),
    "spiral_btsmc_rk4": ("spiral_fault", ["duration=4", "sim.integrator=rk4", "faults.onset=2"], "btsmc"),
    "waypoints_tsmc": (*CASES["waypoints_tsmc"][:1], CASES["waypoints_tsmc"][1][:1] + ["duration=5"], "tsmc"),
    "nested_profiles": CASES["nested_profiles"][:1] + (CASES["nested_profiles"][1][1:] + ["duration=6"], "proposed"),
    "motor_lag": ("hexagon_fault", ["duration=5", "faults.onset=2", "vehicle.motor_tau=0.0333333333333333"],
                  "proposed"),
    "fault_library": CASES["fault_library"],
    "total_loss_crash": CASES["total_loss_crash"],
    "wind_turbulence": ("hexagon_fault", ["duration=5", "wind.mean=[2, 2, 0]", "wind.turbulence.intensity=severe",
                                          "sim.control_rate_hz=250"], "proposed"),
    "sensors_noise": ("hexagon_noise", CASES["sensors_noise"][1][1:] + ["duration=4"], "aibs"),
    "sensors_delay_250hz": CASES["sensors_delay_250hz"],
    "all_effects": ("rotor_loss_lag_wind", ["duration=10", "faults.onset=6"], "proposed"),
    "spin_all": CASES["spin_all"][:1] + (CASES["spin_all"][1][1:] + ["duration=6"], "aibs"),
    "spin_all_x_rk4_250hz": CASES["spin_all_x_rk4_250hz"],
    "spin_total_loss": CASES["spin_total_loss"],
    "detector_x_rk4_250hz": CASES["detector_x_rk4_250hz"],
    "detector_ideal_rotor_sensors": CASES["detector_ideal_rotor_sensors"],
    "crash_tilt": CASES["crash_tilt"],
    "crash_mujoco": CASES["crash_mujoco"],
    "crash_floor": CASES["crash_floor"],
    "crash_pow_overflow": CASES["crash_pow_overflow"],  # raised in the Python controller's update
    "crash_sine_domain": CASES["crash_sine_domain"],  # raised in the plant (the C side)
    "crash_round_inf": CASES["crash_round_inf"],
}


@pytest.mark.parametrize("case", sorted(PLANT_CASES))
def test_a_python_controller_on_the_compiled_plant_flies_the_python_loops_bits(case: str) -> None:
    name, overrides, kind = PLANT_CASES[case]
    sc = scenario.for_controller(scenario.load(SCEN[name], overrides), kind)
    a, b = both(sc)
    assert_identical(a, b)
    if case.startswith("crash_"):
        assert a.crash_time is not None
    assert a.loop_note == 'a Python controller on the compiled plant (loop="plant")'


@pytest.fixture
def template():
    registry.register(controller_template.ENTRY)
    yield "template"
    registry.unregister("template")


def test_a_plugin_flies_the_compiled_plant_by_default_and_says_so(template: str) -> None:
    sc = scenario.for_controller(scenario.load(SCEN["rotor_loss_lag_wind"], ["duration=6", "faults.onset=3"]),
                                 template)
    a = sim.simulate(sim.setup(sc))  # loop="auto"
    b = sim.simulate(sim.setup(sc), loop="python")
    assert_identical(a, b)
    assert a.loop_note == "controller TemplateController"
    assert sim.loop_of(sc) == ("plant", "controller TemplateController") and sim.python_loop_reason(sc) == a.loop_note
    assert sim.loop_text(a.loop, a.loop_note) == "compiled plant, Python controller (controller TemplateController)"
    with pytest.raises(kernel.Unsupported, match="controller TemplateController"):
        sim.simulate(sim.setup(sc), loop="compiled")


def test_a_subclass_of_a_builtin_flies_the_compiled_plant() -> None:
    sc = scenario.load(SCEN["hexagon_fault"], ["duration=3", "faults.onset=1"])
    c = sc.cfg["controller"]

    def make():
        nominal = sim.vehicle_params(sc.cfg)[0]
        return Mine(nominal, c["position_xy"], c["position_z"], c["attitude"], c["shaping"])

    a, b = both(sc, make, loop="auto")
    assert_identical(a, b)
    assert a.loop_note == "controller Mine"


@pytest.mark.parametrize("make", [ci.Thrusts, ci.Speeds], ids=["thrusts_with_inputs", "speeds"])
def test_per_rotor_controllers_fly_the_compiled_plant(make) -> None:
    sc = scenario.loads(ci.HOVER + "vehicle: {motor_tau: 0.03}\nsensors: {attitude: {std: 0.002}}\n", "hover.yaml")
    a, b = both(sc, make, loop="auto")
    assert_identical(a, b)
    assert "extended interface" in a.loop_note


def test_an_own_allocator_and_numpy_commands_fly_the_compiled_plant() -> None:
    calls = []

    class Own(ci.Speeds):
        OUTPUT = "wrench"

        def update(self, t, meas, ref, dt):
            return tuple(np.float64(v) for v in ci._wrench(meas, ref))  # not floats: Python allocates them

        def make_allocator(self, default):
            class Wrapped:
                def allocate(self, *w):
                    calls.append(w)
                    return default.allocate(*w)

                def wrench(self, u):
                    return default.wrench(u)
            return Wrapped()

    sc = scenario.loads(ci.HOVER, "hover.yaml")
    a, b = both(sc, Own, loop="auto")
    assert_identical(a, b)
    assert len(calls) == 2 * a.n  # both flights allocated through it, once per control step


def test_a_numpy_command_is_allocated_in_python_with_the_same_bits(template: str) -> None:
    class NumpyTemplate(controller_template.TemplateController):
        def update(self, t, meas, ref, dt):
            return [np.float64(v) for v in super().update(t, meas, ref, dt)]

    sc = scenario.for_controller(scenario.load(SCEN["hexagon_fault"], ["duration=2"]), template)
    nominal = sim.vehicle_params(sc.cfg)[0]
    c = sc.cfg["controller"]
    a, b = both(sc, lambda: NumpyTemplate(nominal, c["position"], c["attitude"]), loop="auto")
    assert_identical(a, b)


def test_an_exception_of_the_controller_ends_the_flight_as_in_the_python_loop() -> None:
    class Fails(ci.Speeds):
        def update(self, t, meas, ref, dt):
            if t >= 0.5:
                return (math.sqrt(-1.0),) * 4  # a math domain error inside the controller
            return super().update(t, meas, ref, dt)

    a, b = both(scenario.loads(ci.HOVER, "hover.yaml"), Fails, loop="auto")
    assert_identical(a, b)
    assert a.crash_reason == "numerical failure in the control loop: domain error" and abs(a.crash_time - 0.5) < 1e-9

    class Raises(ci.Speeds):
        def update(self, t, meas, ref, dt):
            if t >= 0.2:
                raise KeyError("a bug of the controller")
            return super().update(t, meas, ref, dt)

    with pytest.raises(KeyError):
        sim.simulate(sim.setup(scenario.loads(ci.HOVER, "hover.yaml"), Raises()))


def test_a_flight_whose_plant_c_does_not_know_flies_the_python_loop_and_says_why(template: str, monkeypatch) -> None:
    monkeypatch.setattr(kernel, "_EFFECTS", kernel._EFFECTS - {"detector"})  # as before #24 was in C
    sc = scenario.for_controller(scenario.load(SCEN["total_rotor_loss"], ["duration=0.5"]), template)
    log = sim.simulate(sim.setup(sc))
    assert log.loop == "python" and "not in the compiled loop yet" in log.loop_note
    assert sim.loop_of(sc) == ("python", log.loop_note)
    with pytest.raises(kernel.Unsupported):
        sim.simulate(sim.setup(sc), loop="plant")


def test_the_progress_line_and_chunks_on_the_compiled_plant(template: str) -> None:
    sc = scenario.for_controller(scenario.load(SCEN["hexagon_fault"], ["duration=2"]), template)
    seen, chunks = [], []
    a = sim.simulate(sim.setup(sc), progress=seen.append, on_chunk=lambda c: chunks.append(c.n), chunk=700)
    b = sim.simulate(sim.setup(sc), loop="python")
    assert_identical(a, b)
    assert len(seen) >= 100 and seen == sorted(seen) and sum(chunks) == a.n and max(chunks) == 700


def test_plant_steps_pause_before_each_update_with_the_controllers_inputs(template: str) -> None:
    """With pauses, plantloop.plant_steps yields what pyloop.flight_steps yields: (t, meas, ref) per control step."""
    import mujoco

    from qsmc.flightlog import ROW_WIDTH
    from qsmc.logstore import Rows
    from qsmc.plant import BODY

    sc = scenario.for_controller(scenario.load(SCEN["hexagon_noise"], ["duration=0.5", "sim.control_rate_hz=250"]),
                                 template)
    got = []
    for steps in (plantloop.plant_steps, None):
        s = sim.setup(sc)
        data = mujoco.MjData(s.model)
        body = mujoco.mj_name2id(s.model, mujoco.mjtObj.mjOBJ_BODY, BODY)
        n = int(round(s.duration / s.model.opt.timestep))
        width = ROW_WIDTH + len(s.telemetry_names)
        out = Rows(n, width, keep="none")
        if steps is None:
            gen = sim.flight_steps(s, data, body, None, sim.TAKEOFF_HEIGHT, out, pauses=True)
        else:
            gen = steps(s, data, body, width, sim.TAKEOFF_HEIGHT, math.cos(sim.MAX_TILT_CRASH), None, out, pauses=True)
        got.append([(t, m, r, data.time, tuple(data.qpos)) for t, m, r in gen])
    assert len(got[0]) == 125 and got[0] == got[1]


# --------------------------------------------------------------------------- qsmc's action controller, in C
@pytest.mark.parametrize("space", ["rates", "rotors"])
def test_the_action_controller_runs_in_c_with_the_python_loops_bits(space: str) -> None:
    """policy.ActionController (the environments' controller) with its update in C (kernel.action_hold): an action
    that changes at each control step (set at each pause), through wind, sensors and a fault."""
    from qsmc.controllers import policy

    sc = scenario.load(SCEN["hover_loe"], ["duration=2", "faults.onset=0.5", "faults.rotors[0].k=0.3",
                                           "wind.mean=[1, 0, 0]", "sensors.body_rates.std=0.01"])
    actions = [[0.065 + 0.02 * math.sin(0.01 * k), 0.02 * math.sin(0.003 * k), -0.01 * math.cos(0.002 * k),
                0.005 * (k % 7 - 3)] for k in range(2001)]

    def fly(loop: str) -> FlightLog:
        """An agent's loop: at each pause the action of this control step (the environments' way)."""
        import mujoco

        from qsmc.flightlog import EXTRA_WIDTH, ROW_WIDTH
        from qsmc.logstore import Rows
        from qsmc.plant import BODY

        s = sim.setup(sc, policy.ActionController(sim.vehicle_params(sc.cfg)[0], space))
        ctrl = s.controller
        data = mujoco.MjData(s.model)
        body = mujoco.mj_name2id(s.model, mujoco.mjtObj.mjOBJ_BODY, BODY)
        width = ROW_WIDTH + len(s.telemetry_names) + (EXTRA_WIDTH if s.effects else 0)
        out = Rows(2000, width)
        if loop == "plant":
            steps = plantloop.plant_steps(s, data, body, width, sim.TAKEOFF_HEIGHT, math.cos(sim.MAX_TILT_CRASH),
                                          None, out, pauses=True, hold=1)
        else:
            steps = sim.flight_steps(s, data, body, None, sim.TAKEOFF_HEIGHT, out, pauses=True)
        n = 0
        try:
            while True:
                next(steps)
                ctrl.action = actions[n]
                n += 1
        except StopIteration as end:
            rows, crash = end.value
        reason = None if crash is None else sim._crash_reason(crash[1], crash[2], [])
        log = sim._to_log(rows, ctrl, s, None if crash is None else crash[0], reason, s.model)
        log.loop = loop
        return log

    a, b = fly("plant"), fly("python")
    assert_identical(a, b)
    assert a.n > 1000 and a.telemetry[7].tolist() == actions[7]  # it flew, and on the actions set at the pauses


@pytest.mark.parametrize("rate", [None, 100.0])
def test_an_onnx_policy_flies_the_compiled_plant_its_action_controller_in_c(tmp_path, rate) -> None:
    from tests.test_envs import linear_policy

    p = linear_policy(tmp_path / "p.onnx", rate_hz=rate)  # None: it acts at every control step
    sc = scenario.load(SCEN["hover_loe"], ["duration=2", "faults.onset=0.5", "faults.rotors[0].k=0.3",
                                           "controller.kind=policy", f"controller.path={p}"])
    a, b = both(sc, loop="auto")
    assert_identical(a, b)
    assert a.loop_note.startswith("controller PolicyController") and a.crash_time is None


# --------------------------------------------------------------------------- ftc and relaxed hover (issue #24)
def _switch(log: FlightLog) -> tuple[int, int]:
    """The rows at which the detector fired and at which ftc switched to relaxed hover (-1: never)."""
    first = lambda v: int(np.flatnonzero(v)[0]) if v.any() else -1  # noqa: E731
    names = log.telemetry_names
    return (first(log.telemetry[: log.n, names.index("fdi_detected")]),
            first(log.telemetry[: log.n, names.index("ftc_mode")]) if "ftc_mode" in names else -1)


@pytest.mark.parametrize("kind, overrides", [
    ("ftc", ["duration=14", "faults.onset=12"]),  # the detector and the terms in C, ftc's update in Python
    ("ftc", ["duration=9", "faults.onset=6", "faults.rotors=[{rotor: 4, kind: total_loss}]", "wind.mean=[1, 0, 0]",
             "sensors.body_rates.std=0.002"]),
    ("relaxed_hover", ["duration=4", "initial.position=[0, 0, 1]", "faults.onset=1", "detector.start=0.5",
                       "trajectory={kind: waypoints, waypoints: [{t: 0, pos: [0, 0, 1]}]}"]),
], ids=["ftc_rotor2", "ftc_rotor4_wind_sensors", "relaxed_hover"])
def test_ftc_and_relaxed_hover_fly_the_compiled_plant_with_the_python_loops_bits(kind, overrides) -> None:
    sc = scenario.for_controller(scenario.load(SCEN["total_rotor_loss"], overrides), kind)
    a, b = both(sc, loop="auto")
    assert_identical(a, b)
    assert a.loop_note.startswith("controller ") and "extended interface" in a.loop_note
    assert sim.loop_of(sc) == ("plant", a.loop_note)
    detected, switched = _switch(a)
    assert (detected, switched) == _switch(b)
    onset = sim.setup(sc).fault_onset
    assert detected > 0 and onset < a.t[detected] < onset + 0.1  # it fired, after the loss
    if kind == "ftc":  # it switched in the same step: the estimate reached the controller at that pause
        assert switched == detected and a.crash_time is None


def test_the_estimate_the_controller_gets_is_the_python_loops() -> None:
    """The FaultEstimate handed at each pause equals the Python loop's, field by field and type by type."""
    from qsmc.fdi import FaultEstimate

    class Watch(ci.Thrusts):
        INPUTS = ("fault",)

    sc = scenario.loads(ci.HOVER + "detector: {kind: thrust_residual, start: 1.0}\n"
                        "faults: {onset: 2.0, rotors: [{rotor: 3, kind: total_loss}]}\n", "loss.yaml", ["duration=2.3"])
    seen = []
    for loop in ("plant", "python"):
        c = Watch()
        log = sim.simulate(sim.setup(sc, c), loop="auto" if loop == "plant" else "python")
        assert log.loop == loop
        seen.append([f for *_, f in c.seen])
    a, b = seen
    assert len(a) == len(b) > 2000 and a == b
    assert all(type(x) is FaultEstimate for x in a)
    assert [tuple(map(type, x)) for x in a] == [tuple(map(type, x)) for x in b]
    assert a[0] == FaultEstimate((1.0, 1.0, 1.0, 1.0), None, False, None) and a[-1].detected and a[-1].rotor == 2
