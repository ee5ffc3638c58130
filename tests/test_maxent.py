"""MaxEnt IRL with full observability on the hallway: it recovers the patrollers' behaviour."""

from __future__ import annotations

import numpy as np
import pytest

import mirl_env
from mirl_env.rollout import demonstrations
from mirl_learn.learners.maxent import maxent_irl, soft_policy_gradient
from mirl_learn.learners.mdp import patroller_mdp
from mirl_learn.learners.metrics import near_optimal_agreement, policy_agreement


@pytest.fixture(scope="module")
def hallway():
    return mirl_env.world_model(mirl_env.load_config("hallway-v0"))


def _observe(model, steps: int, seed: int) -> np.ndarray:
    """(state, executed action) of patroller 0 over ``steps`` fully observed steps."""
    return demonstrations(model, steps, seed=seed)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_recovers_the_true_policy_from_2000_steps(hallway, seed):
    demos = _observe(hallway, 2000, seed)
    result = maxent_irl(patroller_mdp(hallway, 0), hallway.phi, demos)
    assert result.converged
    assert np.isfinite(result.weights).all()
    # the criterion: the same action as the true policy on at least 95% of the states
    assert policy_agreement(result.policy, hallway.true_policy[0]) >= 0.95
    # and an optimal action for the true reward (ties either way) on at least 98%
    assert near_optimal_agreement(result.policy, hallway.true_Q[0]) >= 0.98
    # the weights point the right way: moving pays, turning around mid-corridor does not
    moved, _, turn_other = result.weights
    assert moved > 0 > turn_other


def test_gradient_is_exact(hallway):
    mdp = patroller_mdp(hallway, 0)
    demos = _observe(hallway, 300, 5)
    counts = np.zeros((mdp.n_states, mdp.n_actions))
    np.add.at(counts, (demos[:, 0], demos[:, 1]), 1.0)
    theta = np.array([0.7, 0.2, -0.4])
    _, grad, _, _ = soft_policy_gradient(mdp, hallway.phi, theta, counts)
    eps = 1e-5
    for k in range(len(theta)):
        e = np.zeros_like(theta)
        e[k] = eps
        up = soft_policy_gradient(mdp, hallway.phi, theta + e, counts)[0]
        down = soft_policy_gradient(mdp, hallway.phi, theta - e, counts)[0]
        assert grad[k] == pytest.approx((up - down) / (2 * eps), rel=1e-4, abs=1e-4)


def test_result_fields(hallway):
    demos = _observe(hallway, 500, 3)
    result = maxent_irl(patroller_mdp(hallway, 0), hallway.phi, [demos[:250], demos[250:]])
    S, A = hallway.patroller.n_poses, 5
    assert result.policy.shape == (S,)
    assert result.soft_policy.shape == (S, A)
    np.testing.assert_allclose(result.soft_policy.sum(axis=1), 1.0)
    assert result.log_likelihood < 0
    assert result.iterations >= 1
    assert result.seconds > 0


def test_invalid_inputs(hallway):
    mdp = patroller_mdp(hallway, 0)
    with pytest.raises(ValueError, match="empty"):
        maxent_irl(mdp, hallway.phi, [])
    with pytest.raises(ValueError, match="empty"):
        maxent_irl(mdp, hallway.phi, [np.zeros((0, 2), dtype=int)])
    with pytest.raises(ValueError, match="states must be in"):
        maxent_irl(mdp, hallway.phi, np.array([[10_000, 0]]))
    with pytest.raises(ValueError, match="actions must be in"):
        maxent_irl(mdp, hallway.phi, np.array([[0, 7]]))
    with pytest.raises(ValueError, match="phi has shape"):
        maxent_irl(mdp, hallway.phi[:10], np.array([[0, 0]]))
    with pytest.raises(ValueError, match="discounted"):
        maxent_irl(patroller_mdp(hallway, 0, horizon=10), hallway.phi, np.array([[0, 0]]))
