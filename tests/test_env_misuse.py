"""Misuse of the env APIs is a clear error, the same in every env; valid use keeps working.

The envs: ``gymnasium.make`` of ``PenetrateEnv`` (with Gymnasium's wrappers), the raw
``PenetrateEnv``, the PettingZoo parallel env and AEC env, and the native vector env. The
classes: an unknown keyword argument is ``UnknownOptionError`` (a ``ConfigError`` and a
``TypeError``); ``reset(options=...)`` not a mapping is ``TypeError``; an unknown option
key, bad start poses and bad actions are ``ValueError``; a step before reset or after the
episode ended is ``ResetNeeded`` (a ``RuntimeError`` and ``gymnasium.error.ResetNeeded``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium
import numpy as np
import pytest

import mirl_env
from mirl_env import ConfigError, PenetrateEnv, PenetrateVectorEnv, ResetNeeded, UnknownOptionError
from mirl_env.constants import Action

MAP = "hallway-v2"
GYM_ID = "mirl/Penetrate-Hallway-v2"
STOP = int(Action.STOP)
#: valid start poses on the hallway map: both on the top arm, facing east
FAR_AWAY = [(0, 7, 1), (0, 8, 1)]
N_VEC = 2

#: every env, built on MAP with keyword arguments passed on
MAKERS: dict[str, Callable[..., Any]] = {
    "gym.make": lambda **kw: gymnasium.make(GYM_ID, **kw),
    "PenetrateEnv": lambda **kw: PenetrateEnv(map=MAP, **kw),
    "parallel_env": lambda **kw: mirl_env.parallel_env(map=MAP, **kw),
    "aec_env": lambda **kw: mirl_env.env(map=MAP, **kw),
    "vector_env": lambda **kw: PenetrateVectorEnv(num_envs=N_VEC, map=MAP, **kw),
}
#: the envs of one agent or one acting agent per step (not the vector env)
SINGLE = ["gym.make", "PenetrateEnv", "parallel_env", "aec_env"]
#: the name the reset errors give each env
RESET_NAME = {
    "gym.make": "PenetrateEnv",
    "PenetrateEnv": "PenetrateEnv",
    "parallel_env": "PatrolParallelEnv",
    "aec_env": "PatrolParallelEnv",
    "vector_env": "PenetrateVectorEnv",
}
KNOWN_OPTIONS = {name: "reset_mask" if name == "vector_env" else "patrollers" for name in MAKERS}


def _step(kind: str, env: Any, action: Any) -> Any:
    """One step in which the subject (the AEC env: the agent whose turn it is) takes ``action``
    and every other agent stops."""
    if kind == "parallel_env":
        actions: dict[str, Any] = dict.fromkeys(env.agents or env.possible_agents, STOP)
        actions[env.subject_name] = action
        return env.step(actions)
    return env.step(action)


def _reset(kind: str, env: Any, **kwargs: Any) -> dict[str, Any]:
    """``env.reset(**kwargs)``; every agent's first observation (one key for a gym env)."""
    if kind == "aec_env":
        env.reset(**kwargs)
        return {a: env.observe(a) for a in env.agents}
    obs, _info = env.reset(**kwargs)
    return obs if isinstance(obs, dict) else {"obs": obs}


def _actor_pose(kind: str, env: Any) -> int:
    """The pose of the agent :func:`_step` gives the action to."""
    world = env.unwrapped.world
    return int(world.patrollers[0] if kind == "aec_env" else world.subject)


# --- unknown keyword arguments -----------------------------------------------------------------------------


def test_unknown_option_error_is_both_a_config_error_and_a_type_error() -> None:
    assert issubclass(UnknownOptionError, ConfigError)
    assert issubclass(UnknownOptionError, ValueError)  # ConfigError's own base
    assert issubclass(UnknownOptionError, TypeError)
    with pytest.raises(TypeError, match=r"^frameskip$"):
        raise UnknownOptionError("frameskip")
    with pytest.raises(ValueError, match=r"^frameskip$"):
        raise UnknownOptionError("frameskip")


@pytest.mark.parametrize("kind", MAKERS)
def test_an_unknown_keyword_argument_is_config_error_and_type_error(kind: str) -> None:
    with pytest.raises(UnknownOptionError, match=r"unknown override 'frameskip'; use one of \[.*'max_steps'") as info:
        MAKERS[kind](frameskip=4)
    assert isinstance(info.value, ConfigError)
    assert isinstance(info.value, TypeError)


