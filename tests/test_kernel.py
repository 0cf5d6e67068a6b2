"""The compiled loop (qsmc/_kernel.c) against the Python loop: every logged bit, every crash, the fallbacks."""

from __future__ import annotations

import os

import numpy as np
import pytest

from qsmc import kernel, scenario, sim, trajectories
from qsmc.compare import flight_scenario
from qsmc.controllers.proposed import Proposed
from qsmc.flightlog import FlightLog

from conftest import ROOT

FAULT = ROOT / "scenarios" / "hexagon_fault.yaml"


def test_the_compiled_loop_is_built() -> None:
    """`pip install .` builds it wherever there is a C compiler; QSMC_LOOP=python is the way to test without."""
    if os.environ.get("QSMC_LOOP", "").lower() == "python":
        pytest.skip("QSMC_LOOP=python")
    assert kernel.unavailable() is None, kernel.unavailable()


def flights(path, overrides: list[str], kind: str = "proposed") -> tuple[FlightLog, FlightLog]:
    sc = flight_scenario(scenario.load(path, overrides), kind)
    return sim.simulate(sim.setup(sc), loop="compiled"), sim.simulate(sim.setup(sc), loop="python")


def assert_identical(a: FlightLog, b: FlightLog) -> None:
    assert (a.loop, b.loop) == ("compiled", "python")
    assert (a.n, a.crash_time, a.crash_reason) == (b.n, b.crash_time, b.crash_reason)
    for name in FlightLog.SERIES:
        x, y = getattr(a, name)[: a.n], getattr(b, name)[: b.n]
        assert x.shape == y.shape and np.ascontiguousarray(x).tobytes() == np.ascontiguousarray(y).tobytes(), name


needs_kernel = pytest.mark.skipif(kernel.unavailable() is not None, reason=str(kernel.unavailable()))

SCEN = {p.stem: p for p in (ROOT / "scenarios").glob("*.yaml")}
CASES = {  # name: (scenario, overrides, controller)
    **{f"hexagon_fault_{k}": ("hexagon_fault", ["duration=44"], k) for k in ("proposed", "tsmc", "btsmc", "aibs")},
    "case0": ("case0_hexagon_nofault", ["duration=25"], "proposed"),
    "spiral_fault": ("spiral_fault", ["duration=44"], "proposed"),
    "noise": ("hexagon_noise", ["duration=25"], "proposed"),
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
}


@needs_kernel
@pytest.mark.parametrize("case", sorted(CASES))
def test_compiled_and_python_loops_fly_the_same_bits(case: str) -> None:
    name, overrides, kind = CASES[case]
    a, b = flights(SCEN[name], overrides, kind)
    assert_identical(a, b)
    if case.startswith("crash_"):
        assert a.crash_time is not None


@needs_kernel
def test_crash_reasons_are_the_python_ones() -> None:
    """The C side reports Python's exception for each numerical failure, not a NaN further down."""
    reasons = {case: flights(SCEN[CASES[case][0]], CASES[case][1], CASES[case][2])[0].crash_reason
               for case in ("crash_pow_overflow", "crash_sine_domain", "crash_round_inf")}
    assert reasons == {
        "crash_pow_overflow": "numerical failure in the control loop: OverflowError: (34, 'Numerical result out of range')",
        "crash_sine_domain": "numerical failure in the control loop: ValueError: math domain error",
        "crash_round_inf": "numerical failure in the control loop: OverflowError: cannot convert float infinity to integer",
    }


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
    assert (log.loop, log.loop_note) == ("python", "controller Mine")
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


@needs_kernel
def test_a_kernel_built_for_another_mujoco_is_not_used(monkeypatch) -> None:
    monkeypatch.setattr(kernel._kernel, "MJ_VERSION_HEADER", 1)
    assert "built against MuJoCo 1" in kernel.unavailable()
    log = sim.simulate(sim.setup(scenario.load(FAULT, ["duration=0.5"])))
    assert log.loop == "python" and "reinstall qsmc" in log.loop_note


