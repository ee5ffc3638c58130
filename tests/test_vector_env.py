"""Tests of the native vector env (PenetrateVectorEnv) on the batch stepper.

The main test replays the vector env's documented random stream through the scalar world
(``PatrolWorld.step(..., uniforms=...)`` and ``subject_observation``): every sub-env's
observations (bit for bit), rewards, terminations, truncations and infos must be the single
env's, step by step, over episodes that end by detection, by the goal and by truncation, with
autoresets. Then: Gymnasium's vector conventions (spaces, ``make_vec``, infos with masks,
wrappers), seeding, action validation, masks, rendering and the fast lookups.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
import numpy.typing as npt
import pytest
from gymnasium.spaces import Discrete, MultiDiscrete
from gymnasium.utils.env_checker import data_equivalence
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

import mirl_env
from mirl_env import EnvConfig, PatrolWorld, load_config
from mirl_env.constants import Action
from mirl_env.envs import PenetrateEnv, PenetrateVectorEnv, subject_observation
from mirl_env.model import PairLookup
from mirl_env.world import WorldModel

IDS = {
    "hallway-v0": "mirl/Penetrate-Hallway-v0",
    "office-v0": "mirl/Penetrate-Office-v0",
    "hallway-v1": "mirl/Penetrate-Hallway-v1",
    "office-v1": "mirl/Penetrate-Office-v1",
    "hallway-v2": "mirl/Penetrate-Hallway-v2",
    "office-v2": "mirl/Penetrate-Office-v2",
}
INFO_KEYS = {"t", "seen", "detected", "at_goal", "interacting", "patroller_poses"}


# --- helpers ----------------------------------------------------------------------------------------------


class _Stream:
    """A stand-in for the Generator of ``PatrolWorld.reset``: its draws are the given uniforms."""

    def __init__(self, values: npt.NDArray[np.float64]):
        self.values = [float(v) for v in values]

    def random(self, n: int) -> npt.NDArray[np.float64]:
        return np.array((self.values + [0.5] * n)[:n])


def goal_policy(model: WorldModel) -> npt.NDArray[np.int64]:
    """``a[s]``: an action of subject pose ``s`` on a shortest noiseless path to a goal."""
    nxt = model.subject.next_pose
    goal = np.isin(model.subject.pose_cell, sorted(model.goal_cells))
    dist = np.where(goal, 0.0, np.inf)
    while True:
        new = np.where(goal, 0.0, np.minimum(dist, 1.0 + dist[nxt].min(axis=1)))
        if np.array_equal(new, dist):
            break
        dist = new
    return dist[nxt].argmin(axis=1)


def drive(env: PenetrateVectorEnv, worlds: list[PatrolWorld], policy: npt.NDArray[np.int64], rng: np.random.Generator):
    """Actions by sub-env: b % 3 == 0 heads for the goal, 1 waits at S, 2 acts at random."""
    B = env.num_envs
    subject = np.array([w.subject for w in worlds])
    mode = np.arange(B) % 3
    return np.where(mode == 0, policy[subject], np.where(mode == 1, int(Action.STOP), rng.integers(0, 5, size=B)))


def replay(env: PenetrateVectorEnv, *, seed: int, steps: int, stream_seed: int | None = None) -> dict[str, int]:
    """Step ``env`` and, beside it, one PatrolWorld per sub-env fed the documented draws of the
    stream ``default_rng(stream_seed)`` (default ``seed``); assert that they agree. Returns tallies."""
    model = env.model
    B, N = env.num_envs, env.n_patrollers
    sc = model.config.subject
    free = [i for i, a in enumerate(model.config.agent_names) if model.config.patrollers.agents[a].start is None]
    stream = np.random.default_rng(seed if stream_seed is None else stream_seed)
    worlds = [PatrolWorld(model) for _ in range(B)]
    policy = goal_policy(model)
    actions_rng = np.random.default_rng(1000 + seed)

    def start(b: int, u: npt.NDArray[np.float64]) -> None:
        # the scalar world's own rule, drawing patroller i's uniform from column i
        worlds[b].reset(_Stream(u[free]))  # type: ignore[arg-type]

    def check(b: int, step: int, obs: Any, info: dict[str, Any], interacting: bool) -> None:
        w = worlds[b]
        expected = subject_observation(w)
        where = f"sub-env {b}, step {step}"
        assert obs.dtype == np.float32
        assert obs[b].tobytes() == expected.tobytes(), f"{where}: observation {obs[b]} != single env's {expected}"
        assert info["t"][b] == w.t, where
        assert info["seen"][b].tolist() == w.seen_now, where
        assert bool(info["detected"][b]) == w.detected, where
        assert bool(info["at_goal"][b]) == w.at_goal, where
        assert bool(info["interacting"][b]) == interacting, where
        assert [tuple(p) for p in info["patroller_poses"][b].tolist()] == [w.pose_rc(p) for p in w.patrollers], where

    tally = {"detected": 0, "goal": 0, "truncated": 0, "autoresets": 0, "interacting": 0, "seen": 0}
    tally |= {"off_start": 0, "seen_off_start": 0, "seen_outside_vantage": 0}
    start_cell = model.start_cell
    vantage = model.visible_patroller_cells(model.config.sensing.observability)
    obs, info = env.reset(seed=seed)
    u0 = stream.random((B, N))
    for b in range(B):
        start(b, u0[b])
        check(b, 0, obs, info, False)
    ended = np.zeros(B, dtype=bool)
    for step in range(1, steps + 1):
        actions = drive(env, worlds, policy, actions_rng)
        obs, reward, terminated, truncated, info = env.step(actions)
        assert reward.shape == terminated.shape == truncated.shape == (B,)
        u = stream.random((B, N + 1))
        for b, w in enumerate(worlds):
            if ended[b]:  # NEXT_STEP autoreset: this step resets b and ignores its action
                start(b, u[b, :N])
                exp_reward, exp_term, exp_trunc, inter = 0.0, False, False, False
                tally["autoresets"] += 1
            else:
                r = w.step(None, int(actions[b]), uniforms=u[b].tolist())
                exp_reward = sc.detection_reward if r.detected else sc.goal_reward if r.at_goal else 0.0
                exp_term, exp_trunc, inter = r.detected or r.at_goal, r.truncated, bool(r.interactions)
                tally["detected"] += r.detected
                tally["goal"] += r.at_goal and not r.detected
                tally["truncated"] += r.truncated
            where = f"sub-env {b}, step {step}"
            assert reward[b] == exp_reward, f"{where}: reward {reward[b]} != {exp_reward}"
            assert bool(terminated[b]) == exp_term, f"{where}: terminated {terminated[b]} != {exp_term}"
            assert bool(truncated[b]) == exp_trunc, f"{where}: truncated {truncated[b]} != {exp_trunc}"
            check(b, step, obs, info, inter)
            ended[b] = exp_term or exp_trunc
            tally["interacting"] += inter
            tally["seen"] += any(w.seen_now)
            # L off S's cell: where the moving view (v2) differs from the vantage view
            off = int(model.subject.pose_cell[w.subject]) != start_cell
            tally["off_start"] += off
            tally["seen_off_start"] += off and any(w.seen_now)
            cells = model.patroller.pose_cell[w.patrollers]
            tally["seen_outside_vantage"] += any(s and not vantage[c] for s, c in zip(w.seen_now, cells, strict=True))
    return tally


# --- each sub-env is the single env ------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("map_name", "max_steps", "steps"),
    [
        ("hallway-v0", 60, 400),
        ("office-v0", 60, 400),
        ("hallway-v0", None, 430),
        ("hallway-v1", 60, 400),
        ("office-v1", 60, 400),
        ("hallway-v2", 60, 400),
        ("office-v2", 60, 400),
    ],
)
def test_each_sub_env_is_the_single_env_under_the_same_stream(map_name: str, max_steps: int | None, steps: int) -> None:
    env = gymnasium.make_vec(
        IDS[map_name], num_envs=24, vectorization_mode="vector_entry_point", max_steps=max_steps
    ).unwrapped
    assert isinstance(env, PenetrateVectorEnv)
    tally = replay(env, seed=7, steps=steps)
    # the comparison covered every way an episode ends, autoresets, interactions and sightings
    assert tally["detected"] >= 50, tally
    assert tally["goal"] >= 10, tally
    assert tally["truncated"] >= 8, tally
    assert tally["autoresets"] >= 100, tally
    assert tally["interacting"] >= 100, tally
    assert tally["seen"] >= 500, tally
    # L walked off S (towards the goal or at random) in many steps, and saw patrollers there
    assert tally["off_start"] >= 2000, tally
    assert tally["seen_off_start"] >= 100, tally
    # the moving view was exercised on v2 (sightings outside the view from S), and only there
    moving = env.model.config.sensing.moving_view
    assert moving == map_name.endswith("-v2")
    assert (tally["seen_outside_vantage"] >= 100) if moving else (tally["seen_outside_vantage"] == 0), tally


def test_replay_with_fixed_patroller_starts() -> None:
    data = load_config("hallway-v0").model_dump()
    first = load_config("hallway-v0").agent_names[0]
    data["patrollers"]["agents"][first]["start"] = [16, 1, 1]
    cfg = EnvConfig.from_dict(data, source="test: fixed start")
    env = PenetrateVectorEnv(num_envs=12, config=cfg, max_steps=40)
    tally = replay(env, seed=3, steps=200)
    assert tally["autoresets"] >= 10
    assert env.patroller_poses.shape == (12, 2)


def test_replay_fails_on_a_different_stream() -> None:
    """The comparison is sharp: reconstructing from another seed's stream does not match."""
    env = PenetrateVectorEnv(num_envs=6, map="hallway-v0", max_steps=60)
    with pytest.raises(AssertionError):
        replay(env, seed=7, steps=50, stream_seed=8)


