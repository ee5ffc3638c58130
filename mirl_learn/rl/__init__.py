"""Model-free RL baselines: stable-baselines3 agents trained on the subject's Gymnasium env.

The question a reader of the paper asks first: how does learning the patrollers' rewards
compare with simply training an RL agent in the same env on the same partial view?

* :mod:`~mirl_learn.rl.train`: :func:`train_rl` trains one (PPO, DQN, maskable PPO), with
  optional potential-based goal shaping (:class:`GoalShaping`);
* :mod:`~mirl_learn.rl.artifacts`: the directory a run writes (``model.zip``, ``env.json``,
  ``tb/``) and the check that refuses an agent of another map, observability or time scale;
* :mod:`~mirl_learn.rl.evaluate`: :func:`load_rl`, :func:`evaluate_rl` (SB3's
  ``evaluate_policy`` plus our outcome rates with Wilson intervals) and
  :func:`trial_outcomes`, trials of any method through the sweep's one trial runner, for a
  comparison table (:func:`summarise`);
* :mod:`~mirl_learn.rl.policy`: :class:`RLPolicy`, the ``rl`` method, a trained agent as L in
  a trial. Importing this package registers it (and :func:`mirl_learn.methods.get_method`
  imports it on the first lookup of ``rl``).

stable-baselines3, sb3-contrib, torch and tensorboard are the optional ``rl`` extra
(``pip install "mirl[rl]"``); they are imported only when a function here needs them, and a
missing one raises :class:`RLDependencyError` saying what to install.
"""

from mirl_learn.errors import RLDependencyError
from mirl_learn.metrics import summarise, wilson
from mirl_learn.rl.artifacts import ALGOS, ENV_JSON, MODEL_ZIP, read_env_json
from mirl_learn.rl.evaluate import RLEvaluation, evaluate_rl, load_rl, trial_outcomes
from mirl_learn.rl.policy import RLPolicy
from mirl_learn.rl.train import GoalShaping, train_rl

__all__ = [
    "ALGOS",
    "ENV_JSON",
    "MODEL_ZIP",
    "GoalShaping",
    "RLDependencyError",
    "RLEvaluation",
    "RLPolicy",
    "evaluate_rl",
    "load_rl",
    "read_env_json",
    "summarise",
    "train_rl",
    "trial_outcomes",
    "wilson",
]
