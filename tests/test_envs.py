"""Tests of the environments: PenetrateEnv (Gymnasium) and PatrolParallelEnv / env() (PettingZoo).

Both libraries' own checkers, registration, seeding and determinism, random-action invariants
(Hypothesis), action validation, rendering, rewards of constructed episodes, the observability
option and vectorisation.
"""

from __future__ import annotations

import sys
import warnings
from typing import Any

import gymnasium
import numpy as np
import pettingzoo
import pytest
from gymnasium.error import DependencyNotInstalled
from gymnasium.utils.env_checker import check_env as gym_check_env
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pettingzoo.test import api_test, parallel_api_test, render_test
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from stable_baselines3.common.env_util import make_vec_env

import mirl_env
from mirl_env.constants import Action
from mirl_env.envs.patrol import PatrolParallelEnv
from mirl_env.envs.penetrate import PenetrateEnv

MAPS = ["hallway-v0", "office-v0"]
GYM_IDS = {"hallway-v0": "mirl/Penetrate-Hallway-v0", "office-v0": "mirl/Penetrate-Office-v0"}
PZ_IDS = {"hallway-v0": "mirl/Patrol-Hallway-v0", "office-v0": "mirl/Patrol-Office-v0"}
MIRL_GYM_IDS = sorted(i for i in gymnasium.registry if i.startswith("mirl/"))


LATEST = f"-v{max(int(v[1:]) for v in mirl_env.VERSIONS)}"


def _unexpected(caught: list[warnings.WarningMessage], env_id: str) -> list[str]:
    """The warnings caught, less Gymnasium's notice that an id has a newer version (which it
    must give, and only for the ids older than the latest version)."""
    notice = [w for w in caught if "is out of date" in str(w.message)]
    assert bool(notice) != env_id.endswith(LATEST), [str(w.message) for w in notice]
    return [str(w.message) for w in caught if w not in notice]


PATROLLER_CHARS = set(".rG")
SUBJECT_CHARS = set(".rGS")
PX = 16
SUBJECT = "subject"
# indices of the "seen now" flags of patroller 0 and 1 in the subject's observation (7 + 9 i)
SEEN_NOW = (7, 16)
# hallway map (configs/maps/hallway.txt): L starts at (8, 7) in the side room; its shortest path runs
# west along row 8, down column 1 and east along row 16 to the goal at (16, 8)
HALLWAY_START = (8, 7)
FAR_AWAY = [(0, 7, 1), (0, 8, 1)]  # both on the top arm, facing the east wall
IN_THE_WAY = [(8, 1, 1), (9, 1, 1)]  # at the door of L's room, facing east towards L


# --- helpers ----------------------------------------------------------------------------------------------


def equal(a: Any, b: Any) -> bool:
    """Deep equality of observations / infos: numpy arrays by value and dtype, containers recursively."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return (
            isinstance(a, np.ndarray)
            and isinstance(b, np.ndarray)
            and a.dtype == b.dtype
            and a.shape == b.shape
            and bool(np.array_equal(a, b))
        )
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(equal(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return type(a) is type(b) and len(a) == len(b) and all(equal(x, y) for x, y in zip(a, b, strict=True))
    return type(a) is type(b) and a == b


def parallel_trajectory(map_name: str, seed: int, action_seed: int, n_steps: int = 500) -> list[Any]:
    """Every reset and step output of a parallel env over ``n_steps`` steps of random actions."""
    env = mirl_env.parallel_env(map=map_name)
    rng = np.random.default_rng(action_seed)
    episode_seed = seed
    out: list[Any] = [env.reset(seed=episode_seed)]
    for _ in range(n_steps):
        actions = {a: int(rng.integers(0, 5)) for a in env.agents}
        out.append(env.step(actions))
        if not env.agents:
            episode_seed += 1
            out.append(env.reset(seed=episode_seed))
    env.close()
    return out


def gym_trajectory(env_id: str, seed: int, action_seed: int, n_steps: int = 500) -> list[Any]:
    env = gymnasium.make(env_id)
    rng = np.random.default_rng(action_seed)
    episode_seed = seed
    out: list[Any] = [env.reset(seed=episode_seed)]
    for _ in range(n_steps):
        step = env.step(int(rng.integers(0, 5)))
        out.append(step)
        if step[2] or step[3]:
            episode_seed += 1
            out.append(env.reset(seed=episode_seed))
    env.close()
    return out


def shortest_actions(env: PatrolParallelEnv) -> dict[str, int]:
    """STOP for the patrollers, the subject's noiseless shortest-path action to a goal."""
    from mirl_learn.subject.paths import shortest_path_policy

    policy = shortest_path_policy(env.model)
    actions = dict.fromkeys(env.patroller_names, int(Action.STOP))
    actions[SUBJECT] = int(policy[env.world.subject])
    return actions