# --- Gymnasium conventions -----------------------------------------------------------------------------------


@pytest.mark.parametrize("map_name", ["hallway-v0", "office-v0"])
def test_make_vec_entry_point_and_spaces(map_name: str) -> None:
    env = gymnasium.make_vec(IDS[map_name], num_envs=5, vectorization_mode="vector_entry_point", observability=0.5)
    assert isinstance(env, PenetrateVectorEnv)
    assert env.num_envs == 5
    assert env.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    assert env.spec is not None
    assert env.spec.id == IDS[map_name]
    assert env.config.name == map_name
    assert env.config.map == map_name.removesuffix("-v0")
    assert env.observability == 0.5
    single = PenetrateEnv(map=map_name)
    assert env.single_observation_space == single.observation_space
    assert env.single_action_space == Discrete(5)
    assert env.observation_space == batch_space(single.observation_space, 5)
    assert env.action_space == MultiDiscrete([5] * 5)
    # the same spaces as Gymnasium's SyncVectorEnv over the single env
    sync = gymnasium.make_vec(IDS[map_name], num_envs=5, vectorization_mode="sync")
    assert env.observation_space == sync.observation_space
    assert env.action_space == sync.action_space
    obs, info = env.reset(seed=0)
    sync_obs, sync_info = sync.reset(seed=0)
    assert obs.shape == sync_obs.shape
    assert obs.dtype == sync_obs.dtype
    assert set(info) == set(sync_info) == INFO_KEYS | {f"_{k}" for k in INFO_KEYS}
    # the default vectorization mode of these ids is the native env
    assert isinstance(gymnasium.make_vec(IDS[map_name], num_envs=2), PenetrateVectorEnv)
    sync.close()
    env.close()


