"""`QuadrotorEnv`: a Gymnasium environment on any qsmc scenario, stepping the same plant code as `qsmc run`.

The flight is the compiled plant of `qsmc run` (`plantloop.plant_steps`): `_kernel.c` flies the plant and
`policy.ActionController` (the agent's action through the rate loop, or as rotor speeds) and pauses every policy
period for the agent's next action; where the kernel cannot fly the scenario's plant (or is not built), the Python
loop `sim.flight_steps` flies it, pausing at each control step (`QuadrotorEnv.loop` says which, `loop_note` why).
Both give the same flight, bit for bit: every plant effect of the scenario (faults, motor lag, wind, disturbance,
sensors, model error) acts as it does in `qsmc run`, and a flight ends by qsmc's own crash rule (floor after
take-off, tilt > 80°, divergence). `policy.PolicyController` flies an ONNX policy the same way in `qsmc run`
(docs/learning.md).

Episodes: each `reset` draws an episode seed from the environment's generator; from it, the flight's seed
(noise, wind, sensors) and one value per declared draw (`draws`, the sweep files' ``random.draws`` syntax, parsed
by `sweep.DrawsConfig`, drawn by `sweep.draw_values`), applied as ``--set`` overrides of the scenario.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from .. import kernel, plantloop, resources, sim, sweep
from .. import scenario as scn
from ..controllers import policy
from ..flightlog import EXTRA_WIDTH, ROW_WIDTH
from ..logstore import Rows
from ..plant import BODY
from ..scenario.validating import to_data, validate

SCENARIOS = resources.SCENARIOS  # scenarios/ of a checkout, or its copy in an installed wheel

# The reward, per policy step (weights configurable through `reward=`), from the true state at the end of the step:
#   r = alive - pos tanh|e_p| - vel tanh|e_v| - tilt tanh((roll² + pitch²)^½) - rate tanh|ω| - action |a|²/4
# (|e_p| in m, |e_v| in m/s, tilt in rad, |ω| in rad/s, a in [-1, 1]^4), and r = -crash on the step that crashes
# or loses control (|e_p| > metrics.lost_band, which ends the episode unless terminate_lost=False). Each penalty is
# bounded, so that every step flown pays (r >= 0.27 with the defaults): flying on is worth more than crashing.
REWARD = {"alive": 1.0, "pos": 0.5, "vel": 0.1, "tilt": 0.1, "rate": 0.02, "action": 0.01, "crash": 100.0}
OBSERVE = ("measured", "true")


def _draws(draws: dict | str | None) -> tuple[dict[str, sweep.Draw], str]:
    """The declared draws, parsed by the sweep files' own model (`sweep.DrawsConfig`): a mapping
    {key path: {uniform: [lo, hi]} | ...}, or the path of a YAML file holding one. Raises ScenarioError (one
    line: file, line, key)."""
    if not draws:
        return {}, ""
    if isinstance(draws, (str, os.PathLike)):
        file = str(draws)
        text = scn.read_text(Path(file), "draws")
    else:
        file = "<draws>"
        text = "".join(f"{sweep.yaml_text(str(k))}: {sweep.yaml_text(v)}\n" for k, v in dict(draws).items())
    root = scn.compose(text, file)
    parsed = validate(sweep.DrawsConfig, to_data(root, file), root, file, prefix=("draws",))
    return dict(parsed.root), file


class QuadrotorEnv(gym.Env):
    """A qsmc scenario as a Gymnasium environment (docs/learning.md).

    ``scenario``: a scenario file or a loaded `scenario.Scenario`; ``overrides``: ``--set`` items on it;
    ``draws``: per-episode draws (see the module docstring); ``action``: "rates" (collective thrust + body rates)
    or "rotors" (normalised rotor speeds); ``observe``: "measured" (what the scenario's sensors
    measure, `policy.OBSERVATION`) or "true" (the same quantities of the true state); ``reward``: weights replacing
    those of `REWARD`; ``policy_rate_hz``: how often the agent acts (the controller's rate loop runs at the
    scenario's ``sim.control_rate_hz``, which it must divide); ``terminate_lost``: an episode also terminates on
    loss of control, the true position error above the scenario's ``metrics.lost_band`` (a sweep's failure).
    """

    metadata = {"render_modes": []}

    def __init__(self, scenario: str | os.PathLike | scn.Scenario | None = None, *, overrides: list[str] = (),
                 draws: dict | str | None = None, action: str = "rates", observe: str = "measured",
                 reward: dict[str, float] | None = None, policy_rate_hz: float = 100.0, terminate_lost: bool = True,
                 default_scenario: str = "hover_loe.yaml") -> None:
        if action not in policy.ACTIONS:
            raise ValueError(f"action must be one of {policy.ACTIONS}, not {action!r}")
        if observe not in OBSERVE:
            raise ValueError(f"observe must be one of {OBSERVE}, not {observe!r}")
        unknown = set(reward or {}) - set(REWARD)
        if unknown:
            raise ValueError(f"unknown reward terms {sorted(unknown)}; expected some of {list(REWARD)}")
        if scenario is None:
            scenario = SCENARIOS / default_scenario
        base = scenario if isinstance(scenario, scn.Scenario) else scn.load(scenario)
        self.base = scn.with_overrides(base, list(overrides)) if overrides else base
        self._root = scn.compose(self.base.text, str(self.base.path))  # composed once, resolved per episode
        self.draws, _ = _draws(draws)
        for key in self.draws:
            if key == "seed":
                raise scn.ScenarioError("draws: seed: the episode seed is drawn by the environment (reset(seed=))")
        self.action_space_name, self.observe_mode = action, observe
        self.weights = {**REWARD, **(reward or {})}
        self.lost_band = self.base.cfg.metrics.lost_band if terminate_lost else math.inf  # m
        cfg = self.base.cfg
        dt_ctrl = cfg.sim.timestep * (1 if cfg.sim.control_rate_hz is None else
                                      round(1.0 / (cfg.sim.control_rate_hz * cfg.sim.timestep)))
        self.hold = policy.hold_steps(policy_rate_hz, dt_ctrl)
        self.policy_rate_hz = policy_rate_hz
        self.dt = self.hold * dt_ctrl  # s of simulated time per step
        self.max_steps = int(round(cfg.duration / cfg.sim.timestep)) // round(dt_ctrl / cfg.sim.timestep) // self.hold
        self.observation_space = spaces.Box(-np.inf, np.inf, (policy.OBS_DIM,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (policy.ACT_DIM,), np.float32)
        self._steps = None
        self.setup: sim.Setup | None = None
        self.scenario: scn.Scenario | None = None
        self.episode_seed: int | None = None
        self.crash: sim.Crash | None = None

    # ---- episodes
    def episode_overrides(self, episode_seed: int) -> list[str]:
        """The --set items of the episode of `episode_seed`: its draws, then the flight's seed."""
        sets = [f"{k}={sweep.yaml_text(sweep.draw_values(d, episode_seed, k, 1)[0])}" for k, d in self.draws.items()]
        return [*sets, f"seed={episode_seed}"]

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.close()
        self.episode_seed = int(self.np_random.integers(0, 2**31 - 1))
        self.scenario = scn.resolve(self._root, self.base.text, str(self.base.path),
                                    [*self.base.overrides, *self.episode_overrides(self.episode_seed)], self.base.path)
        cfg = self.scenario.cfg
        nominal = sim.vehicle_params(cfg)[0]
        self.controller = policy.ActionController(nominal, self.action_space_name)
        s = self.setup = sim.setup(self.scenario, self.controller)
        self.controller.euler_ref = (0.0, 0.0, s.trajectory(0.0)[9])
        self.data = data = mujoco.MjData(s.model)
        s.initial.apply(data)
        takeoff = -math.inf if s.initial.airborne else sim.TAKEOFF_HEIGHT
        body = mujoco.mj_name2id(s.model, mujoco.mjtObj.mjOBJ_BODY, BODY)
        n_steps = int(round(s.duration / s.model.opt.timestep))
        width = ROW_WIDTH + len(self.controller.telemetry_names) + (EXTRA_WIDTH if s.effects else 0)
        out = Rows(n_steps, width, keep="none")
        self._steps, self.loop, self.loop_note = self._flight(s, data, body, takeoff, width, out)
        self._per_step = 1 if self.loop == "plant" else self.hold  # pauses per env step
        self.crash, self.n = None, 0
        with sim._mujoco_warnings():
            t, meas, ref = next(self._steps)  # the first control step: t = 0
        self._obs = self._observe(meas, ref)
        self._ended = False
        return self._obs, {"t": t, "episode_seed": self.episode_seed, "overrides": self.scenario.overrides}

    def _flight(self, s: sim.Setup, data: mujoco.MjData, body: int, takeoff: float, width: int, out: Rows):
        """(the episode's flight generator, its loop, why): the compiled plant, the kernel running the controller and
        pausing every policy period, where it can; else the Python loop, pausing at each control step."""
        why = kernel.unavailable()
        if why is None:
            cos_crash = math.cos(sim.MAX_TILT_CRASH)
            try:
                encoded = kernel._encode(s, s.model, body, takeoff, cos_crash, python=True, hold=self.hold)
            except kernel.Unsupported as e:
                why = str(e)
            else:
                if encoded[0]["act_kind"]:
                    return plantloop.plant_steps(s, data, body, width, takeoff, cos_crash, None, out, encoded,
                                                 pauses=True), "plant", ""
                why = "the action controller is not the kernel's"
        return sim.flight_steps(s, data, body, None, takeoff, out, pauses=True), "python", why

    def _observe(self, meas, ref) -> np.ndarray:
        if self.observe_mode == "true":
            x, y, z, qw, qx, qy, qz = self.data.qpos.tolist()
            vx, vy, vz, p, q, r = self.data.qvel.tolist()
            meas = (x, y, z, vx, vy, vz, *sim.quat_to_euler(qw, qx, qy, qz), p, q, r)
        return np.array(policy.observe(meas, ref), dtype=np.float32)

    def step(self, action):
        if self._steps is None or self._ended:
            raise RuntimeError("step() called before reset() or after the episode ended")
        a = self.controller.action = policy.clip_action(action)
        terminated = truncated = False
        info: dict[str, Any] = {}
        steps = self._steps
        with sim._mujoco_warnings() as messages:
            try:
                t, meas, ref = next(steps)  # this action's first control step was the last pause
                for _ in range(self._per_step - 1):  # the Python loop pauses at each control step
                    t, meas, ref = next(steps)
            except StopIteration as end:
                self.crash = crash = end.value[1]
                self._ended = True
                terminated, truncated = crash is not None, crash is None
                if crash is not None:
                    info.update(crash_time=crash[0], crash=sim._crash_reason(crash[1], crash[2], messages))
                ref = self.setup.trajectory(self.data.time)
                meas = None
        self.n += 1
        if meas is not None:
            self._obs = self._observe(meas, ref)
        info["t"] = self.data.time
        x, y, z = self.data.qpos[:3].tolist()
        e_p = math.sqrt((x - ref[0]) ** 2 + (y - ref[1]) ** 2 + (z - ref[2]) ** 2)
        if not terminated and e_p > self.lost_band:  # loss of control: the sweeps' failure (metrics.lost_band)
            terminated, truncated, self._ended = True, False, True
            info["lost"] = True
            self.close()
        return self._obs, self._reward(a, ref, e_p, terminated), terminated, truncated, info

    def _reward(self, a: list[float], ref: tuple[float, ...], e_p: float, crashed: bool) -> float:
        """`REWARD` of the true state at the end of the step (a crash or loss of control: -crash)."""
        w = self.weights
        if crashed:
            return -w["crash"]
        qw, qx, qy, qz = self.data.qpos[3:7].tolist()
        vx, vy, vz, p, q, r = self.data.qvel.tolist()
        roll, pitch, _ = sim.quat_to_euler(qw, qx, qy, qz)
        e_v = math.sqrt((vx - ref[3]) ** 2 + (vy - ref[4]) ** 2 + (vz - ref[5]) ** 2)
        tanh = math.tanh
        return (w["alive"] - w["pos"] * tanh(e_p) - w["vel"] * tanh(e_v)
                - w["tilt"] * tanh(math.sqrt(roll * roll + pitch * pitch))
                - w["rate"] * tanh(math.sqrt(p * p + q * q + r * r))
                - w["action"] * 0.25 * sum(v * v for v in a))

    def close(self) -> None:
        if self._steps is not None:
            self._steps.close()
            self._steps = None
