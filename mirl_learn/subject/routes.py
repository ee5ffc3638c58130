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

__all__ = ["RoutePlan", "WatchModel", "caught_on", "dense_detects", "plan_routes"]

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
    index ``offset + tau + j`` is ``cells[j - 1]``, j = 1..L).

    Args:
        detects: ``detects[p, c]``, (P, Cs) bool (:func:`dense_detects`).
        poses: ``poses[b, i, n]``, (B, T+1, N): patroller poses at index i (-1: inactive).
        cells: (L,) subject cells of the walk.
        waits: (W,) the waits ``tau`` to score.

    Returns:
        ``caught[b, w]``, (B, W) bool: some patroller detects L on that timed route in rollout
        b; ``valid[w]``, (W,) bool: the route ends within the rollouts' horizon.
    """
    roll = np.asarray(poses, dtype=np.int64)
    B, T1, N = roll.shape
    route = np.asarray(cells, dtype=np.int64)
    taus = np.asarray(waits, dtype=np.int64)
    L = len(route)
    times = offset + taus[:, None] + np.arange(1, L + 1)[None, :]  # (W, L)
    valid = times < T1
    t_idx = np.minimum(times, T1 - 1)
    caught = np.zeros((B, len(taus)), dtype=bool)
    for n in range(N):
        pat = roll[:, t_idx, n]  # (B, W, L)
        seen = detects[np.maximum(pat, 0), route[None, None, :]] & (pat >= 0) & valid[None]
        caught |= seen.any(axis=2)
    if wait_cell is not None and taus.max(initial=0) > 0:
        # seen while waiting at index offset + 1 .. offset + tau: a running OR over the wait
        k = np.arange(offset + 1, min(offset + int(taus.max()), T1 - 1) + 1)
        pat = roll[:, k]  # (B, K, N)
        watched = (detects[np.maximum(pat, 0), wait_cell] & (pat >= 0)).any(axis=2)  # (B, K)
        ever = np.logical_or.accumulate(watched, axis=1) if len(k) else np.zeros((B, 0), dtype=bool)
        ever = np.concatenate([np.zeros((B, 1), dtype=bool), ever], axis=1)  # ever[:, tau]: seen in the first tau
        caught |= ever[:, np.minimum(taus, ever.shape[1] - 1)]
    return caught, valid.all(axis=1)
