"""mirl_learn: MDP math, games, IRL learners and the ``mirl`` command line.

Array axes follow the names: ``T[s * A + a, s']``, ``phi[s, a, k]``, ``pi[t, s, a]``,
``D[t, s]``. Every MDP of a patroller is read from mirl_env's compiled world.
"""

from mirl_learn.clairvoyant import EpisodeFuture, realised_future, undetected_route
from mirl_learn.features import policy_feature_expectations, trajectory_feature_counts
from mirl_learn.games import NormalFormGame, corridor_game, pure_nash_equilibria
from mirl_learn.learned import Learned
from mirl_learn.maxent import IRLResult, maxent_irl
from mirl_learn.mdp import TabularMDP, patroller_mdp
from mirl_learn.methods import available_methods, get_method, register_method
from mirl_learn.metrics import (
    behaviour_accuracy,
    equilibrium_identification,
    near_optimal_agreement,
    policy_agreement,
)
from mirl_learn.mirl import mirl_interaction, mirl_star
from mirl_learn.observations import Observations, from_log, from_sightings
from mirl_learn.planner import Plan, plan, watch_from_poses
from mirl_learn.planning import PlanningPolicy
from mirl_learn.projection import occupancy, simulate
from mirl_learn.solvers import (
    greedy_policy,
    policy_evaluation,
    soft_value_iteration,
    state_action_visitation,
    state_visitation,
    value_iteration,
)
from mirl_learn.subject import Report, SubjectPolicy, SubjectSettings, SubjectView
from mirl_learn.trial import TrialResult, run_trial

__all__ = [
    "EpisodeFuture",
    "IRLResult",
    "Learned",
    "NormalFormGame",
    "Observations",
    "Plan",
    "PlanningPolicy",
    "Report",
    "SubjectPolicy",
    "SubjectSettings",
    "SubjectView",
    "TabularMDP",
    "TrialResult",
    "available_methods",
    "behaviour_accuracy",
    "corridor_game",
    "equilibrium_identification",
    "from_log",
    "from_sightings",
    "get_method",
    "greedy_policy",
    "maxent_irl",
    "mirl_interaction",
    "mirl_star",
    "near_optimal_agreement",
    "occupancy",
    "patroller_mdp",
    "plan",
    "policy_agreement",
    "policy_evaluation",
    "policy_feature_expectations",
    "pure_nash_equilibria",
    "realised_future",
    "register_method",
    "run_trial",
    "simulate",
    "soft_value_iteration",
    "state_action_visitation",
    "state_visitation",
    "trajectory_feature_counts",
    "undetected_route",
    "value_iteration",
    "watch_from_poses",
]
