"""mirl_env: the patrol world of Bogert & Doshi (AAMAS 2014) as Gymnasium and PettingZoo envs.

Importing the package registers the Gymnasium ids ``mirl/Penetrate-Hallway-v2`` and
``mirl/Penetrate-Office-v2`` (with a native vector env,
``gymnasium.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")``) and the
PettingZoo ids ``mirl/Patrol-Hallway-v2`` and ``mirl/Patrol-Office-v2`` (parallel and AEC),
each on its shipped config (``configs/hallway-v2.yaml``, ``office-v2.yaml``: the v1 world
in which L's view moves with it once it leaves S, line of sight from its own cell). The
``-v1`` ids stay registered on ``hallway-v1.yaml`` and ``office-v1.yaml`` (patrols that
stall, the authors' rewards, L's view always the one from S) and the ``-v0`` ids on
``hallway.yaml`` and ``office.yaml`` (the paper's uniform noise), each with its behaviour
unchanged (Gymnasium notes that an older version is out of date when it is made).
"""

from __future__ import annotations

import gymnasium
import pettingzoo

from mirl_env.batch import BatchPatrol
from mirl_env.config import ConfigError, EnvConfig, UnknownOptionError, load_config
from mirl_env.constants import Action, Heading
from mirl_env.envs import PatrolParallelEnv, PenetrateEnv, PenetrateVectorEnv, ResetNeeded, env, parallel_env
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
    "ResetNeeded",
    "UnknownOptionError",
    "WorldModel",
    "env",
    "load_config",
    "load_map",
    "office_floor",
    "parallel_env",
    "world_model",
]

MAPS = {"Hallway": "hallway", "Office": "office"}
#: The config behind each version of the ids: v0 the paper's noise, v1 stalling patrols,
#: v2 the v1 world with L's view moving with it.
VERSIONS = {"v0": "{}", "v1": "{}-v1", "v2": "{}-v2"}


def _register() -> None:
    for title, name in MAPS.items():
        for version, config in VERSIONS.items():
            kwargs = {"map": config.format(name)}
            gym_id = f"mirl/Penetrate-{title}-{version}"
            if gym_id not in gymnasium.registry:
                gymnasium.register(
                    id=gym_id,
                    entry_point="mirl_env.envs.penetrate:PenetrateEnv",
                    vector_entry_point="mirl_env.envs.vector:PenetrateVectorEnv",
                    kwargs=kwargs,
                )
            pz_id = f"mirl/Patrol-{title}-{version}"
            if pz_id not in pettingzoo.parallel_registry:
                pettingzoo.register("parallel", pz_id, "mirl_env.envs.patrol:parallel_env", kwargs=kwargs)
            if pz_id not in pettingzoo.aec_registry:
                pettingzoo.register("aec", pz_id, "mirl_env.envs.patrol:env", kwargs=kwargs)


_register()