def test_gym_make_with_an_unknown_keyword_raises_type_error() -> None:
    """What TorchRL and other libraries catch to retry without the keyword."""
    with pytest.raises(TypeError, match=r"unknown override 'frameskip'.*Penetrate-Hallway-v2"):
        gymnasium.make(GYM_ID, frameskip=4)
    with pytest.raises(TypeError, match="unknown override 'frameskip'"):
        gymnasium.make_vec(GYM_ID, num_envs=2, vectorization_mode="vector_entry_point", frameskip=4)


@pytest.mark.parametrize(
    ("key", "match"),
    [
        ("sensing__bogus", r"unknown override 'sensing__bogus': no config field sensing\.bogus; sensing has \["),
        ("nosection__x", r"override 'nosection__x': no config section 'nosection'"),
        ("max_steps__x", r"override 'max_steps__x': no config section 'max_steps'"),
    ],
)
def test_an_unknown_section_or_field_is_an_unknown_option(key: str, match: str) -> None:
    overrides: dict[str, Any] = {key: 1}
    with pytest.raises(UnknownOptionError, match=match):
        PenetrateEnv(map=MAP, **overrides)
    with pytest.raises(UnknownOptionError, match=match):
        mirl_env.load_config(MAP).with_overrides(**overrides)


def test_a_known_field_with_a_bad_value_stays_a_plain_config_error() -> None:
    with pytest.raises(ConfigError, match="max_steps") as info:
        PenetrateEnv(map=MAP, max_steps=0)
    assert not isinstance(info.value, TypeError)
    # a field a v1 config leaves out of its dump is still a field
    assert PenetrateEnv(map="hallway-v1", sensing__moving_view=True).config.sensing.moving_view is True


# --- reset options -----------------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", MAKERS)
@pytest.mark.parametrize("options", [[1, 2], "patrollers", 3, ("patrollers", None)])
def test_options_that_are_not_a_mapping_are_a_type_error(kind: str, options: Any) -> None:
    env = MAKERS[kind]()
    match = rf"{RESET_NAME[kind]}\.reset: options must be None or a dict of option names, got {type(options).__name__}"
    with pytest.raises(TypeError, match=match):
        env.reset(seed=0, options=options)


@pytest.mark.parametrize("kind", MAKERS)
def test_an_unknown_option_key_is_refused_listing_the_known_ones(kind: str) -> None:
    env = MAKERS[kind]()
    known = KNOWN_OPTIONS[kind]
    match = rf"{RESET_NAME[kind]}\.reset: unsupported reset options \['patroler'\]; the known ones are \['{known}'\]"
    with pytest.raises(ValueError, match=match):
        env.reset(seed=0, options={"patroler": FAR_AWAY})


@pytest.mark.parametrize("kind", MAKERS)
def test_none_and_empty_options_reset_as_no_options(kind: str) -> None:
    """SB3, Minari and Gymnasium's wrappers pass options=None or {}."""
    env = MAKERS[kind]()
    first = _reset(kind, env, seed=3)
    no_options: list[dict[str, Any] | None] = [None, {}]
    for options in no_options:
        again = _reset(kind, env, seed=3, options=options)
        assert first.keys() == again.keys()
        assert all(np.array_equal(first[a], again[a]) for a in first)


@pytest.mark.parametrize("kind", ["parallel_env", "aec_env"])
def test_the_pettingzoo_api_tests_probe_option_is_ignored(kind: str) -> None:
    """PettingZoo's api tests call reset(seed=0, options={"options": 1}) to check the signature."""
    env = MAKERS[kind]()
    env.reset(seed=5)
    before = env.unwrapped.world.patrollers
    env.reset(seed=5, options={"options": 1})
    assert env.unwrapped.world.patrollers == before


def test_the_gym_env_refuses_the_pettingzoo_probe_option() -> None:
    with pytest.raises(ValueError, match=r"unsupported reset options \['options'\]"):
        PenetrateEnv(map=MAP).reset(options={"options": 1})


# --- start poses -------------------------------------------------------------------------------------------

