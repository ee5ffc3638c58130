"""The clairvoyant bound (mirl_learn.subject.clairvoyant, the ``clairvoyant`` method, the trial's ``bound``).

What the bound rests on: the patrollers' trajectories do not depend on L; the recorded
future is what the real episode did (patrollers and the outcomes of L's noisy actions);
the search over (pose, t) is exact (against every action sequence of L through the real
world on a tiny map); the method reaches the goal exactly when the trial says the episode
admits a route; and the bound reaches the trial JSON, the results columns and the summary.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mirl_env.config import EnvConfig
from mirl_env.constants import Action
from mirl_env.rollout import run_episode
from mirl_env.world import PatrolWorld, WorldModel, resolve_config, world_model
from mirl_learn import plots
from mirl_learn.errors import UsageError
from mirl_learn.experiments.results import BOUND_COLUMNS, bound_values, result_columns
from mirl_learn.seeds import trial_seeds
from mirl_learn.subject.clairvoyant import EpisodeFuture, realised_future, route_after_waiting, undetected_route
from mirl_learn.subject.methods import Clairvoyant, get_method
from mirl_learn.subject.paths import shortest_path_policy
from mirl_learn.subject.policy import SubjectDriver, SubjectSettings
from mirl_learn.subject.trial import run_trial

# A tiny world: one patroller on a 1-wide corridor of five cells, G at its east end, S in a
# side room below its fourth cell (at one end of the corridor itself L could never get past
# the patroller). L starts facing north: N-forward, turn right, forward reaches G in 3 steps.
TINY_MAP = """\
#######
#....G#
####S##
"""
TINY_STEPS = 6  # 5^6 = 15,625 action sequences of L at most
TINY_CONFIG = f"""\
name: tiny
map: tiny.txt
max_steps: {TINY_STEPS}
patrollers:
  success: 0.67
  cells: ".G"
  features: [moved]
  agents:
    patroller_0:
      weights: {{moved: 1.0}}
interaction:
  enabled: false
subject:
  start_heading: N
"""


@pytest.fixture
def tiny_config(tmp_path: Path) -> Path:
    (tmp_path / "tiny.txt").write_text(TINY_MAP, encoding="utf-8")
    (tmp_path / "tiny.yaml").write_text(TINY_CONFIG, encoding="utf-8")
    return tmp_path / "tiny.yaml"


@pytest.fixture
def tiny(tiny_config: Path) -> WorldModel:
    return world_model(resolve_config(None, tiny_config))


def _fixed_start(name: str) -> WorldModel:
    """``name``'s world with patroller 0 starting at a fixed pose (reset draws one uniform fewer)."""
    data = resolve_config(name).model_dump()
    first = next(iter(data["patrollers"]["agents"]))
    data["patrollers"]["agents"][first]["start"] = (0, 1, 1)
    data["name"] = f"{name}-fixed-start"
    return world_model(EnvConfig.from_dict(data))


def _models() -> list[WorldModel]:
    return [
        world_model(resolve_config("hallway-v0")),
        world_model(resolve_config("office-v0")),
        _fixed_start("hallway-v0"),
    ]


# --- the future does not depend on L ------------------------------------------------------------


def _patrollers_under(model: WorldModel, seed: int, subject) -> np.ndarray:
    """``poses[t, n]`` over the whole limit with L acting by ``subject(world)`` (the world
    keeps stepping after a detection or the goal: the patrollers go on regardless)."""
    world = PatrolWorld(model)
    world.reset(np.random.default_rng(seed))
    poses = [list(world.patrollers)]
    for _ in range(model.config.max_steps):
        world.step(None, subject(world))
        poses.append(list(world.patrollers))
    return np.array(poses)


@pytest.mark.parametrize("model", _models(), ids=lambda m: m.config.name)
def test_the_patrollers_do_not_depend_on_l(model: WorldModel) -> None:
    shortest = shortest_path_policy(model)
    for seed in range(3):
        rng = np.random.default_rng(100 + seed)
        still = _patrollers_under(model, seed, lambda w: int(Action.STOP))
        wander = _patrollers_under(model, seed, lambda w, rng=rng: int(rng.integers(5)))
        run = _patrollers_under(model, seed, lambda w: int(shortest[w.subject]))
        np.testing.assert_array_equal(wander, still)
        np.testing.assert_array_equal(run, still)
        other = _patrollers_under(model, seed + 1000, lambda w: int(Action.STOP))
        assert (other != still).any()  # a test that can tell two episodes apart


# --- the recorded future is the real episode ---------------------------------------------------


