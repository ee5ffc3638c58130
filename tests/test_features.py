"""Feature counts along demonstrations and in expectation, optionally in observed states only."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

import mirl_env
from mirl_env.constants import N_HEADINGS
from mirl_learn.learners.features import as_pairs, observed_mask, policy_feature_expectations, trajectory_feature_counts
from mirl_learn.learners.mdp import TabularMDP, patroller_mdp
from mirl_learn.learners.solvers import soft_value_iteration, state_action_visitation

RIGHT, STAY = 0, 1
GAMMA = 0.9


def chain_mdp(*, horizon: int | None = None, p0=None) -> TabularMDP:
    """The chain 0 -> 1 -> 2 -> 3 -> 4 of tests/test_solvers.py; row ``s*2 + a``."""
    T = np.zeros((10, 5))
    T[0 * 2 + RIGHT, 1] = 1.0  # state 0, right: to 1
    T[0 * 2 + STAY, 0] = 1.0  # state 0, stay: stays at 0
    T[1 * 2 + RIGHT, 2] = 0.8  # state 1, right: to 2 with probability 0.8 ...
    T[1 * 2 + RIGHT, 1] = 0.2  # ... or slips and stays at 1
    T[1 * 2 + STAY, 1] = 1.0  # state 1, stay: stays at 1
    T[2 * 2 + RIGHT, 3] = 1.0  # state 2, right: to 3
    T[2 * 2 + STAY, 2] = 1.0  # state 2, stay: stays at 2
    T[3 * 2 + RIGHT, 4] = 1.0  # state 3, right: to 4
    T[3 * 2 + STAY, 3] = 1.0  # state 3, stay: stays at 3
    T[4 * 2 + RIGHT, 4] = 1.0  # state 4 is absorbing
    T[4 * 2 + STAY, 4] = 1.0  # state 4 is absorbing
    start = np.eye(5)[0] if p0 is None else np.asarray(p0, dtype=float)
    return TabularMDP(sp.csr_matrix(T), np.array([0.0, 0.0, 2.0, 0.0, 1.0]), start, 2, horizon, GAMMA)


def chain_phi() -> np.ndarray:
    """phi[s, a, k], (5, 2, 3): k=0 moved (action right), k=1 position s, k=2 in state 4."""
    phi = np.zeros((5, 2, 3))
    phi[:, RIGHT, 0] = 1.0
    phi[:, :, 1] = np.arange(5)[:, None]
    phi[4, :, 2] = 1.0
    return phi


TRAJ_A = np.array([[0, RIGHT], [1, RIGHT], [1, RIGHT], [2, STAY]])
TRAJ_B = np.array([[3, RIGHT], [4, STAY]])


def manual_counts(phi, trajectories, observed=None):
    total = np.zeros(phi.shape[2])
    for traj in trajectories:
        for s, a in traj:
            if observed is None or s in observed:
                total += phi[s, a]
    return total


@pytest.fixture(scope="module")
def hallway():
    return mirl_env.world_model(mirl_env.load_config("hallway-v0"))


# --------------------------------------------------------------------------- demonstrations


def test_trajectory_feature_counts_by_hand():
    phi = chain_phi()
    counts = trajectory_feature_counts(phi, [TRAJ_A, TRAJ_B])
    # moved: 4 rights; position: 0+1+1+2+3+4 = 11; in state 4: once
    np.testing.assert_array_equal(counts, [4.0, 11.0, 1.0])
    np.testing.assert_array_equal(counts, manual_counts(phi, [TRAJ_A, TRAJ_B]))
    assert counts.shape == (3,)


@pytest.mark.parametrize(
    "form",
    [
        lambda: [TRAJ_A, TRAJ_B],
        lambda: np.concatenate([TRAJ_A, TRAJ_B]),  # one (N, 2) array
        lambda: [TRAJ_A.tolist(), TRAJ_B.tolist()],  # nested lists
        lambda: (TRAJ_A, TRAJ_B),
        lambda: [TRAJ_A, np.zeros((0, 2), dtype=int), TRAJ_B],  # an empty trajectory among others
    ],
)
def test_trajectory_forms(form):
    np.testing.assert_array_equal(trajectory_feature_counts(chain_phi(), form()), [4.0, 11.0, 1.0])


def test_equal_length_trajectories_as_3d_array():
    phi = chain_phi()
    trajs = np.stack([TRAJ_A, TRAJ_A[::-1]])
    np.testing.assert_array_equal(trajectory_feature_counts(phi, trajs), manual_counts(phi, trajs))


@pytest.mark.parametrize("observed", [[1, 4], (4, 1, 1), np.array([1, 4])])
def test_trajectory_counts_observed_indices(observed):
    phi = chain_phi()
    counts = trajectory_feature_counts(phi, [TRAJ_A, TRAJ_B], observed=observed)
    # observed pairs: (1, right) twice and (4, stay)
    np.testing.assert_array_equal(counts, [2.0, 6.0, 1.0])
    np.testing.assert_array_equal(counts, manual_counts(phi, [TRAJ_A, TRAJ_B], observed={1, 4}))


def test_trajectory_counts_observed_mask_equals_indices():
    phi = chain_phi()
    rng = np.random.default_rng(3)
    trajs = [np.column_stack([rng.integers(0, 5, 20), rng.integers(0, 2, 20)]) for _ in range(3)]
    for _ in range(10):
        mask = rng.random(5) < 0.5
        by_mask = trajectory_feature_counts(phi, trajs, observed=mask)
        by_idx = trajectory_feature_counts(phi, trajs, observed=np.flatnonzero(mask))
        np.testing.assert_array_equal(by_mask, by_idx)
        np.testing.assert_allclose(by_mask, manual_counts(phi, trajs, observed=set(np.flatnonzero(mask))))
        hidden = trajectory_feature_counts(phi, trajs, observed=~mask)
        np.testing.assert_allclose(by_mask + hidden, trajectory_feature_counts(phi, trajs))


def test_trajectory_counts_nothing_observed():
    phi = chain_phi()
    np.testing.assert_array_equal(trajectory_feature_counts(phi, [TRAJ_A], observed=np.zeros(5, bool)), np.zeros(3))
    np.testing.assert_array_equal(trajectory_feature_counts(phi, [TRAJ_A], observed=[]), np.zeros(3))
    np.testing.assert_array_equal(trajectory_feature_counts(phi, [TRAJ_A], observed=None), [3.0, 4.0, 0.0])


# --------------------------------------------------------------------------- observed_mask


def test_observed_mask_forms():
    np.testing.assert_array_equal(observed_mask(None, 4), [True] * 4)
    np.testing.assert_array_equal(observed_mask([0, 2], 4), [True, False, True, False])
    np.testing.assert_array_equal(observed_mask(np.array([3, 3]), 4), [False, False, False, True])
    np.testing.assert_array_equal(observed_mask([True, False, False, True], 4), [True, False, False, True])
    np.testing.assert_array_equal(observed_mask([], 4), [False] * 4)
    assert observed_mask([1], 4).dtype == bool


@pytest.mark.parametrize(
    ("observed", "match"),
    [
        (np.ones(3, dtype=bool), r"observed mask has shape \(3,\); expected \(4,\)"),
        (np.ones((4, 1), dtype=bool), r"observed mask has shape \(4, 1\)"),
        ([0, 4], r"observed state indices must be in 0\.\.3"),
        ([-1], r"observed state indices must be in 0\.\.3"),
    ],
)
def test_observed_mask_errors(observed, match):
    with pytest.raises(ValueError, match=match):
        observed_mask(observed, 4)
    with pytest.raises(ValueError, match=match):
        trajectory_feature_counts(np.zeros((4, 2, 1)), [[(0, 0)]], observed=observed)


# --------------------------------------------------------------------------- as_pairs


def test_as_pairs_stacks():
    pairs = as_pairs([TRAJ_A, TRAJ_B], 5, 2)
    assert pairs.shape == (6, 2)
    assert np.issubdtype(pairs.dtype, np.integer)
    np.testing.assert_array_equal(pairs, np.concatenate([TRAJ_A, TRAJ_B]))


@pytest.mark.parametrize(
    "empty",
    [[], [[]], [np.zeros((0, 2), dtype=int)], np.zeros((0, 2), dtype=int), [np.zeros((0, 2)), np.zeros((0, 2))]],
)
def test_as_pairs_empty(empty):
    with pytest.raises(ValueError, match="no \\(state, action\\) pairs"):
        as_pairs(empty, 5, 2)
    with pytest.raises(ValueError, match="demonstrations are empty"):
        trajectory_feature_counts(chain_phi(), empty)


@pytest.mark.parametrize(
    ("pairs", "match"),
    [
        ([[0, 0], [5, 1]], r"states must be in 0\.\.4; found 0\.\.5"),
        ([[-1, 0], [2, 1]], r"states must be in 0\.\.4; found -1\.\.2"),
        ([[0, 2], [1, 1]], r"actions must be in 0\.\.1; found 1\.\.2"),
        ([[0, -1]], r"actions must be in 0\.\.1; found -1\.\.-1"),
    ],
)
def test_as_pairs_out_of_range(pairs, match):
    with pytest.raises(ValueError, match=match):
        as_pairs(np.array(pairs), 5, 2)
    with pytest.raises(ValueError, match=match):
        as_pairs([np.array(pairs)], 5, 2)
    with pytest.raises(ValueError, match=match):
        trajectory_feature_counts(chain_phi(), [np.array(pairs)])


@pytest.mark.parametrize(
    "bad",
    [
        np.array([[0, 1, 0], [1, 0, 0]]),  # (state, action, extra) rows: 6 numbers, not 3 pairs
        [np.array([[0, 1, 0], [1, 0, 0]])],
        [np.array([[0], [1]])],  # one column
    ],
)
def test_as_pairs_rejects_rows_that_are_not_pairs(bad):
    with pytest.raises(ValueError, match=r"(?i)pair|column|shape"):
        as_pairs(bad, 5, 2)


# --------------------------------------------------------------------------- expectations


def test_policy_feature_expectations_one_hot_path():
    """Right from 0, then stay at 1: the path 0, 1, 1, 1, 1, 1."""
    phi = chain_phi()
    mdp = chain_mdp(horizon=6)
    policy = np.array([RIGHT, STAY, STAY, STAY, STAY])
    mu = policy_feature_expectations(mdp, phi, policy)
    manual = phi[0, RIGHT] + 5 * phi[1, STAY]
    np.testing.assert_allclose(mu, manual, atol=1e-12)
    np.testing.assert_allclose(mu, [1.0, 5.0, 0.0], atol=1e-12)
    # it is the feature count of that very trajectory
    traj = np.array([[0, RIGHT]] + [[1, STAY]] * 5)
    np.testing.assert_allclose(mu, trajectory_feature_counts(phi, [traj]), atol=1e-12)


def test_policy_feature_expectations_with_slip_by_hand():
    """Always right from 0 over 6 steps; state 1 slips (stays) with probability 0.2."""
    phi = chain_phi()
    mdp = chain_mdp(horizon=6)
    # expected steps in each state (the hand-made visitation of test_solvers): rows t = 0..5
    time_in = np.array(
        [
            1.0,  # state 0 at t = 0
            1 + 0.2 + 0.04 + 0.008 + 0.0016,  # state 1
            0.8 + 0.16 + 0.032 + 0.0064,  # state 2
            0.8 + 0.16 + 0.032,  # state 3
            0.8 + 0.96,  # state 4
        ]
    )
    assert time_in.sum() == pytest.approx(6.0)
    manual = sum(time_in[s] * phi[s, RIGHT] for s in range(5))
    mu = policy_feature_expectations(mdp, phi, np.full(5, RIGHT))
    np.testing.assert_allclose(mu, manual, atol=1e-12)
    # the same with an explicit (H, S, A) one-hot policy and with the horizon passed in
    np.testing.assert_allclose(
        policy_feature_expectations(mdp, phi, np.tile(np.eye(2)[np.full(5, RIGHT)], (6, 1, 1))), manual, atol=1e-12
    )
    np.testing.assert_allclose(policy_feature_expectations(chain_mdp(), phi, np.full(5, RIGHT), horizon=6), manual)
    # restricted to states {1, 4}
    mu_obs = policy_feature_expectations(mdp, phi, np.full(5, RIGHT), observed=[1, 4])
    np.testing.assert_allclose(mu_obs, time_in[1] * phi[1, RIGHT] + time_in[4] * phi[4, RIGHT], atol=1e-12)
    assert (mu_obs <= mu + 1e-12).all()


def test_policy_feature_expectations_discounted_by_hand():
    phi = chain_phi()
    g = GAMMA
    mdp = chain_mdp(p0=np.eye(5)[2])
    mu = policy_feature_expectations(mdp, phi, np.full(5, RIGHT))
    manual = phi[2, RIGHT] + g * phi[3, RIGHT] + g**2 / (1 - g) * phi[4, RIGHT]
    np.testing.assert_allclose(mu, manual, atol=1e-9)
    mu_obs = policy_feature_expectations(mdp, phi, np.full(5, RIGHT), observed=np.array([0, 0, 0, 1, 1], bool))
    np.testing.assert_allclose(mu_obs, g * phi[3, RIGHT] + g**2 / (1 - g) * phi[4, RIGHT], atol=1e-9)


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("horizon", [None, 8])
def test_observed_restriction(seed, horizon):
    rng = np.random.default_rng(seed)
    S, A, K = 7, 3, 4
    T = rng.random((S * A, S))
    T /= T.sum(axis=1, keepdims=True)
    mdp = TabularMDP(sp.csr_matrix(T), rng.normal(size=S), rng.dirichlet(np.ones(S)), A, horizon, 0.9)
    phi = rng.random((S, A, K))  # non-negative
    pi = rng.dirichlet(np.ones(A), size=S)
    mask = rng.random(S) < 0.5
    mu = policy_feature_expectations(mdp, phi, pi)
    mu_obs = policy_feature_expectations(mdp, phi, pi, observed=mask)
    mu_hid = policy_feature_expectations(mdp, phi, pi, observed=~mask)
    assert (mu_obs <= mu + 1e-12).all()
    np.testing.assert_allclose(mu_obs + mu_hid, mu, atol=1e-10)
    np.testing.assert_allclose(policy_feature_expectations(mdp, phi, pi, observed=np.flatnonzero(mask)), mu_obs)
    D = state_action_visitation(mdp, pi)
    if D.ndim == 3:
        D = D.sum(axis=0)
    manual = sum(D[s, a] * phi[s, a] for s in np.flatnonzero(mask) for a in range(A))
    np.testing.assert_allclose(mu_obs, manual if mask.any() else np.zeros(K), atol=1e-10)
    np.testing.assert_allclose(policy_feature_expectations(mdp, phi, pi, observed=[]), np.zeros(K))


def test_policy_feature_expectations_phi_shape():
    with pytest.raises(ValueError, match=r"phi has shape \(5, 3, 2\); expected \(S, A, K\) with S=5, A=2"):
        policy_feature_expectations(chain_mdp(horizon=3), np.zeros((5, 3, 2)), np.zeros(5, dtype=int))
    with pytest.raises(ValueError, match=r"phi has shape \(4, 2, 2\)"):
        policy_feature_expectations(chain_mdp(horizon=3), np.zeros((4, 2, 2)), np.zeros(5, dtype=int))


def test_hallway_expectations_in_visible_poses(hallway):
    """The soft-optimal patroller's expected features over the poses L can see."""
    mdp = patroller_mdp(hallway, horizon=30, gamma=None)
    pi = soft_value_iteration(mdp).pi
    seen = np.repeat(hallway.visible_patroller_cells(), N_HEADINGS)
    assert seen.shape == (mdp.n_states,)
    assert 0 < seen.sum() < mdp.n_states
    phi = hallway.phi
    mu = policy_feature_expectations(mdp, phi, pi)
    mu_seen = policy_feature_expectations(mdp, phi, pi, observed=seen)
    assert (mu_seen <= mu + 1e-12).all()
    assert (mu_seen < mu).any()
    D = state_action_visitation(mdp, pi).sum(axis=0)
    np.testing.assert_allclose(mu_seen, np.einsum("sa,sak->k", D[seen], phi[seen]), atol=1e-10)
    np.testing.assert_allclose(mu, np.einsum("sa,sak->k", D, phi), atol=1e-10)
    # features are 0/1 indicators: no count exceeds the horizon
    assert (mu <= 30 + 1e-9).all()
