"""The linear systems of exact discounted policy evaluation, ``(I - gamma P_pi) V = r``,
built straight from a :class:`~mirl_learn.learners.mdp.TabularMDP`'s sparse transitions.

:func:`policy_matrix` is ``P_pi`` by sparse products (any stochastic policy);
:func:`policy_system` fills ``I - gamma P_pi`` into a cached pattern (the soft solvers and
MaxEnt's gradients); :func:`deterministic_system` gathers it for a deterministic policy from
the rows of the actions taken and :func:`csc_solve` solves it, the same bits as the sparse
expression and ``spsolve`` (policy iteration evaluates thousands of these a fit). Axes:
``pi_sa[s, a]`` (S, A), ``pi[s]`` (S,); matrices (S, S).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from mirl_learn.learners.mdp import TabularMDP

try:  # scipy's kernels behind ``csr[rows]`` and ``csr.tocsc()`` (private: see deterministic_system)
    from scipy.sparse._sparsetools import csr_row_index as _ROW_INDEX
    from scipy.sparse._sparsetools import csr_tocsc as _TOCSC
except ImportError:  # pragma: no cover - a scipy without them: the public operators
    _ROW_INDEX = _TOCSC = None
try:  # SuperLU's driver, the one ``spsolve`` calls (private: see csc_solve)
    from scipy.sparse.linalg._dsolve._superlu import gssv as _GSSV
except ImportError:  # pragma: no cover - a scipy without it: spsolve
    _GSSV = None

__all__ = ["csc_solve", "deterministic_system", "policy_matrix", "policy_system"]

FloatArray = npt.NDArray[np.float64]


def policy_system(mdp: TabularMDP, pi_sa: FloatArray, gamma: float) -> sp.csc_matrix:
    """``I - gamma P_pi``, CSC (S, S), with ``P[s, s'] = sum_a pi[s, a] T[s*A + a, s']``:
    the matrix of every exact policy evaluation (values, visitation, MaxEnt gradients).

    The same entries, to the bit, as ``(sp.identity(S) - gamma * policy_matrix(mdp, pi)).tocsc()``
    (each ``P`` entry summed over actions in the same order), without the sparse products
    and conversions: the pattern (the union over actions of T's, plus the diagonal) and
    where each entry of T lands in it are computed once per dynamics and cached with T's
    layouts, and each call fills the values with one weighted ``bincount``. An entry of P
    that is exactly 0 (a policy that gives an action no probability) stays in the pattern
    as an explicit zero, where the sparse product would drop it.
    """
    S, A = mdp.n_states, mdp.n_actions
    cache = mdp._layouts
    if "policy_system" not in cache:
        T = mdp.T.tocoo()
        src = T.row // A  # the state of T's row s*A + a
        # the pattern of I - gamma P in CSC: (row s, column s') pairs, sorted by column then row
        keys = np.concatenate([T.col.astype(np.int64) * S + src, np.arange(S, dtype=np.int64) * (S + 1)])
        pattern, where = np.unique(keys, return_inverse=True)
        rows, cols = pattern % S, pattern // S
        indptr = np.searchsorted(cols, np.arange(S + 1)).astype(np.int32)
        cache["policy_system"] = (
            T.row.astype(np.int64),  # each T entry's (s*A + a)
            T.data.copy(),
            where[: T.nnz],  # where each T entry adds
            where[T.nnz :],  # where the diagonal is
            rows.astype(np.int32),
            indptr,
        )
    t_row, t_data, dest, diag, indices, indptr = cache["policy_system"]
    P = np.bincount(dest, weights=pi_sa.ravel()[t_row] * t_data, minlength=len(indices))
    data = -(gamma * P)
    data[diag] = 1.0 - gamma * P[diag]
    M = sp.csc_matrix((S, S))
    M.data, M.indices, M.indptr = data, indices, indptr  # canonical by construction: no checks, no copies
    return M


def policy_matrix(mdp: TabularMDP, pi_sa: FloatArray) -> sp.csr_matrix:
    """``P[s, s'] = sum_a pi[s, a] T[s*A + a, s']``, CSR (S, S)."""
    S, A = mdp.n_states, mdp.n_actions
    Pi = sp.csr_matrix((pi_sa.ravel(), np.arange(S * A), np.arange(0, S * A + 1, A)), shape=(S, S * A))
    return (Pi @ mdp.T).tocsr()


def _action_rows(mdp: TabularMDP, gamma: float) -> tuple[sp.csr_matrix, npt.NDArray[np.int64]]:
    """``G``, CSR (S*A, S): row ``s*A + a`` is row ``s`` of ``I - gamma P`` for a policy
    that takes ``a`` in ``s`` (``1 - gamma t`` on the diagonal, ``-(gamma t)`` elsewhere, the
    zeros of T dropped, columns sorted), and each row's length; cached with T's layouts."""
    cache = mdp._layouts
    key = f"action_rows {gamma!r}"
    if key not in cache:
        S, A = mdp.n_states, mdp.n_actions
        T = mdp.T.copy()
        T.sum_duplicates()  # as the sparse product sums a row's repeated columns
        T = T.tocoo()
        keep = T.data != 0.0
        row, col, t = T.row[keep].astype(np.int64), T.col[keep].astype(np.int64), T.data[keep]
        state = row // A
        on_diag = col == state
        # every (s*A + a, s) once: the diagonal of a row without a self-transition is 1
        diag = np.ones(S * A)
        diag[row[on_diag]] = 1.0 - gamma * t[on_diag]
        r = np.concatenate([row[~on_diag], np.arange(S * A, dtype=np.int64)])
        c = np.concatenate([col[~on_diag], np.repeat(np.arange(S, dtype=np.int64), A)])
        v = np.concatenate([-(gamma * t[~on_diag]), diag])
        G = sp.csr_matrix((v, (r, c)), shape=(S * A, S))
        G.sum_duplicates()  # sorts each row's columns; each (row, column) is there once
        G.indices = G.indices.astype(np.int32)
        G.indptr = G.indptr.astype(np.int32)
        cache[key] = (G, np.diff(G.indptr).astype(np.int64))
    return cache[key]


def deterministic_system(
    mdp: TabularMDP, pi: npt.NDArray[np.int64], gamma: float
) -> tuple[FloatArray, npt.NDArray[np.intc], npt.NDArray[np.intc]]:
    """``I - gamma P_pi`` for a deterministic policy ``pi[s]`` (S,), as the CSC arrays
    ``(data, indices, indptr)`` of an (S, S) matrix: the rows ``s*A + pi[s]`` of
    :func:`_action_rows`, gathered and converted by scipy's CSR kernels.

    The same matrix, to the bit and in the same canonical layout (sorted row indices, no
    explicit zeros), as ``(sp.identity(S) - gamma * policy_matrix(mdp, one_hot)).tocsc()``:
    the sparse product of a one-hot policy adds ``0 * t`` and ``1 * t`` (so the entry is
    ``t``) and drops the sums that are zero; the difference stores ``1 - gamma t`` on the
    diagonal and ``0 - gamma t = -(gamma t)`` elsewhere. So the sparse LU solve that
    follows takes the same input and gives the same values, without scipy's product,
    difference and format checks (most of an evaluation's time at a few hundred states).
    """
    S, A = mdp.n_states, mdp.n_actions
    G, lengths = _action_rows(mdp, gamma)
    rows = np.arange(S, dtype=np.int64) * A + pi
    if _ROW_INDEX is None or _TOCSC is None:
        M = G[rows].tocsc()
        return M.data, M.indices.astype(np.intc), M.indptr.astype(np.intc)
    Bp = np.zeros(S + 1, dtype=np.int32)
    np.cumsum(lengths[rows], out=Bp[1:])
    nnz = int(Bp[-1])
    Bj, Bx = np.empty(nnz, dtype=np.int32), np.empty(nnz)
    _ROW_INDEX(S, rows.astype(np.int32), G.indptr, G.indices, G.data, Bj, Bx)
    indptr, indices, data = np.empty(S + 1, dtype=np.intc), np.empty(nnz, dtype=np.intc), np.empty(nnz)
    _TOCSC(S, S, Bp, Bj, Bx, indptr, indices, data)
    return data, indices, indptr


def csc_solve(
    data: FloatArray, indices: npt.NDArray[np.intc], indptr: npt.NDArray[np.intc], b: FloatArray
) -> FloatArray:
    """``x`` with ``M x = b`` for the square CSC matrix ``M`` of these arrays (canonical,
    float64, ``intc`` indices): the call ``spla.spsolve(M, b)`` makes (SuperLU's ``gssv``,
    its default column ordering), so the same bits, without building a scipy matrix."""
    n = len(indptr) - 1
    if _GSSV is None:
        return np.asarray(spla.spsolve(sp.csc_matrix((data, indices, indptr), shape=(n, n)), b))
    x, info = _GSSV(n, len(data), data, indices, indptr, np.array(b, dtype=np.float64), 1, options={"ColPerm": None})
    if info != 0:
        x.fill(np.nan)  # what spsolve returns for an exactly singular matrix (with a warning)
    return np.asarray(x).ravel()