@pytest.mark.parametrize("model", _models(), ids=lambda m: m.config.name)
def test_the_recorded_future_is_what_the_episode_did(model: WorldModel) -> None:
    nxt = model.subject.next_pose
    shortest = shortest_path_policy(model)
    steps = slips = interactions = 0
    for seed in range(6):
        future = realised_future(model, seed)
        assert future.patrollers.shape == (model.config.max_steps + 1, len(model.agents))
        assert future.subject_uniforms.shape == (model.config.max_steps,)
        executed = future.executed(model)
        rng = np.random.default_rng(seed)
        intended: list[int] = []
        patrollers: list[list[int]] = []
        subject: list[int] = []

        def act(world: PatrolWorld, rng=rng, intended=intended) -> int:
            # turn about in the room for a while (its slips move it), then head for a goal
            a = int(rng.integers(1, 5)) if world.t < 150 else int(shortest[world.subject])
            intended.append(a)
            return a

        def observe(world: PatrolWorld, patrollers=patrollers, subject=subject) -> None:
            patrollers.append(list(world.patrollers))
            subject.append(world.subject)

        summary = run_episode(model, seed=seed, subject_policy=act, observer=observe)
        T = summary.steps
        np.testing.assert_array_equal(np.array(patrollers), future.patrollers[: T + 1])
        for t, a in enumerate(intended):
            assert subject[t + 1] == nxt[subject[t], executed[t, a]], f"seed {seed}, t={t}"
        steps += T
        slips += sum(int(executed[t, a] != a) for t, a in enumerate(intended))
        interactions += summary.interactions
    # the episodes exercised what the replay must get right: L's slips and (with two
    # patrollers) interaction macros, during which the patrollers draw no uniforms
    assert steps > 900, steps
    assert slips > 0
    if len(model.agents) > 1:
        assert interactions > 0


def test_executed_follows_the_subjects_sampling_rule(tiny: WorldModel) -> None:
    u = np.array([0.0, 0.5, 0.97, 0.999])
    future = EpisodeFuture(seed=0, patrollers=np.zeros((5, 1), dtype=np.int64), subject_uniforms=u)
    executed = future.executed(tiny)
    for t in range(len(u)):
        expected = tiny.subject_sampler.sample(np.arange(5), np.full(5, u[t]))
        np.testing.assert_array_equal(executed[t], expected)
    assert (executed[:, Action.STOP] == Action.STOP).all()  # L's STOP never fails
    assert (executed[0] == np.arange(5)).all()
    assert (executed[3] != np.arange(5)).any()


# --- the search is exact -------------------------------------------------------------------------


def _brute_force_arrival(model: WorldModel, seed: int, wait: int = 0) -> int | None:
    """The fewest steps in which some action sequence of L reaches a goal undetected, each
    sequence replayed from the seed through the real world (None: no sequence does); with
    ``wait``, only sequences that STOP for their first ``wait`` steps.

    Sequences are tried by length; a sequence whose episode ended (detection or goal: the
    world's outcome rule, detection first) is not extended."""
    world = PatrolWorld(model)

    def outcome(seq: tuple[int, ...]) -> str | None:
        world.reset(np.random.default_rng(seed))
        for a in seq:
            world.step(None, a)
            if world.detected:
                return "detected"
            if world.at_goal:
                return "goal"
        return None

    prefix = (int(Action.STOP),) * wait
    frontier: list[tuple[int, ...]] = [prefix] if outcome(prefix) is None else []
    for length in range(wait + 1, model.config.max_steps + 1):
        longer = []
        for seq in frontier:
            for a in range(5):
                out = outcome((*seq, a))
                if out == "goal":
                    return length
                if out is None:
                    longer.append((*seq, a))
        frontier = longer
    return None


def _follow(model: WorldModel, seed: int, actions: tuple[int, ...]) -> tuple[str, int]:
    summary = run_episode(model, seed=seed, subject_policy=lambda w: actions[w.t] if w.t < len(actions) else 1)
    return summary.outcome, summary.steps


def test_the_search_agrees_with_brute_force_on_a_tiny_map(tiny: WorldModel) -> None:
    answers = []
    for seed in range(16):
        expected = _brute_force_arrival(tiny, seed)
        route = undetected_route(tiny, realised_future(tiny, seed))
        assert (None if route is None else route.arrival) == expected, f"seed {seed}"
        if route is not None:  # the route itself works in the real world
            assert route.t0 == 0
            assert route.poses[0] == tiny.subject_start
            assert len(route.poses) == len(route.actions) + 1
            assert _follow(tiny, seed, route.actions) == ("goal", route.arrival)
        answers.append(expected)
    reached = [a for a in answers if a is not None]
    assert len(reached) >= 3, answers  # both answers occur
    assert answers.count(None) >= 3, answers
    assert len(set(reached)) >= 2, answers  # and more than one arrival time


def test_the_search_from_a_later_time_and_pose(tiny: WorldModel) -> None:
    """From (pose, t0) the search is the same search: a route from the start's route's
    second pose at t = 1 arrives when the whole route does (it is still the earliest)."""
    for seed in range(16):
        future = realised_future(tiny, seed)
        route = undetected_route(tiny, future)
        if route is not None and len(route.actions) > 1:
            later = undetected_route(tiny, future, pose=route.poses[1], t0=1)
            assert later is not None
            assert later.t0 == 1
            assert later.arrival == route.arrival
    with pytest.raises(ValueError, match="t0"):
        undetected_route(tiny, realised_future(tiny, 0), t0=TINY_STEPS + 1)


