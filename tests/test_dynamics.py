"""L's estimate of the patrollers' transition model."""

from __future__ import annotations

import numpy as np
import pytest
from test_search import _watch

from mirl_env.model import action_noise
from mirl_learn.learners.dynamics import estimate_noise, estimated_model


@pytest.mark.parametrize(
    ("config", "failure", "success"),
    [("hallway-v2-misspecified", "stall", 0.9), ("hallway-v0", "uniform", 0.67), ("office-v2", "stall", 0.9)],
)
def test_the_estimate_recovers_the_worlds_noise_from_what_l_told_it(config: str, failure: str, success: float) -> None:
    """Watching 200 steps at observability 0.43, L finds what a failure does and the success
    probability within 0.06, whatever it was told (the misspecified variant tells it the
    paper's uniform 0.67 about robots that stall at 0.9)."""
    for seed in range(3):
        model, obs = _watch(config, 0.43, 200, seed)
        est_model, est = estimated_model(model, obs)
        assert est is not None
        assert est.failure == failure
        assert abs(est.success - success) <= 0.06
        assert est.pairs > 50
        np.testing.assert_allclose(est_model.model_noise, action_noise(est.success, failure=est.failure))
        np.testing.assert_allclose(est_model.execution_noise, model.execution_noise)  # the world is the world


def test_the_likelihood_peaks_at_the_truth_under_the_true_policies() -> None:
    model, obs = _watch("hallway-v2", 1.0, 300, 0)
    est = estimate_noise(model, obs, model.true_policy)
    assert est is not None
    grid, ll = est.table["stall"]
    assert est.failure == "stall"
    assert abs(grid[int(np.argmax(ll))] - 0.9) <= 0.03
    assert est.table["uniform"][1].max() < ll.max()
    with pytest.raises(ValueError, match="eps"):
        estimate_noise(model, obs, model.true_policy, eps=0.0)


def test_nothing_seen_nothing_estimated() -> None:
    model, obs = _watch("hallway-v2", 0.0, 20, 0)
    assert estimate_noise(model, obs, model.true_policy) is None
    same, est = estimated_model(model, obs)
    assert est is None
    assert same is model


def test_a_trial_with_estimated_dynamics_plans_with_the_estimate() -> None:
    """On the misspecified hallway (L is told the paper's uniform 0.67 about robots that
    stall at 0.9), ``dynamics: estimated`` replaces what L was told: the trial notes the
    estimate, and L's model of the patrollers is a stalling one."""
    from mirl_env.world import PatrolWorld, resolve_config, world_model
    from mirl_learn.subject.methods import get_method
    from mirl_learn.subject.policy import SubjectDriver, SubjectSettings

    model = world_model(resolve_config(None, "hallway-v2-misspecified", observability=1.0))
    assert model.model_noise[0, 0] == pytest.approx(0.67)
    for dynamics, failure in (("given", "uniform"), ("estimated", "stall")):
        policy = get_method("known-policy")
        settings = SubjectSettings(observe_steps=60, dynamics=dynamics)
        driver = SubjectDriver(model, policy, rng=np.random.default_rng(0), settings=settings)
        world = PatrolWorld(model, observability=1.0)
        world.reset(np.random.default_rng(3))
        for _ in range(62):
            world.step(None, driver(world))
        noise = policy.patrol_model.model_noise  # type: ignore[attr-defined]
        np.testing.assert_allclose(noise, action_noise(noise[0, 0], failure=failure))
        estimated = [n for n in policy.report().notes if "estimated the patrollers' noise" in n]
        assert bool(estimated) == (dynamics == "estimated")


def test_the_dynamics_setting_is_checked() -> None:
    from mirl_learn.errors import UsageError
    from mirl_learn.subject.policy import SubjectSettings

    assert SubjectSettings().dynamics == "given"
    with pytest.raises(UsageError, match="dynamics must be one of"):
        SubjectSettings(dynamics="learned")


def test_a_trial_with_mirl_em_re_estimating_the_noise_projects_with_its_estimate() -> None:
    """``mirl-em`` with ``noise: em`` on the misspecified hallway, the dynamics given: the
    planner's model of the patrollers becomes the stalling one EM found."""
    from mirl_env.world import PatrolWorld, resolve_config, world_model
    from mirl_learn.subject.methods import get_method
    from mirl_learn.subject.policy import SubjectDriver, SubjectSettings

    model = world_model(resolve_config(None, "hallway-v2-misspecified", observability=1.0))
    policy = get_method("mirl-em", noise="em")
    driver = SubjectDriver(model, policy, rng=np.random.default_rng(0), settings=SubjectSettings(observe_steps=80))
    world = PatrolWorld(model, observability=1.0)
    world.reset(np.random.default_rng(3))
    for _ in range(82):
        world.step(None, driver(world))
    noise = policy.patrol_model.model_noise  # type: ignore[attr-defined]
    np.testing.assert_allclose(noise, action_noise(noise[0, 0], failure="stall"))
    assert abs(noise[0, 0] - 0.9) <= 0.06
    assert any("re-estimated the patrollers' noise" in n for n in policy.report().notes)