PATROLLERS = r"\.reset: options\['patrollers'\]"
BAD_POSES = [
    ([(0, 1, 0)], r" needs 2 \(row, col, heading\) poses, one per patroller, got 1"),
    ([*FAR_AWAY, (0, 6, 1)], r" needs 2 .* got 3"),
    ([], r" needs 2 .* got 0"),
    (3, r" must be a list of 2 \(row, col, heading\) poses, got 3"),
    ("ab", r" must be a list of 2 \(row, col, heading\) poses, got 'ab'"),
    ({"patroller_0": (0, 7, 1)}, r" must be a list of 2"),
    ([(0, 7), (0, 8, 1)], r"\[0\] must be a \(row, col, heading\) triple of ints, got \(0, 7\)"),
    ([(0, 7, 1), (0, 8, 1, 0)], r"\[1\] must be a \(row, col, heading\) triple of ints"),
    ([(0, 7, 1), (0, 8.0, 1)], r"\[1\] must be a \(row, col, heading\) triple of ints, got \(0, 8\.0, 1\)"),
    ([(0, 7, 1), (0, 8, True)], r"\[1\] must be a \(row, col, heading\) triple of ints"),
    ([(0, 7, 1), "081"], r"\[1\] must be a \(row, col, heading\) triple of ints, got '081'"),
    ([(0, 7, 1), None], r"\[1\] must be a \(row, col, heading\) triple of ints, got None"),
    ([(0, 7, 1), (0, 99, 1)], r"\[1\] = \(0, 99, 1\): \(0, 99\) is outside the map \(17 rows, 9 columns\)"),
    ([(-1, 7, 1), (0, 8, 1)], r"\[0\] = \(-1, 7, 1\): \(-1, 7\) is outside the map"),
    ([(1, 2, 0), (0, 8, 1)], r"\[0\] = \(1, 2, 0\): \(1, 2\) is '#', not a cell patrollers may stand on \('\.G'\)"),
    ([(0, 7, 1), (5, 3, 0)], r"\[1\] = \(5, 3, 0\): \(5, 3\) is 'r', not a cell patrollers may stand on"),
    ([(0, 7, 4), (0, 8, 1)], r"\[0\] = \(0, 7, 4\): heading must be 0\.\.3 \(N, E, S, W\), got 4"),
]
POSE_ENVS = ["gym.make", "PenetrateEnv", "parallel_env", "aec_env"]


@pytest.mark.parametrize("kind", POSE_ENVS)
@pytest.mark.parametrize(("poses", "match"), BAD_POSES)
def test_bad_start_poses_are_a_value_error_naming_the_pose(kind: str, poses: Any, match: str) -> None:
    env = MAKERS[kind]()
    with pytest.raises(ValueError, match=RESET_NAME[kind] + PATROLLERS + match):
        env.reset(seed=0, options={"patrollers": poses})


@pytest.mark.parametrize("kind", POSE_ENVS)
@pytest.mark.parametrize(
    "poses",
    [
        FAR_AWAY,
        [list(p) for p in FAR_AWAY],
        np.array(FAR_AWAY),
        [tuple(np.int64(x) for x in p) for p in FAR_AWAY],
        tuple(FAR_AWAY),
    ],
    ids=["tuples", "lists", "array", "np.int64", "tuple"],
)
def test_valid_start_poses_place_the_patrollers(kind: str, poses: Any) -> None:
    env = MAKERS[kind]()
    env.reset(seed=0, options={"patrollers": poses})
    world = env.unwrapped.world
    assert [world.pose_rc(p) for p in world.patrollers] == FAR_AWAY


@pytest.mark.parametrize("kind", POSE_ENVS)
def test_patrollers_none_keeps_the_random_starts(kind: str) -> None:
    env = MAKERS[kind]()
    env.reset(seed=11)
    random_starts = env.unwrapped.world.patrollers
    env.reset(seed=11, options={"patrollers": None})
    assert env.unwrapped.world.patrollers == random_starts


def test_a_refused_reset_leaves_the_running_episode_alone() -> None:
    env = PenetrateEnv(map=MAP)
    env.reset(seed=0, options={"patrollers": FAR_AWAY})
    env.step(STOP)
    with pytest.raises(ValueError, match="outside the map"):
        env.reset(seed=1, options={"patrollers": [(0, 7, 1), (0, 99, 1)]})
    assert env.world.t == 1
    assert env.step(STOP)[4]["t"] == 2


# --- the order of calls ------------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["PenetrateEnv", "parallel_env", "aec_env"])
def test_step_before_reset_raises_reset_needed(kind: str) -> None:
    env = MAKERS[kind]()
    with pytest.raises(ResetNeeded, match=r"^step\(\) called before reset\(\); call reset\(\) first$") as info:
        _step(kind, env, STOP)
    assert isinstance(info.value, RuntimeError)
    assert isinstance(info.value, gymnasium.error.ResetNeeded)
    assert env.unwrapped.world.t == 0  # nothing moved


def test_vector_step_before_reset_raises_reset_needed() -> None:
    env = MAKERS["vector_env"]()
    with pytest.raises(ResetNeeded, match=r"step\(\) called before reset\(\)"):
        env.step(np.full(N_VEC, STOP))


def test_gym_make_step_before_reset_is_gymnasiums_reset_needed() -> None:
    """Gymnasium's order-enforcing wrapper speaks first; its class is a base of ours."""
    env = MAKERS["gym.make"]()
    with pytest.raises(gymnasium.error.ResetNeeded, match=r"before calling env\.reset\(\)"):
        env.step(STOP)


