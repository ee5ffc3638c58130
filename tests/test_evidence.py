"""The equilibrium evidence: a particle filter's likelihood of L's sightings under each
candidate profile."""

from __future__ import annotations

import numpy as np
import pytest
from test_search import _watch

from mirl_learn.errors import UsageError
from mirl_learn.learners.evidence import equilibrium_evidence, evidence_weights
from mirl_learn.learners.mirl import candidate_equilibria, mirl_interaction
from mirl_learn.subject.methods import get_method


@pytest.mark.parametrize("seed", [1, 5])
def test_with_the_true_policies_the_evidence_names_the_true_profile(seed: int) -> None:
    """Hallway v2, 6 of 14 cells watched for 200 steps, episodes in which the patrollers
    interacted where L could not see: scored with the true policies, the true profile
    (stop / sidestep) explains the sightings best of Table 1's five."""
    model, obs = _watch("hallway-v2", 0.43, 200, seed)
    assert not obs.interactions  # L saw none: all five candidates are in play
    cands = candidate_equilibria(obs)
    assert len(cands) == 5
    z = equilibrium_evidence(model, obs, model.true_policy, cands)
    truth = tuple(model.config.interaction.equilibrium)
    assert cands[int(np.argmax(z))] == truth
    w = evidence_weights(z)
    assert w.sum() == pytest.approx(1.0)
    assert w[cands.index(truth)] > 0.4


def test_the_evidence_is_a_likelihood_and_checks_its_arguments() -> None:
    model, obs = _watch("hallway-v2", 0.43, 60, 0)
    cands = candidate_equilibria(obs)
    z = equilibrium_evidence(model, obs, model.true_policy, cands, n_particles=32)
    assert z.shape == (len(cands),)
    assert (z <= 0).all()
    # the same seed gives the same evidence; slack 1 makes every observation free
    np.testing.assert_array_equal(z, equilibrium_evidence(model, obs, model.true_policy, cands, n_particles=32))
    assert (equilibrium_evidence(model, obs, model.true_policy, cands, n_particles=8, slack=1.0) == 0).all()
    with pytest.raises(ValueError, match="slack"):
        equilibrium_evidence(model, obs, model.true_policy, cands, slack=0.0)
    with pytest.raises(ValueError, match="n_particles"):
        equilibrium_evidence(model, obs, model.true_policy, cands, n_particles=0)


def test_mirl_interaction_can_weigh_its_candidates_by_evidence() -> None:
    model, obs = _watch("hallway-v2", 0.43, 100, 1)
    by_distance = mirl_interaction(model, obs, max_evaluations=30)
    by_evidence = mirl_interaction(model, obs, max_evaluations=30, weights="evidence")
    np.testing.assert_array_equal(by_distance.policies, by_evidence.policies)  # the same fit
    assert by_evidence.equilibrium_weights.sum() == pytest.approx(1.0)
    assert not np.allclose(by_distance.equilibrium_weights, by_evidence.equilibrium_weights)
    with pytest.raises(ValueError, match="weights must be"):
        mirl_interaction(model, obs, weights="vote")
    with pytest.raises(UsageError, match="weights must be"):
        get_method("mirl-interaction", weights="vote")
