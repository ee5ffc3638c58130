"""Exact solvers for :class:`~mirl_learn.learners.mdp.TabularMDP`, vectorised over the sparse matrix.

Array axes: ``V[s]``, ``Q[s, a]``, ``pi[s, a]`` for stationary and ``V[t, s]``,
``Q[t, s, a]``, ``pi[t, s, a]`` for time-indexed quantities; ``D[t, s]`` visitation.
No Python loop runs over states or actions; the finite-horizon passes loop over time, each
step in preallocated buffers with scipy's CSR kernel called directly (:func:`csr_matvec`),
the same operations as the plain numpy and scipy expressions, so the same bits.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from mirl_env.mdp import value_iteration as _sparse_value_iteration
from mirl_learn.learners.mdp import TabularMDP
from mirl_learn.learners.systems import csc_solve, deterministic_system, policy_matrix, policy_system

try:  # scipy's own CSR kernel, the one ``csr_matrix @ vector`` calls (private: see csr_matvec)
    from scipy.sparse._sparsetools import csr_matvec as _SCIPY_CSR_MATVEC
except ImportError:  # pragma: no cover - a scipy without it: the public operator
    _SCIPY_CSR_MATVEC = None
__all__ = [
    "NEWTON_MAX_STATES",
    "SoftVI",
    "deterministic_visitation",
    "greedy_policy",
    "policy_evaluation",
    "policy_iteration",
    "policy_system",
    "soft_value_iteration",
    "state_action_visitation",
    "state_visitation",
    "value_iteration",
]

FloatArray = npt.NDArray[np.float64]

#: ``y += M @ x`` in place, scipy's CSR kernel (``csr_matvec(n_row, n_col, indptr, indices,
#: data, x, y)``), or None to use the public operator; tests set it to None to check that both
#: paths agree.
_CSR_MATVEC: Callable[..., None] | None = _SCIPY_CSR_MATVEC


def csr_matvec(M: sp.csr_matrix) -> Callable[[FloatArray, FloatArray], None]:
    """``kernel(x, y)`` overwrites ``y`` with ``M @ x``, bit for bit what the operator gives.

    ``x`` (n_col,) and ``y`` (n_row,) must be C-contiguous float64 arrays (``y`` a buffer
    the caller owns, which may be a row of a larger array); they are not checked, as the
    finite-horizon passes call the kernel once a step. With scipy's private kernel this is
    what ``M @ x`` does without its dispatch and allocation (zero the output, then
    ``csr_matvec``, which adds ``M @ x`` to it); without it, or for a matrix the kernel does
    not take as it is, the public operator.
    """
    kernel = _CSR_MATVEC
    n_row, n_col = M.shape
    indptr, indices, data = M.indptr, M.indices, M.data
    if (
        kernel is None
        or data.dtype != np.float64
        or indices.dtype != indptr.dtype
        or indptr.dtype not in (np.int32, np.int64)
        or not (data.flags.c_contiguous and indices.flags.c_contiguous and indptr.flags.c_contiguous)
    ):

        def public(x: FloatArray, y: FloatArray) -> None:
            y[...] = M @ x

        return public

    def private(x: FloatArray, y: FloatArray) -> None:
        y.fill(0.0)
        kernel(n_row, n_col, indptr, indices, data, x, y)

    return private


def _discount(mdp: TabularMDP) -> float:
    if mdp.gamma is None or mdp.gamma >= 1.0:
        raise ValueError(f"a discounted solver needs gamma < 1, got {mdp.gamma}")
    return float(mdp.gamma)


def value_iteration(mdp: TabularMDP, *, tol: float = 1e-8, max_iter: int = 100_000) -> tuple[FloatArray, FloatArray]:
    """Discounted value iteration; returns ``V[s]`` (S,) and ``Q[s, a]`` (S, A), with
    ``|V - V*| <= tol``."""
    return _sparse_value_iteration(
        mdp.T, np.ascontiguousarray(mdp.reward_sa), _discount(mdp), tol=tol, max_iter=max_iter
    )


def greedy_policy(Q: npt.ArrayLike) -> npt.NDArray[np.int64]:
    """``pi[..., s] = argmax_a Q[..., s, a]`` (ties to the lowest action)."""
    return np.asarray(Q).argmax(axis=-1)


def _as_stochastic(pi: npt.ArrayLike, S: int, A: int) -> FloatArray:
    """A policy as action probabilities: (S,) ints -> (S, A) one-hot; (S, A) / (H, S, A) kept."""
    arr = np.asarray(pi)
    if arr.shape == (S,):
        if not np.issubdtype(arr.dtype, np.integer) or arr.min(initial=0) < 0 or arr.max(initial=0) >= A:
            raise ValueError(f"a deterministic policy must hold action indices 0..{A - 1}")
        out = np.zeros((S, A))
        out[np.arange(S), arr] = 1.0
        return out
    if arr.shape[-2:] != (S, A) or arr.ndim not in (2, 3):
        raise ValueError(f"policy has shape {arr.shape}; expected (S,), (S, A) or (H, S, A) with S={S}, A={A}")
    # a time-indexed policy is checked at its first and last step (checking all of a
    # (H, S, A) array would cost as much as computing it)
    probe = arr if arr.ndim == 2 else arr[[0, -1]]
    # np.allclose(sums, 1.0, atol=1e-6) (so rtol 1e-5; NaN and inf fail), without its overhead
    if (probe < -1e-12).any() or not (np.abs(probe.sum(axis=-1) - 1.0) <= 1e-6 + 1e-5).all():
        raise ValueError("policy rows must be probability distributions over actions")
    return arr


def policy_evaluation(mdp: TabularMDP, pi: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Exact discounted values of a stationary policy: ``V[s]`` (S,) and ``Q[s, a]`` (S, A).

    Solves ``(I - gamma P_pi) V = r_pi`` with a sparse direct solver. A deterministic
    policy's matrix is gathered from T's rows (:func:`~mirl_learn.learners.systems.deterministic_system`, the same bits
    as the sparse expression a stochastic policy's goes through).
    """
    gamma = _discount(mdp)
    S, A = mdp.n_states, mdp.n_actions
    arr = np.asarray(pi)
    pi_sa = _as_stochastic(arr, S, A)
    if pi_sa.ndim != 2:
        raise ValueError("policy_evaluation needs a stationary policy of shape (S,) or (S, A)")
    R = mdp.reward_sa
    r_pi = (pi_sa * R).sum(axis=1)
    if arr.shape == (S,):
        V = csc_solve(*deterministic_system(mdp, arr.astype(np.int64, copy=False), gamma), r_pi)
    else:
        V = spla.spsolve((sp.identity(S, format="csc") - gamma * policy_matrix(mdp, pi_sa)).tocsc(), r_pi)
    Q = R + gamma * (mdp.T @ V).reshape(S, A)
    return np.asarray(V), Q