def run_to_end(env: PatrolParallelEnv, limit: int = 100) -> list[tuple[dict, dict, dict, dict, dict]]:
    steps = []
    while env.agents and len(steps) < limit:
        steps.append(env.step(shortest_actions(env)))
    return steps


# --- registration -----------------------------------------------------------------------------------------


def test_gymnasium_ids_registered() -> None:
    for version in ("v0", "v1", "v2"):
        assert f"mirl/Penetrate-Hallway-{version}" in MIRL_GYM_IDS
        assert f"mirl/Penetrate-Office-{version}" in MIRL_GYM_IDS


@pytest.mark.parametrize("map_name", MAPS)
def test_gymnasium_make_builds_the_map(map_name: str) -> None:
    env = gymnasium.make(GYM_IDS[map_name])
    assert isinstance(env.unwrapped, PenetrateEnv)
    assert env.unwrapped.config.name == map_name
    assert env.observation_space.shape == (25,)
    assert env.action_space == gymnasium.spaces.Discrete(5)


def test_pettingzoo_make_parallel() -> None:
    env = pettingzoo.make("parallel", "mirl/Patrol-Hallway-v0")
    assert isinstance(env, PatrolParallelEnv)
    assert env.config.name == "hallway-v0"
    obs, _infos = env.reset(seed=0)
    assert set(obs) == set(env.possible_agents) == {"patroller_0", "patroller_1", SUBJECT}
    obs, *_ = env.step(dict.fromkeys(env.agents, int(Action.STOP)))
    assert env.observation_space(SUBJECT).contains(obs[SUBJECT])


def test_pettingzoo_make_aec() -> None:
    env = pettingzoo.make("aec", "mirl/Patrol-Office-v0")
    assert isinstance(env.unwrapped, PatrolParallelEnv)
    assert env.unwrapped.config.name == "office-v0"
    env.reset(seed=0)
    assert env.agent_selection in env.possible_agents
    for _ in range(6):
        obs, _, term, trunc, _ = env.last()
        assert env.observation_space(env.agent_selection).contains(obs)
        env.step(None if term or trunc else int(Action.STOP))


# --- PettingZoo's own tests -------------------------------------------------------------------------------


@pytest.mark.parametrize("map_name", MAPS)
def test_pettingzoo_parallel_api(map_name: str) -> None:
    parallel_api_test(mirl_env.parallel_env(map=map_name), num_cycles=300)


@pytest.mark.parametrize("map_name", MAPS)
def test_pettingzoo_aec_api(map_name: str) -> None:
    api_test(mirl_env.env(map=map_name), num_cycles=300)


