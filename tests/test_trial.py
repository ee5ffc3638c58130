"""The subject-policy protocol (mirl_learn.subject.policy), the methods registry (mirl_learn.subject.methods)
and the penetration trial (mirl_learn.subject.trial)."""

from __future__ import annotations

import json
import textwrap
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import mirl_env
import mirl_learn.subject.methods as methods
from mirl_env.constants import Action
from mirl_env.logs import read_episode_log
from mirl_env.rollout import run_episode
from mirl_env.world import PatrolWorld, WorldModel
from mirl_learn.errors import UsageError
from mirl_learn.learners.learned import Learned
from mirl_learn.learners.observations import Observations
from mirl_learn.subject.methods import available_methods, get_method, register_method
from mirl_learn.subject.paths import shortest_path_policy
from mirl_learn.subject.planning import PlanningPolicy
from mirl_learn.subject.policy import Report, SubjectDriver, SubjectPolicy, SubjectSettings, SubjectView
from mirl_learn.subject.trial import TrialResult, run_trial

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


class Oracle(PlanningPolicy):
    """A user method: the true policies and equilibrium, reported as learned."""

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


class WaitThenRun(SubjectPolicy):
    """A user policy of another kind: waits ``observe_steps``, then takes the shortest path;
    keeps every view it was shown."""

    def reset(self, view: SubjectView, *, rng: np.random.Generator, settings: SubjectSettings) -> None:
        self.route = shortest_path_policy(view.model)
        self.leave = settings.observe_steps
        self.views: list[SubjectView] = []

    def act(self, view: SubjectView) -> int:
        self.views.append(view)
        return int(Action.STOP) if view.t < self.leave else int(self.route[view.pose])


# --- registry ---------------------------------------------------------------------------------------------


def test_available_methods_are_the_builtins_and_rl() -> None:
    names = available_methods()
    assert names == sorted(names)
    assert set(BUILTIN) | {"rl"} <= set(names)  # rl is listed before its module is imported
    for name in BUILTIN:
        method = get_method(name)
        assert isinstance(method, SubjectPolicy)
        assert method.name == name
    # the three planning methods share one loop and differ only in how they model the patrollers
    assert all(isinstance(get_method(n), PlanningPolicy) for n in ("known-policy", "mirl", "mirl-interaction"))
    assert not isinstance(get_method("random"), PlanningPolicy)


def test_unknown_method_lists_the_known_ones() -> None:
    with pytest.raises(UsageError, match="nope") as info:
        get_method("nope")
    for name in [*BUILTIN, "rl"]:
        assert name in str(info.value)


def test_unknown_options_raise() -> None:
    assert get_method("mirl", max_evaluations=10).options == {"max_evaluations": 10}
    assert get_method("mirl-interaction", seed=3, rollouts_per_candidate=4).options["seed"] == 3
    with pytest.raises(UsageError, match="bogus"):
        get_method("mirl", bogus=1)
    with pytest.raises(UsageError, match="seed"):
        get_method("known-policy", seed=1)
    with pytest.raises(UsageError, match="rollouts_per_candidate"):
        get_method("mirl", rollouts_per_candidate=4)


def test_rl_is_found_on_lookup_and_needs_a_model() -> None:
    with pytest.raises(UsageError, match="needs the option model=DIR"):
        get_method("rl")
    policy = get_method("rl", model="runs/none")
    assert isinstance(policy, SubjectPolicy)
    assert policy.name == "rl"
    assert type(policy).__module__ == "mirl_learn.bridges.rl.policy"


def test_registered_user_method_runs_in_a_trial(registry: None) -> None:
    register_method("test-oracle")(Oracle)
    assert "test-oracle" in available_methods()
    assert get_method("test-oracle", tag="x").options == {"tag": "x"}
    with pytest.raises(ValueError, match="nope"):
        get_method("test-oracle", nope=1)
    result = run_trial("hallway-v0", "test-oracle", observability=0.3, observe_steps=40, seed=2, agent_options=FAST)
    assert result.method == "test-oracle"
    assert result.rounds >= 1
    assert "oracle" in result.notes
    # the true behaviour, reported as learned, is 100% accurate
    assert result.lba is not None
    assert result.lba == {"patroller_0": 1.0, "patroller_1": 1.0, "joint": 1.0}
    assert result.equilibrium == ("stop", "sidestep")
    # an instance works as well as a name, with its options
    again = run_trial(
        "hallway-v0",
        get_method("test-oracle", tag="y"),
        observability=0.3,
        observe_steps=40,
        seed=2,
        agent_options=FAST,
    )
    assert "oracle y" in again.notes
    assert (again.outcome, again.steps) == (result.outcome, result.steps)
    # and the oracle plans exactly as known-policy does (same model of the patrollers, same loop)
    known = run_trial("hallway-v0", "known-policy", observability=0.3, observe_steps=40, seed=2, agent_options=FAST)
    assert (known.outcome, known.steps, known.go_time) == (result.outcome, result.steps, result.go_time)
    assert known.lba is None