def policy_iteration(
    mdp: TabularMDP, *, pi0: npt.ArrayLike | None = None, max_iter: int = 1000
) -> tuple[FloatArray, FloatArray, npt.NDArray[np.int64]]:
    """Howard's policy iteration: exact ``V[s]``, ``Q[s, a]`` and the optimal ``pi[s]``.

    Each round evaluates the policy exactly (:func:`policy_evaluation`) and switches a
    state's action only where another is better by more than 1e-12 (so ties cannot cycle).
    Warm-started from ``pi0``, it usually needs two or three rounds.
    """
    S = mdp.n_states
    pi = np.zeros(S, dtype=np.int64) if pi0 is None else np.asarray(pi0, dtype=np.int64).copy()
    if pi.shape != (S,):
        raise ValueError(f"pi0 has shape {pi.shape}; expected ({S},)")
    rows = np.arange(S)
    for _ in range(max_iter):
        V, Q = policy_evaluation(mdp, pi)
        best = Q.argmax(axis=1)
        better = Q[rows, best] > Q[rows, pi] + 1e-12
        if not better.any():
            return V, Q, pi
        pi = np.where(better, best, pi)
    raise RuntimeError(f"policy iteration did not converge in {max_iter} rounds")


class SoftVI(NamedTuple):
    """Result of :func:`soft_value_iteration`. Finite horizon H: ``V[t, s]`` (H, S),
    ``Q[t, s, a]`` (H, S, A) (None with ``keep_q=False``), ``pi[t, s, a]`` (H, S, A).
    Discounted: ``V[s]``, ``Q[s, a]``, ``pi[s, a]``."""

    V: FloatArray
    Q: FloatArray | None
    pi: FloatArray


