"""Kinematics and action noise, compiled once per map into tables.

A *pose* is ``cell * 4 + heading``, where ``cell`` indexes the free cells a kind of robot
may stand on (patrollers and the subject have different cell sets). Everything about
motion is in two tables:

* ``next_pose[pose, action]``: the deterministic outcome of each action;
* ``action_noise(success)[a, e]``: the probability that intended action ``a`` executes as
  ``e`` (``success`` on the diagonal, the rest spread uniformly over the other four).

Their product is the sparse transition matrix ``T[pose * A + a, pose']`` that the learner
uses; the env samples the same thing by drawing the executed action and reading
``next_pose``. No other code moves a robot.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from mirl_env.constants import HEADING_DELTA, N_ACTIONS, N_HEADINGS, Action
from mirl_env.maps import GridMap

__all__ = ["Motion", "NoiseSampler", "PairLookup", "action_noise", "compile_motion"]

IntArray = npt.NDArray[np.int64]


def action_noise(
    success: float, n_actions: int = N_ACTIONS, *, reliable_stop: bool = False, failure: str = "uniform"
) -> npt.NDArray[np.float64]:
    """``M[a, e]``: probability that intended action ``a`` is executed as ``e``, shape (A, A).

    The intended action happens with probability ``success``; otherwise, with ``failure``:

    * ``"uniform"``: one of the other ``n_actions - 1`` actions, uniformly (the paper's
      0.67 / 0.33 failure model, which turns a patrol into a random walk);
    * ``"stall"``: a STOP (a robot that fails to act stays where it is, as the paper's robots
      delayed rather than reversed).

    With ``reliable_stop`` a STOP always stays a STOP (the subject holding still at its
    vantage point does not wander off).
    """
    if not 0.0 <= success <= 1.0:
        raise ValueError(f"action success probability must be in [0, 1], got {success}")
    if failure == "uniform":
        M = np.full((n_actions, n_actions), (1.0 - success) / (n_actions - 1))
        np.fill_diagonal(M, success)
    elif failure == "stall":
        M = np.zeros((n_actions, n_actions))
        np.fill_diagonal(M, success)
        M[:, Action.STOP] += 1.0 - success
    else:
        raise ValueError(f"failure must be 'uniform' or 'stall', got {failure!r}")
    if reliable_stop:
        M[Action.STOP] = 0.0
        M[Action.STOP, Action.STOP] = 1.0
    return M


class PairLookup:
    """Vectorised membership ``table[row, col]`` of a sparse bool (R, C) table.

    Dense (a flat bool array indexed by ``row * C + col``) when ``R * C <= dense_limit``,
    else the sorted flat keys of the nonzeros, searched with ``np.searchsorted``.
    """

    def __init__(self, table: sp.csr_matrix, *, dense_limit: int = 1 << 24):
        csr = sp.csr_matrix(table, dtype=bool)
        csr.eliminate_zeros()
        R, C = csr.shape
        self.n_cols = int(C)
        rows = np.repeat(np.arange(R, dtype=np.int64), np.diff(csr.indptr))
        keys = np.sort(rows * C + csr.indices.astype(np.int64))
        self.dense: npt.NDArray[np.bool_] | None = None
        self.keys: IntArray = keys
        if dense_limit >= R * C:
            self.dense = np.zeros(R * C, dtype=bool)
            self.dense[keys] = True

    def __call__(self, rows: npt.ArrayLike, cols: npt.ArrayLike) -> npt.NDArray[np.bool_]:
        """``hit[...] = table[rows[...], cols[...]]`` (same shapes)."""
        q = np.asarray(rows, dtype=np.int64) * self.n_cols + np.asarray(cols, dtype=np.int64)
        if self.dense is not None:
            return self.dense[q]
        if len(self.keys) == 0:
            return np.zeros(q.shape, dtype=bool)
        i = np.minimum(np.searchsorted(self.keys, q), len(self.keys) - 1)
        return np.asarray(self.keys[i] == q)


@dataclass(frozen=True, eq=False)
class NoiseSampler:
    """How a uniform number ``u`` in [0, 1) becomes the executed action: the one sampling rule.

    For intended action ``a`` the outcomes are taken in ``order[a]`` (the intended action
    first, then the others in action order) and ``u`` selects the first whose cumulative
    probability exceeds it. The scalar stepper and the batch stepper both draw executed
    actions through this table, so equal uniforms give equal actions.

    Attributes:
        order: ``order[a, k]``, (A, A): the k-th outcome tried for intended action ``a``.
        thresholds: ``cum[a, k]``, (A, A): cumulative probability up to and including
            ``order[a, k]``; +inf from the last outcome of nonzero probability on, so
            that rounding never selects an impossible action.
    """

    order: IntArray
    thresholds: npt.NDArray[np.float64]

    @classmethod
    def from_noise(cls, noise: npt.NDArray[np.float64]) -> NoiseSampler:
        """The sampler of ``M[a, e]`` (:func:`action_noise`), shape (A, A)."""
        M = np.asarray(noise, dtype=np.float64)
        A = M.shape[0]
        order = np.array([[a] + [e for e in range(A) if e != a] for a in range(A)], dtype=np.int64)
        probs = np.take_along_axis(M, order, axis=1)
        cum = np.cumsum(probs, axis=1)
        for a in range(A):
            cum[a, np.flatnonzero(probs[a] > 0)[-1] :] = np.inf
        for arr in (order, cum):
            arr.setflags(write=False)
        return cls(order, cum)

    @cached_property
    def _distinct_rows(self) -> tuple[npt.NDArray[np.float64], IntArray]:
        """The distinct threshold rows (G, A) and the row of each intended action (A,)."""
        rows, group = np.unique(self.thresholds, axis=0, return_inverse=True)
        return rows, np.asarray(group, dtype=np.int64).reshape(-1)

    def sample(self, intended: npt.ArrayLike, u: npt.ArrayLike) -> IntArray:
        """Executed actions for ``intended`` actions and uniforms ``u`` of the same shape.

        The outcome index is the number of thresholds of row ``a`` at or below ``u``
        (``searchsorted(..., side="right")``: rows are non-decreasing), searched once per
        distinct row (the patrollers' rows are all alike; the subject's STOP row differs)."""
        a = np.asarray(intended, dtype=np.int64)
        uu = np.asarray(u, dtype=np.float64)
        rows, group = self._distinct_rows
        k = np.searchsorted(rows[0], uu, side="right")
        for g in range(1, len(rows)):
            m = group[a] == g
            if m.any():
                k[m] = np.searchsorted(rows[g], uu[m], side="right")
        return self.order[a, k]

    def rows(self) -> list[list[tuple[float, int]]]:
        """Per intended action, its (threshold, outcome) pairs up to the last possible
        outcome: the same table as Python lists, for a fast scalar step."""
        out = []
        for a in range(self.order.shape[0]):
            finite = int(np.isfinite(self.thresholds[a]).sum())
            pairs = [(float(self.thresholds[a, k]), int(self.order[a, k])) for k in range(finite)]
            out.append([*pairs, (float("inf"), int(self.order[a, finite]))])
        return out


@dataclass(frozen=True, eq=False)
class Motion:
    """The kinematics of one kind of robot on one map.

    Attributes:
        cells: ``cells[c] = (row, col)`` of each cell the robot may stand on, shape (C, 2),
            in reading order.
        cell_index: ``cell_index[row, col]``: the cell id, or -1 where the robot may not
            stand; shape (H, W).
        next_pose: ``next_pose[pose, action]``, shape (P, A) with P = 4 C: the pose after
            executing ``action`` without noise. FORWARD into a cell the robot may not
            enter leaves the pose unchanged.
    """

    cells: IntArray
    cell_index: IntArray
    next_pose: IntArray

    @property
    def n_cells(self) -> int:
        return int(self.cells.shape[0])

    @property
    def n_poses(self) -> int:
        return int(self.next_pose.shape[0])

    @property
    def n_actions(self) -> int:
        return int(self.next_pose.shape[1])

    @cached_property
    def pose_cell(self) -> IntArray:
        """``pose_cell[pose]``: the cell id of each pose, shape (P,)."""
        return np.arange(self.n_poses) // N_HEADINGS

    @cached_property
    def pose_heading(self) -> IntArray:
        """``pose_heading[pose]``: the heading of each pose, shape (P,)."""
        return np.arange(self.n_poses) % N_HEADINGS

    @cached_property
    def pose_rc(self) -> IntArray:
        """``pose_rc[pose] = (row, col, heading)``, shape (P, 3)."""
        return np.column_stack([self.cells[self.pose_cell], self.pose_heading])

    @cached_property
    def action_masks(self) -> npt.NDArray[np.int8]:
        """``mask[pose, a]``, (P, A) int8: 1 for every action but a FORWARD that goes nowhere
        (into a wall or a cell this robot may not enter)."""
        mask = np.ones((self.n_poses, self.n_actions), dtype=np.int8)
        mask[self.next_pose[:, Action.FORWARD] == np.arange(self.n_poses), Action.FORWARD] = 0
        mask.setflags(write=False)
        return mask

    def action_mask(self, pose: int) -> npt.NDArray[np.int8]:
        """The (A,) int8 action mask of one pose (a fresh array)."""
        return self.action_masks[pose].copy()

    @staticmethod
    def pose_of(cell: int, heading: int) -> int:
        """The pose id of (cell, heading): ``cell * 4 + heading`` (the one pose codec)."""
        return cell * N_HEADINGS + heading

    @staticmethod
    def cell_of(pose: npt.ArrayLike) -> npt.NDArray[np.int64]:
        """The cell id of each pose (vectorised): ``pose // 4``; -1 stays -1."""
        p = np.asarray(pose)
        return np.where(p >= 0, p // N_HEADINGS, -1)

    def pose(self, row: int, col: int, heading: int) -> int:
        """The pose id of (row, col, heading). Raises ValueError off the robot's cells."""
        h, w = self.cell_index.shape
        if not (0 <= row < h and 0 <= col < w) or self.cell_index[row, col] < 0:
            raise ValueError(f"({row}, {col}) is not a cell this robot may stand on")
        if not 0 <= heading < N_HEADINGS:
            raise ValueError(f"heading must be 0..3 (N, E, S, W), got {heading}")
        return int(self.cell_index[row, col]) * N_HEADINGS + int(heading)

    def transition_matrix(self, noise: npt.NDArray[np.float64]) -> sp.csr_matrix:
        """Sparse ``T[pose * A + a, pose']`` of shape (P*A, P) under the noise ``M[a, e]``
        of :func:`action_noise`.

        Outcomes that coincide (e.g. FORWARD into a wall and STOP) are summed, so each row
        has at most A entries and sums to one.
        """
        P, A = self.n_poses, self.n_actions
        M = np.asarray(noise, dtype=np.float64)
        if M.shape != (A, A):
            raise ValueError(f"noise must have shape (A, A) = ({A}, {A}), got {M.shape}")
        rows = np.repeat(np.arange(P * A), A)  # (P*A*A,): for row (s, a), one entry per executed e
        cols = np.repeat(self.next_pose, A, axis=0).reshape(-1)  # next_pose[s, e] for each (s, a, e)
        data = np.tile(M.reshape(-1), P)  # M[a, e] for each (s, a, e)
        T = sp.csr_matrix((data, (rows, cols)), shape=(P * A, P))
        T.sum_duplicates()
        T.eliminate_zeros()
        return T


def compile_motion(grid_map: GridMap, passable: frozenset[str]) -> Motion:
    """Compile the kinematics of a robot that may stand on the characters ``passable``."""
    mask = np.isin(grid_map.chars, list(passable))
    rs, cs = np.nonzero(mask)
    cells = np.column_stack([rs, cs]).astype(np.int64)
    cell_index = np.full(mask.shape, -1, dtype=np.int64)
    cell_index[rs, cs] = np.arange(len(rs))
    C = len(rs)
    cell = np.repeat(np.arange(C), N_HEADINGS)  # (P,)
    heading = np.tile(np.arange(N_HEADINGS), C)  # (P,)
    delta = np.array(HEADING_DELTA)[heading]  # (P, 2)
    ahead_r = cells[cell, 0] + delta[:, 0]
    ahead_c = cells[cell, 1] + delta[:, 1]
    inside = (ahead_r >= 0) & (ahead_r < mask.shape[0]) & (ahead_c >= 0) & (ahead_c < mask.shape[1])
    ahead = np.full(C * N_HEADINGS, -1, dtype=np.int64)
    ahead[inside] = cell_index[ahead_r[inside], ahead_c[inside]]
    stay = np.arange(C * N_HEADINGS)
    next_pose = np.empty((C * N_HEADINGS, N_ACTIONS), dtype=np.int64)
    next_pose[:, Action.FORWARD] = np.where(ahead >= 0, ahead * N_HEADINGS + heading, stay)
    next_pose[:, Action.STOP] = stay
    next_pose[:, Action.TURN_LEFT] = cell * N_HEADINGS + (heading + 3) % N_HEADINGS
    next_pose[:, Action.TURN_RIGHT] = cell * N_HEADINGS + (heading + 1) % N_HEADINGS
    next_pose[:, Action.TURN_AROUND] = cell * N_HEADINGS + (heading + 2) % N_HEADINGS
    for arr in (cells, cell_index, next_pose):
        arr.setflags(write=False)
    return Motion(cells=cells, cell_index=cell_index, next_pose=next_pose)
