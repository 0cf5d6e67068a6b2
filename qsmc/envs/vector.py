"""`QuadrotorVectorEnv`: N `QuadrotorEnv` plants as one `gymnasium.vector.VectorEnv`, in this process or split
over a few worker processes, one message per worker per step (docs/learning.md, "Vector environments").

Gymnasium's `AsyncVectorEnv` sends one message to one process per environment and step. qsmc's step is cheap
(≈ 35 µs: 10 MuJoCo steps of the compiled plant), so that round trip (≈ 130 µs on the shared 2-core machine, of
which the operating system's pipe ping-pong is ≈ 40 µs and Gymnasium's pickling and bookkeeping the rest) is the
cost, and it is paid by the main process once per environment: two workers give about 1.3× one worker's steps per
second (benchmarks/envs.py). Here a worker holds a block of the N plants and steps them all for one message
(the actions of its block in, their observations, rewards, flags and infos out), so the round trip is paid once
per worker and step, not once per plant.

    import gymnasium, qsmc.envs
    venv = gymnasium.make_vec("qsmc/Hover-v0", num_envs=8, workers=2)   # qsmc's vector env (vector_entry_point)
    venv = qsmc.envs.QuadrotorVectorEnv(8, workers=0)                  # the 8 plants in this process
    venv = gymnasium.make_vec("qsmc/Hover-v0", 8, vectorization_mode="async")  # Gymnasium's, one process per env

Every episode is the one `SyncVectorEnv` of the same environments gives, bit for bit (tests/test_envs.py):
``reset(seed=s)`` seeds env i with s + i, and an episode that ends resets on the next step
(`AutoresetMode.NEXT_STEP`, Gymnasium's default: that step's reward is 0 and its info the reset's). Infos are
Gymnasium's vector infos (a key's values in an array, ``_key`` the mask of the envs that have it).
"""

from __future__ import annotations

import multiprocessing as mp
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..controllers.policy import ACT_DIM, OBS_DIM
from .quadrotor import QuadrotorEnv


class _Block:
    """The plants of one process, envs [lo, hi) of the vector env: steps them in turn, resetting (NEXT_STEP) those
    whose episode ended, and writes their observations, rewards and flags into the vector env's arrays (`out`:
    shared memory when the block is a worker's)."""

    def __init__(self, lo: int, hi: int, env_kwargs: dict[str, Any], out: tuple[np.ndarray, ...],
                 first: QuadrotorEnv | None = None) -> None:
        self.lo, self.hi = lo, hi
        self.envs = [first or QuadrotorEnv(**env_kwargs)] + [QuadrotorEnv(**env_kwargs) for _ in range(hi - lo - 1)]
        self.obs, self.act, self.rew, self.term, self.trunc = (x[lo:hi] for x in out)
        self.autoreset = [False] * (hi - lo)

    def reset(self, seeds: list[int | None], options: dict | None) -> list[dict]:
        infos = []
        for i, (env, s) in enumerate(zip(self.envs, seeds)):
            self.obs[i], info = env.reset(seed=s, options=options)
            infos.append(info)
        self.rew[:], self.term[:], self.trunc[:] = 0.0, False, False
        self.autoreset = [False] * len(self.envs)
        return infos

    def step(self) -> list[dict]:
        """Step every plant with its action in ``act`` (a plant whose episode ended last step resets instead)."""
        infos = []
        obs, act, rew, term, trunc = self.obs, self.act, self.rew, self.term, self.trunc
        for i, env in enumerate(self.envs):
            if self.autoreset[i]:
                obs[i], info = env.reset()
                rew[i], term[i], trunc[i] = 0.0, False, False
            else:
                obs[i], rew[i], term[i], trunc[i], info = env.step(act[i])
            self.autoreset[i] = bool(term[i] or trunc[i])
            infos.append(info)
        return infos

    def close(self) -> None:
        for env in self.envs:
            env.close()


def _arrays(raw: tuple, n: int) -> tuple[np.ndarray, ...]:
    """(obs, act, rew, term, trunc) of `n` envs as NumPy views of the shared buffers `raw` (`_buffers`)."""
    obs, act, rew, flags = (np.frombuffer(r, dtype=t) for r, t in zip(raw, (np.float32, np.float32, np.float64,
                                                                             np.bool_)))
    return obs.reshape(n, OBS_DIM), act.reshape(n, ACT_DIM), rew, flags[:n], flags[n:]


def _buffers(ctx, n: int) -> tuple:
    """Shared memory for `_arrays`: the workers write their blocks' results there, the actions are read there."""
    return (ctx.RawArray("f", n * OBS_DIM), ctx.RawArray("f", n * ACT_DIM), ctx.RawArray("d", n),
            ctx.RawArray("b", 2 * n))


def _worker(conn, lo: int, hi: int, n: int, raw: tuple, env_kwargs: dict[str, Any]) -> None:
    """One worker process: a `_Block` of envs [lo, hi), writing into the shared arrays and answering
    ("reset" | "step" | "close", data) messages with (True, the infos) or (False, "Type: message")."""
    try:
        block = _Block(lo, hi, env_kwargs, _arrays(raw, n))
        conn.send((True, None))
        while True:
            command, data = conn.recv()
            if command == "close":
                block.close()
                conn.send((True, None))
                return
            conn.send((True, block.reset(*data) if command == "reset" else block.step()))
    except KeyboardInterrupt:
        return
    except Exception as e:  # the main process raises it
        try:
            conn.send((False, f"{type(e).__name__}: {e}"))
        except (BrokenPipeError, EOFError):
            pass


