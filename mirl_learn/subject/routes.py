"""The route planner: a fixed shortest route to each goal, scored against the projected
patrollers at every start time; L takes the best (start time, goal) and commits to it.

:func:`plan_routes` scores routes with :func:`caught_on`, the probability that L is caught
on a walk given the projected patrollers' occupancies (``dense_detects``: which patroller
pose detects which subject cell). The time-indexed MDP of the paper is
:mod:`mirl_learn.subject.planner`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from mirl_learn.subject.paths import path_poses, shortest_path_policy

__all__ = ["Exposure", "RoutePlan", "WatchModel", "caught_on", "dense_detects", "plan_routes"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


class WatchModel(Protocol):
    """What :func:`watch_from_poses` reads: the detection table ``detects[p, c]``."""

    @property
    def detects(self) -> sp.spmatrix | sp.sparray | npt.ArrayLike:
        """Whether a patroller in pose ``p`` detects the subject in subject cell ``c``, (P, Cs)."""
        ...


@dataclass(frozen=True)
class RoutePlan:
    """The best (start time, goal) for a fixed shortest route, scored against projections.

    Attributes:
        go_time: time index (from now) at which L should leave.
        goal: the goal cell (subject cell id) of the route.
        policy: ``pi[pose]``, (Ps,): the shortest-path policy to that goal.
        poses: the route's noiseless poses, from the start pose to the goal.
        success: ``p[g, tau]``, (G, W+1): the probability of getting through, per goal and start time.
        p_success: the best of them.
    """

    go_time: int
    goal: int
    policy: IntArray
    poses: list[int]
    success: FloatArray
    p_success: float

    @property
    def value(self) -> float:
        """+1 for the goal, -1 when caught: ``2 p - 1`` (the route cannot time out)."""
        return 2.0 * self.p_success - 1.0

    def should_go(self) -> bool:
        return self.value > 0.0


def plan_routes(
    model: Any, poses: npt.ArrayLike, weights: npt.ArrayLike, *, window: int, start_pose: int | None = None
) -> RoutePlan:
    """Score the shortest route to each goal, for every start time in ``[0, window]``,
    against joint projected rollouts, rollout by rollout.

    Unlike :func:`plan`, whose caught state is entered step by step with the marginal
    probability that some patroller watches the cell (independent across steps), this keeps
    the correlations of each rollout: a patroller that would see L on five consecutive steps
    counts once. It plans less (fixed routes, noiseless) and judges better.

    Args:
        poses: ``poses[b, i, n]``, (B, T+1, N): patroller poses at time index i from now
            (-1: inactive), e.g. ``Rollouts.poses[:, now - t0:]``.
        weights: ``w[b]``, (B,).
        window: latest start time index.
    """
    roll = np.asarray(poses, dtype=np.int64)
    w = np.asarray(weights, dtype=np.float64)
    start = model.subject_start if start_pose is None else int(start_pose)
    detects = dense_detects(model)
    goals = sorted(model.goal_cells)
    success = np.zeros((len(goals), window + 1))
    routes = []
    waits = np.arange(window + 1)
    for g, goal in enumerate(goals):
        policy = shortest_path_policy(model, frozenset({goal}))
        route = path_poses(model, policy, start)
        routes.append((policy, route))
        cells = model.subject.pose_cell[route[1:]]  # L's cell at steps 1..L
        caught, valid = caught_on(detects, roll, cells, waits=waits)
        success[g] = (w[:, None] * ~caught).sum(axis=0) * valid  # routes past the horizon score 0
    best_g, best_tau = (int(i) for i in np.unravel_index(int(np.argmax(success)), success.shape))
    policy, route = routes[best_g]
    return RoutePlan(best_tau, goals[best_g], policy, route, success, float(success[best_g, best_tau]))


def dense_detects(model: WatchModel) -> npt.NDArray[np.bool_]:
    """``detects[p, c]``, (P, Cs) bool, dense (for gathers over rollouts)."""
    raw = model.detects
    if sp.issparse(raw):
        return np.asarray(sp.csr_matrix(raw).toarray(), dtype=bool)
    return np.asarray(raw, dtype=bool)


def caught_on(
    detects: npt.NDArray[np.bool_],
    poses: npt.ArrayLike,
    cells: npt.ArrayLike,
    *,
    waits: npt.ArrayLike,
    offset: int = 0,
    wait_cell: int | None = None,
) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.bool_]]:
    """Whether L is seen on a timed route, rollout by rollout, for several waits before it.

    L waits ``tau`` steps on ``wait_cell`` (its cells at index ``offset + 1 .. offset + tau``;
    None: waiting is not watched, as at a hidden S), then walks ``cells`` (its cell at
    index ``offset + tau + j`` is ``cells[j - 1]``, j = 1..L). Indices past the rollouts'
    horizon are not watched. :meth:`Exposure.caught_on` on ``Exposure(detects, poses)``
    (which scores many routes against one set of rollouts).

    Args:
        detects: ``detects[p, c]``, (P, Cs) bool (:func:`dense_detects`).
        poses: ``poses[b, i, n]``, (B, T+1, N): patroller poses at index i (-1: inactive).
        cells: (L,) subject cells of the walk.
        waits: (W,) the waits ``tau >= 0`` to score.

    Returns:
        ``caught[b, w]``, (B, W) bool: some patroller detects L on that timed route in rollout
        b; ``valid[w]``, (W,) bool: the route ends within the rollouts' horizon.
    """
    return Exposure(detects, poses).caught_on(cells, waits=waits, offset=offset, wait_cell=wait_cell)


class Exposure:
    """Rollouts of the patrollers, ready to score L's timed routes against (:meth:`caught_on`).

    The walk is scored as bits. ``hits[s, b]`` holds bit ``j - 1`` when some patroller of
    rollout b at index ``lo + s`` detects the walk's ``j``-th cell (a gather of a per-pose
    bit table per patroller; ``lo`` is the first index a walk step can fall on); L, leaving
    after ``tau`` waits, is seen on step j exactly when bit ``j - 1`` of ``hits[tau - t_lo +
    j - 1]`` is set (``t_lo`` the least wait scored). The OR of those bits along the diagonal
    is folded into bit 0 by shift-and-OR doubling (``x[s] |= x[s + h] >> h`` for h = 1, 2,
    4, ...), 64 route steps a word. The poses are kept time-major (``[i, n, b]``) so that
    every row is one contiguous run over the rollouts.

    Args:
        detects: ``detects[p, c]``, (P, Cs) bool (:func:`dense_detects`).
        poses: ``poses[b, i, n]``, (B, T+1, N): patroller poses at index i (-1: inactive).
        bit_cache: where to keep each walk's bit table, by its cells, across instances
            (valid for one ``detects`` only); None keeps none.
    """

    def __init__(
        self,
        detects: npt.NDArray[np.bool_],
        poses: npt.ArrayLike,
        *,
        bit_cache: dict[bytes, npt.NDArray[np.uint64]] | None = None,
    ):
        roll = np.asarray(poses, dtype=np.int64)
        if roll.ndim != 3:
            raise ValueError(f"poses have shape {roll.shape}; expected (B, T+1, N)")
        self.detects = detects
        self._bits = bit_cache
        self.n_rollouts, self.n_times, self.n_patrollers = roll.shape
        self._poses = np.ascontiguousarray(roll.transpose(1, 2, 0))  # [i, n, b]

    def caught_on(
        self, cells: npt.ArrayLike, *, waits: npt.ArrayLike, offset: int = 0, wait_cell: int | None = None
    ) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.bool_]]:
        """:func:`caught_on` of these rollouts: ``caught[b, w]``, (B, W) and ``valid[w]``, (W,)."""
        B, T1, N = self.n_rollouts, self.n_times, self.n_patrollers
        roll = self._poses
        route = np.asarray(cells, dtype=np.int64).reshape(-1)
        taus = np.asarray(waits, dtype=np.int64).reshape(-1)
        L, W = len(route), len(taus)
        valid = offset + taus + L < T1 if L else np.ones(W, dtype=bool)
        if W == 0:
            return np.zeros((B, 0), dtype=bool), valid
        t_lo, t_hi = int(taus.min()), int(taus.max())
        span = t_hi - t_lo + 1  # the waits scored, as a contiguous range from t_lo
        lo = offset + t_lo + 1  # the first index a walk step may fall on
        hi = min(offset + t_hi + L, T1 - 1)  # the last one within the horizon
        caught = np.zeros((W, B), dtype=bool)  # caught[w, b], transposed at the end
        if L and hi >= lo:
            words = self._route_bits(route)  # (P + 1, K): the last row for an inactive patroller (-1)
            walk = np.zeros((span, B), dtype=bool)
            for k in range(words.shape[1]):
                table = np.ascontiguousarray(words[:, k])
                hits = table[roll[lo : hi + 1, 0]]  # (S, B)
                for n in range(1, N):
                    hits |= table[roll[lo : hi + 1, n]]
                nbits = min(64, L - 64 * k)
                reach = 1 << (nbits - 1).bit_length()  # the doubling covers bits 0 .. reach - 1
                x = np.zeros((span + 64 * k + reach, B), dtype=np.uint64)
                width = min(len(hits), len(x))
                x[:width] = hits[:width]
                h = 1
                while h < reach:
                    x[:-h] |= x[h:] >> np.uint64(h)
                    h *= 2
                walk |= (x[64 * k : 64 * k + span] & np.uint64(1)).astype(bool)
            caught = walk[taus - t_lo]
        if wait_cell is not None and t_hi > 0:
            # seen while waiting at index offset + 1 .. offset + tau: a running OR over the wait
            first, last = offset + 1, min(offset + t_hi, T1 - 1)
            column = np.zeros(len(self.detects) + 1, dtype=bool)  # column[p]: pose p watches the wait cell (-1: no)
            column[:-1] = self.detects[:, wait_cell]
            ever = np.zeros((max(last - first + 1, 0) + 1, B), dtype=bool)  # ever[tau]: seen in the first tau
            if last >= first:
                watched = column[roll[first : last + 1, 0]]  # (K, B)
                for n in range(1, N):
                    watched |= column[roll[first : last + 1, n]]
                np.logical_or.accumulate(watched, axis=0, out=ever[1:])
            caught = caught | ever[np.minimum(taus, len(ever) - 1)]
        return np.ascontiguousarray(caught.T), valid

    def _route_bits(self, route: npt.NDArray[np.int64]) -> npt.NDArray[np.uint64]:
        if self._bits is None:
            return _route_bits(self.detects, route)
        key = route.tobytes()
        if key not in self._bits:
            self._bits[key] = _route_bits(self.detects, route)
        return self._bits[key]


def _route_bits(detects: npt.NDArray[np.bool_], route: npt.NDArray[np.int64]) -> npt.NDArray[np.uint64]:
    """``words[p, k]``, (P + 1, K) uint64, K = ceil(L / 64): bit ``j % 64`` of word ``j // 64``
    set when patroller pose p detects ``route[j]``; the last row, read for pose -1 (an
    inactive patroller), is empty."""
    L = len(route)
    K = (L + 63) // 64
    packed = np.zeros((len(detects) + 1, 8 * K), dtype=np.uint8)
    packed[:-1, : (L + 7) // 8] = np.packbits(detects[:, route], axis=1, bitorder="little")
    return packed.view("<u8").astype(np.uint64, copy=False)
