"""Benchmark: the Gymnasium environment (qsmc.envs) against the physics it advances, and vector envs.

  (a) mj_step:     raw mj_step of the environment's own compiled model, `hold` steps (one policy period), with
                   hover controls: MuJoCo alone
  (b) Python loop: `sim.flight_steps` without pauses (the Python loop of `qsmc run`, the environment's fallback)
                   flying the same scenario with the environment's controller (`policy.ActionController`, a constant
                   action), per policy period
  (c) env.step:    `QuadrotorEnv.step` with a constant action, per step (resets excluded; (r) is the reset): the
                   compiled plant with the action controller in C, pausing once per step (`QuadrotorEnv.loop`)
  (v) vector:      total env steps per second of the in-process env.step, Gymnasium's `SyncVectorEnv` (2 envs) and
                   `AsyncVectorEnv` (1 and 2 worker processes, one env each), and `qsmc.envs.QuadrotorVectorEnv`
                   (1 env on 1 worker, 2 on 2; --plants envs in this process, on 1 worker, on 2 workers, and in
                   this process and 1 worker at once, `local=True`), one of
                   each per round, interleaved; ratios are medians of per-round ratios, each naming what "one
                   worker" is; (z) 1 and 2 processes stepping their own env with no messages at all, the ceiling
                   the shared machine gives 2 workers in that round (others' work takes cores)

(a), (b), (c) run interleaved, one of each per round; the ratios are the medians of the per-round ratios (on a
shared machine whose speed drifts within seconds, ratios of separately measured medians are not reliable).
Usage: python benchmarks/envs.py [--repeat 5] [--steps 300] [--timestep 0.001] [--plants 8] [--no-vector]
"""

from __future__ import annotations

import argparse
import dataclasses
import multiprocessing as mp
import statistics
import time
import warnings

import gymnasium
import mujoco
import numpy as np