def _softmax_backup(Q: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Stable ``V[s] = logsumexp_a Q[a, s]`` and ``pi[a, s] = exp(Q - V)`` with one
    exponential. Action-major ``[a, s]`` layout: reductions over actions are contiguous."""
    m = Q.max(axis=0)
    e = np.exp(Q - m)
    z = e.sum(axis=0)
    return m + np.log(z), e / z


def _reward_as(mdp: TabularMDP) -> FloatArray:
    """``R[a, s]``, contiguous (A, S)."""
    R = mdp.reward
    if R.ndim == 1:
        return np.broadcast_to(R, (mdp.n_actions, mdp.n_states))
    return np.ascontiguousarray(R.T)


def soft_value_iteration(
    mdp: TabularMDP,
    *,
    horizon: int | None = None,
    keep_q: bool = True,
    tol: float = 1e-10,
    max_iter: int = 100_000,
    dtype: npt.DTypeLike = np.float64,
    v0: npt.ArrayLike | None = None,
    method: str = "auto",
) -> SoftVI:
    """Soft (maximum causal entropy) value iteration.

    Finite horizon ``H`` (``horizon`` or ``mdp.horizon``), the convention of Ziebart (2010)
    and of imitation's ``mce_partition_fh``: ``V_H = 0``,
    ``Q_t = R + gamma_f T V_{t+1}`` (``gamma_f`` = ``mdp.gamma`` or 1),
    ``V_t = logsumexp_a Q_t``, ``pi[t, s, a] = exp(Q_t - V_t)``.

    With no horizon (and ``mdp.gamma < 1``), the discounted fixed point
    ``V = logsumexp_a (R + gamma T V)``, to a Bellman residual below ``tol``; a stationary
    ``pi[s, a]``. ``method`` says how: ``"iterate"`` applies the backup until it moves ``V``
    by less than ``tol`` (about ``log(1/tol) / (1 - gamma)`` backups: 2,000 at gamma =
    0.99); ``"newton"`` is soft policy iteration (Newton's method on the soft Bellman
    equation): evaluate the current softmax policy exactly, ``(I - gamma P_pi) V =
    sum_a pi (R - log pi)``, by a sparse LU solve, back up, repeat; it converges
    quadratically, in a handful of solves. ``"auto"`` takes Newton up to
    :data:`NEWTON_MAX_STATES` states (where a sparse LU is cheap), else iterates.

    The arrays are computed action-major and returned as ``[t, s, a]`` views (index them
    as usual; ``np.ascontiguousarray`` gives a compact copy). ``dtype`` sets the storage
    of the time-indexed ``Q`` and ``pi`` (the recursion itself runs in float64); ``v0``
    warm-starts the discounted iteration. Stable for rewards of any magnitude: every
    exponential is shifted by its maximum.
    """
    S, A = mdp.n_states, mdp.n_actions
    R = _reward_as(mdp)
    Tam = mdp.T_action_major
    H = horizon if horizon is not None else mdp.horizon
    if H is None:
        gamma = _discount(mdp)
        V = np.zeros(S) if v0 is None else np.array(v0, dtype=np.float64)
        if method not in ("auto", "iterate", "newton"):
            raise ValueError(f"method must be 'auto', 'iterate' or 'newton', got {method!r}")
        if method == "newton" or (method == "auto" and S <= NEWTON_MAX_STATES):
            return _soft_newton(mdp, R, gamma, V, tol=tol)
        for _ in range(max_iter):
            Q = R + gamma * (Tam @ V).reshape(A, S)
            V_new, pi = _softmax_backup(Q)
            if np.abs(V_new - V).max() < tol:
                return SoftVI(V_new, Q.T, pi.T)
            V = V_new
        raise RuntimeError(f"discounted soft value iteration did not converge in {max_iter} iterations")
    if int(H) != H or H < 1:
        raise ValueError(f"horizon must be a positive integer, got {H}")
    H = int(H)
    gamma = 1.0 if mdp.gamma is None else float(mdp.gamma)
    V = np.empty((H, S))
    Qs = np.empty((H, A, S), dtype=dtype) if keep_q else None
    pi = np.empty((H, A, S), dtype=dtype)
    # R[a, s] compact (a state reward is a broadcast view): added once a step
    _soft_backward(csr_matvec(Tam), np.ascontiguousarray(R), gamma, V, Qs, pi)
    return SoftVI(V, None if Qs is None else Qs.transpose(0, 2, 1), pi.transpose(0, 2, 1))


def _soft_backward(
    matvec: Callable[[FloatArray, FloatArray], None],
    R: FloatArray,
    gamma: float,
    V: FloatArray,
    Qs: npt.NDArray[np.floating] | None,
    pi: npt.NDArray[np.floating],
) -> None:
    """The finite-horizon soft backups, filling ``V[t, s]`` (H, S), ``Qs[t, a, s]`` (H, A, S)
    (unless None) and ``pi[t, a, s]`` (H, A, S) in place, from ``t = H - 1`` down to 0.

    ``matvec(x, y)`` sets ``y[a * S + s] = (T_action_major @ x)[a * S + s]`` for ``x`` (S,)
    (see :func:`csr_matvec`); ``R[a, s]`` (A, S). Each step runs in three preallocated
    buffers, ``Q[a, s]`` (A, S) and ``m[s]``, ``z[s]`` (S,), with the float64 operations of
    the plain expressions in their order: ``Q = T V_{t+1}``, ``Q *= gamma`` (unless 1),
    ``Q += R``; ``m = Q.max(0)``; ``Q = exp(Q - m)``; ``z = Q.sum(0)``; ``V_t = m + log z``;
    ``pi_t = Q / z``. So the results are the same bits, without the new arrays and the
    operator dispatch of every step, which at a few hundred states cost as much as the
    sparse product.
    """
    H, (A, S) = V.shape[0], R.shape
    Q = np.empty((A, S))
    q = Q.reshape(-1)  # the same memory, (A*S,): row a*S + s of T_action_major
    m, z = np.empty(S), np.empty(S)
    maximum, add, exp, log, divide = np.maximum.reduce, np.add.reduce, np.exp, np.log, np.divide
    for t in range(H - 1, -1, -1):
        if t == H - 1:
            np.copyto(Q, R)  # V_H = 0: Q_{H-1} = R
        else:
            matvec(V[t + 1], q)
            if gamma != 1.0:
                Q *= gamma
            Q += R
        if Qs is not None:
            Qs[t] = Q
        maximum(Q, axis=0, out=m)
        Q -= m
        exp(Q, out=Q)
        add(Q, axis=0, out=z)
        v = V[t]
        log(z, out=v)
        v += m
        divide(Q, z, out=pi[t], casting="same_kind")


#: Up to this many states ``soft_value_iteration(method="auto")`` solves the discounted
#: case by Newton's method (sparse LU solves), above it by plain backups.
NEWTON_MAX_STATES = 20_000


def _soft_newton(mdp: TabularMDP, R: FloatArray, gamma: float, V: FloatArray, *, tol: float) -> SoftVI:
    """Soft policy iteration from ``V`` (S,) for ``R[a, s]``: see :func:`soft_value_iteration`."""
    S, A = mdp.n_states, mdp.n_actions
    Tam = mdp.T_action_major
    for _ in range(200):
        Q = R + gamma * (Tam @ V).reshape(A, S)
        V_new, pi = _softmax_backup(Q)
        if np.abs(V_new - V).max() < tol:
            return SoftVI(V_new, Q.T, pi.T)
        # sum_a pi (R - log pi) = V_new - sum_a pi (Q - R): no log of an underflowed pi
        r_pi = V_new - (pi * (Q - R)).sum(axis=0)
        V = np.asarray(spla.spsolve(policy_system(mdp, np.ascontiguousarray(pi.T), gamma), r_pi))
    raise RuntimeError("soft policy iteration did not converge in 200 rounds")


def state_visitation(
    mdp: TabularMDP, pi: npt.ArrayLike, *, horizon: int | None = None, p0: npt.ArrayLike | None = None
) -> FloatArray:
    """State visitation of a policy.

    Finite horizon ``H``: ``D[t, s]`` of shape (H, S), the probability of being in ``s`` at
    step ``t`` (``D[0] = p0``), so that ``D.sum() == H``. ``pi`` may be (S,) actions,
    (S, A) or (H, S, A) probabilities. With no horizon: the discounted total
    ``D[s] = sum_t gamma^t P(s_t = s)``, solving ``(I - gamma P_pi^T) D = p0``.
    """
    S, A = mdp.n_states, mdp.n_actions
    start = mdp.p0 if p0 is None else np.asarray(p0, dtype=np.float64)
    if start.shape != (S,):
        raise ValueError(f"p0 has shape {start.shape}; expected ({S},)")
    pi_sa = _as_stochastic(pi, S, A)
    H = horizon if horizon is not None else mdp.horizon
    if H is None:
        if pi_sa.ndim != 2:
            raise ValueError("discounted visitation needs a stationary policy")
        gamma = _discount(mdp)
        P = policy_matrix(mdp, pi_sa)
        D = spla.spsolve((sp.identity(S, format="csc") - gamma * P.T).tocsc(), start)
        return np.asarray(D)
    H = int(H)
    if pi_sa.ndim == 3 and pi_sa.shape[0] < H:
        raise ValueError(f"a time-indexed policy covers {pi_sa.shape[0]} steps; the horizon is {H}")
    TT = mdp.T_action_major_transpose
    pi_as = np.swapaxes(pi_sa, -1, -2)  # [.., a, s]: contiguous for policies from soft_value_iteration
    D = np.empty((H, S))
    D[0] = start
    if np.result_type(pi_as.dtype, np.float64) != np.float64:  # e.g. complex: the plain expressions
        for t in range(H - 1):
            p = pi_as[t] if pi_as.ndim == 3 else pi_as
            D[t + 1] = TT @ (p * D[t]).ravel()
        return D
    if pi_as.ndim == 2:
        pi_as = np.ascontiguousarray(pi_as)  # read once a step: compact it once
    _forward(csr_matvec(TT), pi_as, D)
    return D


def _forward(matvec: Callable[[FloatArray, FloatArray], None], pi_as: npt.NDArray[np.generic], D: FloatArray) -> None:
    """The finite-horizon forward pass ``D[t + 1, s'] = sum_{s, a} T[s*A + a, s'] pi[t, a, s]
    D[t, s]``, in place in ``D[t, s]`` (H, S) from its given ``D[0]``.

    ``pi_as`` is ``pi[t, a, s]`` (>= H - 1, A, S) or a stationary ``pi[a, s]`` (A, S), of a
    dtype that promotes with float64 to float64; ``matvec(x, y)`` sets ``y = TT @ x`` for
    ``TT = T_action_major.T`` (S, A*S) (see :func:`csr_matvec`). The same bits as
    ``D[t + 1] = TT @ (pi[t] * D[t]).ravel()``, in one preallocated (A, S) buffer.
    """
    H = D.shape[0]
    x = np.empty(pi_as.shape[-2:])  # x[a, s] = pi[t, a, s] D[t, s]
    flat = x.reshape(-1)
    multiply = np.multiply
    stationary = pi_as.ndim == 2
    for t in range(H - 1):
        multiply(pi_as if stationary else pi_as[t], D[t], out=x)
        matvec(flat, D[t + 1])


def deterministic_visitation(
    mdp: TabularMDP, pis: npt.ArrayLike, *, horizon: int, p0: npt.ArrayLike, total: bool = False
) -> FloatArray:
    """State visitation of ``B`` deterministic stationary policies at once: ``D[t, b, s]``
    (H, B, S) for ``pis[b, s]`` (B, S) action indices, each from ``p0`` (S,); with
    ``total``, only its sum over time, ``mu[b, s]`` (B, S), in memory for two steps.

    ``D[:, b]`` is, to the bit, ``state_visitation(mdp, pis[b], horizon=H, p0=p0)`` (and
    ``mu[b]`` its ``.sum(axis=0)``, which adds the steps in order): the
    one-hot policy's forward pass adds ``t * (1.0 * D[s])`` for the chosen action and
    ``t * 0.0 = 0.0`` for the others, in the order of ``T_action_major.T``'s rows. Here the
    zero terms are left out and the others kept in that order, in one block-diagonal CSR
    matrix of the ``B`` policies' transposed transitions, so one sparse product a step
    serves every policy, over a fifth of the entries (at five actions).
    """
    S, A = mdp.n_states, mdp.n_actions
    P = np.asarray(pis, dtype=np.int64)
    if P.ndim != 2 or P.shape[1] != S or (P.size and (P.min() < 0 or P.max() >= A)):
        raise ValueError(f"pis must be (B, {S}) action indices in 0..{A - 1}, got shape {P.shape}")
    start = np.asarray(p0, dtype=np.float64)
    if start.shape != (S,):
        raise ValueError(f"p0 has shape {start.shape}; expected ({S},)")
    H, B = int(horizon), P.shape[0]
    if H < 1:
        raise ValueError(f"horizon must be a positive integer, got {horizon}")
    TT = mdp.T_action_major_transpose  # (S, A*S): column a*S + s
    row = np.repeat(np.arange(S, dtype=np.int64), np.diff(TT.indptr))
    state, action = TT.indices % S, TT.indices // S
    keep = P[:, state] == action  # (B, nnz): the chosen action's entries, in TT's order
    b, j = np.nonzero(keep)  # sorted by block, then by TT's entry: CSR order of row b*S + row
    counts = np.bincount(b * S + row[j], minlength=B * S)
    indptr = np.zeros(B * S + 1, dtype=TT.indptr.dtype)
    np.cumsum(counts, out=indptr[1:])
    M = sp.csr_matrix((B * S, B * S))
    M.data, M.indices, M.indptr = TT.data[j], (b * S + state[j]).astype(TT.indices.dtype), indptr
    matvec = csr_matvec(M)
    if total:
        cur, nxt = np.tile(start, B), np.empty(B * S)
        mu = cur.copy()
        for _ in range(H - 1):
            matvec(cur, nxt)
            mu += nxt
            cur, nxt = nxt, cur
        return mu.reshape(B, S)
    D = np.empty((H, B * S))
    D[0] = np.tile(start, B)
    for t in range(H - 1):
        matvec(D[t], D[t + 1])
    return D.reshape(H, B, S)


def state_action_visitation(
    mdp: TabularMDP, pi: npt.ArrayLike, *, horizon: int | None = None, p0: npt.ArrayLike | None = None
) -> FloatArray:
    """``D_sa[t, s, a] = D[t, s] pi[t, s, a]`` (H, S, A), or the discounted total (S, A)."""
    S, A = mdp.n_states, mdp.n_actions
    pi_sa = _as_stochastic(pi, S, A)
    D = state_visitation(mdp, pi_sa, horizon=horizon, p0=p0)
    if D.ndim == 1:
        return D[:, None] * pi_sa
    H = D.shape[0]
    return D[:, :, None] * (pi_sa[:H] if pi_sa.ndim == 3 else pi_sa[None])
