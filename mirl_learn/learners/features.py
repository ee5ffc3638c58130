"""Reward features and feature expectations, optionally restricted to observed states.

``phi[s, a, k]`` comes from mirl_env's compiled world (:attr:`WorldModel.phi`); the
functions here count features along demonstrations and in expectation under a policy.
With ``observed`` (a boolean mask over states, or state indices) both counts keep only
the observed states: the constraint of the paper's Eq. 8,
``sum_{s in Obs(S)} mu_pi(s) phi_k(s, pi(s)) = phi_hat_k``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from mirl_learn.learners.mdp import TabularMDP
from mirl_learn.learners.solvers import state_action_visitation

__all__ = ["as_pairs", "observed_mask", "policy_feature_expectations", "trajectory_feature_counts"]

FloatArray = npt.NDArray[np.float64]


def observed_mask(observed: npt.ArrayLike | None, n_states: int) -> npt.NDArray[np.bool_]:
    """A bool mask (S,) from a mask, a list of state indices, or None (all states)."""
    if observed is None:
        return np.ones(n_states, dtype=bool)
    arr = np.asarray(observed)
    if arr.dtype == bool:
        if arr.shape != (n_states,):
            raise ValueError(f"observed mask has shape {arr.shape}; expected ({n_states},)")
        return arr
    idx = arr.astype(np.int64).ravel()
    if idx.size and (idx.min() < 0 or idx.max() >= n_states):
        raise ValueError(f"observed state indices must be in 0..{n_states - 1}")
    mask = np.zeros(n_states, dtype=bool)
    mask[idx] = True
    return mask


def as_pairs(
    trajectories: Sequence[npt.ArrayLike] | npt.ArrayLike, n_states: int, n_actions: int
) -> npt.NDArray[np.int64]:
    """Stack trajectories of (state, action) rows into one (N, 2) int array, validated."""
    if isinstance(trajectories, np.ndarray) and trajectories.ndim == 2:
        parts = [trajectories]
    else:
        parts = [np.asarray(t) for t in trajectories]  # type: ignore[union-attr]
    for i, p in enumerate(parts):
        if p.size and (p.ndim != 2 or p.shape[1] != 2):
            raise ValueError(f"trajectory {i} has shape {p.shape}; expected (N, 2) rows of (state, action)")
        if p.size and not np.issubdtype(p.dtype, np.integer):
            raise ValueError(f"trajectory {i} has dtype {p.dtype}; states and actions must be integers")
    parts = [p if p.size else p.reshape(0, 2) for p in parts]
    pairs = np.concatenate(parts).astype(np.int64) if parts else np.zeros((0, 2), dtype=np.int64)
    if len(pairs) == 0:
        raise ValueError("no (state, action) pairs: the demonstrations are empty")
    s, a = pairs[:, 0], pairs[:, 1]
    if s.min() < 0 or s.max() >= n_states:
        raise ValueError(f"demonstration states must be in 0..{n_states - 1}; found {s.min()}..{s.max()}")
    if a.min() < 0 or a.max() >= n_actions:
        raise ValueError(f"demonstration actions must be in 0..{n_actions - 1}; found {a.min()}..{a.max()}")
    return pairs


def trajectory_feature_counts(
    phi: FloatArray, trajectories: Sequence[npt.ArrayLike] | npt.ArrayLike, *, observed: npt.ArrayLike | None = None
) -> FloatArray:
    """``sum phi[s_t, a_t, k]`` over the demonstrated pairs (in observed states), shape (K,)."""
    S, A, _ = phi.shape
    pairs = as_pairs(trajectories, S, A)
    keep = observed_mask(observed, S)[pairs[:, 0]]
    return phi[pairs[keep, 0], pairs[keep, 1]].sum(axis=0)


def policy_feature_expectations(
    mdp: TabularMDP,
    phi: FloatArray,
    pi: npt.ArrayLike,
    *,
    horizon: int | None = None,
    p0: npt.ArrayLike | None = None,
    observed: npt.ArrayLike | None = None,
) -> FloatArray:
    """``sum_{t, s in Obs, a} D[t, s] pi[t, s, a] phi[s, a, k]``, shape (K,): the expected
    feature counts of a policy over the horizon (or discounted), in observed states only."""
    if phi.shape[:2] != (mdp.n_states, mdp.n_actions):
        raise ValueError(f"phi has shape {phi.shape}; expected (S, A, K) with S={mdp.n_states}, A={mdp.n_actions}")
    D_sa = state_action_visitation(mdp, pi, horizon=horizon, p0=p0)
    if D_sa.ndim == 3:
        D_sa = D_sa.sum(axis=0)
    D_sa = D_sa * observed_mask(observed, mdp.n_states)[:, None]
    return np.einsum("sa,sak->k", D_sa, phi)
