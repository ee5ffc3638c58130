"""mirl_learn: MDP math, games, IRL learners and the ``mirl`` command line.

Array axes follow the names: ``T[s * A + a, s']``, ``phi[s, a, k]``, ``pi[t, s, a]``,
``D[t, s]``. Every MDP of a patroller is read from mirl_env's compiled world.
"""

from mirl_learn.features import policy_feature_expectations, trajectory_feature_counts
from mirl_learn.games import NormalFormGame, corridor_game, pure_nash_equilibria
from mirl_learn.maxent import IRLResult, maxent_irl
from mirl_learn.mdp import TabularMDP, patroller_mdp
from mirl_learn.metrics import near_optimal_agreement, policy_agreement
from mirl_learn.solvers import (
    greedy_policy,
    policy_evaluation,
    soft_value_iteration,
    state_action_visitation,
    state_visitation,
    value_iteration,
)

__all__ = [
    "IRLResult",
    "NormalFormGame",
    "TabularMDP",
    "corridor_game",
    "greedy_policy",
    "maxent_irl",
    "near_optimal_agreement",
    "patroller_mdp",
    "policy_agreement",
    "policy_evaluation",
    "policy_feature_expectations",
    "pure_nash_equilibria",
    "soft_value_iteration",
    "state_action_visitation",
    "state_visitation",
    "trajectory_feature_counts",
    "value_iteration",
]
