"""How well a learned policy matches the truth."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = ["near_optimal_agreement", "policy_agreement"]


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
