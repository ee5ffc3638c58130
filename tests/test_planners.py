"""The planner protocol and its registry (mirl_learn.subject.planners): chosen by name, one
implementation per planner, and the planning policy hands every step to the planner."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from mirl_env.constants import Action
from mirl_env.world import PatrolWorld, WorldModel, resolve_config, world_model
from mirl_learn.errors import UsageError
from mirl_learn.subject import settings as settings_module
from mirl_learn.subject.methods import get_method
from mirl_learn.subject.planners import (
    PLANNER_FACTORIES,
    Commitment,
    Forecaster,
    MDPPlanner,
    ReactPlanner,
    RoutesPlanner,
    make_planner,
)
from mirl_learn.subject.planning import PlanningPolicy
from mirl_learn.subject.policy import PLANNERS, SubjectDriver, SubjectSettings, SubjectView


@pytest.fixture(scope="module")
def model() -> WorldModel:
    return world_model(resolve_config(None, "hallway-v2", observability=1.0))


def test_the_registry_names_the_settings_planners_each_with_its_own_class(model: WorldModel) -> None:
    assert tuple(PLANNER_FACTORIES) == PLANNERS
    kinds = {name: type(make_planner(name, model, SubjectSettings(planner=name))) for name in PLANNERS}
    assert kinds == {"react": ReactPlanner, "routes": RoutesPlanner, "mdp": MDPPlanner}


def test_an_unknown_planner_is_the_settings_error(model: WorldModel) -> None:
    with pytest.raises(UsageError) as from_settings:
        SubjectSettings(planner="astar")
    with pytest.raises(UsageError) as from_registry:
        make_planner("astar", model, SubjectSettings())
    assert str(from_registry.value) == str(from_settings.value)
    assert str(from_registry.value) == "planner must be one of ['react', 'routes', 'mdp'], got 'astar'"


class _Still:
    """A planner that fits once at t = 3, stays at S and commits to nothing until t = 5."""

    def __init__(self, model: WorldModel, settings: SubjectSettings):
        self.model, self.settings = model, settings
        self.seen: list[int] = []
        self._commitment: Commitment | None = None

    @property
    def commitment(self) -> Commitment | None:
        return self._commitment

    def act(self, view: SubjectView, forecaster: Forecaster) -> int:
        self.seen.append(view.t)
        if view.t == self.settings.observe_steps:
            forecaster.fit(view)
        if view.t == 5:
            cells = np.zeros((1, len(self.model.agents), self.model.patroller.n_cells))
            self._commitment = Commitment(0.25, view.t, cells)
        return int(Action.STOP)

    def overlay(self, t: int) -> dict[str, Any]:
        return {"plan": [(t, t)]}


def test_the_planning_policy_hands_every_step_to_its_planner(
    model: WorldModel, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(PLANNER_FACTORIES, "still", _Still)
    monkeypatch.setattr(settings_module, "PLANNERS", (*PLANNERS, "still"))  # what SubjectSettings checks
    policy = get_method("known-policy")
    assert isinstance(policy, PlanningPolicy)
    settings = SubjectSettings(observe_steps=3, planner="still")
    driver = SubjectDriver(model, policy, rng=np.random.default_rng(0), settings=settings)
    world = PatrolWorld(model, observability=1.0)
    world.reset(np.random.default_rng(1))
    for _ in range(8):
        world.step(None, driver(world))
    planner = policy.planner
    assert isinstance(planner, _Still)
    assert planner.seen == list(range(8))
    assert policy.learned_at == 3
    assert policy.overlay(7) == {"plan": [(7, 7)]}
    report = policy.report()
    assert report.rounds == 1
    assert (report.plan_value, report.projection_t0) == (0.25, 5)
    assert report.plan_seconds >= 0.0
    # a new episode, a new planner
    policy.reset(driver.view(world), rng=np.random.default_rng(2), settings=settings)
    assert policy.planner is not planner
    assert policy.report().plan_value is None


def test_a_policy_before_its_first_episode_has_no_planner() -> None:
    policy = get_method("known-policy")
    assert isinstance(policy, PlanningPolicy)
    assert policy.report().plan_value is None
    assert policy.overlay(0) == {}
    with pytest.raises(RuntimeError, match="before reset"):
        policy.act(None)  # type: ignore[arg-type]
