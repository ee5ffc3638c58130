"""The one noiseless walk (mirl_learn.subject.paths.walk) and the pose-to-cell sum of the planners."""

from __future__ import annotations

import numpy as np
import pytest

import mirl_env
from mirl_env.constants import SUBJECT_CELLS, Action, Heading
from mirl_env.maps import map_from_text
from mirl_env.model import compile_motion
from mirl_learn.subject.paths import path_poses, shortest_path_policy, walk
from mirl_learn.subject.planning import cell_occupancy

FORWARD, STOP, LEFT = int(Action.FORWARD), int(Action.STOP), int(Action.TURN_LEFT)


@pytest.fixture(scope="module")
def corridor():
    """``S..G``: four cells in a row, L at cell 0 facing east."""
    grid = map_from_text("S..G")
    motion = compile_motion(grid, SUBJECT_CELLS)
    goal = int(motion.cell_index[grid.goals[0]])
    return motion, frozenset({goal}), motion.pose(0, 0, Heading.E)


def test_a_stationary_walk_ends_on_the_goal(corridor) -> None:
    motion, goals, start = corridor
    pi = np.full(motion.n_poses, FORWARD)
    poses = walk(motion, pi, start, goals)
    assert [int(motion.pose_cell[p]) for p in poses] == [0, 1, 2, 3]
    assert all(int(motion.pose_heading[p]) == Heading.E for p in poses)


def test_a_stationary_walk_stops_before_it_loops(corridor) -> None:
    motion, goals, start = corridor
    assert walk(motion, np.full(motion.n_poses, STOP), start, goals) == [start]
    turning = walk(motion, np.full(motion.n_poses, LEFT), start, goals)  # E, N, W, S, then E again
    assert len(turning) == 4
    assert len(set(turning)) == 4


def test_a_time_indexed_walk_follows_the_clock_to_the_horizon(corridor) -> None:
    motion, goals, start = corridor
    pi = np.full((6, motion.n_poses), FORWARD)
    pi[:2] = STOP  # wait two steps, then go
    poses = walk(motion, pi, start, goals)
    assert [int(motion.pose_cell[p]) for p in poses] == [0, 0, 0, 1, 2, 3]
    assert walk(motion, pi, start, goals, t0=4) == poses[:1] + poses[3:5]  # two steps left: cells 1, 2
    waiting = np.full((3, motion.n_poses), STOP)
    assert walk(motion, waiting, start, goals) == [start] * 4  # waits repeat the pose, up to T


def test_path_poses_on_the_hallway() -> None:
    model = mirl_env.world_model(mirl_env.load_config("hallway-v0"))
    pi = shortest_path_policy(model)
    poses = path_poses(model, pi, model.subject_start)
    assert int(model.subject.pose_cell[poses[-1]]) in model.goal_cells
    assert not any(int(model.subject.pose_cell[p]) in model.goal_cells for p in poses[:-1])
    with pytest.raises(ValueError, match="does not reach a goal"):
        path_poses(model, np.full(model.subject.n_poses, STOP), model.subject_start)
    with pytest.raises(ValueError, match="does not reach a goal"):
        path_poses(model, pi, model.subject_start, limit=len(poses) - 2)


def test_cell_occupancy_sums_each_cells_headings() -> None:
    model = mirl_env.world_model(mirl_env.load_config("hallway-v0"))
    motion = model.patroller
    occ = np.random.default_rng(0).random((7, 2, motion.n_poses))
    cells = cell_occupancy(motion, occ)
    assert cells.shape == (7, 2, motion.n_cells)
    for c in (0, 5, motion.n_cells - 1):
        poses = np.flatnonzero(motion.pose_cell == c)
        assert len(poses) == 4
        assert np.array_equal(
            cells[..., c], ((occ[..., poses[0]] + occ[..., poses[1]]) + occ[..., poses[2]]) + occ[..., poses[3]]
        )
    assert np.allclose(cells.sum(axis=-1), occ.sum(axis=-1))
