"""mirl_env: the patrol world of Bogert & Doshi (AAMAS 2014) as Gymnasium and PettingZoo envs.

Importing the package registers the Gymnasium ids ``mirl/Penetrate-Hallway-v0`` and
``mirl/Penetrate-Office-v0`` (with a native vector env,
``gymnasium.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")``) and the
PettingZoo ids ``mirl/Patrol-Hallway-v0`` and ``mirl/Patrol-Office-v0`` (parallel and AEC).
"""

from __future__ import annotations

import gymnasium
import pettingzoo

from mirl_env.batch import BatchPatrol
from mirl_env.config import ConfigError, EnvConfig, load_config
from mirl_env.constants import Action, Heading
from mirl_env.envs import PatrolParallelEnv, PenetrateEnv, PenetrateVectorEnv, env, parallel_env
from mirl_env.interaction import InteractionRule
from mirl_env.maps import GridMap, MapError, load_map, office_floor
from mirl_env.model import NoiseSampler
from mirl_env.world import PatrolWorld, WorldModel, world_model

__version__ = "0.1.0"

__all__ = [
    "Action",
    "BatchPatrol",
    "ConfigError",
    "EnvConfig",
    "GridMap",
    "Heading",
    "InteractionRule",
    "MapError",
    "NoiseSampler",
    "PatrolParallelEnv",
    "PatrolWorld",
    "PenetrateEnv",
    "PenetrateVectorEnv",
    "WorldModel",
    "env",
    "load_config",
    "load_map",
    "office_floor",
    "parallel_env",
    "world_model",
]

MAPS = {"Hallway": "hallway", "Office": "office"}


def _register() -> None:
    for title, name in MAPS.items():
        gym_id = f"mirl/Penetrate-{title}-v0"
        if gym_id not in gymnasium.registry:
            gymnasium.register(
                id=gym_id,
                entry_point="mirl_env.envs.penetrate:PenetrateEnv",
                vector_entry_point="mirl_env.envs.vector:PenetrateVectorEnv",
                kwargs={"map": name},
            )
        pz_id = f"mirl/Patrol-{title}-v0"
        if pz_id not in pettingzoo.parallel_registry:
            pettingzoo.register("parallel", pz_id, "mirl_env.envs.patrol:parallel_env", kwargs={"map": name})
        if pz_id not in pettingzoo.aec_registry:
            pettingzoo.register("aec", pz_id, "mirl_env.envs.patrol:env", kwargs={"map": name})


_register()