def test_pettingzoo_render_test(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    render_test(lambda render_mode=None: mirl_env.env(render_mode=render_mode))


# --- Gymnasium's and SB3's checkers ----------------------------------------------------------------------


@pytest.mark.parametrize("env_id", MIRL_GYM_IDS)
def test_gymnasium_check_env_without_warnings(env_id: str) -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(gymnasium.make(env_id).unwrapped)
    assert _unexpected(caught, env_id) == []


@pytest.mark.parametrize("env_id", MIRL_GYM_IDS)
def test_passive_checker_random_steps_without_warnings(env_id: str) -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gymnasium.make(env_id)
        env.action_space.seed(3)
        obs, _ = env.reset(seed=3)
        resets = 0
        for _ in range(400):
            obs, _reward, terminated, truncated, _info = env.step(env.action_space.sample())
            assert env.observation_space.contains(obs)
            if terminated or truncated:
                obs, _info = env.reset()
                resets += 1
        env.close()
    assert _unexpected(caught, env_id) == []
    assert resets >= 1  # random walks end episodes (detection or goal), so resets were exercised


@pytest.mark.parametrize("map_name", MAPS)
def test_sb3_check_env_without_warnings(map_name: str) -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(gymnasium.make(GYM_IDS[map_name]), warn=True)
    assert _unexpected(caught, GYM_IDS[map_name]) == []


# --- determinism ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("map_name", MAPS)
def test_parallel_env_deterministic(map_name: str) -> None:
    a = parallel_trajectory(map_name, seed=11, action_seed=5)
    b = parallel_trajectory(map_name, seed=11, action_seed=5)
    assert len(a) == len(b)
    for k, (x, y) in enumerate(zip(a, b, strict=True)):
        assert equal(x, y), f"trajectories differ at record {k}"


@pytest.mark.parametrize("map_name", MAPS)
def test_parallel_env_different_seeds_differ(map_name: str) -> None:
    a = parallel_trajectory(map_name, seed=11, action_seed=5, n_steps=200)
    b = parallel_trajectory(map_name, seed=12, action_seed=5, n_steps=200)
    assert not equal(a, b)
    assert not equal(a[0][0], b[0][0])  # the patrollers' random start poses already differ


@pytest.mark.parametrize("map_name", MAPS)
def test_gym_env_deterministic(map_name: str) -> None:
    a = gym_trajectory(GYM_IDS[map_name], seed=21, action_seed=8)
    b = gym_trajectory(GYM_IDS[map_name], seed=21, action_seed=8)
    assert len(a) == len(b)
    for k, (x, y) in enumerate(zip(a, b, strict=True)):
        assert equal(x, y), f"trajectories differ at record {k}"


@pytest.mark.parametrize("map_name", MAPS)
def test_gym_env_different_seeds_differ(map_name: str) -> None:
    a = gym_trajectory(GYM_IDS[map_name], seed=21, action_seed=8, n_steps=200)
    b = gym_trajectory(GYM_IDS[map_name], seed=22, action_seed=8, n_steps=200)
    assert not equal(a, b)
    # ground truth of the start: the patrollers' random start poses
    assert a[0][1]["patroller_poses"] != b[0][1]["patroller_poses"]


def test_reset_without_seed_continues_the_stream() -> None:
    env = mirl_env.parallel_env(map="hallway-v0")
    first, _ = env.reset(seed=4)
    starts = {tuple(np.round(env.state(), 6))}
    for _ in range(5):
        env.reset()
        starts.add(tuple(np.round(env.state(), 6)))
    assert len(starts) > 1  # unseeded resets do not replay the seeded episode
    again, _ = env.reset(seed=4)
    assert equal(first, again)


# --- random-action invariants (Hypothesis) ---------------------------------------------------------------

action_triples = st.lists(st.tuples(st.integers(0, 4), st.integers(0, 4), st.integers(0, 4)), max_size=200)


def check_invariants(env: PatrolParallelEnv, obs: dict, infos: dict) -> None:
    world = env.world
    rows = env.model.grid_map.rows
    for i, pose in enumerate(world.patrollers):
        r, c, h = world.pose_rc(pose)
        assert rows[r][c] in PATROLLER_CHARS, f"patroller {i} on {rows[r][c]!r} at ({r},{c})"
        assert 0 <= h <= 3
    r, c, h = world.pose_rc(world.subject, subject=True)
    assert rows[r][c] in SUBJECT_CHARS, f"subject on {rows[r][c]!r} at ({r},{c})"
    assert 0 <= h <= 3
    for agent in env.possible_agents:
        assert env.observation_space(agent).contains(obs[agent]), (agent, obs[agent])
    masks = {
        name: (env.model.patroller.next_pose, pose)
        for name, pose in zip(env.patroller_names, world.patrollers, strict=True)
    }
    masks[SUBJECT] = (env.model.subject.next_pose, world.subject)
    for agent, (next_pose, pose) in masks.items():
        mask = infos[agent]["action_mask"]
        assert isinstance(mask, np.ndarray)
        assert mask.dtype == np.int8
        assert mask.shape == (5,)
        assert set(np.unique(mask).tolist()) <= {0, 1}
        blocked = int(next_pose[pose][Action.FORWARD]) == pose
        assert mask[Action.FORWARD] == (0 if blocked else 1), agent
        assert mask[1:].tolist() == [1, 1, 1, 1]


@pytest.mark.parametrize("map_name", MAPS)
@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), actions=action_triples)
def test_random_actions_keep_invariants(map_name: str, seed: int, actions: list[tuple[int, int, int]]) -> None:
    env = mirl_env.parallel_env(map=map_name)
    obs, infos = env.reset(seed=seed)
    check_invariants(env, obs, infos)
    for k, (a0, a1, a2) in enumerate(actions):
        if not env.agents:
            obs, infos = env.reset(seed=seed + k + 1)
            check_invariants(env, obs, infos)
        obs, rewards, terms, truncs, infos = env.step(dict(zip(env.possible_agents, (a0, a1, a2), strict=True)))
        check_invariants(env, obs, infos)
        assert set(rewards) == set(terms) == set(truncs) == set(env.possible_agents)
        assert len(set(terms.values())) == 1  # every agent ends together
        assert rewards[SUBJECT] in (-1.0, 0.0, 1.0)
        assert (rewards[SUBJECT] != 0.0) == terms[SUBJECT]


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), actions=st.lists(st.integers(0, 4), max_size=200))
def test_gym_action_masks_match_next_pose(seed: int, actions: list[int]) -> None:
    env = mirl_env.PenetrateEnv(map="hallway-v0")
    obs, _ = env.reset(seed=seed)
    for a in actions:
        mask = env.action_masks()
        assert mask.dtype == np.int8
        assert mask.shape == (5,)
        pose = env.world.subject
        assert mask[Action.FORWARD] == int(int(env.model.subject.next_pose[pose][Action.FORWARD]) != pose)
        obs, _, terminated, truncated, _ = env.step(a)
        assert env.observation_space.contains(obs)
        if terminated or truncated:
            obs, _ = env.reset()


