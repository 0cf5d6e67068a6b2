"""Benchmark: the Gymnasium environment (qsmc.envs) against the physics it advances, and vector envs.

  (a) mj_step:     raw mj_step of the environment's own compiled model, `hold` steps (one policy period), with
                   hover controls: MuJoCo alone
  (b) Python loop: `sim.flight_steps` without pauses (the Python loop of `qsmc run`, the environment's fallback)
                   flying the same scenario with the environment's controller (`policy.ActionController`, a constant
                   action), per policy period
  (c) env.step:    `QuadrotorEnv.step` with a constant action, per step (resets excluded; (r) is the reset): the
                   compiled plant with the action controller in C, pausing once per step (`QuadrotorEnv.loop`)
  (v) vector:      `gymnasium.vector.AsyncVectorEnv` with 1 and with 2 worker processes, total steps per second

(a), (b), (c) run interleaved, one of each per round; the ratios are the medians of the per-round ratios (on a
shared machine whose speed drifts within seconds, ratios of separately measured medians are not reliable).
Usage: python benchmarks/envs.py [--repeat 5] [--steps 300] [--timestep 0.001] [--no-vector]
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time
import warnings

import mujoco
import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--steps", type=int, default=300, help="env steps per timing (policy steps at 100 Hz)")
    ap.add_argument("--timestep", type=float, default=0.001, help="physics step, s (the control rate follows)")
    ap.add_argument("--no-vector", action="store_true")
    a = ap.parse_args()
    warnings.filterwarnings("ignore")
    import gymnasium

    import qsmc.envs
    from qsmc import sim
    from qsmc.controllers import policy
    from qsmc.envs import QuadrotorEnv
    from qsmc.flightlog import EXTRA_WIDTH, ROW_WIDTH
    from qsmc.logstore import Rows
    from qsmc.plant import BODY

    overrides = [f"sim.timestep={a.timestep!r}", f"sim.control_rate_hz={1.0 / a.timestep!r}", "duration=1000.0",
                 "faults.onset=1.0", "faults.rotors[0].k=0.0"]
    env = QuadrotorEnv(None, overrides=overrides, terminate_lost=False)  # a constant action drifts, slowly
    hold = env.hold
    action = np.array([0.065, 0.0, 0.0, 0.0], np.float32)  # about hover (the plant is 6.5 % heavier)
    env.reset(seed=0)
    print(f"qsmc/Hover-v0 (scenarios/hover_loe.yaml, the fault at k = 0): physics {a.timestep * 1e3:g} ms, policy "
          f"{env.policy_rate_hz:g} Hz: {hold} physics steps per env step; {a.steps} env steps per timing; the env "
          f"steps the {sim.LOOP_WORDS[env.loop]}{f' ({env.loop_note})' if env.loop_note else ''}")

    def t_mj() -> float:
        env.reset(seed=0)
        m, d = env.setup.model, mujoco.MjData(env.setup.model)
        env.setup.initial.apply(d)
        d.ctrl[:] = env.setup.plant.hover_omega ** 2
        n = a.steps * hold
        t0 = time.perf_counter()
        for _ in range(n):
            mujoco.mj_step(m, d)
        return (time.perf_counter() - t0) / a.steps

    def t_loop() -> float:
        env.reset(seed=0)
        s = dataclasses.replace(env.setup, duration=a.steps * env.dt)  # the same parts, a.steps policy periods
        s.controller.action = policy.clip_action(action)
        d = mujoco.MjData(s.model)
        s.initial.apply(d)
        body = mujoco.mj_name2id(s.model, mujoco.mjtObj.mjOBJ_BODY, BODY)
        width = ROW_WIDTH + len(s.controller.telemetry_names) + (EXTRA_WIDTH if s.effects else 0)
        out = Rows(int(round(s.duration / s.model.opt.timestep)), width, keep="none")
        t0 = time.perf_counter()
        sim._python_loop(s, d, body, None, -np.inf, out)
        return (time.perf_counter() - t0) / a.steps

    def t_env() -> float:
        env.reset(seed=0)
        t0 = time.perf_counter()
        for _ in range(a.steps):
            env.step(action)
        return (time.perf_counter() - t0) / a.steps

    rows = []
    for _ in range(a.repeat):
        rows.append((t_mj(), t_loop(), t_env()))
    t0 = time.perf_counter()
    for i in range(10):
        env.reset(seed=i)
    t_reset = (time.perf_counter() - t0) / 10
    med = [statistics.median(c) for c in zip(*rows)]
    r_loop = statistics.median(c / b for _, b, c in rows)
    r_mj = statistics.median(c / m for m, _, c in rows)
    print(f"  (a) mj_step x {hold}:        {med[0] * 1e6:8.1f} us per env step")
    print(f"  (b) Python loop, {hold} steps: {med[1] * 1e6:8.1f} us per env step")
    print(f"  (c) env.step:              {med[2] * 1e6:8.1f} us   ({1.0 / med[2]:7.0f} steps/s, "
          f"{1.0 / med[2] * env.dt:6.1f}x real time)")
    print(f"      c/b = {r_loop:.3f}  (the env's step against the Python loop of the same physics)")
    print(f"      c/a = {r_mj:.2f}   (against MuJoCo's stepping alone; target <= 1.5: "
          f"{'met' if r_mj <= 1.5 else 'NOT met'})")
    print(f"  (r) reset:                 {t_reset * 1e3:8.1f} ms")
    if a.no_vector:
        return
    fns = lambda k: [lambda: gymnasium.make("qsmc/Hover-v0", overrides=overrides, draws=None, terminate_lost=False)  # noqa: E731
                     for _ in range(k)]
    rates = {}
    for k in (1, 2, 1, 2):
        venv = gymnasium.vector.AsyncVectorEnv(fns(k))
        venv.reset(seed=list(range(k)))
        acts = np.tile(action, (k, 1))
        for _ in range(20):
            venv.step(acts)
        t0 = time.perf_counter()
        for _ in range(a.steps):
            venv.step(acts)
        rates.setdefault(k, []).append(k * a.steps / (time.perf_counter() - t0))
        venv.close()
    r1, r2 = max(rates[1]), max(rates[2])
    print(f"  (v) AsyncVectorEnv: 1 worker {r1:7.0f} steps/s, 2 workers {r2:7.0f} steps/s: x{r2 / r1:.2f} "
          f"(best of 2 each; target >= 1.6: {'met' if r2 / r1 >= 1.6 else 'NOT met'})")


if __name__ == "__main__":
    main()
