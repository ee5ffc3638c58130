"""The RL bridge's names, as plain values importing nothing: what ``mirl train-rl`` and
``mirl rl`` offer as choices, shown by ``--help`` without loading gymnasium's wrappers,
the trial runner or torch."""

from __future__ import annotations

__all__ = ["ALGOS", "BASELINES", "CURRICULA", "REWARDS"]

#: The algorithms :func:`~mirl_learn.bridges.rl.train.train_rl` knows, all with an ``MlpPolicy``.
ALGOS = ("ppo", "dqn", "maskable-ppo")
#: ``reward`` of :func:`~mirl_learn.bridges.rl.train.train_rl`: the env's own, or the benchmark's.
REWARDS = ("benchmark", "env")
#: ``curriculum`` of :func:`~mirl_learn.bridges.rl.train.train_rl`.
CURRICULA = ("none", "path")
#: The policies :func:`evaluate_baseline` plays: the shortest path from t = 0, uniformly
#: random actions, and the benchmark's ``random`` method (wait ``observe_steps``, then leave
#: at a uniformly random time within the next ``window + 1`` steps along the shortest path).
BASELINES = ("shortest-path", "random-actions", "random")