# --- action validation ------------------------------------------------------------------------------------


@pytest.mark.parametrize("map_name", MAPS)
@pytest.mark.parametrize("bad", [7, -1, 5, "x", 1.5, None])
def test_gym_env_rejects_invalid_actions(map_name: str, bad: Any) -> None:
    env = gymnasium.make(GYM_IDS[map_name])
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"0\.\.4"):
        env.step(bad)


@pytest.mark.parametrize("good", [0, np.int64(1), np.int32(2), np.array(3), Action.TURN_AROUND, 4.0])
def test_gym_env_accepts_integral_actions(good: Any) -> None:
    env = gymnasium.make(GYM_IDS["hallway-v0"])
    env.reset(seed=0, options={"patrollers": FAR_AWAY})
    obs, _reward, _terminated, _truncated, info = env.step(good)
    assert env.observation_space.contains(obs)
    assert info["t"] == 1


def test_parallel_env_missing_agent_named() -> None:
    env = mirl_env.parallel_env(map="hallway-v0")
    env.reset(seed=0)
    actions = dict.fromkeys(["patroller_0", "patroller_1"], 1)
    with pytest.raises(ValueError, match="subject"):
        env.step(actions)


def test_parallel_env_unknown_agent_named() -> None:
    env = mirl_env.parallel_env(map="hallway-v0")
    env.reset(seed=0)
    actions = dict.fromkeys([*env.agents, "intruder_7"], 1)
    with pytest.raises(ValueError, match="intruder_7"):
        env.step(actions)


@pytest.mark.parametrize("bad", [9, -1, "x", 2.5])
def test_parallel_env_invalid_action_names_the_agent(bad: Any) -> None:
    env = mirl_env.parallel_env(map="hallway-v0")
    env.reset(seed=0)
    actions: dict[str, Any] = dict.fromkeys(env.agents, 1)
    actions["patroller_1"] = bad
    with pytest.raises(ValueError, match=r"patroller_1.*0\.\.4"):
        env.step(actions)


def test_parallel_env_step_after_end_raises() -> None:
    env = mirl_env.parallel_env(map="hallway-v0", max_steps=3)
    env.reset(seed=0, options={"patrollers": FAR_AWAY})
    for _ in range(3):
        _obs, _rewards, terms, truncs, _infos = env.step(dict.fromkeys(env.agents, int(Action.STOP)))
    assert all(truncs.values())
    assert not any(terms.values())
    assert env.agents == []
    with pytest.raises(RuntimeError, match="reset"):
        env.step(dict.fromkeys(env.possible_agents, int(Action.STOP)))
    env.reset(seed=1)
    assert env.agents == env.possible_agents


