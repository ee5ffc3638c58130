"""The environments: :class:`PenetrateEnv` (Gymnasium, the subject alone), its native vector
env :class:`PenetrateVectorEnv` (Gymnasium, many worlds on the batch stepper) and
:class:`PatrolParallelEnv` (PettingZoo, patrollers and subject)."""

from mirl_env.envs._common import ResetNeeded, subject_observation
from mirl_env.envs.patrol import PatrolParallelEnv, env, parallel_env
from mirl_env.envs.penetrate import PenetrateEnv
from mirl_env.envs.vector import PenetrateVectorEnv

__all__ = [
    "PatrolParallelEnv",
    "PenetrateEnv",
    "PenetrateVectorEnv",
    "ResetNeeded",
    "env",
    "parallel_env",
    "subject_observation",
]