class _Idle(gymnasium.Env):
    """An env that does nothing, with qsmc's spaces and a 1-key info: `AsyncVectorEnv`'s own cost per step."""

    observation_space = gymnasium.spaces.Box(-np.inf, np.inf, (18,), np.float32)
    action_space = gymnasium.spaces.Box(-1.0, 1.0, (4,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(18, np.float32), {}

    def step(self, action):
        return np.zeros(18, np.float32), 1.0, False, False, {"t": 0.0}


def _alone(overrides: list[str], steps: int, barrier, out) -> None:
    """One process stepping its own env, no messages: (z), what the machine gives k processes at this moment."""
    from qsmc.envs import QuadrotorEnv

    warnings.filterwarnings("ignore")
    env = QuadrotorEnv(None, overrides=overrides, terminate_lost=False)
    env.reset(seed=0)
    action = np.array([0.065, 0.0, 0.0, 0.0], np.float32)
    for _ in range(20):
        env.step(action)
    barrier.wait()
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(action)
    out.put(steps / (time.perf_counter() - t0))


def alone(k: int, overrides: list[str], steps: int) -> float:
    """(z): k processes each stepping its own env at once, no messages: total env steps/s (the ceiling of any
    vector env of k workers on this machine, now; others' work takes cores)."""
    barrier, out = mp.Barrier(k), mp.Queue()
    procs = [mp.Process(target=_alone, args=(overrides, steps, barrier, out)) for _ in range(k)]
    for p in procs:
        p.start()
    total = sum(out.get() for _ in procs)
    for p in procs:
        p.join()
    return total


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--steps", type=int, default=300, help="env steps per timing (policy steps at 100 Hz)")
    ap.add_argument("--timestep", type=float, default=0.001, help="physics step, s (the control rate follows)")
    ap.add_argument("--plants", type=int, default=8, help="plants of the QuadrotorVectorEnv rows (v)")
    ap.add_argument("--no-vector", action="store_true")
    a = ap.parse_args()
    warnings.filterwarnings("ignore")
    import qsmc.envs
    from qsmc import sim
    from qsmc.controllers import policy
    from qsmc.envs import QuadrotorEnv, QuadrotorVectorEnv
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
    make = lambda: gymnasium.make("qsmc/Hover-v0", overrides=overrides, draws=None, terminate_lost=False)  # noqa: E731
    kw = dict(overrides=overrides, draws=None, terminate_lost=False)
    venvs = {  # name: (vector env, plants); every one made once, its workers idle (blocked on a pipe) between timings
        "sync2": (gymnasium.vector.SyncVectorEnv([make, make]), 2),
        "async1": (gymnasium.vector.AsyncVectorEnv([make]), 1),
        "idle1": (gymnasium.vector.AsyncVectorEnv([_Idle]), 1),
        "async2": (gymnasium.vector.AsyncVectorEnv([make, make]), 2),
        "q1w1": (QuadrotorVectorEnv(1, workers=1, **kw), 1),
        "q2w2": (QuadrotorVectorEnv(2, workers=2, **kw), 2),
        f"q{a.plants}w0": (QuadrotorVectorEnv(a.plants, workers=0, **kw), a.plants),
        f"q{a.plants}w1": (QuadrotorVectorEnv(a.plants, workers=1, **kw), a.plants),
        f"q{a.plants}w2": (QuadrotorVectorEnv(a.plants, workers=2, **kw), a.plants),
        f"q{a.plants}w1l": (QuadrotorVectorEnv(a.plants, workers=1, local=True, **kw), a.plants),
    }
    for venv, k in venvs.values():
        venv.reset(seed=list(range(k)))
        for _ in range(20):
            venv.step(np.tile(action, (k, 1)))

    def t_vec(name: str) -> float:  # total env steps per second
        venv, k = venvs[name]
        acts = np.tile(action, (k, 1))
        t0 = time.perf_counter()
        for _ in range(a.steps):
            venv.step(acts)
        return k * a.steps / (time.perf_counter() - t0)

    rates: dict[str, list[float]] = {"env": [], "alone1": [], "alone2": []}
    for _ in range(a.repeat):  # one of each per round, interleaved
        rates["env"].append(1.0 / t_env())
        for name in venvs:
            rates.setdefault(name, []).append(t_vec(name))
        rates["alone1"].append(alone(1, overrides, a.plants * a.steps // 2))
        rates["alone2"].append(alone(2, overrides, a.plants * a.steps // 2))
    for venv, _ in venvs.values():
        venv.close()

    def ratio(x: str, y: str) -> float:  # the median of the per-round ratios
        return statistics.median(p / q for p, q in zip(rates[x], rates[y]))

    m = {k: statistics.median(v) for k, v in rates.items()}
    n = a.plants
    print(f"  (v) vector envs, total env steps/s (medians of {a.repeat} interleaved rounds):")
    print(f"      in-process env.step              {m['env']:7.0f}")
    print(f"      SyncVectorEnv, 2 envs            {m['sync2']:7.0f}")
    print(f"      AsyncVectorEnv, 1 worker         {m['async1']:7.0f}")
    print(f"      AsyncVectorEnv, 1 worker, an env that does nothing {m['idle1']:7.0f}")
    print(f"      AsyncVectorEnv, 2 workers        {m['async2']:7.0f}")
    print(f"      QuadrotorVectorEnv 1 env, 1 worker   {m['q1w1']:7.0f}")
    print(f"      QuadrotorVectorEnv 2 envs, 2 workers {m['q2w2']:7.0f}")
    print(f"      QuadrotorVectorEnv {n} envs, in this process {m[f'q{n}w0']:7.0f}")
    print(f"      QuadrotorVectorEnv {n} envs, 1 worker   {m[f'q{n}w1']:7.0f}")
    print(f"      QuadrotorVectorEnv {n} envs, 2 workers  {m[f'q{n}w2']:7.0f}")
    print(f"      QuadrotorVectorEnv {n} envs, this process + 1 worker  {m[f'q{n}w1l']:7.0f}")
    print(f"      (z) 1 process alone, no messages     {m['alone1']:7.0f}")
    print(f"      (z) 2 processes alone, no messages   {m['alone2']:7.0f}   (the machine's ceiling now: "
          f"x{ratio('alone2', 'alone1'):.2f})")
    verdict = lambda r: "met" if r >= 1.6 else "NOT met"  # noqa: E731
    for label, x, y in (("AsyncVectorEnv, 2 workers / 1 (a worker: one process, one env)", "async2", "async1"),
                        ("QuadrotorVectorEnv, 2 workers / 1 (a worker: one process, one env)", "q2w2", "q1w1"),
                        (f"QuadrotorVectorEnv, {n} envs, 2 workers / 1 (a worker: one process, all {n} envs)",
                         f"q{n}w2", f"q{n}w1"),
                        (f"QuadrotorVectorEnv, {n} envs, 2 workers / this process alone", f"q{n}w2", f"q{n}w0"),
                        (f"QuadrotorVectorEnv, {n} envs, this process + 1 worker / this process alone",
                         f"q{n}w1l", f"q{n}w0"),
                        (f"QuadrotorVectorEnv, {n} envs, 2 workers / one in-process env.step", f"q{n}w2", "env")):
        r = ratio(x, y)
        print(f"      {label}: x{r:.2f} (target >= 1.6: {verdict(r)})")
    print(f"      one async worker's step: {1e6 / m['async1']:.0f} us = {1e6 / m['env']:.0f} us in-process + "
          f"{1e6 / m['async1'] - 1e6 / m['env']:.0f} us, of which AsyncVectorEnv's own (an env that does nothing): "
          f"{1e6 / m['idle1']:.0f} us; QuadrotorVectorEnv's, 1 env on 1 worker: {1e6 / m['q1w1']:.0f} us")

if __name__ == "__main__":
    main()
