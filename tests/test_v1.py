"""The v1 world: stalling patrols, execution noise apart from L's model, the authors' rewards,
PettingZoo naming and state; v0 stays registered as it was."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, state_test

import mirl_env
from mirl_env import PatrolWorld, load_config, world_model
from mirl_env.constants import Action
from mirl_env.model import action_noise
from mirl_learn.learners.mdp import patroller_mdp
from mirl_learn.learners.projection import simulate

V1 = ["hallway-v1", "office-v1"]


@pytest.mark.parametrize(
    ("title", "v0", "v1"), [("Hallway", "hallway-v0", "hallway-v1"), ("Office", "office-v0", "office-v1")]
)
def test_both_versions_are_registered_on_their_configs(title: str, v0: str, v1: str) -> None:
    assert gym.make(f"mirl/Penetrate-{title}-v0").unwrapped.config.name == v0
    assert gym.make(f"mirl/Penetrate-{title}-v1").unwrapped.config.name == v1
    vec = gym.make_vec(f"mirl/Penetrate-{title}-v1", num_envs=3, vectorization_mode="vector_entry_point")
    assert vec.unwrapped.config.name == v1

    par = mirl_env.parallel_env(map=v1)
    assert par.possible_agents == ["patroller_0", "patroller_1", "subject_0"]
    assert mirl_env.parallel_env(map=v0).possible_agents == ["patroller_0", "patroller_1", "subject"]


@pytest.mark.parametrize("name", V1)
def test_pettingzoo_api_and_state_tests_pass_on_v1(name: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)  # no naming (or other) warnings on v1
        warnings.filterwarnings("ignore", message="Observations are different shapes")
        parallel_api_test(mirl_env.parallel_env(map=name), num_cycles=200)
    api_test(mirl_env.env(map=name), num_cycles=200)
    state_test(mirl_env.env(map=name), mirl_env.parallel_env(map=name))
    par = mirl_env.parallel_env(map=name)
    par.reset(seed=0)
    assert par.state_space.contains(par.state())


def test_execution_noise_stalls_and_v0_keeps_the_papers_noise() -> None:
    v1, v0 = world_model(load_config("hallway-v1")), world_model(load_config("hallway-v0"))
    M = v1.execution_noise
    assert np.allclose(np.diag(M), [0.9, 1.0, 0.9, 0.9, 0.9])  # a failed STOP is still a STOP
    assert np.allclose(M[:, Action.STOP], [0.1, 1.0, 0.1, 0.1, 0.1])
    assert np.allclose(v0.execution_noise, action_noise(0.67))
    assert np.allclose(v1.model_noise, M)  # by default L's model is the world's own


def test_misspecified_model_is_what_l_reads_and_the_world_ignores() -> None:
    world = world_model(load_config("hallway-v1-misspecified"))
    assert np.allclose(world.model_noise, action_noise(0.67))
    assert np.allclose(world.execution_noise, world_model(load_config("hallway-v1")).execution_noise)
    # L's learner: its MDP's transitions are the model noise's
    T_model = world.patroller.transition_matrix(action_noise(0.67))
    assert abs(patroller_mdp(world).T - T_model).max() < 1e-12
    # the world: a FORWARD never turns the robot (it moves or stalls)
    w = PatrolWorld(world)
    w.reset(np.random.default_rng(0))
    executed = set()
    for _ in range(400):
        r = w.step([int(Action.FORWARD)] * 2, int(Action.STOP))
        executed |= {e for e, i in zip(r.executed, r.intended, strict=True) if i == Action.FORWARD}
    assert executed <= {int(Action.FORWARD), int(Action.STOP)}
    # L's projection: the same intended FORWARDs turn under the model's uniform failures
    pi = np.full((2, world.patroller.n_poses), int(Action.FORWARD))
    roll = simulate(world, pi, steps=50, n_rollouts=64, rng=np.random.default_rng(0), interactions=False)
    assert {int(Action.TURN_LEFT), int(Action.TURN_AROUND)} <= set(np.unique(roll.executed).tolist())
    # ...and the true policies are those of the world's own dynamics, not of L's model
    assert np.array_equal(world.true_policy, world_model(load_config("hallway-v1")).true_policy)


def _noiseless_cycle(name: str, start: int) -> list[int]:
    """The poses of the cycle the true policy of patroller 0 enters from ``start``, without noise."""
    model = world_model(load_config(name))
    nxt, pi = model.patroller.next_pose, model.true_policy[0]
    seen: dict[int, int] = {}
    path = []
    pose = start
    while pose not in seen:
        seen[pose] = len(path)
        path.append(pose)
        pose = int(nxt[pose, pi[pose]])
    return path[seen[pose] :]


def test_hallway_v1_patrols_the_authors_cycle_from_every_start() -> None:
    """boyd2's intended patrol: corridor and arms up to columns 4-5, turning around there."""
    model = world_model(load_config("hallway-v1"))
    rc = model.patroller.pose_rc
    cycles = {tuple(sorted(_noiseless_cycle("hallway-v1", int(p)))) for p in model.patrol_start_poses}
    assert len(cycles) == 1
    (cycle,) = cycles
    cells = {(int(rc[p, 0]), int(rc[p, 1])) for p in cycle}
    assert cells == {(r, 1) for r in range(17)} | {(r, c) for r in (0, 16) for c in range(2, 6)}
    pi = model.true_policy[0]
    turns = {(int(rc[p, 0]), int(rc[p, 1])) for p in cycle if pi[p] == Action.TURN_AROUND}
    assert turns == {(0, 5), (16, 5)}
    assert len(cycle) == 54


@pytest.mark.parametrize(("row", "other"), [(6, 14), (14, 6)])
def test_office_v1_patrols_a_whole_hallway(row: int, other: int) -> None:
    """boydright's weights: each patroller walks the hallway it is on, end to end."""
    model = world_model(load_config("office-v1"))
    rc = model.patroller.pose_rc
    start = model.patroller.pose(row, 10, 1)
    cycle = _noiseless_cycle("office-v1", start)
    cells = {(int(rc[p, 0]), int(rc[p, 1])) for p in cycle}
    assert cells == {(row, c) for c in range(1, 23)}
    pi = model.true_policy[0]
    assert {(int(rc[p, 0]), int(rc[p, 1])) for p in cycle if pi[p] == Action.TURN_AROUND} == {(row, 1), (row, 22)}


def test_extends_merges_over_the_base(tmp_path) -> None:  # type: ignore[no-untyped-def]
    base = load_config("hallway-v1")
    turn = load_config("hallway-v1-turn-around")
    assert turn.interaction.equilibrium == ("turn_around", "sidestep")
    assert turn.patrollers == base.patrollers
    assert turn.interaction.range == base.interaction.range
    (tmp_path / "a.yaml").write_text("extends: b.yaml\nname: a\n")
    (tmp_path / "b.yaml").write_text("extends: a.yaml\nname: b\n")
    with pytest.raises(mirl_env.ConfigError, match="extends: a cycle"):
        load_config(tmp_path / "a.yaml")