def test_steps_stay_in_the_spaces_and_infos_are_masked_arrays() -> None:
    env = PenetrateVectorEnv(num_envs=16, map="hallway-v0", max_steps=30)
    env.action_space.seed(0)
    obs, info = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    for _ in range(100):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs)
        assert reward.dtype == np.float64
        assert terminated.dtype == truncated.dtype == np.bool_
        for key in INFO_KEYS:
            assert len(info[key]) == 16
            assert info[f"_{key}"].dtype == np.bool_
            assert info[f"_{key}"].all()
    assert info["seen"].shape == (16, 2)
    assert info["patroller_poses"].shape == (16, 2, 3)
    # Gymnasium's own wrappers read the infos and the autoreset mode
    listed = gymnasium.wrappers.vector.DictInfoToList(PenetrateVectorEnv(num_envs=3, map="hallway-v0"))
    _, infos = listed.reset(seed=0)
    assert len(infos) == 3
    assert set(infos[0]) == INFO_KEYS


def test_record_episode_statistics_sees_the_episodes() -> None:
    env = gymnasium.wrappers.vector.RecordEpisodeStatistics(
        PenetrateVectorEnv(num_envs=8, map="hallway-v0", max_steps=25)
    )
    env.reset(seed=0)
    lengths: list[int] = []
    for _ in range(80):
        *_, info = env.step(np.full(8, int(Action.STOP)))
        if "episode" in info:
            lengths += info["episode"]["l"][info["_episode"]].tolist()
    assert lengths
    assert max(lengths) <= 25
    assert 25 in lengths  # waiting at S until truncation, for the undetected ones


