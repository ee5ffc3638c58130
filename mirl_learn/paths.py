"""Shortest paths of the subject over its motion table (the planner-free baseline)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp
from scipy.sparse.csgraph import shortest_path

from mirl_env.world import WorldModel

__all__ = ["goal_distance", "path_poses", "shortest_path_policy"]


def goal_distance(model: WorldModel, goals: frozenset[int] | None = None) -> npt.NDArray[np.float64]:
    """``dist[pose]``: fewest noiseless actions from each subject pose to any goal (or to the
    subject cells ``goals``), shape (Ps,).

    ``inf`` where no goal can be reached. Computed by scipy's Dijkstra on the reversed
    ``next_pose`` graph of the subject, from a virtual node joined to every goal pose.
    """
    nxt = model.subject.next_pose
    P, A = nxt.shape
    src = np.repeat(np.arange(P), A)
    dst = nxt.ravel()
    moving = src != dst
    targets = model.goal_cells if goals is None else goals
    goal_poses = np.array([c * 4 + h for c in sorted(targets) for h in range(4)], dtype=np.int64)
    # reversed edges dst -> src, plus a virtual node P -> every goal pose at cost 0 (stored as tiny weight)
    rows = np.concatenate([dst[moving], np.full(len(goal_poses), P)])
    cols = np.concatenate([src[moving], goal_poses])
    w = np.concatenate([np.ones(int(moving.sum())), np.full(len(goal_poses), 1e-12)])
    graph = sp.csr_matrix((w, (rows, cols)), shape=(P + 1, P + 1))
    dist = shortest_path(graph, method="D", directed=True, indices=P)[:P]
    return np.where(np.isfinite(dist), np.round(dist), np.inf)


def shortest_path_policy(model: WorldModel, goals: frozenset[int] | None = None) -> npt.NDArray[np.int64]:
    """``pi[pose]``: an action that most shortens the noiseless path to a goal (or to the
    subject cells ``goals``), shape (Ps,).

    Ties go to the lowest action index (FORWARD first). At a goal the action is STOP.
    """
    dist = goal_distance(model, goals)
    nxt = model.subject.next_pose
    after = dist[nxt]  # (Ps, A)
    pi = np.argmin(after, axis=1)
    at_goal = np.isin(model.subject.pose_cell, sorted(model.goal_cells))
    pi[at_goal] = 1
    return pi


def path_poses(model: WorldModel, policy: npt.NDArray[np.int64], start: int, *, limit: int = 10_000) -> list[int]:
    """The noiseless poses from ``start`` under ``policy`` until a goal cell (inclusive)."""
    poses = [int(start)]
    nxt = model.subject.next_pose
    while (poses[-1] >> 2) not in model.goal_cells:
        if len(poses) > limit:
            raise ValueError("the policy does not reach a goal")
        poses.append(int(nxt[poses[-1], policy[poses[-1]]]))
    return poses