@pytest.mark.parametrize(("start", "outcome"), [(FAR_AWAY, "at_goal"), (IN_THE_WAY, "detected"), (None, "truncated")])
def test_gym_env_step_after_end_raises_until_reset(start: list[tuple[int, int, int]] | None, outcome: str) -> None:
    """The raw env (no OrderEnforcing wrapper) refuses to step a finished episode: before, it
    stepped on, and paid +1 for every step taken on the goal."""
    from mirl_learn.subject.paths import shortest_path_policy

    env = PenetrateEnv(map="hallway-v0", subject__success=1.0, max_steps=40 if start else 3)
    policy = shortest_path_policy(env.model)
    env.reset(seed=0, options={"patrollers": start})
    terminated = truncated = False
    while not (terminated or truncated):
        action = int(policy[env.world.subject]) if start else int(Action.STOP)
        _obs, _reward, terminated, truncated, info = env.step(action)
    assert (truncated if outcome == "truncated" else info[outcome]) is True
    for _ in range(2):  # every further step, not only the first
        with pytest.raises(RuntimeError, match=r"call reset\(\) first"):
            env.step(int(Action.STOP))
    assert env.world.t == info["t"]  # nothing moved
    env.reset(seed=1)
    assert env.step(int(Action.STOP))[4]["t"] == 1


def test_aec_env_checks_each_action_on_its_own_turn() -> None:
    env = mirl_env.env(map="hallway-v1")
    env.reset(seed=0)
    assert env.agent_selection == "patroller_0"
    with pytest.raises(ValueError, match=r"invalid action 7 for patroller_0"):
        env.step(7)  # refused at once, not when the subject acts at the end of the cycle
    assert env.agent_selection == "patroller_0"  # nothing recorded: the same agent's turn again
    env.step(int(Action.STOP))
    assert env.agent_selection == "patroller_1"
    with pytest.raises(ValueError, match=r"invalid action 'left' for patroller_1"):
        env.step("left")
    env.step(np.int32(Action.STOP))
    with pytest.raises(ValueError, match=r"for subject_0"):
        env.step(None)  # a live agent's None is a bad action too
    env.step(int(Action.STOP))
    assert env.unwrapped.world.t == 1


def test_aec_env_after_the_end() -> None:
    env = mirl_env.env(map="hallway-v1", max_steps=2)
    env.reset(seed=0)
    for agent in env.agent_iter():
        _obs, _reward, terminated, truncated, _info = env.last()
        if terminated or truncated:
            with pytest.raises(ValueError, match=rf"{agent} is done: its step takes None"):
                env.step(int(Action.STOP))
            env.step(None)
        else:
            env.step(int(Action.STOP))
    assert env.agents == []
    with pytest.raises(RuntimeError, match=r"call reset\(\) first"):
        env.step(None)  # PettingZoo's own wrapper would only warn
    env.reset(seed=1)
    env.step(int(Action.STOP))
    assert env.agent_selection == "patroller_1"


def test_parallel_env_max_cycles_alias() -> None:
    env = mirl_env.parallel_env(map="hallway-v0", max_cycles=5)
    env.reset(seed=0, options={"patrollers": FAR_AWAY})
    n = 0
    while env.agents:
        _, _, _, truncs, _ = env.step(dict.fromkeys(env.agents, int(Action.STOP)))
        n += 1
    assert n == 5
    assert all(truncs.values())


def test_gym_env_wrong_number_of_start_poses() -> None:
    env = gymnasium.make(GYM_IDS["hallway-v0"])
    with pytest.raises(ValueError, match="2"):
        env.reset(seed=0, options={"patrollers": [(0, 7, 1)]})


@pytest.mark.parametrize("make", ["gym", "parallel"])
def test_reset_options_place_patrollers(make: str) -> None:
    poses = [(3, 1, 2), (16, 4, 3)]
    if make == "gym":
        env: Any = gymnasium.make(GYM_IDS["hallway-v0"]).unwrapped
        env.reset(seed=0, options={"patrollers": poses})
    else:
        env = mirl_env.parallel_env(map="hallway-v0")
        env.reset(seed=0, options={"patrollers": poses})
    assert [env.world.pose_rc(p) for p in env.world.patrollers] == poses
    assert env.world.pose_rc(env.world.subject, subject=True)[:2] == HALLWAY_START