def test_seeding_is_deterministic_over_many_steps() -> None:
    def run(seed: int) -> list[Any]:
        env = PenetrateVectorEnv(num_envs=32, map="office-v0", max_steps=50)
        out: list[Any] = [env.reset(seed=seed)]
        actions = np.random.default_rng(0).integers(0, 5, size=(300, 32))
        out += [env.step(a) for a in actions]
        return out

    a, b, c = run(5), run(5), run(6)
    assert data_equivalence(a, b, exact=True)
    assert not data_equivalence(a, c)
    # a second reset with the same seed starts the same stream again
    env = PenetrateVectorEnv(num_envs=4, map="hallway-v0")
    first = env.reset(seed=11)
    env.step(np.zeros(4, dtype=np.int64))
    assert data_equivalence(env.reset(seed=11), first, exact=True)


def test_returned_arrays_are_not_reused() -> None:
    env = PenetrateVectorEnv(num_envs=4, map="hallway-v0")
    obs0, _ = env.reset(seed=0)
    kept = obs0.copy()
    obs1, *_ = env.step(np.zeros(4, dtype=np.int64))
    env.step(np.zeros(4, dtype=np.int64))
    assert np.array_equal(obs0, kept)
    assert obs1 is not obs0


def test_reset_mask_resets_only_the_masked_sub_envs() -> None:
    env = PenetrateVectorEnv(num_envs=4, map="hallway-v0")
    env.reset(seed=0)
    for _ in range(5):
        obs, *_ = env.step(np.full(4, int(Action.TURN_LEFT)))
    mask = np.array([False, True, False, False])
    new, info = env.reset(options={"reset_mask": mask})
    assert np.array_equal(new[[0, 2, 3]], obs[[0, 2, 3]])
    assert info["t"][1] == 0
    assert info["_t"].tolist() == mask.tolist()
    with pytest.raises(ValueError, match="reset_mask"):
        env.reset(options={"reset_mask": np.array([1, 0, 1, 1])})
    with pytest.raises(ValueError, match="reset_mask"):
        env.reset(options={"reset_mask": np.ones(3, dtype=bool)})
    with pytest.raises(ValueError, match="unsupported reset options"):
        env.reset(options={"patrollers": [(0, 7, 1), (0, 8, 1)]})


