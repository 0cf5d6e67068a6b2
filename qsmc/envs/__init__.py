"""Gymnasium environments on qsmc's scenarios (the `rl` extra: ``pip install 'qsmc[rl]'``; docs/learning.md).

Importing this module registers them with Gymnasium, each with its `entry_point`::

    import gymnasium, qsmc.envs
    env = gymnasium.make("qsmc/Hover-v0")                     # scenarios/hover_loe.yaml, LoE drawn per episode
    env = gymnasium.make("qsmc/Track-v0", action="rates")     # scenarios/hexagon_fault.yaml
    env = gymnasium.make("qsmc.envs:qsmc/Hover-v0")           # the same, importing this module on the way
    venv = gymnasium.make_vec("qsmc/Hover-v0", num_envs=8, workers=2)   # QuadrotorVectorEnv: 8 plants, 2 processes

Every keyword of `QuadrotorEnv` passes through `gymnasium.make`.
"""

from __future__ import annotations

import gymnasium

from .quadrotor import OBSERVE, REWARD, QuadrotorEnv
from .vector import QuadrotorVectorEnv

__all__ = ["QuadrotorEnv", "QuadrotorVectorEnv", "REWARD", "OBSERVE", "HOVER_DRAWS", "register"]

# Hover-v0's default faults: one rotor, chosen per episode, loses k of its effectiveness at a random onset
HOVER_DRAWS = {
    "faults.rotors[0].rotor": {"integer": [1, 4]},
    "faults.rotors[0].k": {"uniform": [0.0, 0.5]},
    "faults.onset": {"uniform": [1.0, 5.0]},
}


def register() -> None:
    """Register qsmc/Hover-v0 and qsmc/Track-v0 (again, harmlessly, if they are)."""
    for env_id, kwargs in (("qsmc/Hover-v0", {"default_scenario": "hover_loe.yaml", "draws": HOVER_DRAWS}),
                           ("qsmc/Track-v0", {"default_scenario": "hexagon_fault.yaml"})):
        if env_id not in gymnasium.registry:
            gymnasium.register(env_id, entry_point="qsmc.envs.quadrotor:QuadrotorEnv", kwargs=kwargs,
                               vector_entry_point="qsmc.envs.vector:QuadrotorVectorEnv", disable_env_checker=False)


register()
