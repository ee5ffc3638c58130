"""mirl_env: the patrol world of Bogert & Doshi (AAMAS 2014) as Gymnasium and PettingZoo envs.

Importing the package registers the Gymnasium ids ``mirl/Penetrate-Hallway-v2`` and
``mirl/Penetrate-Office-v2`` (with a native vector env,
``gymnasium.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")``) and the
PettingZoo ids ``mirl/Patrol-Hallway-v2`` and ``mirl/Patrol-Office-v2`` (parallel and AEC),
each on its shipped config (``configs/hallway-v2.yaml``, ``office-v2.yaml``). v2 is the
current world: the bare config names ``hallway`` and ``office``, :func:`env`,
:func:`parallel_env` and every default give it. The older ids stay registered, each on its
explicit config (``-v1`` on ``hallway-v1``, ``-v0`` on ``hallway-v0``) with its behaviour
unchanged; the versions and what changed between them are in docs/environments.md.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import gymnasium
import pettingzoo

from mirl_env.lazy import lazy_loader

if TYPE_CHECKING:  # what the names below load, for type checkers and editors
    from mirl_env.batch import BatchPatrol
    from mirl_env.config import EnvConfig, load_config
    from mirl_env.constants import Action, Heading
    from mirl_env.envs import PatrolParallelEnv, PenetrateEnv, PenetrateVectorEnv, ResetNeeded, env, parallel_env
    from mirl_env.errors import ConfigError, MapError, UnknownOptionError
    from mirl_env.interaction import InteractionRule
    from mirl_env.maps import GridMap, load_map, office_floor
    from mirl_env.model import NoiseSampler
    from mirl_env.names import NameNotice
    from mirl_env.world import PatrolWorld, WorldModel, world_model

__version__ = "0.1.0"

#: Where each exported name lives: loaded on first use (PEP 562), so that importing the
#: package (which registers the ids) or one light module of it (``mirl_env.errors``,
#: ``mirl_env.files``) does not load the config schema, scipy or the envs.
_EXPORTS = {
    "Action": "mirl_env.constants",
    "BatchPatrol": "mirl_env.batch",
    "ConfigError": "mirl_env.errors",
    "EnvConfig": "mirl_env.config",
    "GridMap": "mirl_env.maps",
    "Heading": "mirl_env.constants",
    "InteractionRule": "mirl_env.interaction",
    "MapError": "mirl_env.errors",
    "NameNotice": "mirl_env.names",
    "NoiseSampler": "mirl_env.model",
    "PatrolParallelEnv": "mirl_env.envs",
    "PatrolWorld": "mirl_env.world",
    "PenetrateEnv": "mirl_env.envs",
    "PenetrateVectorEnv": "mirl_env.envs",
    "ResetNeeded": "mirl_env.envs",
    "UnknownOptionError": "mirl_env.errors",
    "WorldModel": "mirl_env.world",
    "env": "mirl_env.envs",
    "load_config": "mirl_env.config",
    "load_map": "mirl_env.maps",
    "office_floor": "mirl_env.maps",
    "parallel_env": "mirl_env.envs",
    "world_model": "mirl_env.world",
}

__all__ = [
    "Action",
    "BatchPatrol",
    "ConfigError",
    "EnvConfig",
    "GridMap",
    "Heading",
    "InteractionRule",
    "MapError",
    "NameNotice",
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


_load = lazy_loader(__name__, _EXPORTS, globals())


def __getattr__(name: str) -> Any:
    return _load(name)


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))


MAPS = {"Hallway": "hallway", "Office": "office"}
#: The versions of the ids, each registered on the config ``MAP-VERSION`` (docs/environments.md).
VERSIONS = ("v0", "v1", "v2")


def _register() -> None:
    for title, name in MAPS.items():
        for version in VERSIONS:
            kwargs = {"map": f"{name}-{version}"}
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