# --- actions and masks ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("actions", "match"),
    [
        (np.zeros(3, dtype=np.int64), r"shape \(num_envs,\) = \(4,\)"),
        (np.zeros((4, 1), dtype=np.int64), r"shape \(num_envs,\) = \(4,\)"),
        (3, r"shape \(num_envs,\)"),
        (np.array([0, 1, 5, 2]), r"env 2: 5.*0\.\.4"),
        ([0, -1, 1, 1], r"env 1: -1"),
        (np.array([0.0, 1.5, 2.0, 3.0]), "integers in 0..4"),
        (["a", "b", "c", "d"], "integers in 0..4"),
    ],
)
def test_invalid_actions_raise_value_error(actions: Any, match: str) -> None:
    env = PenetrateVectorEnv(num_envs=4, map="hallway-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(actions)


def test_valid_action_forms_and_step_before_reset() -> None:
    env = PenetrateVectorEnv(num_envs=3, map="hallway-v0")
    with pytest.raises(RuntimeError, match="reset"):
        env.step([1, 1, 1])
    env.reset(seed=0)
    for actions in ([1, 1, 1], np.array([1, 2, 3], dtype=np.int8), np.array([0.0, 1.0, 4.0])):
        env.step(actions)
    with pytest.raises(ValueError, match="num_envs"):
        PenetrateVectorEnv(num_envs=0)
    with pytest.raises(ValueError, match="render_mode"):
        PenetrateVectorEnv(num_envs=2, render_mode="human")


def test_action_masks_are_the_single_envs() -> None:
    env = PenetrateVectorEnv(num_envs=8, map="hallway-v0")
    env.reset(seed=0)
    single = PenetrateEnv(map="hallway-v0")
    single.reset(seed=0)
    masks = env.action_masks()
    assert masks.dtype == np.int8
    assert masks.shape == (8, 5)
    assert (masks == single.action_masks()).all()  # everyone starts at S
    for _ in range(30):
        env.step(np.random.default_rng(0).integers(0, 5, size=8))
        expected = np.stack([env.model.subject.action_mask(int(s)) for s in env.subject_poses])
        assert np.array_equal(env.action_masks(), expected)


# --- rendering and lookups ----------------------------------------------------------------------------------


def test_render_is_sub_env_zero_as_the_single_env_draws_it() -> None:
    env = PenetrateVectorEnv(num_envs=3, map="hallway-v0", render_mode="rgb_array")
    env.reset(seed=2)
    poses = [tuple(int(x) for x in env.model.patroller.pose_rc[p]) for p in env.patroller_poses[0]]
    single = PenetrateEnv(map="hallway-v0", render_mode="rgb_array")
    single.reset(seed=0, options={"patrollers": poses})
    assert np.array_equal(env.render(), single.render())
    text = PenetrateVectorEnv(num_envs=2, map="hallway-v0", render_mode="ansi")
    text.reset(seed=0)
    assert text.render().endswith("t=0")
    with pytest.warns(UserWarning, match="render_mode"):
        assert PenetrateVectorEnv(num_envs=2).render() is None


@pytest.mark.parametrize("map_name", ["hallway-v0", "office-v0"])
def test_sparse_and_dense_detection_lookups_agree(map_name: str) -> None:
    model = mirl_env.world_model(load_config(map_name))
    dense, sparse = PairLookup(model.detects), PairLookup(model.detects, dense_limit=0)
    assert dense.dense is not None
    assert sparse.dense is None
    rng = np.random.default_rng(0)
    p = rng.integers(0, model.detects.shape[0], size=20_000)
    c = rng.integers(0, model.detects.shape[1], size=20_000)
    truth = model.detects.toarray()[p, c]
    assert truth.any()
    assert not truth.all()
    assert np.array_equal(dense(p, c), truth)
    assert np.array_equal(sparse(p, c), truth)


def test_noise_sampler_matches_its_definition() -> None:
    """The vectorised search gives, for every uniform, the first outcome whose threshold exceeds it."""
    model = mirl_env.world_model(load_config("hallway-v0"))
    rng = np.random.default_rng(0)
    for sampler in (model.execution_sampler, model.subject_sampler):
        a = rng.integers(0, 5, size=(50_000, 2))
        u = rng.random((50_000, 2))
        th = sampler.thresholds[a[:500, 0], rng.integers(0, 4, size=500)]
        u[:500, 0] = np.where(np.isfinite(th), th, 0.5)  # uniforms exactly on a threshold
        k = (u[..., None] >= sampler.thresholds[a]).sum(axis=-1)
        assert np.array_equal(sampler.sample(a, u), sampler.order[a, k])