def test_the_bound_after_waiting_agrees_with_brute_force_on_a_tiny_map(tiny: WorldModel) -> None:
    """An L that holds still at S for its first ``wait`` steps (as every observing method
    does) arrives no sooner than the search after waiting says, and can arrive then."""
    later = 0
    for seed in range(16):
        future = realised_future(tiny, seed)
        for wait in (0, 1, 2):
            expected = _brute_force_arrival(tiny, seed, wait=wait)
            route = route_after_waiting(tiny, future, wait)
            assert (None if route is None else route.arrival) == expected, f"seed {seed}, wait {wait}"
            if route is not None:
                assert route.t0 == wait
                actions = (int(Action.STOP),) * wait + route.actions
                assert _follow(tiny, seed, actions) == ("goal", route.arrival)
        first, waited = undetected_route(tiny, future), route_after_waiting(tiny, future, 2)
        if first is not None and waited is not None:
            later += waited.arrival > first.arrival
    assert later >= 2  # the wait costs time in some episodes: the two bounds differ
    assert route_after_waiting(tiny, realised_future(tiny, 0), TINY_STEPS + 1) is None
    with pytest.raises(ValueError, match="wait"):
        route_after_waiting(tiny, realised_future(tiny, 0), -1)


# --- the method and the trial -------------------------------------------------------------------


def test_clairvoyant_trials_succeed_exactly_when_the_bound_says(tiny_config: Path) -> None:
    bounds = []
    for config, seeds in (("hallway-v0", range(12)), (str(tiny_config), range(24))):
        for seed in seeds:
            r = run_trial(config, "clairvoyant", seed=seed, observe_steps=100)
            assert r.success == r.bound, (config, seed, r.outcome)
            if r.bound:
                assert r.steps == r.bound_steps
                assert r.go_time is not None
                assert r.go_time < 100
            else:
                assert r.bound_steps is None
                assert r.notes == ["no undetected route in this episode"]
            bounds.append((config, r.bound))
    assert {b for c, b in bounds if c != "hallway-v0"} == {True, False}


def test_every_trial_records_the_bound() -> None:
    r = run_trial("hallway-v0", "random", seed=3, observe_steps=20)
    again = run_trial("hallway-v0", "clairvoyant", seed=3, observe_steps=20)
    assert (r.bound, r.bound_steps) == (again.bound, again.bound_steps)  # the episode's, not the method's
    d = r.as_dict()
    assert d["bound"] is r.bound
    assert d["bound_steps"] == r.bound_steps
    model = world_model(resolve_config("hallway-v0"))  # the trials' world
    waited = route_after_waiting(model, realised_future(model, trial_seeds(3)[0]), 20)  # the observation: 20 steps
    assert d["bound_steps_after_observation"] == (None if waited is None else waited.arrival)
    assert r.bound_steps_after_observation == again.bound_steps_after_observation
    assert "bound_s" in d["timings"]
    row = bound_values(r)
    assert set(row) == set(BOUND_COLUMNS) <= set(result_columns(["patroller_0", "patroller_1"]))
    assert row["bound"] == int(r.bound)


def test_clairvoyant_needs_its_future(tiny: WorldModel) -> None:
    policy = get_method("clairvoyant")
    assert isinstance(policy, Clairvoyant)
    driver = SubjectDriver(tiny, policy, rng=np.random.default_rng(0), settings=SubjectSettings())
    with pytest.raises(UsageError, match="foresee"):
        run_episode(tiny, seed=0, subject_policy=driver)
    # other methods ignore the future (the protocol's default)
    assert get_method("random").foresee(realised_future(tiny, 0)) is None


def test_the_summary_shows_the_bound_beside_each_method() -> None:
    rows = []
    for run in range(10):
        for method in ("known-policy", "clairvoyant"):
            bound = int(run < 8)
            success = bound if method == "clairvoyant" else int(run < 4)
            row = dict.fromkeys(result_columns(["patroller_0", "patroller_1"]), "")
            row |= {
                "config": "hallway",
                "method": method,
                "observability": "1.0",
                "observe_steps": "100",
                "max_steps": "400",
                "run": str(run),
                "outcome": "goal" if success else "detected",
                "success": str(success),
                "detected": str(1 - success),
                "timed_out": "0",
                "bound": str(bound),
            }
            rows.append(row)
    text = plots._summary(rows, ["hallway"])
    assert "| bound | 95% interval |" in text
    assert "| KnownPolicy | 1.0 | 10 | 0.400 | [0.168, 0.687] | 0.600 | - | - | - | 0.800 | [0.490, 0.943] |" in text
    assert "| Clairvoyant | 100 | 400 | 10 | 0.800 |" in text
    old = [{k: v for k, v in r.items() if k not in BOUND_COLUMNS} for r in rows]  # a table from before
    assert "| KnownPolicy | 1.0 | 10 | 0.400 | [0.168, 0.687] | 0.600 | - | - | - | - | - |" in plots._summary(
        old, ["hallway"]
    )
