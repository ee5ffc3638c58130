"""Model-free RL baselines: stable-baselines3 agents trained on the subject's Gymnasium env.

The question a reader of the paper asks first: how does learning the patrollers' rewards
compare with simply training an RL agent in the same env on the same partial view?

* :mod:`~mirl_learn.bridges.rl.train`: :func:`train_rl` trains one (PPO, DQN, maskable PPO) and
  writes its learning curve (``training.csv``);
* :mod:`~mirl_learn.bridges.rl.wrappers`: what training wraps the env in: the benchmark's reward
  (:class:`BenchmarkReward`: 1 on reaching a goal, 0 for detection or timeout), optional
  potential-based goal shaping (:class:`GoalShaping`), a stacked history of the observation
  (:class:`HistoryStack`) and a curriculum over L's start (:class:`StartCurriculum`), all
  recorded in ``env.json`` so that evaluation and trials rebuild what the model sees;
* :mod:`~mirl_learn.bridges.rl.watch`: the hybrid agent's extra input, L's projected watch from a
  learned model of the patrollers (:class:`~mirl_learn.bridges.rl.watch.WatchInput`, ``--watch``);
* :mod:`~mirl_learn.bridges.rl.artifacts`: the directory a run writes (``model.zip``, ``env.json``,
  ``tb/``) and the check that refuses an agent of another map, observability or time scale;
* :mod:`~mirl_learn.bridges.rl.evaluate`: :func:`load_rl`, :func:`evaluate_rl` (SB3's
  ``evaluate_policy`` plus our outcome rates with Wilson intervals, or one episode per given
  seed), :func:`evaluate_baseline` (shortest path from t = 0, random actions, the ``random``
  method) on the same seeds, :func:`mcnemar` on two such evaluations, and
  :func:`trial_outcomes`, trials of any method through the sweep's one trial runner, for a
  comparison table (:func:`summarise`);
* :mod:`~mirl_learn.bridges.rl.policy`: :class:`RLPolicy`, the ``rl`` method, a trained agent as L in
  a trial, registered when its module is imported (:func:`mirl_learn.subject.methods.get_method`
  imports it on the first lookup of ``rl``).

stable-baselines3, sb3-contrib, torch and tensorboard are the optional ``rl`` extra
(``pip install "mirl[rl]"``); they are imported only when a function here needs them, and a
missing one raises :class:`RLDependencyError` saying what to install.
"""

from typing import Any

from mirl_env.lazy import lazy_loader

#: Where each name lives, loaded on first use (PEP 562): the command line reads the choices
#: (:mod:`.names`) without loading the env wrappers, the trial runner or torch.
_EXPORTS = {
    "ALGOS": "mirl_learn.bridges.rl.names",
    "BASELINES": "mirl_learn.bridges.rl.names",
    "BenchmarkReward": "mirl_learn.bridges.rl.wrappers",
    "CURRICULA": "mirl_learn.bridges.rl.names",
    "ENV_JSON": "mirl_learn.bridges.rl.artifacts",
    "GoalShaping": "mirl_learn.bridges.rl.wrappers",
    "HistoryBuffer": "mirl_learn.bridges.rl.wrappers",
    "HistoryStack": "mirl_learn.bridges.rl.wrappers",
    "MODEL_ZIP": "mirl_learn.bridges.rl.artifacts",
    "REWARDS": "mirl_learn.bridges.rl.names",
    "RLDependencyError": "mirl_learn.errors",
    "RLEvaluation": "mirl_learn.bridges.rl.evaluate",
    "RLPolicy": "mirl_learn.bridges.rl.policy",
    "StartCurriculum": "mirl_learn.bridges.rl.wrappers",
    "TRAINING_CSV": "mirl_learn.bridges.rl.train",
    "evaluate_baseline": "mirl_learn.bridges.rl.evaluate",
    "evaluate_rl": "mirl_learn.bridges.rl.evaluate",
    "load_rl": "mirl_learn.bridges.rl.evaluate",
    "make_eval_env": "mirl_learn.bridges.rl.evaluate",
    "mcnemar": "mirl_learn.bridges.rl.evaluate",
    "read_env_json": "mirl_learn.bridges.rl.artifacts",
    "summarise": "mirl_learn.statistics",
    "train_rl": "mirl_learn.bridges.rl.train",
    "trial_outcomes": "mirl_learn.bridges.rl.evaluate",
    "wilson": "mirl_learn.statistics",
}

__all__ = [
    "ALGOS",
    "BASELINES",
    "CURRICULA",
    "ENV_JSON",
    "MODEL_ZIP",
    "REWARDS",
    "TRAINING_CSV",
    "BenchmarkReward",
    "GoalShaping",
    "HistoryBuffer",
    "HistoryStack",
    "RLDependencyError",
    "RLEvaluation",
    "RLPolicy",
    "StartCurriculum",
    "evaluate_baseline",
    "evaluate_rl",
    "load_rl",
    "make_eval_env",
    "mcnemar",
    "read_env_json",
    "summarise",
    "train_rl",
    "trial_outcomes",
    "wilson",
]


_load = lazy_loader(__name__, _EXPORTS, globals())


def __getattr__(name: str) -> Any:
    return _load(name)