@needs_kernel
def test_telemetry_picks_follow_record() -> None:
    s = sim.setup(scenario.load(FAULT))
    picks = kernel._telemetry_picks(s.controller)
    names = [f"{kernel._SLOTS[slot]}.{kernel._LAWS[type(getattr(s.controller, kernel._SLOTS[slot]))][2][i]}"
             for slot, i in picks]
    assert names == ["px.s", "py.s", "pz.s", "px.nu", "py.nu", "ax.s", "ay.s", "az.s", "ax.nu", "ay.nu", "az.nu",
                     "ax.eta", "ay.eta", "az.eta"]


@needs_kernel
def test_a_mujoco_fatal_error_is_the_same_exception_in_both_loops(tmp_path, monkeypatch) -> None:
    """mju_error inside mj_step: the Python bindings raise FatalError; the compiled loop must not exit the process."""
    import mujoco

    monkeypatch.chdir(tmp_path)  # MuJoCo's own handlers (the direct mj_step below) write MUJOCO_LOG.TXT here

    spec = mujoco.MjSpec.from_file(str(ROOT / "models" / "scene.xml"))
    spec.memory = 2000  # bytes: too small an arena for the first contact
    small = spec.compile()
    sc = scenario.load(FAULT, ["duration=1"])
    messages = []
    for loop in ("python", "compiled"):
        s = sim.setup(sc)
        s.model = small
        with pytest.raises(mujoco.FatalError) as e:
            sim.simulate(s, loop=loop)
        messages.append(str(e.value))
    assert messages[0] == messages[1] and "mj_stackAlloc: out of memory" in messages[0]
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()  # qsmc's flights report, MuJoCo writes nothing
    with pytest.raises(mujoco.FatalError):  # the bindings' own error hook is back in place
        mujoco.mj_step(small, mujoco.MjData(small))
    assert sim.simulate(sim.setup(sc)).loop == "compiled"


# The effects beyond the paper: until _kernel.c encodes one, the compiled loop refuses every flight using it
# (naming it), and "auto" flies it in the Python loop. It must never fly one while ignoring it.
EFFECT_SETS = {
    "motors": ["vehicle.motor_tau=0.03"],
    "rotor_faults": ["faults.rotors=[{rotor: 2, kind: stuck, start: 1}]"],
    "wind": ["wind.mean=[2, 0, 0]"],
    "turbulence": ["wind.turbulence.intensity=light", "wind.turbulence.airspeed=3"],
    "sensors": ["sensors.velocity.std=0.01"],
    "sensor_delay": ["sensors.delay_steps=1"],
}


@needs_kernel
@pytest.mark.parametrize("case", sorted(EFFECT_SETS))
def test_the_compiled_loop_refuses_what_it_does_not_encode(case: str) -> None:
    sc = scenario.load(FAULT, ["duration=0.5", *EFFECT_SETS[case]])
    s = sim.setup(sc)
    unknown = [e for e in s.effects if e not in kernel._EFFECTS]
    assert unknown, "this effect is encoded now: give it a parity case in CASES instead"
    with pytest.raises(kernel.Unsupported, match="not in the compiled loop"):
        sim.simulate(s, loop="compiled")
    log = sim.simulate(sim.setup(sc))
    assert log.loop == "python" and kernel._EFFECT_NAMES[unknown[0]] in log.loop_note


def test_every_setup_field_is_known_to_the_compiled_loop() -> None:
    """A new Setup field is either read by kernel._encode or declared an effect (which it then refuses)."""
    import dataclasses

    encoded = {"model", "nominal", "plant", "allocator", "controller", "trajectory", "faults", "disturbance",
               "noise", "duration", "control_every", "initial"}
    fields = {f.name for f in dataclasses.fields(sim.Setup)}
    assert fields == encoded | set(sim.EFFECTS)
    assert set(kernel._EFFECT_NAMES) == set(sim.EFFECTS)