# --- rendering --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("map_name", MAPS)
def test_gym_render_ansi(map_name: str) -> None:
    env = gymnasium.make(GYM_IDS[map_name], render_mode="ansi")
    env.reset(seed=0)
    grid = env.unwrapped.model.grid_map
    text = env.render()
    assert isinstance(text, str)
    lines = text.splitlines()
    assert len(lines) > grid.height
    for r in range(grid.height):
        assert len(lines[r]) == grid.width
        for c, ch in enumerate(grid.rows[r]):
            assert (lines[r][c] == "#") == (ch == "#"), (r, c)
    assert "L" in "".join(lines[: grid.height])
    assert "t=0" in text
    env.step(int(Action.STOP))
    assert "t=1" in env.render()


@pytest.mark.parametrize("map_name", MAPS)
def test_gym_render_rgb_array(map_name: str) -> None:
    env = gymnasium.make(GYM_IDS[map_name], render_mode="rgb_array")
    env.reset(seed=0)
    grid = env.unwrapped.model.grid_map
    frame = env.render()
    assert isinstance(frame, np.ndarray)
    assert frame.dtype == np.uint8
    assert frame.shape == (grid.height * PX, grid.width * PX, 3)
    env.reset(seed=0)
    assert np.array_equal(env.render(), frame)


@pytest.mark.parametrize("mode", ["ansi", "rgb_array"])
def test_parallel_render(mode: str) -> None:
    env = mirl_env.parallel_env(map="hallway-v0", render_mode=mode)
    env.reset(seed=0)
    grid = env.model.grid_map
    out = env.render()
    if mode == "ansi":
        assert isinstance(out, str)
        assert len(out.splitlines()) > grid.height
    else:
        assert out.dtype == np.uint8
        assert out.shape == (grid.height * PX, grid.width * PX, 3)


def test_render_fps_in_metadata() -> None:
    for metadata in (PenetrateEnv.metadata, PatrolParallelEnv.metadata, gymnasium.make(GYM_IDS["office-v0"]).metadata):
        assert metadata["render_fps"] > 0
        assert set(metadata["render_modes"]) == {"ansi", "rgb_array", "human"}


def test_render_mode_none_returns_none() -> None:
    env = mirl_env.parallel_env(map="hallway-v0")
    env.reset(seed=0)
    assert env.render() is None


def test_invalid_render_mode_rejected() -> None:
    with pytest.raises(ValueError, match="render_mode"):
        mirl_env.PenetrateEnv(render_mode="video")


def test_gym_human_render_without_pygame(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "pygame", None)
    env = gymnasium.make(GYM_IDS["hallway-v0"], render_mode="human")
    env.reset(seed=0)
    with pytest.raises(DependencyNotInstalled, match="pip install"):
        env.render()


def test_parallel_human_render_without_pygame(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "pygame", None)
    env = mirl_env.parallel_env(map="hallway-v0", render_mode="human")
    env.reset(seed=0)
    with pytest.raises(DependencyNotInstalled, match="pip install"):
        env.render()