@pytest.mark.parametrize("kind", ["gym.make", "PenetrateEnv", "parallel_env"])
def test_step_after_the_end_raises_reset_needed(kind: str) -> None:
    env = MAKERS[kind](max_steps=1)
    env.reset(seed=0, options={"patrollers": FAR_AWAY})
    _step(kind, env, STOP)  # truncated
    with pytest.raises(ResetNeeded, match=r"(after the episode|finished episode).*; call reset\(\) first$"):
        _step(kind, env, STOP)
    env.reset(seed=0, options={"patrollers": FAR_AWAY})
    _step(kind, env, STOP)  # a new episode steps again
    assert env.unwrapped.world.t == 1


def test_aec_step_after_the_end_raises_reset_needed() -> None:
    env = MAKERS["aec_env"](max_steps=1)
    env.reset(seed=0, options={"patrollers": FAR_AWAY})
    for _agent in env.agent_iter():
        _obs, _reward, terminated, truncated, _info = env.last()
        env.step(None if terminated or truncated else STOP)
    with pytest.raises(ResetNeeded, match=r"after every agent finished the episode; call reset\(\) first$"):
        env.step(None)


# --- actions -----------------------------------------------------------------------------------------------

NOT_ACTIONS = [
    True,
    False,
    np.bool_(True),
    np.array(True),
    1.5,
    np.float64(2.5),
    np.array(1.5),
    float("inf"),
    float("nan"),
    "1",
    None,
    np.array([1]),
    np.array([[1]]),
    [1],
    5,
    -1,
]


@pytest.mark.parametrize("kind", SINGLE)
@pytest.mark.parametrize("action", NOT_ACTIONS, ids=repr)
def test_what_is_not_an_action_is_a_value_error(kind: str, action: Any) -> None:
    env = MAKERS[kind]()
    env.reset(seed=0, options={"patrollers": FAR_AWAY})
    who = {"parallel_env": "subject_0", "aec_env": "patroller_0"}.get(kind, "the subject")
    with pytest.raises(ValueError, match=rf"^invalid action .* for {who}: expected an int in 0\.\.4 \(0=FORWARD"):
        _step(kind, env, action)


@pytest.mark.parametrize("kind", SINGLE)
@pytest.mark.parametrize(
    "action",
    [1, np.int64(1), np.int32(1), np.uint8(1), np.array(1), np.array(1, dtype=np.int8), Action.STOP, 1.0],
    ids=repr,
)
def test_integers_in_any_form_are_actions(kind: str, action: Any) -> None:
    """SB3 passes np.int64 and 0-d arrays; every form of STOP is STOP."""
    env = MAKERS[kind]()
    env.reset(seed=0, options={"patrollers": FAR_AWAY})
    before = _actor_pose(kind, env)
    _step(kind, env, action)
    if kind == "aec_env":  # the other agents' turns complete the cycle
        for _ in range(len(env.possible_agents) - 1):
            env.step(STOP)
    assert env.unwrapped.world.t == 1
    assert _actor_pose(kind, env) == before  # it stopped (a STOP never fails)


@pytest.mark.parametrize(
    ("actions", "match"),
    [
        (np.ones(N_VEC, dtype=bool), "integers in 0..4"),
        ([True, False], "integers in 0..4"),
        (np.full(N_VEC, np.inf), "integers in 0..4"),
        (np.array([1.0, 1.5]), "integers in 0..4"),
        (np.ones((N_VEC, 1), dtype=np.int64), r"shape \(num_envs,\) = \(2,\)"),
        (np.int64(1), r"shape \(num_envs,\) = \(2,\)"),
    ],
    ids=["bool array", "bool list", "inf", "1.5", "(2, 1)", "scalar"],
)
def test_vector_env_refuses_what_are_not_actions(actions: Any, match: str) -> None:
    env = MAKERS["vector_env"]()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(actions)


@pytest.mark.parametrize(
    "actions",
    [
        np.full(N_VEC, STOP, dtype=np.int64),
        [np.int64(STOP)] * N_VEC,
        np.full(N_VEC, STOP, dtype=np.int8),
        [STOP] * N_VEC,
    ],
    ids=["int64", "np.int64 list", "int8", "list"],
)
def test_vector_env_takes_integer_actions(actions: Any) -> None:
    env = MAKERS["vector_env"]()
    env.reset(seed=0, options=None)
    env.reset(seed=0, options={})
    _obs, _reward, _terminated, _truncated, info = env.step(actions)
    assert info["t"].tolist() == [1] * N_VEC
