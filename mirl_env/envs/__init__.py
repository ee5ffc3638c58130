"""The environments: :class:`PenetrateEnv` (Gymnasium, the subject alone) and
:class:`PatrolParallelEnv` (PettingZoo, patrollers and subject)."""

from mirl_env.envs._common import subject_observation
from mirl_env.envs.patrol import PatrolParallelEnv, env, parallel_env
from mirl_env.envs.penetrate import PenetrateEnv

__all__ = ["PatrolParallelEnv", "PenetrateEnv", "env", "parallel_env", "subject_observation"]
