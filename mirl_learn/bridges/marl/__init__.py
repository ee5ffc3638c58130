"""Multi-agent training on the Patrol env (PettingZoo): RLlib with one module per role, or SuperSuit + SB3
(``scripts/train_marl.py`` is the command line).

Two modes, each on the parallel env of a PettingZoo id (default ``mirl/Patrol-Hallway-v2``: agents
``patroller_0``, ``patroller_1``, ``subject_0``)::

    .venv-marl/bin/python scripts/train_marl.py rllib --iterations 5 --seed 0 --out runs/marl/rllib
    .venv/bin/python scripts/train_marl.py sb3 --timesteps 20000 --seed 0 --out runs/marl/sb3

``rllib``: PPO on RLlib's new API stack (RLModule, Learner, EnvRunner, ConnectorV2) through RLlib's
``ParallelPettingZooEnv``, with a ``MultiRLModuleSpec`` of two modules: ``patroller``, shared by both
patrollers (one set of weights, trained on both robots' experience), and ``subject``, the subject's own.
It prints each iteration's mean episode return per module (RLlib's: over its last 100 episodes, a module's
return the sum of its agents') and writes them to ``OUT/metrics.json``, and RLlib's checkpoint to
``OUT/checkpoint/`` (``RLModule.from_checkpoint(OUT/checkpoint/learner_group/learner/rl_module/patroller)``).
``ray[rllib]`` 2.61 pins ``gymnasium==1.2.2``, so this mode runs in ``.venv-marl/``
(``python3 scripts/side_venv.py marl`` builds it), not in mirl's dev venv (gymnasium 1.4).

``sb3``: parameter sharing with SuperSuit and stable-baselines3: one PPO policy acts for all three
agents. ``pettingzoo_env_to_vec_env_v1`` needs every agent to have the same spaces, and the patrollers
observe 14 numbers, the subject 25, so ``pad_observations_v0`` comes first (zero-padding the
patrollers' observations to 25); the action spaces already agree (``Discrete(5)``), so
``pad_action_space_v0`` is not needed. ``agent_indicator_v0(type_only=True)`` then appends a one-hot of
the agent's type (``patroller`` or ``subject``, from PettingZoo's ``<type>_<n>`` names) so the shared
policy knows which role it plays (``--no-agent-indicator`` leaves it out). Each agent is one slot of
the vector env, so ``--timesteps`` counts agent steps (3 per step of a world). It writes
``OUT/model.zip``, ``OUT/env.json`` (the env id, options, wrappers and seed: what rebuilds the env the
model acts in) and ``OUT/metrics.json`` (mean episode return per role after each rollout).

Both modes run on the CPU and are deterministic under ``--seed`` (same machine, thread count and library
versions). :mod:`~mirl_learn.bridges.marl.common` holds what they share (the env, the roles, the
versions), :mod:`~mirl_learn.bridges.marl.rllib` :func:`train_rllib`, :mod:`~mirl_learn.bridges.marl.sb3`
:func:`train_sb3`; each returns the run's metrics (``metrics.json``). A bad env id or option is a
:class:`~mirl_learn.errors.UsageError`, a missing library a
:class:`~mirl_learn.errors.MissingDependencyError`.
"""

from __future__ import annotations

from mirl_learn.bridges.marl.common import DEFAULT_ENV, MODULE_PATH, MODULES, make_parallel, rllib_gymnasium, roles
from mirl_learn.bridges.marl.rllib import train_rllib
from mirl_learn.bridges.marl.sb3 import sb3_vec_env, train_sb3

__all__ = [
    "DEFAULT_ENV",
    "MODULES",
    "MODULE_PATH",
    "make_parallel",
    "rllib_gymnasium",
    "roles",
    "sb3_vec_env",
    "train_rllib",
    "train_sb3",
]