def test_gym_human_render_with_dummy_driver(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    env = gymnasium.make(GYM_IDS["hallway-v0"], render_mode="human")
    env.reset(seed=0)
    assert env.render() is None
    for _ in range(3):
        env.step(int(Action.STOP))
    env.close()
    env.close()  # idempotent


# --- rewards of constructed episodes ---------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(5))
def test_subject_reaches_goal_reward(seed: int) -> None:
    env = mirl_env.parallel_env(map="hallway-v0", subject__success=1.0)
    env.reset(seed=seed, options={"patrollers": FAR_AWAY})
    steps = run_to_end(env)
    *before, (_obs, rewards, terms, truncs, infos) = steps
    assert rewards[SUBJECT] == 1.0
    assert all(s[1][SUBJECT] == 0.0 for s in before)
    assert all(terms.values())
    assert set(terms) == set(env.possible_agents)
    assert not any(truncs.values())
    assert infos[SUBJECT]["at_goal"] is True
    assert infos[SUBJECT]["detected"] is False
    assert env.agents == []
    r, c, _ = env.world.pose_rc(env.world.subject, subject=True)
    assert env.model.grid_map.rows[r][c] == "G"


@pytest.mark.parametrize("seed", range(5))
def test_subject_detected_reward(seed: int) -> None:
    env = mirl_env.parallel_env(map="hallway-v0", subject__success=1.0)
    env.reset(seed=seed, options={"patrollers": IN_THE_WAY})
    steps = run_to_end(env)
    *before, (_obs, rewards, terms, truncs, infos) = steps
    assert rewards[SUBJECT] == -1.0
    assert all(s[1][SUBJECT] == 0.0 for s in before)
    assert all(terms.values())
    assert not any(truncs.values())
    assert infos[SUBJECT]["detected"] is True
    assert infos[SUBJECT]["at_goal"] is False
    assert env.agents == []
    assert len(steps) < 10  # caught on the way west, long before any goal


@pytest.mark.parametrize("map_name", MAPS)
def test_gym_env_rewards_match_outcome(map_name: str) -> None:
    from mirl_learn.subject.paths import shortest_path_policy

    env = gymnasium.make(GYM_IDS[map_name], subject__success=1.0)
    policy = shortest_path_policy(env.unwrapped.model)
    outcomes = set()
    for seed in range(12):
        env.reset(seed=seed)
        terminated = truncated = False
        while not (terminated or truncated):
            _, reward, terminated, truncated, info = env.step(int(policy[env.unwrapped.world.subject]))
            expected = -1.0 if info["detected"] else 1.0 if info["at_goal"] else 0.0
            assert reward == expected, (seed, info)
            assert terminated == (info["detected"] or info["at_goal"])
        outcomes.add("detected" if info["detected"] else "goal" if info["at_goal"] else "timeout")
    assert "timeout" not in outcomes  # the shortest path is far shorter than max_steps


# --- observability ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("map_name", MAPS)
@pytest.mark.parametrize("seed", range(3))
def test_full_observability_sees_every_patroller(map_name: str, seed: int) -> None:
    env = gymnasium.make(GYM_IDS[map_name], observability=1.0)
    assert env.unwrapped.observability == 1.0
    obs, info = env.reset(seed=seed)
    n = 0
    while True:
        assert [obs[i] for i in SEEN_NOW] == [1.0, 1.0], (n, info["patroller_poses"])
        assert info["seen"] == (True, True)
        obs, _, terminated, truncated, info = env.step(int(Action.STOP))
        n += 1
        if terminated or truncated:
            break
    assert [obs[i] for i in SEEN_NOW] == [1.0, 1.0]
    assert n > 10


@pytest.mark.parametrize("map_name", MAPS)
@pytest.mark.parametrize("seed", range(3))
def test_zero_observability_sees_no_patroller(map_name: str, seed: int) -> None:
    env = gymnasium.make(GYM_IDS[map_name], observability=0.0)
    obs, info = env.reset(seed=seed)
    n = 0
    while True:
        assert [obs[i] for i in SEEN_NOW] == [0.0, 0.0], (n, info["patroller_poses"])
        assert info["seen"] == (False, False)
        obs, _, terminated, truncated, info = env.step(int(Action.STOP))
        n += 1
        if terminated or truncated:
            break
    assert [obs[i] for i in SEEN_NOW] == [0.0, 0.0], (n, info["patroller_poses"])
    assert n > 10


# --- vectorisation ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("map_name", MAPS)
def test_sync_vector_env(map_name: str) -> None:
    env_id = GYM_IDS[map_name]
    envs = gymnasium.vector.SyncVectorEnv([lambda: gymnasium.make(env_id) for _ in range(2)])
    obs, _infos = envs.reset(seed=[0, 1])
    assert obs.shape == (2, 25)
    assert obs.dtype == np.float32
    envs.action_space.seed(0)
    for _ in range(20):
        obs, rewards, terms, truncs, _infos = envs.step(envs.action_space.sample())
        assert obs.shape == (2, 25)
        assert all(envs.single_observation_space.contains(o) for o in obs)
        assert rewards.shape == terms.shape == truncs.shape == (2,)
    envs.close()


def test_sb3_make_vec_env() -> None:
    vec = make_vec_env("mirl/Penetrate-Hallway-v0", n_envs=2, seed=0)
    obs = vec.reset()
    assert obs.shape == (2, 25)
    for _ in range(20):
        obs, rewards, dones, infos = vec.step(np.array([Action.STOP, Action.FORWARD]))
        assert obs.shape == (2, 25)
        assert rewards.shape == dones.shape == (2,)
        assert len(infos) == 2
        assert np.all((obs >= 0.0) & (obs <= 1.0))
    vec.close()
