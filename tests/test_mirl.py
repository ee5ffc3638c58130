"""mIRL* and mIRL*+Interaction (mirl_learn.learners.mirl) on watching windows of the real world."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import ttest_rel

import mirl_env
from mirl_env.world import PatrolWorld, WorldModel
from mirl_learn.learners.learned import Learned
from mirl_learn.learners.metrics import behaviour_accuracy, policy_agreement
from mirl_learn.learners.mirl import candidate_equilibria, mirl_interaction, mirl_star
from mirl_learn.learners.observations import Observations, from_sightings
from mirl_learn.subject.methods import get_method

TABLE1_EQUILIBRIA = {
    ("sidestep", "sidestep"),
    ("sidestep", "turn_around"),
    ("sidestep", "stop"),
    ("turn_around", "sidestep"),
    ("stop", "sidestep"),
}


def watch(f: float, steps: int, seed: int) -> tuple[WorldModel, Observations]:
    model = mirl_env.world_model(mirl_env.load_config("hallway-v0").with_overrides(observability=f))
    world = PatrolWorld(model, observability=f)
    world.reset(np.random.default_rng(seed))
    sightings = np.full((world.n, steps + 1), -1, dtype=np.int64)
    for t in range(steps + 1):
        for n in range(world.n):
            sightings[n, t] = world.patrollers[n] if world.seen_now[n] else -1
        if t < steps:
            world.step(None, 1)
    return model, from_sightings(model, sightings, model.visible(f))


def _well_formed(model: WorldModel, result: Learned) -> None:
    N, K, P = len(model.agents), model.phi.shape[2], model.patroller.n_poses
    assert result.weights.shape == (N, K)
    assert np.isfinite(result.weights).all()
    assert np.allclose(np.linalg.norm(result.weights, axis=1), 1.0)
    assert result.policies.shape == (N, P)
    assert ((result.policies >= 0) & (result.policies < 5)).all()
    assert np.isfinite(result.objective)
    assert result.seconds >= 0


@pytest.mark.expensive
def test_full_observation_recovers_policies_and_equilibrium() -> None:
    """Full observability and long observation (1,000 steps), five seeded windows: the ten
    fitted policies agree with the truth on 95% of the 124 states on average and on at
    least 85% each, and every fit names the true equilibrium.

    Measured over 20 fits (seeds 0-9) with the projection on the world's sampling rule:
    0.887 to 1.0, mean 0.974 (on the old rule: 0.927 to 1.0, mean 0.979). The low fit
    (seed 3, patroller_1) starts at 0.952 from MaxEnt and Nelder-Mead lowers the objective
    from 4.95 to 2.12 while it loses agreement: the optimiser defect of the paper's single
    Nelder-Mead run (docs/design-notes.md), so a floor of 0.9 on every fit held by luck of
    the draws."""
    agreements = []
    for seed in range(5):
        model, obs = watch(1.0, 1000, seed=seed)
        assert obs.interactions
        result = mirl_interaction(model, obs)
        _well_formed(model, result)
        assert result.method == "mirl-interaction"
        assert result.interactions
        assert model.patroller.n_poses == 124
        agreements += [policy_agreement(result.policies[n], model.true_policy[n]) for n in range(2)]
        assert result.equilibrium == ("stop", "sidestep")
        assert result.equilibrium_weights.sum() == pytest.approx(1.0)
        assert not result.notes
    assert np.mean(agreements) >= 0.95, agreements
    assert min(agreements) >= 0.85, agreements
    # mIRL* learns policies too, and models no equilibrium
    star = mirl_star(model, obs)
    _well_formed(model, star)
    assert star.method == "mirl"
    assert not star.interactions
    assert star.equilibria == []
    assert star.equilibrium is None
    assert min(policy_agreement(star.policies[n], model.true_policy[n]) for n in range(2)) >= 0.8


@pytest.mark.expensive
def test_interaction_model_beats_mirl_star_on_behaviour_accuracy() -> None:
    joint_star, joint_inter, pol_star, pol_inter = [], [], [], []
    for f in (0.3, 0.5):
        for seed in range(10):
            model, obs = watch(f, 200, seed)
            star = get_method("mirl").learn(model, obs)
            inter = get_method("mirl-interaction").learn(model, obs)
            joint_star.append(behaviour_accuracy(model, star)["joint"])
            joint_inter.append(behaviour_accuracy(model, inter)["joint"])
            pol_star.append(np.mean([policy_agreement(star.policies[n], model.true_policy[n]) for n in range(2)]))
            pol_inter.append(np.mean([policy_agreement(inter.policies[n], model.true_policy[n]) for n in range(2)]))
    assert len(joint_star) == 20
    diff = np.array(joint_inter) - np.array(joint_star)
    test = ttest_rel(joint_inter, joint_star, alternative="greater")
    summary = (
        f"joint LBA: mIRL*+I {np.mean(joint_inter):.3f}, mIRL* {np.mean(joint_star):.3f}, "
        f"mean paired difference {diff.mean():+.3f}, p={test.pvalue:.2g}; "
        f"policy agreement: mIRL*+I {np.mean(pol_inter):.3f}, mIRL* {np.mean(pol_star):.3f}"
    )
    print(summary)
    assert diff.mean() > 0, summary
    assert test.pvalue < 0.05, summary
    # on the policies alone the interaction model is not worse on average
    assert np.mean(pol_inter) >= np.mean(pol_star) - 0.01, summary


def test_candidate_equilibria_without_and_with_seen_interactions() -> None:
    model, obs = watch(1.0, 300, seed=0)
    sightings = obs.sightings.copy()
    sightings[1, 1::2] = -1  # patroller_1 seen every other step only: no interaction can be read off
    obs_none = from_sightings(model, sightings, model.visible(1.0))
    assert obs.interactions
    assert not obs_none.interactions
    cands = candidate_equilibria(obs_none)
    assert len(cands) == 5
    assert set(cands) == TABLE1_EQUILIBRIA
    assert candidate_equilibria(obs) == [("stop", "sidestep")]


def test_never_seen_patrollers_fall_back_to_the_prior() -> None:
    model, obs = watch(0.0, 100, seed=0)
    assert (obs.sightings == -1).all()
    for result in (mirl_star(model, obs), mirl_interaction(model, obs, rollouts_per_candidate=8)):
        _well_formed(model, result)
        for agent in model.agents:
            assert any(agent in note and "never seen" in note for note in result.notes), result.notes
    assert len(mirl_interaction(model, obs, rollouts_per_candidate=8).equilibria) == 5


def test_one_patroller_never_seen() -> None:
    model, obs = watch(1.0, 150, seed=1)
    sightings = obs.sightings.copy()
    sightings[0] = -1  # L never saw patroller_0
    masked = from_sightings(model, sightings, model.visible(1.0))
    for result in (mirl_star(model, masked), mirl_interaction(model, masked, rollouts_per_candidate=8)):
        _well_formed(model, result)
        assert len(result.notes) == 1
        assert "patroller_0" in result.notes[0]
        assert "never seen" in result.notes[0]
        # the patroller L did see is still learned
        assert policy_agreement(result.policies[1], model.true_policy[1]) >= 0.8


def test_noise_corrected_eq5_is_centred_at_the_truth_and_negative_elsewhere() -> None:
    """z_5 (mirl_learn.learners.mirl): with executed actions, the printed Eq. 5 is far below zero even
    for the true weights; the corrected term is about a standard normal there, and clearly
    negative for weights whose policy disagrees with what L saw."""
    from mirl_learn.learners.objective import PatrollerTerms
    from mirl_learn.learners.solvers import policy_iteration

    names = None
    at_truth, printed, wrong = [], [], []
    for seed in range(8):
        model, obs = watch(1.0, 600, seed=seed)
        names = model.feature_names
        truth = np.array([model.config.patrollers.agents["patroller_0"].weights[k] for k in names])
        truth /= np.linalg.norm(truth)
        spin = np.array([0.0, 0.0, 1.0])  # rewards turning around anywhere outside the ends
        p = PatrollerTerms(model, obs, 0, without_interactions=True)
        at_truth.append(p.solve(truth)[1][0])
        V, Q, _ = policy_iteration(p.mdp.with_reward(model.phi @ truth))
        printed.append(float((Q[p.pairs[:, 0], p.pairs[:, 1]] - V[p.pairs[:, 0]]).sum()))
        wrong.append(p.solve(spin)[1][0])
    assert list(names or ()) == ["moved", "turn_around@ends", "turn_around@other"]
    assert max(printed) < -50, printed  # the uncorrected sum is biased
    assert abs(np.mean(at_truth)) < 1.5, at_truth  # about a standard normal at the truth
    assert max(abs(z) for z in at_truth) < 4, at_truth
    assert max(wrong) < -10, wrong
