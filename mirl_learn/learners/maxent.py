"""Maximum causal entropy IRL with full observability: the reference learner.

Model (Ziebart 2010; discounted form of Haarnoja et al. 2017's soft Q): the stationary
soft-optimal policy ``pi_theta(a | s) = exp(Q(s, a) - V(s))`` of the reward
``R[s, a] = phi[s, a] @ theta`` under the MDP's own dynamics and discount, where
``Q = R + gamma T V`` and ``V = logsumexp_a Q`` (:func:`~mirl_learn.learners.solvers.soft_value_iteration`).

Data: (state, action) pairs. They need not be contiguous: steps that were not seen are
simply absent, which is what partial observation leaves.

Objective: the log-likelihood ``sum_i log pi_theta(a_i | s_i) - l2 / 2 |theta|^2``,
maximised with L-BFGS-B. Its exact gradient is, for every pair, the observed minus the
expected discounted feature counts from its state,
``psi(s_i, a_i) - sum_a pi_theta(a | s_i) psi(s_i, a)``, where the successor features
``psi = dQ / dtheta`` solve ``psi = phi + gamma T Psi`` with ``Psi(s) = sum_a pi(a | s) psi(s, a)``,
i.e. ``(I - gamma P_pi) Psi = phi_pi``: one sparse LU factorisation and K solves per
evaluation.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import scipy.sparse.linalg as spla
from scipy.optimize import minimize

from mirl_learn.learners.features import as_pairs
from mirl_learn.learners.mdp import TabularMDP
from mirl_learn.learners.solvers import greedy_policy, policy_system, soft_value_iteration, value_iteration

__all__ = ["IRLResult", "maxent_irl", "soft_policy_gradient"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class IRLResult:
    """What an IRL fit returns.

    Attributes:
        weights: ``theta[k]``, (K,).
        policy: ``pi[s]``, (S,): the optimal policy of the learned reward by value iteration
            (how the patrollers' own policies are made).
        soft_policy: ``pi[s, a]``, (S, A): the fitted stochastic policy.
        log_likelihood: of the demonstrated pairs under ``soft_policy``.
        iterations: optimiser iterations.
        seconds: wall time of the fit.
        converged: whether the optimiser reported success.
    """

    weights: FloatArray
    policy: npt.NDArray[np.int64]
    soft_policy: FloatArray
    log_likelihood: float
    iterations: int
    seconds: float
    converged: bool


def soft_policy_gradient(
    mdp: TabularMDP, phi: FloatArray, theta: FloatArray, counts: FloatArray, *, v0: FloatArray | None = None
) -> tuple[float, FloatArray, FloatArray, FloatArray]:
    """Log-likelihood of weighted pairs and its exact gradient in ``theta``.

    Args:
        counts: ``n[s, a]``, (S, A): how often each pair was demonstrated (may be fractional).
        v0: a warm start for the soft values.

    Returns:
        ``(loglik, grad (K,), pi (S, A), V (S,))``.
    """
    S, A, K = phi.shape
    gamma = float(mdp.gamma) if mdp.gamma is not None else 1.0
    R = (phi.reshape(S * A, K) @ theta).reshape(S, A)
    soft = soft_value_iteration(mdp.with_reward(R), v0=v0)
    assert soft.Q is not None
    Q, V, pi = soft.Q, soft.V, soft.pi
    loglik = float((counts * (Q - V[:, None])).sum())
    phi_pi = np.einsum("sa,sak->sk", pi, phi)
    Psi = spla.splu(policy_system(mdp, pi, gamma)).solve(phi_pi)  # (S, K)
    psi = phi + gamma * (mdp.T @ Psi).reshape(S, A, K)  # dQ/dtheta, (S, A, K)
    n_s = counts.sum(axis=1)
    grad = np.einsum("sa,sak->k", counts, psi) - np.einsum("s,sa,sak->k", n_s, pi, psi)
    return loglik, grad, pi, V


def maxent_irl(
    mdp: TabularMDP,
    phi: FloatArray,
    trajectories: Sequence[npt.ArrayLike] | npt.ArrayLike,
    *,
    l2: float = 0.1,
    theta0: npt.ArrayLike | None = None,
    max_iter: int = 200,
    tol: float = 1e-6,
) -> IRLResult:
    """Fit reward weights to demonstrated (state, action) pairs by maximum causal entropy.

    Args:
        mdp: dynamics and discount (``gamma < 1``); its reward is ignored.
        phi: ``phi[s, a, k]``, (S, A, K).
        trajectories: (N_i, 2) arrays of (state, action) rows, or one (N, 2) array;
            missing steps simply left out.
        l2: ridge penalty on the weights (keeps them finite when the data never show
            some feature, e.g. rooms a patroller never entered).
        theta0: starting weights (default zeros).

    Raises:
        ValueError: empty demonstrations, states or actions out of range, wrong shapes.
    """
    S, A = mdp.n_states, mdp.n_actions
    if mdp.gamma is None or not 0.0 < mdp.gamma < 1.0:
        raise ValueError(f"maxent_irl needs a discounted MDP (0 < gamma < 1), got gamma={mdp.gamma}")
    if phi.ndim != 3 or phi.shape[:2] != (S, A):
        raise ValueError(f"phi has shape {phi.shape}; expected (S, A, K) = ({S}, {A}, K)")
    K = phi.shape[2]
    pairs = as_pairs(trajectories, S, A)
    counts = np.zeros((S, A))
    np.add.at(counts, (pairs[:, 0], pairs[:, 1]), 1.0)
    x0 = np.zeros(K) if theta0 is None else np.asarray(theta0, dtype=np.float64)
    if x0.shape != (K,):
        raise ValueError(f"theta0 has shape {x0.shape}; expected ({K},)")
    warm: dict[str, FloatArray] = {}

    def objective(theta: FloatArray) -> tuple[float, FloatArray]:
        loglik, grad, _, V = soft_policy_gradient(mdp, phi, theta, counts, v0=warm.get("V"))
        warm["V"] = V
        return -(loglik - 0.5 * l2 * float(theta @ theta)), -(grad - l2 * theta)

    t0 = time.perf_counter()
    res = minimize(objective, x0, jac=True, method="L-BFGS-B", options={"maxiter": max_iter, "gtol": tol})
    theta = np.asarray(res.x)
    loglik, _, pi, _ = soft_policy_gradient(mdp, phi, theta, counts, v0=warm.get("V"))
    _, Q = value_iteration(mdp.with_reward(phi @ theta))
    return IRLResult(
        weights=theta,
        policy=greedy_policy(Q),
        soft_policy=pi,
        log_likelihood=loglik,
        iterations=int(res.nit),
        seconds=time.perf_counter() - t0,
        converged=bool(res.success),
    )
