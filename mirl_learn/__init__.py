"""mirl_learn: the learners, the subject and its planners, the experiments, the bridges and the
``mirl`` command line.

The subpackages follow the architecture:

* :mod:`mirl_learn.learners`: the tabular MDP math (MDPs, solvers, features, games), the
  patrollers' Monte Carlo projection, the metrics of a learned model and the IRL learners (maxent, mIRL*, mIRL*+Interaction, mirl-em, noise estimation) that fit the
  patrollers' rewards from what L saw;
* :mod:`mirl_learn.subject`: the subject's policy protocol, the methods, the planners,
  the clairvoyant bound and one trial;
* :mod:`mirl_learn.experiments`: sweeps on the transactional store, the results table,
  the metrics and the figures;
* :mod:`mirl_learn.bridges`: the RL baselines (stable-baselines3) and the imitation and
  Minari exporters;
* :mod:`mirl_learn.cli`: the ``mirl`` command.

The names below are importable from ``mirl_learn`` itself; each is loaded on first use, so
``import mirl_learn`` is cheap. Array axes follow the names: ``T[s * A + a, s']``,
``phi[s, a, k]``, ``pi[t, s, a]``, ``D[t, s]``. Every MDP of a patroller is read from
mirl_env's compiled world.
"""

from __future__ import annotations

from typing import Any

from mirl_env.lazy import lazy_loader
from mirl_learn import _moved

_moved.install()  # the modules' paths before the subpackages keep working for one version

#: Each name of ``mirl_learn`` and the module that defines it.
_EXPORTS: dict[str, str] = {
    "EpisodeFuture": "mirl_learn.subject.clairvoyant",
    "IRLResult": "mirl_learn.learners.maxent",
    "Learned": "mirl_learn.learners.learned",
    "NormalFormGame": "mirl_learn.learners.games",
    "Observations": "mirl_learn.learners.observations",
    "Plan": "mirl_learn.subject.planner",
    "PlanningPolicy": "mirl_learn.subject.planning",
    "Report": "mirl_learn.subject.policy",
    "SubjectPolicy": "mirl_learn.subject.policy",
    "SubjectSettings": "mirl_learn.subject.policy",
    "SubjectView": "mirl_learn.subject.policy",
    "TabularMDP": "mirl_learn.learners.mdp",
    "TrialResult": "mirl_learn.subject.trial",
    "available_methods": "mirl_learn.subject.methods",
    "behaviour_accuracy": "mirl_learn.learners.metrics",
    "corridor_game": "mirl_learn.learners.games",
    "equilibrium_identification": "mirl_learn.learners.metrics",
    "from_log": "mirl_learn.learners.observations",
    "from_sightings": "mirl_learn.learners.observations",
    "get_method": "mirl_learn.subject.methods",
    "greedy_policy": "mirl_learn.learners.solvers",
    "maxent_irl": "mirl_learn.learners.maxent",
    "mirl_interaction": "mirl_learn.learners.mirl",
    "mirl_star": "mirl_learn.learners.mirl",
    "near_optimal_agreement": "mirl_learn.learners.metrics",
    "occupancy": "mirl_learn.learners.projection",
    "patroller_mdp": "mirl_learn.learners.mdp",
    "plan": "mirl_learn.subject.planner",
    "policy_agreement": "mirl_learn.learners.metrics",
    "policy_evaluation": "mirl_learn.learners.solvers",
    "policy_feature_expectations": "mirl_learn.learners.features",
    "pure_nash_equilibria": "mirl_learn.learners.games",
    "realised_future": "mirl_learn.subject.clairvoyant",
    "register_method": "mirl_learn.subject.methods",
    "run_trial": "mirl_learn.subject.trial",
    "simulate": "mirl_learn.learners.projection",
    "soft_value_iteration": "mirl_learn.learners.solvers",
    "state_action_visitation": "mirl_learn.learners.solvers",
    "state_visitation": "mirl_learn.learners.solvers",
    "trajectory_feature_counts": "mirl_learn.learners.features",
    "undetected_route": "mirl_learn.subject.clairvoyant",
    "value_iteration": "mirl_learn.learners.solvers",
    "watch_from_poses": "mirl_learn.subject.planner",
}

__all__ = sorted(_EXPORTS)


_load = lazy_loader(__name__, _EXPORTS, globals())


def __getattr__(name: str) -> Any:
    return _load(name)


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
