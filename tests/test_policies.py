"""The patrollers' true policies: they walk the whole hallway, turn around only at the ends
of their routes, meet head-on regularly, and leave L at its vantage point unseen."""

from __future__ import annotations

import numpy as np
import pytest

import mirl_env
from mirl_env.constants import GOAL, HALLWAY, Action
from mirl_env.features import zone_masks
from mirl_env.world import PatrolWorld, world_model

CONFIGS = ["hallway-v0", "office-v0"]


def _model(name):
    return world_model(mirl_env.load_config(name))


def _hallway_cells(model) -> np.ndarray:
    pat = model.patroller
    return np.isin(model.grid_map.chars[pat.cells[:, 0], pat.cells[:, 1]], [HALLWAY, GOAL])


@pytest.mark.parametrize("name", CONFIGS)
def test_policies_turn_around_only_at_the_route_ends(name):
    model = _model(name)
    pat = model.patroller
    ends = zone_masks(model.grid_map, pat, model.config.patrollers.zones)["ends"]
    hall = _hallway_cells(model)
    for n, policy in enumerate(model.true_policy):
        turns = np.flatnonzero((policy == Action.TURN_AROUND) & hall[pat.pose_cell])
        assert len(turns) > 0, f"patroller {n} never turns around in the hallway"
        off = [tuple(pat.pose_rc[p]) for p in turns if not ends[pat.pose_cell[p]]]
        assert not off, f"patroller {n} turns around away from the route's ends at {off}"


@pytest.mark.parametrize("name", CONFIGS)
def test_noise_free_policy_walks_the_whole_hallway(name):
    """Following next_pose[pose, pi(pose)] from any hallway pose soon settles into a cycle
    that covers every hallway cell and turns around exactly twice (once at each end)."""
    model = _model(name)
    pat = model.patroller
    hall = _hallway_cells(model)
    nxt = pat.next_pose
    for n, policy in enumerate(model.true_policy):
        for start in model.patrol_start_poses[::7]:
            pose, seen_at = int(start), {}
            path = []
            while pose not in seen_at:
                seen_at[pose] = len(path)
                path.append(pose)
                pose = int(nxt[pose, policy[pose]])
            cycle = path[seen_at[pose] :]
            cells = {int(pat.pose_cell[p]) for p in cycle}
            assert cells == set(np.flatnonzero(hall)), (
                f"patroller {n} from {tuple(pat.pose_rc[start])}: cycle misses cells"
            )
            turnarounds = sum(policy[p] == Action.TURN_AROUND for p in cycle)
            assert turnarounds == 2


@pytest.mark.parametrize("name", CONFIGS)
def test_noisy_patrol_meets_head_on_regularly_and_covers_the_hallway(name):
    model = _model(name)
    world = PatrolWorld(model)
    world.reset(np.random.default_rng(123))
    steps, started = 20_000, 0
    visits = np.zeros(model.patroller.n_cells)
    in_room = 0
    hall = _hallway_cells(model)
    for _ in range(steps):
        result = world.step(None, Action.STOP)
        started += sum(i.step == 0 for i in result.interactions)
        for p in world.patrollers:
            visits[p >> 2] += 1
            in_room += not hall[p >> 2]
    # DESIGN.md: face to face within 2 cells on roughly 2% of steps
    assert 0.005 < started / steps < 0.05, f"{started} interactions in {steps} steps"
    assert (visits[hall] > 0).all(), "some hallway cell was never visited"
    assert in_room / (2 * steps) < 0.02, "patrollers spend too long in rooms they should dislike"


@pytest.mark.parametrize("name", CONFIGS)
def test_subject_waiting_at_its_vantage_point_is_almost_never_detected(name):
    """No hallway pose can see S (tests/test_sensing.py); only a patroller pushed deep into
    L's room by a chain of failed actions can. Over 20,000 steps that stays rare."""
    model = _model(name)
    world = PatrolWorld(model)
    world.reset(np.random.default_rng(7))
    start = world.subject
    detections = 0
    for _ in range(20_000):
        detections += world.step(None, Action.STOP).detected
        assert world.subject == start
    assert detections / 20_000 < 1e-3
