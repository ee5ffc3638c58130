"""How well a learned model of the patrollers matches the truth.

(``wilson`` and ``summarise``, the success statistics, live in :mod:`mirl_learn.statistics`;
they are importable from here too, as before.)"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from mirl_learn.statistics import summarise, wilson

if TYPE_CHECKING:
    from mirl_env.world import WorldModel
    from mirl_learn.learners.learned import Learned

__all__ = [
    "accuracy_states",
    "behaviour_accuracy",
    "equilibrium_identification",
    "near_optimal_agreement",
    "policy_agreement",
    "summarise",
    "wilson",
]


def _select(n: int, states: npt.ArrayLike | None, weights: npt.ArrayLike | None) -> npt.NDArray[np.float64]:
    w = np.ones(n) if weights is None else np.asarray(weights, dtype=np.float64)
    if w.shape != (n,):
        raise ValueError(f"weights have shape {w.shape}; expected ({n},)")
    if states is not None:
        mask = np.zeros(n, dtype=bool)
        mask[np.asarray(states)] = True
        w = w * mask
    if w.sum() <= 0:
        raise ValueError("no states selected (or all weights zero)")
    return w


def policy_agreement(
    learned: npt.ArrayLike,
    true: npt.ArrayLike,
    *,
    states: npt.ArrayLike | None = None,
    weights: npt.ArrayLike | None = None,
) -> float:
    """Share of states where ``learned[s] == true[s]``: over all states, over ``states``
    (a mask or indices), or weighted by ``weights[s]`` (e.g. visit counts)."""
    learned, true = np.asarray(learned), np.asarray(true)
    if learned.shape != true.shape:
        raise ValueError(f"policies have shapes {learned.shape} and {true.shape}")
    w = _select(len(true), states, weights)
    return float((w * (learned == true)).sum() / w.sum())


def near_optimal_agreement(
    learned: npt.ArrayLike,
    Q_true: npt.ArrayLike,
    *,
    tol: float = 1e-2,
    states: npt.ArrayLike | None = None,
    weights: npt.ArrayLike | None = None,
) -> float:
    """Share of states where the learned action is optimal for the true ``Q[s, a]`` up to
    ``tol``: states where the expert is indifferent between actions (a patroller facing
    a wall may turn left or right) count as agreement whichever the learner picks."""
    learned = np.asarray(learned)
    Q = np.asarray(Q_true)
    if Q.shape[0] != learned.shape[0]:
        raise ValueError(f"learned policy has {learned.shape[0]} states, Q has {Q.shape[0]}")
    ok = Q[np.arange(len(learned)), learned] >= Q.max(axis=1) - tol
    w = _select(len(learned), states, weights)
    return float((w * ok).sum() / w.sum())


def behaviour_accuracy(model: WorldModel, learned: Learned) -> dict[str, float]:
    """Learned behaviour accuracy (the paper, Sec. 5.1), per patroller and joint.

    The share of all states at which the learned behaviour prescribes the true action:
    every pose of each patroller (its policy), plus every *interaction state*, a pair of
    poses ``(p, q)`` of the two patrollers that triggers an interaction, where each robot's
    action is the first action of the equilibrium macro. A method that models interactions
    prescribes its (most weighted) learned equilibrium there; one that does not, its
    policies. Per patroller: its own decisions; joint: all of them. No rescaling.
    """
    true_pi = np.asarray(model.true_policy)
    pi = np.asarray(learned.policies)
    N = true_pi.shape[0]
    p, q = _interaction_states(model)
    rule = model.interaction
    first = rule.macro_table[:, 0]  # each strategy's first action, under the world's macros
    true_eq = tuple(model.config.interaction.equilibrium)
    true_first = [int(first[rule.strategy_index(s)]) for s in true_eq]
    learned_eq = learned.equilibrium if learned.interactions else None
    agree = np.zeros(N)
    total = np.zeros(N)
    for n in range(N):
        agree[n] = float((pi[n] == true_pi[n]).sum())
        total[n] = float(len(true_pi[n]))
    if len(p):
        for role, poses in ((0, p), (1, q)):
            if learned_eq is not None:
                hits = np.full(len(poses), int(first[rule.strategy_index(learned_eq[role])]) == true_first[role])
            else:
                hits = pi[role][poses] == true_first[role]
            agree[role] += float(hits.sum())
            total[role] += float(len(poses))
    out = {name: float(agree[n] / total[n]) for n, name in enumerate(model.agents)}
    out["joint"] = float(agree.sum() / total.sum())
    return out


def _interaction_states(model: WorldModel) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """``(p, q)``: the first and the second patroller's poses of each interaction state
    :func:`behaviour_accuracy` counts; both empty in a world without interactions (or
    with fewer than two patrollers)."""
    partners = model.interaction.partners.tocoo()
    if len(model.agents) < 2 or not model.config.interaction.enabled:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    return partners.row.astype(np.int64), partners.col.astype(np.int64)


def accuracy_states(model: WorldModel) -> dict[str, int]:
    """What :func:`behaviour_accuracy` counts per patroller: ``poses``, every pose of the
    patroller (its policy's decisions, all that :func:`policy_agreement` counts over all
    states), and ``interaction_states``, the pairs of poses that trigger an interaction
    (the first action of the equilibrium's macro; 0 in a world without interactions)."""
    return {"poses": int(model.patroller.n_poses), "interaction_states": len(_interaction_states(model)[0])}


def equilibrium_identification(model: WorldModel, learned: Learned) -> tuple[bool, float] | None:
    """Whether the most weighted candidate equilibrium is the world's true profile, and the
    entropy (nats) of the candidates' weights; None for a model without candidates.

    Apart from :func:`behaviour_accuracy`, which mixes it with the policies: a learner that
    names the truth with weights (0.21, 0.2, 0.2, 0.2, 0.19) identifies it by a hair
    (entropy near log 5 = 1.61), one with (0.96, 0.01, ...) by a margin.
    """
    if not learned.interactions or not len(learned.equilibria):
        return None
    w = np.asarray(learned.equilibrium_weights, dtype=np.float64)
    w = w / w.sum()
    nz = w[w > 0]
    entropy = float(-(nz * np.log(nz)).sum())
    return learned.equilibrium == tuple(model.config.interaction.equilibrium), entropy
