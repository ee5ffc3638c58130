"""The methods registry (mirl_learn.methods) and the penetration trial (mirl_learn.trial)."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import mirl_env
import mirl_learn.methods as methods
from mirl_env.logs import read_episode_log
from mirl_env.rollout import run_episode
from mirl_env.world import PatrolWorld, WorldModel
from mirl_learn.methods import Learned, Method, available_methods, get_method, register_method
from mirl_learn.observations import Observations
from mirl_learn.trial import SubjectAgent, TrialResult, run_trial

BUILTIN = ["known-policy", "mirl", "mirl-interaction", "random"]
KEYS = {"method", "seed", "observability", "observe_steps", "success", "detected", "lba", "timings"}
#: a lighter subject loop for tests that check plumbing, not performance
FAST = {"n_rollouts": 100, "replan_every": 20, "relearn_every": 1000}


@pytest.fixture
def registry() -> Iterator[None]:
    """Undo registrations made by a test."""
    before = dict(methods._REGISTRY)
    yield
    methods._REGISTRY.clear()
    methods._REGISTRY.update(before)


class Oracle(Method):
    """A user method: the true policies and equilibrium, reported as learned."""

    learns = True

    @classmethod
    def option_names(cls) -> list[str]:
        return ["tag"]

    def learn(self, model: WorldModel, obs: Observations) -> Learned:
        return Learned(
            policies=np.asarray(model.true_policy),
            interactions=True,
            equilibria=[tuple(model.config.interaction.equilibrium)],
            equilibrium_weights=np.ones(1),
            notes=[f"oracle {self.options.get('tag', '')}".strip()],
        )


# --- registry ---------------------------------------------------------------------------------------------


def test_available_methods_are_the_four_builtins() -> None:
    names = available_methods()
    assert names == sorted(names)
    assert set(BUILTIN) <= set(names)  # (other modules may register more, e.g. an RL subject)
    for name in BUILTIN:
        method = get_method(name)
        assert isinstance(method, Method)
        assert method.name == name
    assert get_method("known-policy").learns is False
    assert get_method("random").plans is False
    assert get_method("mirl").learns
    assert get_method("mirl-interaction").learns


def test_unknown_method_lists_the_known_ones() -> None:
    with pytest.raises(ValueError, match="nope") as info:
        get_method("nope")
    for name in BUILTIN:
        assert name in str(info.value)


def test_unknown_options_raise() -> None:
    assert get_method("mirl", max_evaluations=10).options == {"max_evaluations": 10}
    assert get_method("mirl-interaction", seed=3, rollouts_per_candidate=4).options["seed"] == 3
    with pytest.raises(ValueError, match="bogus"):
        get_method("mirl", bogus=1)
    with pytest.raises(ValueError, match="seed"):
        get_method("known-policy", seed=1)
    with pytest.raises(ValueError, match="rollouts_per_candidate"):
        get_method("mirl", rollouts_per_candidate=4)


def test_registered_user_method_runs_in_a_trial(registry: None) -> None:
    register_method("test-oracle")(Oracle)
    assert "test-oracle" in available_methods()
    assert get_method("test-oracle", tag="x").options == {"tag": "x"}
    with pytest.raises(ValueError, match="nope"):
        get_method("test-oracle", nope=1)
    result = run_trial("hallway", "test-oracle", observability=0.3, observe_steps=40, seed=2, agent_options=FAST)
    assert result.method == "test-oracle"
    assert result.rounds >= 1
    assert "oracle" in result.notes
    # the true behaviour, reported as learned, is 100% accurate
    assert result.lba is not None
    assert result.lba == {"patroller_0": 1.0, "patroller_1": 1.0, "joint": 1.0}
    assert result.equilibrium == ("stop", "sidestep")
    # an instance works as well as a name, with its options
    again = run_trial(
        "hallway", get_method("test-oracle", tag="y"), observability=0.3, observe_steps=40, seed=2, agent_options=FAST
    )
    assert "oracle y" in again.notes
    assert (again.outcome, again.steps) == (result.outcome, result.steps)


def test_duplicate_name_raises(registry: None) -> None:
    class Other(Method):
        def learn(self, model: WorldModel, obs: Observations) -> Learned:
            raise NotImplementedError

    with pytest.raises(ValueError, match="already registered"):
        register_method("mirl")(Other)
    assert methods._REGISTRY["mirl"] is methods.MIRLStar
    register_method("test-other")(Other)
    register_method("test-other")(Other)  # the same class again is harmless
    with pytest.raises(ValueError, match="test-other"):
        register_method("test-other")(Oracle)


# --- trials -----------------------------------------------------------------------------------------------


def _check_dict(result: TrialResult, method: str, seed: int) -> dict:
    d = result.as_dict()
    assert set(d) >= KEYS
    assert d["method"] == method
    assert d["seed"] == seed
    assert d["observability"] == pytest.approx(0.3)
    assert d["observe_steps"] == 60
    assert d["success"] == (d["outcome"] == "goal")
    assert d["detected"] == (d["outcome"] == "detected")
    assert d["outcome"] in ("goal", "detected", "timeout")
    assert not (d["success"] and d["detected"])
    assert {"learn_s", "plan_s", "total_s"} <= set(d["timings"])
    assert all(v >= 0 for v in d["timings"].values())
    assert 0 < d["steps"] <= 400
    json.dumps(d)  # plain JSON
    return d


@pytest.mark.parametrize("method", ["known-policy", "random"])
def test_trial_result_of_methods_that_learn_nothing(method: str) -> None:
    result = run_trial("hallway", method, observability=0.3, observe_steps=60, seed=1, agent_options=FAST)
    d = _check_dict(result, method, 1)
    assert d["lba"] is None
    assert result.equilibrium is None
    if method == "random":
        assert d["timings"]["learn_s"] == 0.0
        assert d["rounds"] == 0


@pytest.mark.parametrize("method", ["mirl", "mirl-interaction"])
def test_trial_result_of_learning_methods(method: str) -> None:
    result = run_trial("hallway", method, observability=0.3, observe_steps=60, seed=1, agent_options=FAST)
    d = _check_dict(result, method, 1)
    assert set(d["lba"]) == {"patroller_0", "patroller_1", "joint"}
    assert all(0.0 <= v <= 1.0 for v in d["lba"].values())
    assert d["rounds"] >= 1
    assert d["timings"]["learn_s"] > 0
    if method == "mirl-interaction":
        assert result.equilibrium is not None


@pytest.mark.parametrize("method", ["random", "known-policy"])
def test_same_seed_same_trial(method: str) -> None:
    runs = [
        run_trial("hallway", method, observability=0.3, observe_steps=60, seed=s, agent_options=FAST) for s in (5, 5, 6)
    ]
    a, b, _ = runs
    assert (a.outcome, a.steps, a.go_time, a.rounds) == (b.outcome, b.steps, b.go_time, b.rounds)
    assert a.plan_value == b.plan_value
    if method == "random":  # over a few seeds the random start differs
        others = {(r.outcome, r.steps) for r in (run_trial("hallway", "random", seed=s) for s in range(6))}
        assert len(others) > 1


def test_trial_writes_a_log_and_a_gif(tmp_path: Path) -> None:
    log_path, gif_path = tmp_path / "out" / "episode.jsonl", tmp_path / "out" / "episode.gif"
    result = run_trial(
        "hallway",
        "random",
        observability=0.3,
        observe_steps=20,
        seed=3,
        log_path=log_path,
        gif_path=gif_path,
    )
    assert result.log == str(log_path)
    assert result.gif == str(gif_path)
    log = read_episode_log(log_path)
    assert log.n_steps == result.steps
    assert log.outcome == result.outcome
    assert log.has_truth
    assert log.header["observability"] == pytest.approx(0.3)
    with Image.open(gif_path) as gif:
        assert gif.format == "GIF"
        assert gif.is_animated
        assert gif.n_frames > 1
    # without paths, nothing is written
    bare = run_trial("hallway", "random", observability=0.3, observe_steps=20, seed=3)
    assert bare.log is None
    assert bare.gif is None
    assert (bare.outcome, bare.steps) == (result.outcome, result.steps)


@pytest.mark.expensive
def test_known_policy_succeeds_at_least_as_often_as_random() -> None:
    n = 50
    goals = {}
    for method in ("known-policy", "random"):
        outcomes = [
            run_trial("hallway", method, observability=0.3, observe_steps=100, seed=s).outcome for s in range(n)
        ]
        goals[method] = sum(o == "goal" for o in outcomes)
        print(method, {o: outcomes.count(o) for o in set(outcomes)})
    assert goals["known-policy"] >= goals["random"], goals


def test_subject_agent_sees_nothing_when_nothing_is_visible() -> None:
    model = mirl_env.world_model(mirl_env.load_config("hallway").with_overrides(observability=0.0))
    assert not model.visible_patroller_cells(0.0).any()
    agent = SubjectAgent(model, get_method("known-policy"), observe_steps=30, rng=np.random.default_rng(0), **FAST)
    truth: list[list[int]] = []

    def observer(world: PatrolWorld) -> None:
        truth.append(list(world.patrollers))

    summary = run_episode(model, seed=0, subject_policy=agent, max_steps=60, observer=observer)
    seen = np.array(agent.sightings)
    assert seen.shape == (summary.steps, 2)
    assert (seen == -1).all()
    assert len({tuple(p) for p in truth}) > 1  # the patrollers did move, unseen


def test_subject_agent_records_exactly_what_l_sees() -> None:
    f = 0.5
    model = mirl_env.world_model(mirl_env.load_config("hallway").with_overrides(observability=f))
    watched = model.visible_patroller_cells(f)
    agent = SubjectAgent(model, get_method("random"), observe_steps=1000, rng=np.random.default_rng(0))
    truth: list[list[int]] = []

    def observer(world: PatrolWorld) -> None:
        truth.append(list(world.patrollers))

    summary = run_episode(model, seed=1, subject_policy=agent, max_steps=120, observer=observer)
    seen = np.array(agent.sightings)
    true = np.array(truth)[: summary.steps]
    expected = np.where(watched[true >> 2], true, -1)
    assert np.array_equal(seen, expected)
    assert (seen >= 0).any()
    assert (seen == -1).any()
