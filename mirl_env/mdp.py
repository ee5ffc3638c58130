"""A minimal sparse value iteration, so that mirl_env can compute the patrollers' true
policies without importing mirl_learn. mirl_learn's solvers build on this function."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp


def value_iteration(
    T: sp.csr_matrix,
    R: npt.NDArray[np.float64],
    gamma: float,
    *,
    tol: float = 1e-8,
    max_iter: int = 100_000,
    v0: npt.NDArray[np.float64] | None = None,
    T_action_major: sp.csr_matrix | None = None,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Discounted value iteration over sparse transitions.

    Args:
        T: ``T[s * A + a, s']``, CSR of shape (S*A, S).
        R: ``R[s, a]``, shape (S, A).
        gamma: discount in (0, 1).
        tol: stop when the sup-norm change of V falls below ``tol * (1 - gamma) / gamma``,
            which bounds the error of V by ``tol``.
        v0: a warm start for V (e.g. the values of a nearby reward).
        T_action_major: ``T`` with rows reordered to ``a * S + s``, if the caller has it
            (built here otherwise).

    Returns:
        ``V[s]`` of shape (S,) and ``Q[s, a]`` of shape (S, A) (a transposed view of an
        action-major array).
    """
    S, A = R.shape
    if T.shape != (S * A, S):
        raise ValueError(f"T has shape {T.shape}, expected (S*A, S) = ({S * A}, {S}) for R of shape {R.shape}")
    if not 0.0 < gamma < 1.0:
        raise ValueError(f"gamma must be in (0, 1), got {gamma}")
    # action-major rows (a * S + s): Q comes out as a contiguous [a, s] array, whose max
    # over actions is an elementwise pass rather than a slow reduction over a short axis
    if T_action_major is None:
        T_action_major = action_major(T, S, A)
    T_am = T_action_major
    R_as = np.ascontiguousarray(R.T)
    V = np.zeros(S) if v0 is None else np.array(v0, dtype=np.float64)
    threshold = tol * (1.0 - gamma) / gamma
    for _ in range(max_iter):
        Q = (T_am @ V).reshape(A, S)
        Q *= gamma
        Q += R_as
        V_new = Q.max(axis=0)
        if np.abs(V_new - V).max() < threshold:
            return V_new, Q.T
        V = V_new
    raise RuntimeError(f"value iteration did not converge in {max_iter} iterations")


def action_major(T: sp.csr_matrix, S: int, A: int) -> sp.csr_matrix:
    """``T[s * A + a, s']`` with its rows reordered to ``a * S + s``, CSR (A*S, S)."""
    order = (np.arange(S)[None, :] * A + np.arange(A)[:, None]).ravel()
    return sp.csr_matrix(T)[order]