class QuadrotorVectorEnv(VectorEnv):
    """`num_envs` plants of `QuadrotorEnv(**env_kwargs)`: in this process (``workers=0``) or over ``workers``
    processes, each stepping a contiguous block of them per message; with ``local=True`` this process steps a block
    too, while the workers step theirs (``workers=1, local=True``: two processes, as many as 2 cores; this process
    would otherwise wait idle). `context`: the multiprocessing start method (None: the platform's default).
    Registered as the ``vector_entry_point`` of qsmc/Hover-v0 and qsmc/Track-v0."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, *, workers: int = 0, local: bool = False, context: str | None = None,
                 **env_kwargs: Any) -> None:
        local = local or workers == 0
        blocks = workers + (1 if local else 0)
        if num_envs < 1:
            raise ValueError(f"num_envs must be at least 1, not {num_envs}")
        if workers < 0 or blocks > num_envs:
            raise ValueError(f"workers must be 0 (in this process) to {num_envs - (local and workers > 0)} for "
                             f"{num_envs} envs{' with local=True' if local and workers else ''}, not {workers}")
        env_kwargs.pop("max_episode_steps", None)  # gymnasium.make_vec passes the spec's (None): truncation is ours
        self.num_envs, self.workers = num_envs, workers
        probe = QuadrotorEnv(**env_kwargs)  # bad input raises here, in the caller's process
        self.single_observation_space, self.single_action_space = probe.observation_space, probe.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.dt, self.max_steps = probe.dt, probe.max_steps  # s per step, steps per episode
        edges = np.cumsum([0, *(len(b) for b in np.array_split(np.arange(num_envs), blocks))]).tolist()
        spans = list(zip(edges[:-1], edges[1:]))  # [lo, hi) of each block: this process's first, if local
        self._blocks = spans[1:] if local else spans  # the workers'
        self._pipes, self._procs = [], []
        if workers == 0:
            out = (np.zeros((num_envs, OBS_DIM), np.float32), np.zeros((num_envs, ACT_DIM), np.float32),
                   np.zeros(num_envs), np.zeros(num_envs, bool), np.zeros(num_envs, bool))
        else:
            ctx = mp.get_context(context)
            raw = _buffers(ctx, num_envs)
            out = _arrays(raw, num_envs)
        self._obs, self._act, self._rew, self._term, self._trunc = out
        self._local = _Block(*spans[0], env_kwargs, out, first=probe) if local else None
        if not local:
            probe.close()
        for lo, hi in self._blocks:
            parent, child = ctx.Pipe()
            p = ctx.Process(target=_worker, args=(child, lo, hi, num_envs, raw, env_kwargs), daemon=True)
            p.start()
            child.close()
            self._pipes.append(parent)
            self._procs.append(p)
        self._gather()

    # ---- the blocks
    def _gather(self) -> list[Any]:
        out = []
        for pipe in self._pipes:
            try:
                ok, result = pipe.recv()
            except EOFError:
                ok, result = False, "the worker process ended"
            if not ok:
                self.close(terminate=True)
                raise RuntimeError(f"qsmc vector env worker: {result}")
            out.append(result)
        return out

    def _infos(self, blocks: list[list[dict]]) -> dict[str, Any]:
        infos: dict[str, Any] = {}
        for i, info in enumerate(x for b in blocks for x in b):
            infos = self._add_info(infos, info, i)
        return infos

    def _results(self, blocks: list[list[dict]]):
        return self._obs.copy(), self._rew.copy(), self._term.copy(), self._trunc.copy(), self._infos(blocks)

    # ---- the VectorEnv API
    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        seeds = [None] * self.num_envs if seed is None else \
            [seed + i for i in range(self.num_envs)] if isinstance(seed, int) else list(seed)
        if len(seeds) != self.num_envs:
            raise ValueError(f"reset: {len(seeds)} seeds for {self.num_envs} envs")
        for pipe, (lo, hi) in zip(self._pipes, self._blocks):
            pipe.send(("reset", (seeds[lo:hi], options)))
        infos = [self._local.reset(seeds[self._local.lo:self._local.hi], options)] if self._local else []
        return self._obs.copy(), self._infos(infos + self._gather())

    def step(self, actions):
        self._act[:] = np.asarray(actions, dtype=np.float32).reshape(self.num_envs, ACT_DIM)
        for pipe in self._pipes:  # the workers step their blocks while this process steps its own
            pipe.send(("step", None))
        try:
            infos = [self._local.step()] if self._local else []
        except Exception:
            self.close(terminate=True)  # the workers' answers would be read as the next step's
            raise
        return self._results(infos + self._gather())

    def close_extras(self, terminate: bool = False, **kwargs: Any) -> None:
        """The plants' flights closed; the workers asked to end (`terminate`: ended), then joined."""
        if self._local is not None:
            self._local.close()
        for pipe, p in zip(self._pipes, self._procs):
            if not terminate and p.is_alive():
                try:
                    pipe.send(("close", None))
                    pipe.recv()
                except (BrokenPipeError, EOFError, OSError):
                    pass
            p.join(timeout=5)
            if p.is_alive():
                p.terminate()
                p.join()
            pipe.close()

    def __del__(self) -> None:
        if not self.closed and hasattr(self, "_procs"):
            self.close(terminate=True)