def test_a_user_policy_of_its_own_kind_runs_in_a_trial(registry: None) -> None:
    register_method("test-wait-then-run")(WaitThenRun)
    policy = get_method("test-wait-then-run")
    result = run_trial("hallway-v0", policy, observability=0.3, observe_steps=25, seed=4)
    assert result.method == "test-wait-then-run"
    assert result.go_time == 25  # the first step at which it did not STOP
    assert result.lba is None  # it reports no learned model: no accuracy, no equilibrium
    assert result.equilibrium is None
    assert result.prediction is None
    assert (result.rounds, result.timings["learn_s"], result.plan_value) == (0, 0.0, None)
    assert [v.t for v in policy.views] == list(range(result.steps))


def test_the_docstring_example_of_register_method_works(registry: None) -> None:
    doc = register_method.__doc__
    assert doc is not None
    assert "::\n\n" in doc
    block = textwrap.dedent(doc.split("::\n\n", 1)[1])
    block = block.replace("observe_steps=60)", "observe_steps=60, agent_options=FAST)")
    scope: dict = {"FAST": FAST}
    exec(compile(block, "register_method.__doc__", "exec"), scope)
    assert "stand-still" in available_methods()
    result = scope["result"]
    assert result.method == "stand-still"
    assert result.lba is not None  # it learned (badly): its accuracy is reported
    assert 0.0 <= result.lba["joint"] < 1.0


def test_duplicate_name_raises(registry: None) -> None:
    class Other(SubjectPolicy):
        def act(self, view: SubjectView) -> int:
            return int(Action.STOP)

    with pytest.raises(ValueError, match="already registered"):
        register_method("mirl")(Other)
    assert methods._REGISTRY["mirl"] is methods.MIRLStar
    register_method("test-other")(Other)
    register_method("test-other")(Other)  # the same class again is harmless
    with pytest.raises(ValueError, match="test-other"):
        register_method("test-other")(Oracle)


@pytest.mark.parametrize("method", ["known-policy", "random"])
def test_methods_that_learn_nothing_report_no_model(method: str) -> None:
    policy = get_method(method)
    result = run_trial("hallway-v0", policy, observability=0.3, observe_steps=30, seed=3, agent_options=FAST)
    report = policy.report()
    assert isinstance(report, Report)
    assert report.learned is None
    assert result.lba is None
    assert result.equilibrium is None
    if method == "known-policy":  # it still planned with the truth
        assert report.rounds >= 1
        assert report.projection is not None or result.go_time is None


def test_settings_are_checked() -> None:
    assert SubjectSettings.from_options(30, FAST).n_rollouts == 100
    with pytest.raises(UsageError, match=r"unknown subject settings \['rollouts'\]"):
        SubjectSettings.from_options(30, {"rollouts": 10})
    with pytest.raises(UsageError, match="planner must be"):
        SubjectSettings(planner="astar")
    with pytest.raises(UsageError, match="observe_steps must be a whole number >= 0"):
        SubjectSettings(observe_steps=-1)
    with pytest.raises(UsageError, match="planner"):
        run_trial("hallway-v0", "random", agent_options={"planner": "astar"})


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
    result = run_trial("hallway-v0", method, observability=0.3, observe_steps=60, seed=1, agent_options=FAST)
    d = _check_dict(result, method, 1)
    assert d["lba"] is None
    assert result.equilibrium is None
    assert d["agreement"] is None
    assert d["equilibrium_correct"] is None
    assert d["equilibrium_entropy"] is None
    if method == "random":
        assert d["timings"]["learn_s"] == 0.0
        assert d["rounds"] == 0


@pytest.mark.parametrize("method", ["mirl", "mirl-interaction"])
def test_trial_result_of_learning_methods(method: str) -> None:
    result = run_trial("hallway-v0", method, observability=0.3, observe_steps=60, seed=1, agent_options=FAST)
    d = _check_dict(result, method, 1)
    assert set(d["lba"]) == {"patroller_0", "patroller_1", "joint"}
    assert all(0.0 <= v <= 1.0 for v in d["lba"].values())
    assert d["rounds"] >= 1
    assert d["timings"]["learn_s"] > 0
    assert set(d["agreement"]) == {"patroller_0", "patroller_1"}
    assert all(0.0 <= v <= 1.0 for v in d["agreement"].values())
    if method == "mirl-interaction":
        assert result.equilibrium is not None
        assert d["equilibrium_correct"] == (result.equilibrium == ("stop", "sidestep"))
        assert 0.0 <= d["equilibrium_entropy"] <= np.log(5) + 1e-9
    else:  # mIRL* models no equilibrium: nothing to identify
        assert d["equilibrium_correct"] is None
        assert d["equilibrium_entropy"] is None


