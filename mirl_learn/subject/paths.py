"""Noiseless paths of the subject over its motion table: shortest paths (the planner-free
baseline) and the one walk along a policy that every route drawing and route score uses."""

from __future__ import annotations

from collections.abc import Set

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp
from scipy.sparse.csgraph import shortest_path

from mirl_env.model import Motion
from mirl_env.world import WorldModel

__all__ = ["goal_distance", "path_poses", "shortest_path_policy", "walk"]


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
    goal_poses = np.flatnonzero(np.isin(model.subject.pose_cell, sorted(targets)))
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

    Ties go to the lowest action index (FORWARD first). On a target cell the action is STOP.
    """
    dist = goal_distance(model, goals)
    nxt = model.subject.next_pose
    after = dist[nxt]  # (Ps, A)
    pi = np.argmin(after, axis=1)
    at_goal = np.isin(model.subject.pose_cell, sorted(model.goal_cells if goals is None else goals))
    pi[at_goal] = 1
    return pi


def walk(motion: Motion, policy: npt.ArrayLike, start: int, goal_cells: Set[int], *, t0: int = 0) -> list[int]:
    """The poses of a walk from ``start`` along ``policy`` in which every intended action happens.

    ``policy`` is stationary, ``pi[pose]`` of shape (P,), or time-indexed, ``pi[t, pose]`` of
    shape (T, P), followed from time ``t0``. The walk ends on arriving at a cell of
    ``goal_cells`` (that pose included; the start itself does not count as an arrival), at the
    horizon ``T`` of a time-indexed policy, or, for a stationary one, before the first pose it
    would repeat (from there it would loop forever). The first pose is ``start``.
    """
    pi = np.asarray(policy)
    nxt = motion.next_pose
    cell = motion.pose_cell
    pose = int(start)
    poses = [pose]
    if pi.ndim == 2:
        for t in range(t0, pi.shape[0]):
            pose = int(nxt[pose, pi[t, pose]])
            poses.append(pose)
            if int(cell[pose]) in goal_cells:
                break
        return poses
    seen = {pose}
    while True:
        pose = int(nxt[pose, pi[pose]])
        if pose in seen:
            return poses
        poses.append(pose)
        seen.add(pose)
        if int(cell[pose]) in goal_cells:
            return poses


def path_poses(model: WorldModel, policy: npt.NDArray[np.int64], start: int, *, limit: int = 10_000) -> list[int]:
    """The noiseless poses from ``start`` under the stationary ``policy`` until a goal cell
    (inclusive); ``[start]`` from a goal. ValueError if the policy does not get there within
    ``limit`` steps."""
    cell = model.subject.pose_cell
    if int(cell[start]) in model.goal_cells:
        return [int(start)]
    poses = walk(model.subject, policy, start, model.goal_cells)
    if int(cell[poses[-1]]) not in model.goal_cells or len(poses) > limit + 1:
        raise ValueError("the policy does not reach a goal")
    return poses
