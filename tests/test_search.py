"""mIRL*'s search over weights and the MaxEnt method it starts from."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import mirl_env
from mirl_env.world import WorldModel
from mirl_learn.errors import UsageError
from mirl_learn.learners.chains import SightingCheck
from mirl_learn.learners.metrics import policy_agreement
from mirl_learn.learners.mirl import (
    StarObjective,
    maxent_fit,
    mirl_interaction,
    mirl_star,
    screen,
    search_weights,
    sphere_points,
)
from mirl_learn.learners.observations import Observations, watch_from_start
from mirl_learn.subject.methods import get_method


def _watch(config: str, f: float, steps: int, seed: int) -> tuple[WorldModel, Observations]:
    model = mirl_env.world_model(mirl_env.load_config(config))
    return model, watch_from_start(model, f, steps, seed)


def test_the_kept_best_search_keeps_its_start_on_a_plateau() -> None:
    """On a step function whose other steps are better by less than the tolerance, the
    kept-best search returns its start unchanged; a clearly lower step is taken."""
    x0 = np.array([0.3, 0.0, 0.0])
    calls: list[np.ndarray] = []

    def flat(x: np.ndarray) -> float:
        calls.append(x.copy())
        return 1.0 if x[0] < 0.4 else 1.0 - 1e-4

    x, fx, used = search_weights(flat, x0, max_evaluations=60, search="best")
    np.testing.assert_array_equal(x, x0)
    assert fx == 1.0
    assert used == len(calls) <= 60

    def step(x: np.ndarray) -> float:
        return 1.0 if x[0] < 0.4 else 0.5

    x, fx, _ = search_weights(step, x0, max_evaluations=60, search="best")
    assert x[0] >= 0.4
    assert fx == 0.5


def test_the_kept_best_search_is_never_worse_than_its_start_by_its_objective() -> None:
    rng = np.random.default_rng(2)
    for _ in range(10):
        c = rng.normal(size=4)

        def bumpy(x: np.ndarray, c: np.ndarray = c) -> float:
            return float(np.floor(4 * np.abs(x - c)).sum() + 0.1 * np.sin(7 * x).sum())

        x0 = rng.normal(size=4)
        _, fx, _ = search_weights(bumpy, x0, max_evaluations=80, search="best")
        assert fx <= bumpy(x0)


def test_search_names_are_checked() -> None:
    with pytest.raises(ValueError, match="search must be"):
        search_weights(lambda x: 0.0, np.zeros(2), max_evaluations=10, search="anneal")
    with pytest.raises(UsageError, match="search must be"):
        get_method("mirl", search="anneal")
    with pytest.raises(UsageError, match="search must be"):
        get_method("mirl-interaction", search="anneal")
    assert get_method("mirl", search="paper").options == {"search": "paper"}


def test_maxent_is_the_start_of_mirl_star() -> None:
    """The maxent method's weights are where mIRL* starts: with no evaluations to spend,
    mIRL* returns them."""
    model, obs = _watch("hallway-v2", 1.0, 100, seed=0)
    start = maxent_fit(model, obs)
    assert start.method == "maxent"
    assert start.interactions is False
    assert np.allclose(np.linalg.norm(start.weights, axis=1), 1.0)
    frozen = mirl_star(model, obs, max_evaluations=1, samples=0)
    np.testing.assert_allclose(frozen.weights, start.weights)
    np.testing.assert_array_equal(frozen.policies, start.policies)
    for n in range(len(model.agents)):
        assert policy_agreement(start.policies[n], model.true_policy[n]) > 0.8


def test_kept_best_does_not_lose_to_its_start_as_the_paper_search_does() -> None:
    """On the v2 hallway at observability 0.43 after 100 steps (seeds 10-13, 8 fits), the
    paper's single Nelder-Mead run ends below its MaxEnt start's agreement with the true
    policy more often than the kept-best search, which never ends above it by its objective."""
    worse = {"paper": 0, "best": 0}
    for seed in range(10, 14):
        model, obs = _watch("hallway-v2", 0.43, 100, seed)
        start = maxent_fit(model, obs)
        for n in range(len(model.agents)):
            f = StarObjective(model, obs, n)
            a0 = policy_agreement(start.policies[n], model.true_policy[n])
            for search in worse:
                x, fx, _ = search_weights(f, start.weights[n], max_evaluations=150, search=search)
                pi = f.terms(x)[3]
                worse[search] += policy_agreement(pi, model.true_policy[n]) < a0
                if search == "best":
                    assert fx <= f(start.weights[n])
    assert worse["best"] < worse["paper"]


def test_the_maxent_method_runs_a_trial() -> None:
    from mirl_learn.subject.trial import run_trial

    r = run_trial("hallway-v2", "maxent", observability=1.0, observe_steps=60, seed=1)
    assert r.method == "maxent"
    assert r.lba is not None
    assert r.agreement is not None
    assert r.outcome in ("goal", "detected", "timeout")


def test_expected_features_count_only_the_moves_l_tells_apart() -> None:
    """The expected seen features leave out what the observed ones drop (moves out of L's
    view, and an executed action another action would explain)."""
    from mirl_learn.learners.objective import PatrollerTerms
    from mirl_learn.learners.observations import identifiable_actions

    model, obs = _watch("office-v0", 0.43, 200, seed=0)
    p = PatrollerTerms(model, obs, 0, without_interactions=False)
    told = identifiable_actions(model.patroller.next_pose)
    assert (~told).any()
    assert not p.phi_seen[~told].any()
    assert not p.phi_seen[~obs.observed_states].any()


@pytest.mark.parametrize("config", ["office-v0", "office-v2", "hallway-v2"])
def test_observed_and_expected_features_agree_under_the_true_policy(config: str) -> None:
    """With everything visible for 1,500 steps, the features L counts in what it saw match
    the exact expectation of the same count under the true policy, feature by feature,
    within a Poisson band (the two sides count the same moves)."""
    from mirl_learn.learners.objective import PatrollerTerms

    model, obs = _watch(config, 1.0, 1500, seed=1)
    for n in range(len(model.agents)):
        p = PatrollerTerms(model, obs, n, without_interactions=False)
        expected = p.exact_expected(model.true_policy[n])
        band = 4.0 * np.sqrt(expected + 1.0) + 2.0
        assert (np.abs(p.phi_hat - expected) <= band).all(), (model.feature_names, p.phi_hat, expected)


def test_sphere_points_cover_the_sphere_and_follow_their_seed() -> None:
    pts = sphere_points(6, 128, seed=3)
    assert pts.shape == (128, 6)
    np.testing.assert_allclose(np.linalg.norm(pts, axis=1), 1.0)
    np.testing.assert_array_equal(pts, sphere_points(6, 128, seed=3))
    assert not np.array_equal(pts, sphere_points(6, 128, seed=4))
    # every orthant's sign in every coordinate, and a mean direction near the centre
    assert ((pts > 0).mean(axis=0) > 0.35).all()
    assert ((pts < 0).mean(axis=0) > 0.35).all()
    assert np.linalg.norm(pts.mean(axis=0)) < 0.2
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any sample count, no warning
        odd = sphere_points(6, 100, seed=3)
    assert odd.shape == (100, 6)


def test_the_screen_keeps_its_start_unless_a_point_is_clearly_better() -> None:
    x0 = np.array([1.0, 0.0])
    pts = np.array([[0.0, 1.0], [-1.0, 0.0]])
    x, fx = screen(lambda x: 1.0 - 1e-5 * x[1], x0, pts)  # better by less than the tolerance
    np.testing.assert_array_equal(x, x0)
    assert fx == 1.0
    x, fx = screen(lambda x: 1.0 - x[1], x0, pts)
    np.testing.assert_array_equal(x, pts[0])
    assert fx == 0.0


def test_the_global_search_finds_a_basin_the_kept_best_search_cannot_see() -> None:
    """A plateau around the start and a lower basin on the far side of the sphere: the
    kept-best search keeps its start, the global search lands in the basin."""
    c = np.array([-0.6, 0.5, -0.4, 0.3, 0.2, -0.3])
    c /= np.linalg.norm(c)

    def f(x: np.ndarray) -> float:
        u = x / max(float(np.linalg.norm(x)), 1e-12)
        return 1.0 if u @ c < 0.8 else 1.0 - float(u @ c)

    x0 = -c + 0.1
    _, fx, _ = search_weights(f, x0, max_evaluations=150, search="best")
    assert fx == 1.0
    _x, fx, used = search_weights(f, x0, max_evaluations=150, search="global", samples=128, seed=0)
    assert fx < 0.2
    assert used <= 150 + 129
    with pytest.raises(ValueError, match="samples"):
        search_weights(f, x0, max_evaluations=10, search="global", samples=-1)
    with pytest.raises(UsageError, match="samples"):
        get_method("mirl", samples=-2)


def test_the_sightings_check_ranks_the_truth_above_the_maxent_start() -> None:
    """On the v1 hallway at observability 0.43 after 200 steps the true policy explains
    each patroller's sightings far better than MaxEnt's start (which learns the watched
    poses only), and a policy that contradicts the seen moves explains them worse still."""
    model, obs = _watch("hallway-v1", 0.43, 200, seed=0)
    check = SightingCheck(model, obs)
    start = maxent_fit(model, obs)
    for n in range(len(model.agents)):
        truth = check.log_likelihood(n, model.true_policy[n])
        assert truth > check.log_likelihood(n, start.policies[n]) + 10.0
        pairs = obs.policy_pairs(n, without_interactions=True)
        wrong = model.true_policy[n].copy()
        wrong[pairs[:, 0]] = (pairs[:, 1] + 1) % model.patroller.next_pose.shape[1]
        assert check.log_likelihood(n, wrong) < truth - 10.0
    with pytest.raises(ValueError, match="tremble"):
        SightingCheck(model, obs, tremble=0.0)


@pytest.mark.parametrize("learn", [mirl_star, mirl_interaction], ids=["mirl", "mirl-interaction"])
def test_the_global_search_never_explains_the_sightings_worse_than_its_start(learn) -> None:
    """The fit's policies explain each patroller's sightings at least as well as the MaxEnt
    start's (the check keeps the start otherwise), the fit is repeatable, and on these
    windows (v1 hallway, observability 0.43, 50 steps, tuning seeds 0-2) it agrees with the
    true policy better than the start on average, where the kept-best search did worse."""
    gains = []
    for seed in range(3):
        model, obs = _watch("hallway-v1", 0.43, 50, seed)
        check = SightingCheck(model, obs)
        start = maxent_fit(model, obs)
        fit = learn(model, obs)
        again = learn(model, obs)
        np.testing.assert_array_equal(fit.policies, again.policies)
        for n in range(len(model.agents)):
            assert check.log_likelihood(n, fit.policies[n]) >= check.log_likelihood(n, start.policies[n])
            gains.append(
                policy_agreement(fit.policies[n], model.true_policy[n])
                - policy_agreement(start.policies[n], model.true_policy[n])
            )
    assert np.mean(gains) > 0.02
