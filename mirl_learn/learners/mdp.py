"""Tabular MDPs over sparse transitions.

``T[s * A + a, s']`` is a CSR matrix of shape (S*A, S): row ``s*A + a`` holds the
distribution of the next state after action ``a`` in state ``s``. A patroller's MDP is
read straight from mirl_env's compiled world (:func:`patroller_mdp`): the same tables
the environment steps with.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from mirl_env.files import atomic_open
from mirl_env.mdp import action_major
from mirl_env.world import WorldModel

__all__ = ["TabularMDP", "patroller_mdp"]

FloatArray = npt.NDArray[np.float64]
_ROW_TOL = 1e-8


@dataclass(frozen=True, eq=False)
class TabularMDP:
    """A finite MDP with sparse transitions.

    Attributes:
        T: ``T[s * A + a, s']``, CSR of shape (S*A, S), rows summing to one.
        reward: ``R[s]`` of shape (S,) or ``R[s, a]`` of shape (S, A).
        p0: initial distribution ``p0[s]``, shape (S,).
        n_actions: A.
        horizon: number of steps of a finite-horizon problem, or None.
        gamma: discount in (0, 1] (1 only with a horizon), or None for undiscounted
            finite horizon.
    """

    T: sp.csr_matrix
    reward: FloatArray
    p0: FloatArray
    n_actions: int
    horizon: int | None = None
    gamma: float | None = None

    def __post_init__(self) -> None:
        A = int(self.n_actions)
        if A < 1:
            raise ValueError(f"n_actions must be at least 1, got {A}")
        if not sp.issparse(self.T):
            raise ValueError(f"T must be a scipy.sparse matrix of shape (S*A, S), got {type(self.T).__name__}")
        T = sp.csr_matrix(self.T, dtype=np.float64)
        rows, S = T.shape
        if rows != S * A:
            raise ValueError(f"T has shape {T.shape}; with n_actions={A} it must be (S*A, S) = ({S * A}, {S})")
        if T.nnz and not np.isfinite(T.data).all():
            raise ValueError("T has non-finite entries")
        if T.nnz and T.data.min() < 0:
            bad = int(np.argmin(T.data))
            raise ValueError(f"T has a negative entry {T.data[bad]:.3g}")
        sums = np.asarray(T.sum(axis=1)).ravel()
        off = np.flatnonzero(np.abs(sums - 1.0) > _ROW_TOL)
        if len(off):
            r = int(off[0])
            raise ValueError(
                f"T rows must sum to one; {len(off)} do not, e.g. row {r} (state {r // A}, action {r % A}) sums to {sums[r]:.6g}"
            )
        R = np.asarray(self.reward, dtype=np.float64)
        if R.shape not in ((S,), (S, A)):
            raise ValueError(f"reward has shape {R.shape}; expected (S,) = ({S},) or (S, A) = ({S}, {A})")
        if not np.isfinite(R).all():
            raise ValueError("reward has non-finite entries")
        p0 = np.asarray(self.p0, dtype=np.float64)
        if p0.shape != (S,):
            raise ValueError(f"p0 has shape {p0.shape}; expected (S,) = ({S},)")
        if (p0 < 0).any() or abs(p0.sum() - 1.0) > 1e-8:
            raise ValueError(f"p0 must be a distribution (non-negative, summing to one); it sums to {p0.sum():.6g}")
        if self.horizon is not None and (int(self.horizon) != self.horizon or self.horizon < 1):
            raise ValueError(f"horizon must be a positive integer or None, got {self.horizon}")
        if self.gamma is not None and not 0.0 < self.gamma <= 1.0:
            raise ValueError(f"gamma must be in (0, 1], got {self.gamma}")
        if self.horizon is None and (self.gamma is None or self.gamma >= 1.0):
            raise ValueError("an MDP needs a horizon, or a discount gamma < 1")
        object.__setattr__(self, "T", T)
        object.__setattr__(self, "reward", R)
        object.__setattr__(self, "p0", p0)
        object.__setattr__(self, "n_actions", A)

    @property
    def n_states(self) -> int:
        return int(self.T.shape[1])

    @property
    def reward_sa(self) -> FloatArray:
        """``R[s, a]``, shape (S, A) (a state reward broadcast over actions)."""
        R = self.reward
        return np.broadcast_to(R[:, None], (self.n_states, self.n_actions)) if R.ndim == 1 else R

    @cached_property
    def _layouts(self) -> dict[str, sp.csr_matrix]:
        return {}

    @property
    def T_action_major(self) -> sp.csr_matrix:
        """``T`` with rows reordered to ``a * S + s``, CSR (A*S, S): then ``T @ V`` reshapes
        to a contiguous ``[a, s]`` array, whose reductions over actions are fast. Cached
        and shared by :meth:`with_reward`."""
        cache = self._layouts
        if "am" not in cache:
            cache["am"] = action_major(self.T, self.n_states, self.n_actions)
        return cache["am"]

    @property
    def T_action_major_transpose(self) -> sp.csr_matrix:
        """``T_action_major.T`` as CSR (S, A*S), for forward (visitation) passes."""
        cache = self._layouts
        if "am_t" not in cache:
            cache["am_t"] = self.T_action_major.T.tocsr()
        return cache["am_t"]

    def with_reward(self, reward: npt.ArrayLike) -> TabularMDP:
        """The same dynamics with another reward (the cached layouts of T are shared).

        Only the reward is checked: the rest was when this MDP was made (a learner calls
        this at every evaluation of its objective)."""
        S, A = self.n_states, self.n_actions
        R = np.asarray(reward, dtype=np.float64)
        if R.shape not in ((S,), (S, A)):
            raise ValueError(f"reward has shape {R.shape}; expected (S,) = ({S},) or (S, A) = ({S}, {A})")
        if not np.isfinite(R).all():
            raise ValueError("reward has non-finite entries")
        new = object.__new__(TabularMDP)
        for name, value in (
            ("T", self.T),
            ("reward", R),
            ("p0", self.p0),
            ("n_actions", A),
            ("horizon", self.horizon),
            ("gamma", self.gamma),
        ):
            object.__setattr__(new, name, value)
        new.__dict__["_layouts"] = self._layouts
        return new

    def save_npz(self, path: str | Path) -> Path:
        """Write the MDP as .npz (keys T_data, T_indices, T_indptr, n_states, n_actions,
        reward, p0, horizon (-1: none), gamma (NaN: none)); plain arrays, readable with
        numpy alone (``scripts/imitation_kernels.py`` hands them to the imitation library)."""
        path = Path(path)
        with atomic_open(path) as fh:
            np.savez(
                fh,
                T_data=self.T.data,
                T_indices=self.T.indices,
                T_indptr=self.T.indptr,
                n_states=self.n_states,
                n_actions=self.n_actions,
                reward=self.reward,
                p0=self.p0,
                horizon=-1 if self.horizon is None else int(self.horizon),
                gamma=np.nan if self.gamma is None else float(self.gamma),
            )
        return path

    @classmethod
    def load_npz(cls, path: str | Path) -> TabularMDP:
        """Read an MDP written by :meth:`save_npz`. Raises ValueError naming missing keys."""
        with np.load(path, allow_pickle=False) as z:
            need = ["T_data", "T_indices", "T_indptr", "n_states", "n_actions", "reward", "p0", "horizon", "gamma"]
            missing = [k for k in need if k not in z]
            if missing:
                raise ValueError(f"{path}: not a mirl MDP file; missing keys {missing}")
            S, A = int(z["n_states"]), int(z["n_actions"])
            T = sp.csr_matrix((z["T_data"], z["T_indices"], z["T_indptr"]), shape=(S * A, S))
            horizon = int(z["horizon"])
            gamma = float(z["gamma"])
            return cls(T, z["reward"], z["p0"], A, None if horizon < 0 else horizon, None if np.isnan(gamma) else gamma)


def patroller_mdp(
    model: WorldModel,
    patroller: int = 0,
    *,
    reward: npt.ArrayLike | None = None,
    horizon: int | None = None,
    gamma: float | None = None,
    p0: npt.ArrayLike | None = None,
) -> TabularMDP:
    """Patroller ``patroller``'s MDP from mirl_env's compiled tables.

    Transitions are ``model.T`` (the env's own kinematics and noise); the reward defaults
    to the patroller's true reward ``phi @ w``; ``p0`` to uniform over hallway poses;
    ``gamma`` to the config's discount when no horizon is given.
    """
    R = model.reward(patroller) if reward is None else np.asarray(reward, dtype=np.float64)
    if p0 is None:
        p = np.zeros(model.patroller.n_poses)
        p[model.patrol_start_poses] = 1.0 / len(model.patrol_start_poses)
    else:
        p = np.asarray(p0, dtype=np.float64)
    if gamma is None and horizon is None:
        gamma = model.config.patrollers.discount
    return TabularMDP(model.T, R, p, model.patroller.n_actions, horizon, gamma)