@pytest.mark.parametrize("method", ["random", "known-policy"])
def test_same_seed_same_trial(method: str) -> None:
    runs = [
        run_trial("hallway-v0", method, observability=0.3, observe_steps=60, seed=s, agent_options=FAST)
        for s in (5, 5, 6)
    ]
    a, b, _ = runs
    assert (a.outcome, a.steps, a.go_time, a.rounds) == (b.outcome, b.steps, b.go_time, b.rounds)
    assert a.plan_value == b.plan_value
    if method == "random":  # over a few seeds the random start differs
        others = {(r.outcome, r.steps) for r in (run_trial("hallway-v0", "random", seed=s) for s in range(6))}
        assert len(others) > 1


def test_trial_writes_a_log_and_a_gif(tmp_path: Path) -> None:
    log_path, gif_path = tmp_path / "out" / "episode.jsonl", tmp_path / "out" / "episode.gif"
    result = run_trial(
        "hallway-v0",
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
    bare = run_trial("hallway-v0", "random", observability=0.3, observe_steps=20, seed=3)
    assert bare.log is None
    assert bare.gif is None
    assert (bare.outcome, bare.steps) == (result.outcome, result.steps)


@pytest.mark.expensive
def test_known_policy_succeeds_at_least_as_often_as_random() -> None:
    n = 50
    goals = {}
    for method in ("known-policy", "random"):
        outcomes = [
            run_trial("hallway-v0", method, observability=0.3, observe_steps=100, seed=s).outcome for s in range(n)
        ]
        goals[method] = sum(o == "goal" for o in outcomes)
        print(method, {o: outcomes.count(o) for o in set(outcomes)})
    assert goals["known-policy"] >= goals["random"], goals


def _drive(model: WorldModel, policy: SubjectPolicy, *, seed: int, max_steps: int, observe_steps: int):
    driver = SubjectDriver(
        model, policy, rng=np.random.default_rng(0), settings=SubjectSettings(observe_steps=observe_steps, **FAST)
    )
    truth: list[list[int]] = []

    def observer(world: PatrolWorld) -> None:
        truth.append(list(world.patrollers))

    summary = run_episode(model, seed=seed, subject_policy=driver, max_steps=max_steps, observer=observer)
    return driver, np.array(truth)[: summary.steps], summary


def test_the_driver_shows_nothing_when_nothing_is_visible() -> None:
    model = mirl_env.world_model(mirl_env.load_config("hallway-v0").with_overrides(observability=0.0))
    assert not model.visible_patroller_cells(0.0).any()
    driver, truth, summary = _drive(model, get_method("known-policy"), seed=0, max_steps=60, observe_steps=30)
    seen = driver.sightings
    assert seen.shape == (2, summary.steps)
    assert (seen == -1).all()
    assert len({tuple(p) for p in truth}) > 1  # the patrollers did move, unseen


def test_the_view_holds_exactly_what_l_sees() -> None:
    f = 0.5
    model = mirl_env.world_model(mirl_env.load_config("hallway-v0").with_overrides(observability=f))
    watched = model.visible_patroller_cells(f)
    policy = WaitThenRun()
    driver, true, summary = _drive(model, policy, seed=1, max_steps=120, observe_steps=1000)
    expected = np.where(watched[model.patroller.cell_of(true)], true, -1).T  # (N, T)
    assert np.array_equal(driver.sightings, expected)
    assert (expected >= 0).any()
    assert (expected == -1).any()
    assert len(policy.views) == summary.steps
    for view in policy.views:
        assert view.pose == model.subject_start  # it waited at S
        assert np.array_equal(view.sightings, expected[:, : view.t + 1])
        assert not view.sightings.flags.writeable
        assert view.observation.shape == (25,)
        assert view.observation.dtype == np.float32
        assert view.action_mask.shape == (5,)
        assert view.visible is model.visible(f)
        # no ground truth: nothing in the view is (or holds) the running world
        assert not any(isinstance(v, PatrolWorld) for v in vars(view).values())


def test_equilibrium_identification_measures_the_weights() -> None:
    from mirl_env import load_config, world_model
    from mirl_learn.learners.learned import Learned
    from mirl_learn.learners.metrics import equilibrium_identification

    model = world_model(load_config("hallway-v0"))
    cands = [("stop", "sidestep"), ("sidestep", "stop"), ("sidestep", "sidestep")]
    pi = np.asarray(model.true_policy)
    sure = Learned(pi, True, cands, np.array([0.98, 0.01, 0.01]))
    flat = Learned(pi, True, cands, np.array([0.33, 0.34, 0.33]))
    assert equilibrium_identification(model, sure) == (True, pytest.approx(0.112, abs=1e-3))
    named, entropy = equilibrium_identification(model, flat)  # type: ignore[misc]
    assert named is False
    assert entropy == pytest.approx(np.log(3), abs=1e-3)
    assert equilibrium_identification(model, Learned(pi, False)) is None
