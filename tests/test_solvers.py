"""Solvers: exact values on a hand-made chain, brute force on tiny random MDPs, soft value
iteration against the imitation library, visitation, and extreme rewards."""

from __future__ import annotations

import itertools
import warnings
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.special import logsumexp

import mirl_env
from mirl_env.world import resolve_config, world_model
from mirl_learn import solvers
from mirl_learn.learners import systems
from mirl_learn.learners.mdp import TabularMDP, patroller_mdp
from mirl_learn.learners.solvers import (
    greedy_policy,
    policy_evaluation,
    soft_value_iteration,
    state_action_visitation,
    state_visitation,
    value_iteration,
)

DATA = Path(__file__).resolve().parent / "data"
RIGHT, STAY = 0, 1
GAMMA = 0.9
SLIP = 0.2  # probability that "right" fails in state 1
CHAIN_REWARD = np.array([0.0, 0.0, 2.0, 0.0, 1.0])


def chain_T() -> sp.csr_matrix:
    """The chain 0 -> 1 -> 2 -> 3 -> 4, actions RIGHT (0) and STAY (1); row ``s*2 + a``."""
    T = np.zeros((10, 5))
    T[0 * 2 + RIGHT, 1] = 1.0  # state 0, right: to 1
    T[0 * 2 + STAY, 0] = 1.0  # state 0, stay: stays at 0
    T[1 * 2 + RIGHT, 2] = 1.0 - SLIP  # state 1, right: to 2 with probability 0.8 ...
    T[1 * 2 + RIGHT, 1] = SLIP  # ... or slips and stays at 1 with probability 0.2
    T[1 * 2 + STAY, 1] = 1.0  # state 1, stay: stays at 1
    T[2 * 2 + RIGHT, 3] = 1.0  # state 2, right: to 3
    T[2 * 2 + STAY, 2] = 1.0  # state 2, stay: stays at 2
    T[3 * 2 + RIGHT, 4] = 1.0  # state 3, right: to 4
    T[3 * 2 + STAY, 3] = 1.0  # state 3, stay: stays at 3
    T[4 * 2 + RIGHT, 4] = 1.0  # state 4 is absorbing: right stays at 4
    T[4 * 2 + STAY, 4] = 1.0  # state 4 is absorbing: stay stays at 4
    return sp.csr_matrix(T)


def chain_mdp(*, horizon: int | None = None, gamma: float | None = GAMMA, p0=None) -> TabularMDP:
    """The chain with state reward [0, 0, 2, 0, 1], starting in state 0."""
    start = np.eye(5)[0] if p0 is None else np.asarray(p0, dtype=float)
    return TabularMDP(chain_T(), CHAIN_REWARD, start, 2, horizon, gamma)


def random_mdp(rng: np.random.Generator, S: int, A: int, *, gamma=0.9, horizon=None, sa_reward=True) -> TabularMDP:
    """A random dense stochastic T (some entries zeroed), as CSR."""
    T = rng.random((S * A, S))
    T[rng.random(T.shape) < 0.3] = 0.0
    T[np.arange(S * A), rng.integers(0, S, S * A)] += 0.1  # no empty row
    T /= T.sum(axis=1, keepdims=True)
    R = rng.normal(size=(S, A) if sa_reward else S)
    return TabularMDP(sp.csr_matrix(T), R, rng.dirichlet(np.ones(S)), A, horizon, gamma)


def exact_value(mdp: TabularMDP, policy) -> np.ndarray:
    """V of a deterministic policy by a dense solve of (I - gamma P) V = r."""
    S, A = mdp.n_states, mdp.n_actions
    T = mdp.T.toarray().reshape(S, A, S)
    s = np.arange(S)
    P = T[s, policy]
    r = mdp.reward_sa[s, policy]
    return np.linalg.solve(np.eye(S) - mdp.gamma * P, r)


@pytest.fixture(scope="module")
def hallway():
    return mirl_env.world_model(mirl_env.load_config("hallway-v0"))


# --------------------------------------------------------------------------- hand-made chain


def chain_optimal_values(g: float = GAMMA) -> np.ndarray:
    """V* of the chain, by hand.

    State 4: reward 1 forever, sum_t g^t = 1/(1-g).
    State 3: nothing now, then state 4: g/(1-g) (staying at 3 earns 0).
    State 2: staying earns 2/(1-g) = 20, more than moving on (2 + g * V3 = 10.1).
    State 1: "right" takes K steps, K ~ Geometric(0.8) on 1, 2, ...; E[g^K] =
        sum_k 0.8 * 0.2^(k-1) g^k = 0.8 g / (1 - 0.2 g); then V2.
    State 0: one step to state 1.
    """
    V4 = 1.0 / (1.0 - g)
    V3 = g * V4
    V2 = 2.0 / (1.0 - g)
    V1 = (1 - SLIP) * g / (1.0 - SLIP * g) * V2
    V0 = g * V1
    return np.array([V0, V1, V2, V3, V4])


def test_chain_optimal_values_by_hand():
    V_hand = chain_optimal_values()
    np.testing.assert_allclose(V_hand, [0.9 * 14.4 / 0.82, 14.4 / 0.82, 20.0, 9.0, 10.0])
    V, Q = value_iteration(chain_mdp())
    np.testing.assert_allclose(V, V_hand, atol=1e-6)
    g = GAMMA
    Q_hand = np.array(
        [
            [g * V_hand[1], g * V_hand[0]],  # 0: right to 1, stay at 0
            [V_hand[1], g * V_hand[1]],  # 1: right is optimal; stay keeps V1 one step later
            [2.0 + g * V_hand[3], V_hand[2]],  # 2: moving on gives 10.1, staying 20
            [V_hand[3], g * V_hand[3]],  # 3: right to 4
            [V_hand[4], V_hand[4]],  # 4: absorbing, both actions the same
        ]
    )
    np.testing.assert_allclose(Q, Q_hand, atol=1e-6)
    np.testing.assert_array_equal(greedy_policy(Q), [RIGHT, RIGHT, STAY, RIGHT, RIGHT])


def test_chain_policy_evaluation_by_hand():
    g = GAMMA
    mdp = chain_mdp()
    # always stay: each state earns its own reward forever
    V, _ = policy_evaluation(mdp, np.full(5, STAY))
    np.testing.assert_allclose(V, CHAIN_REWARD / (1 - g), atol=1e-6)
    # always right: state 4 forever; 3 one step before; 2 earns 2 then is at 3; 1 slips
    V4 = 1 / (1 - g)
    V3 = g * V4
    V2 = 2 + g * V3
    V1 = (1 - SLIP) * g / (1 - SLIP * g) * V2
    V, Q = policy_evaluation(mdp, np.full(5, RIGHT))
    np.testing.assert_allclose(V, [g * V1, V1, V2, V3, V4], atol=1e-6)
    np.testing.assert_allclose(Q[:, RIGHT], V, atol=1e-6)
    np.testing.assert_allclose(Q[:, STAY], CHAIN_REWARD + g * V, atol=1e-6)
    # the greedy policy's value is V*
    _, Q_star = value_iteration(mdp)
    V_pi, Q_pi = policy_evaluation(mdp, greedy_policy(Q_star))
    np.testing.assert_allclose(V_pi, chain_optimal_values(), atol=1e-6)
    np.testing.assert_allclose(Q_pi, Q_star, atol=1e-6)


def test_chain_policy_evaluation_stochastic_policy():
    """Half right, half stay in every state: V solves a small triangular system by hand."""
    g = GAMMA
    pi = np.full((5, 2), 0.5)
    V, _ = policy_evaluation(chain_mdp(), pi)
    # state 4: 1/(1-g). state s < 4: V_s = r_s + g (p_stay V_s + p_move V_{s+1})
    V4 = 1 / (1 - g)
    V3 = g * 0.5 * V4 / (1 - 0.5 * g)
    V2 = (2 + g * 0.5 * V3) / (1 - 0.5 * g)
    stay1 = 0.5 + 0.5 * SLIP  # state 1: stays unless "right" succeeds
    V1 = g * (1 - stay1) * V2 / (1 - g * stay1)
    V0 = g * 0.5 * V1 / (1 - 0.5 * g)
    np.testing.assert_allclose(V, [V0, V1, V2, V3, V4], atol=1e-6)
    np.testing.assert_allclose(V, exact_value_stochastic(chain_mdp(), pi), atol=1e-9)


def exact_value_stochastic(mdp: TabularMDP, pi: np.ndarray) -> np.ndarray:
    S, A = mdp.n_states, mdp.n_actions
    P = np.einsum("sa,sat->st", pi, mdp.T.toarray().reshape(S, A, S))
    return np.linalg.solve(np.eye(S) - mdp.gamma * P, (pi * mdp.reward_sa).sum(axis=1))


@pytest.mark.parametrize("g", [0.5, 0.99])
def test_chain_other_discounts(g):
    mdp = chain_mdp(gamma=g)
    V, Q = value_iteration(mdp, tol=1e-10)
    # staying at 2 (2/(1-g)) beats moving on (2 + g^2/(1-g)) for every g < 1 here
    np.testing.assert_allclose(V, chain_optimal_values(g), rtol=1e-8, atol=1e-6)
    np.testing.assert_array_equal(greedy_policy(Q), [RIGHT, RIGHT, STAY, RIGHT, RIGHT])


def test_greedy_policy_ties_and_time_axis():
    Q = np.array([[1.0, 1.0, 0.0], [0.0, 2.0, 2.0], [-1.0, -3.0, -0.5]])
    np.testing.assert_array_equal(greedy_policy(Q), [0, 1, 2])
    Qt = np.stack([Q, -Q])
    np.testing.assert_array_equal(greedy_policy(Qt), [[0, 1, 2], [2, 0, 1]])


# --------------------------------------------------------------------------- brute force


@pytest.mark.parametrize("seed", range(40))
def test_value_iteration_matches_brute_force(seed):
    rng = np.random.default_rng(seed)
    S, A = int(rng.integers(2, 5)), int(rng.integers(2, 4))
    mdp = random_mdp(rng, S, A, sa_reward=bool(seed % 2))
    values = np.array([exact_value(mdp, np.array(p)) for p in itertools.product(range(A), repeat=S)])
    assert values.shape == (A**S, S)
    best = values.max(axis=0)
    V, Q = value_iteration(mdp)
    np.testing.assert_allclose(V, best, atol=1e-6)
    pi = greedy_policy(Q)
    np.testing.assert_allclose(exact_value(mdp, pi), best, atol=1e-6)
    # policy_evaluation agrees with the dense solve for every policy
    for p, v in zip(itertools.product(range(A), repeat=S), values, strict=True):
        np.testing.assert_allclose(policy_evaluation(mdp, np.array(p))[0], v, atol=1e-9)
    # and Bellman optimality holds for the returned Q
    S_A_S = mdp.T.toarray().reshape(S, A, S)
    np.testing.assert_allclose(Q, mdp.reward_sa + mdp.gamma * S_A_S @ V, atol=1e-6)


@pytest.mark.parametrize("seed", range(10))
def test_policy_evaluation_stochastic_matches_dense(seed):
    rng = np.random.default_rng(100 + seed)
    mdp = random_mdp(rng, 6, 3)
    pi = rng.dirichlet(np.ones(3), size=6)
    V, Q = policy_evaluation(mdp, pi)
    np.testing.assert_allclose(V, exact_value_stochastic(mdp, pi), atol=1e-9)
    np.testing.assert_allclose((pi * Q).sum(axis=1), V, atol=1e-9)


# --------------------------------------------------------------------------- soft value iteration


def naive_soft_vi(mdp: TabularMDP, H: int):
    """Dense finite-horizon soft VI with scipy's logsumexp (imitation's convention)."""
    S, A = mdp.n_states, mdp.n_actions
    T = mdp.T.toarray().reshape(S, A, S)
    g = 1.0 if mdp.gamma is None else mdp.gamma
    R = np.asarray(mdp.reward_sa, dtype=float)
    V = np.zeros((H, S))
    Q = np.zeros((H, S, A))
    Q[H - 1] = R
    V[H - 1] = logsumexp(Q[H - 1], axis=1)
    for t in reversed(range(H - 1)):
        Q[t] = R + g * T @ V[t + 1]
        V[t] = logsumexp(Q[t], axis=1)
    return V, Q, np.exp(Q - V[:, :, None])


@pytest.fixture(scope="module")
def imitation_fixture():
    mdp = TabularMDP.load_npz(DATA / "imitation_hallway.npz")
    pi_ref = np.load(DATA / "imitation_hallway_pi.npy")
    return mdp, pi_ref


def test_soft_vi_matches_imitation(imitation_fixture):
    mdp, pi_ref = imitation_fixture
    assert pi_ref.shape == (12, 124, 5)
    assert mdp.horizon == 12
    res = soft_value_iteration(mdp)
    assert res.pi.shape == pi_ref.shape
    assert res.V.shape == (12, 124)
    assert res.Q.shape == (12, 124, 5)
    assert np.abs(res.pi - pi_ref).max() < 1e-8
    np.testing.assert_allclose(res.V, logsumexp(res.Q, axis=2), rtol=0, atol=1e-10)
    np.testing.assert_allclose(res.pi.sum(axis=2), 1.0, atol=1e-12)
    # convention: V at the horizon is 0, so the last Q is the reward itself
    np.testing.assert_array_equal(res.Q[-1], mdp.reward_sa)
    np.testing.assert_allclose(res.Q[:-1], mdp.reward_sa + (mdp.T @ res.V[1:].T).T.reshape(11, 124, 5), atol=1e-10)


def test_soft_vi_matches_naive_on_fixture(imitation_fixture):
    mdp, _ = imitation_fixture
    V, Q, pi = naive_soft_vi(mdp, 12)
    res = soft_value_iteration(mdp)
    np.testing.assert_allclose(res.V, V, atol=1e-10)
    np.testing.assert_allclose(res.Q, Q, atol=1e-10)
    np.testing.assert_allclose(res.pi, pi, atol=1e-12)


def test_soft_vi_horizon_override_is_the_tail(imitation_fixture):
    """A horizon-5 problem is the last 5 steps of the horizon-12 one."""
    mdp, pi_ref = imitation_fixture
    res = soft_value_iteration(mdp, horizon=5)
    assert res.pi.shape == (5, 124, 5)
    np.testing.assert_allclose(res.pi, pi_ref[7:], atol=1e-8)


def test_soft_vi_keep_q_and_dtype(imitation_fixture):
    mdp, pi_ref = imitation_fixture
    res = soft_value_iteration(mdp, keep_q=False)
    assert res.Q is None
    np.testing.assert_array_equal(res.pi, soft_value_iteration(mdp).pi)
    res32 = soft_value_iteration(mdp, dtype=np.float32)
    assert res32.pi.dtype == np.float32
    assert res32.Q.dtype == np.float32
    np.testing.assert_allclose(res32.pi, pi_ref, atol=1e-6)


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("gamma", [None, 0.7, 1.0])
def test_soft_vi_finite_matches_naive_random(seed, gamma):
    rng = np.random.default_rng(seed)
    mdp = random_mdp(rng, 5, 3, gamma=gamma, horizon=7, sa_reward=bool(seed % 2))
    V, Q, pi = naive_soft_vi(mdp, 7)
    res = soft_value_iteration(mdp)
    np.testing.assert_allclose(res.V, V, atol=1e-10)
    np.testing.assert_allclose(res.Q, Q, atol=1e-10)
    np.testing.assert_allclose(res.pi, pi, atol=1e-12)


@pytest.mark.parametrize("seed", range(6))
def test_soft_vi_discounted_fixed_point(seed):
    rng = np.random.default_rng(seed)
    mdp = random_mdp(rng, 6, 3, gamma=0.8, sa_reward=bool(seed % 2))
    res = soft_value_iteration(mdp, tol=1e-12)
    S, A = 6, 3
    assert res.V.shape == (S,)
    assert res.Q.shape == (S, A)
    assert res.pi.shape == (S, A)
    Q = mdp.reward_sa + 0.8 * (mdp.T.toarray().reshape(S, A, S) @ res.V)
    np.testing.assert_allclose(res.Q, Q, atol=1e-10)
    np.testing.assert_allclose(res.V, logsumexp(Q, axis=1), atol=1e-10)
    np.testing.assert_allclose(res.pi, np.exp(Q - res.V[:, None]), atol=1e-10)
    # a warm start at the fixed point converges at once to the same point
    warm = soft_value_iteration(mdp, tol=1e-12, v0=res.V)
    np.testing.assert_allclose(warm.V, res.V, atol=1e-10)
    # soft values exceed hard values: logsumexp >= max
    V_hard, _ = value_iteration(mdp)
    assert (res.V - V_hard >= -1e-6).all()


def test_soft_vi_discounted_does_not_converge_raises():
    with pytest.raises(RuntimeError, match="did not converge"):
        soft_value_iteration(chain_mdp(), max_iter=3, method="iterate")


@pytest.mark.parametrize("gamma", [0.5, 0.9, 0.99])
def test_soft_vi_newton_reaches_the_fixed_point_of_the_backups(gamma):
    """Soft policy iteration and plain backups find the same fixed point; Newton's has the
    smaller Bellman residual (it is exact up to the LU solve)."""
    rng = np.random.default_rng(3)
    S, A = 40, 3
    T = rng.random((S * A, S)) * (rng.random((S * A, S)) < 0.2)
    T[np.arange(S * A), rng.integers(0, S, S * A)] += 1.0
    T /= T.sum(axis=1, keepdims=True)
    mdp = TabularMDP(sp.csr_matrix(T), rng.normal(size=(S, A)) * 3, np.full(S, 1.0 / S), A, gamma=gamma)
    it = soft_value_iteration(mdp, method="iterate", tol=1e-12)
    nw = soft_value_iteration(mdp, method="newton", tol=1e-12)
    scale = 1.0 / (1.0 - gamma)
    np.testing.assert_allclose(nw.V, it.V, atol=1e-10 * scale)
    np.testing.assert_allclose(nw.pi, it.pi, atol=1e-9)
    Q = mdp.reward_sa + gamma * (T.reshape(S, A, S) @ nw.V)
    np.testing.assert_allclose(nw.V, logsumexp(Q, axis=1), atol=1e-10)
    assert pytest.approx(nw.V, abs=0.0) == soft_value_iteration(mdp, method="auto", tol=1e-12).V
    with pytest.raises(ValueError, match="method must be"):
        soft_value_iteration(mdp, method="anderson")


def test_soft_vi_bad_horizon():
    with pytest.raises(ValueError, match="horizon must be a positive integer"):
        soft_value_iteration(chain_mdp(), horizon=0)
    with pytest.raises(ValueError, match="horizon must be a positive integer"):
        soft_value_iteration(chain_mdp(), horizon=2.5)


# --------------------------------------------------------------------------- visitation


def test_chain_visitation_by_hand():
    """Always right from state 0: state 1 slips with probability 0.2 each step."""
    D = state_visitation(chain_mdp(horizon=6), np.full(5, RIGHT))
    e = np.eye(5)
    expected = np.array(
        [
            e[0],
            e[1],
            0.2 * e[1] + 0.8 * e[2],
            0.04 * e[1] + 0.16 * e[2] + 0.8 * e[3],
            0.008 * e[1] + 0.032 * e[2] + 0.16 * e[3] + 0.8 * e[4],
            0.0016 * e[1] + 0.0064 * e[2] + 0.032 * e[3] + 0.96 * e[4],
        ]
    )
    np.testing.assert_allclose(D, expected, atol=1e-12)


@pytest.mark.parametrize(
    ("start", "policy", "path"),
    [
        (2, [RIGHT] * 5, [2, 3, 4, 4, 4, 4, 4]),
        (0, [RIGHT, STAY, RIGHT, RIGHT, RIGHT], [0, 1, 1, 1, 1, 1, 1]),
        (3, [STAY] * 5, [3] * 7),
        (0, [RIGHT, RIGHT, STAY, RIGHT, RIGHT], None),  # the optimal policy; not one-hot (slip)
    ],
)
def test_chain_visitation_one_hot_paths(start, policy, path):
    mdp = chain_mdp(horizon=7, p0=np.eye(5)[start])
    D = state_visitation(mdp, np.array(policy))
    assert D.shape == (7, 5)
    np.testing.assert_allclose(D.sum(axis=1), 1.0, atol=1e-12)
    if path is not None:
        np.testing.assert_array_equal(D, np.eye(5)[path])
    else:
        # optimal: reaches 2 and stays; P(at 2 by step t) = 1 - 0.2^(t-1) for t >= 1
        t = np.arange(2, 7)
        np.testing.assert_allclose(D[2:, 2], 1 - 0.2 ** (t - 1), atol=1e-12)


def test_p0_override():
    mdp = chain_mdp(horizon=4)
    D = state_visitation(mdp, np.full(5, RIGHT), p0=np.eye(5)[3])
    np.testing.assert_array_equal(D, np.eye(5)[[3, 4, 4, 4]])
    D_h = state_visitation(chain_mdp(), np.full(5, RIGHT), horizon=4, p0=np.eye(5)[3])
    np.testing.assert_array_equal(D_h, D)


@pytest.mark.parametrize("seed", range(6))
def test_finite_visitation_properties(seed):
    rng = np.random.default_rng(seed)
    S, A, H = 6, 3, 9
    mdp = random_mdp(rng, S, A, horizon=H)
    pi = rng.dirichlet(np.ones(A), size=S)
    D = state_visitation(mdp, pi)
    assert D.shape == (H, S)
    np.testing.assert_allclose(D.sum(axis=1), 1.0, atol=1e-12)
    assert D.sum() == pytest.approx(H)
    np.testing.assert_array_equal(D[0], mdp.p0)
    assert (D >= 0).all()
    # against a dense forward pass
    P = np.einsum("sa,sat->st", pi, mdp.T.toarray().reshape(S, A, S))
    d = mdp.p0.copy()
    for t in range(H):
        np.testing.assert_allclose(D[t], d, atol=1e-12)
        d = d @ P
    Dsa = state_action_visitation(mdp, pi)
    assert Dsa.shape == (H, S, A)
    np.testing.assert_allclose(Dsa.sum(axis=2), D, atol=1e-12)
    np.testing.assert_allclose(Dsa, D[:, :, None] * pi[None], atol=1e-12)


@pytest.mark.parametrize("seed", range(6))
def test_policy_forms_are_consistent(seed):
    rng = np.random.default_rng(seed)
    S, A, H = 5, 3, 6
    mdp = random_mdp(rng, S, A, horizon=H)
    # stationary (S, A) and its tiling (H, S, A)
    pi = rng.dirichlet(np.ones(A), size=S)
    D = state_visitation(mdp, pi)
    np.testing.assert_allclose(state_visitation(mdp, np.tile(pi, (H, 1, 1))), D, atol=1e-14)
    np.testing.assert_allclose(state_visitation(mdp, np.tile(pi, (H + 3, 1, 1))), D, atol=1e-14)
    np.testing.assert_allclose(
        state_action_visitation(mdp, np.tile(pi, (H + 3, 1, 1))), state_action_visitation(mdp, pi), atol=1e-14
    )
    # deterministic (S,) ints and their one-hot (S, A)
    det = rng.integers(0, A, S)
    one_hot = np.eye(A)[det]
    np.testing.assert_array_equal(state_visitation(mdp, det), state_visitation(mdp, one_hot))
    np.testing.assert_array_equal(state_action_visitation(mdp, det), state_action_visitation(mdp, one_hot))
    np.testing.assert_array_equal(state_visitation(mdp, det), state_visitation(mdp, np.tile(one_hot, (H, 1, 1))))
    # discounted forms too
    disc = random_mdp(np.random.default_rng(seed), S, A)
    np.testing.assert_allclose(state_visitation(disc, det), state_visitation(disc, one_hot), atol=1e-12)
    np.testing.assert_allclose(policy_evaluation(disc, det)[0], policy_evaluation(disc, one_hot)[0], atol=1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_time_indexed_visitation_matches_dense(seed):
    rng = np.random.default_rng(seed)
    S, A, H = 5, 3, 7
    mdp = random_mdp(rng, S, A, horizon=H)
    pi = rng.dirichlet(np.ones(A), size=(H, S))
    T = mdp.T.toarray().reshape(S, A, S)
    D = state_visitation(mdp, pi)
    d = mdp.p0.copy()
    for t in range(H):
        np.testing.assert_allclose(D[t], d, atol=1e-12)
        d = d @ np.einsum("sa,sat->st", pi[t], T)
    Dsa = state_action_visitation(mdp, pi)
    np.testing.assert_allclose(Dsa, D[:, :, None] * pi, atol=1e-12)
    np.testing.assert_allclose(Dsa.sum(axis=2), D, atol=1e-12)


def test_visitation_of_soft_vi_policy(imitation_fixture):
    mdp, pi_ref = imitation_fixture
    res = soft_value_iteration(mdp)
    D = state_visitation(mdp, res.pi)
    np.testing.assert_allclose(D, state_visitation(mdp, np.ascontiguousarray(pi_ref)), atol=1e-10)
    np.testing.assert_allclose(D.sum(axis=1), 1.0, atol=1e-10)
    np.testing.assert_array_equal(D[0], mdp.p0)


def test_discounted_visitation_by_hand():
    g = GAMMA
    mdp = chain_mdp(p0=np.eye(5)[2])
    D = state_visitation(mdp, np.full(5, RIGHT))
    assert D.shape == (5,)
    np.testing.assert_allclose(D, [0, 0, 1, g, g**2 / (1 - g)], atol=1e-9)
    D = state_visitation(chain_mdp(), np.full(5, STAY))
    np.testing.assert_allclose(D, [1 / (1 - g), 0, 0, 0, 0], atol=1e-9)


@pytest.mark.parametrize("seed", range(6))
def test_discounted_visitation_properties(seed):
    rng = np.random.default_rng(seed)
    S, A, g = 6, 3, 0.85
    mdp = random_mdp(rng, S, A, gamma=g)
    pi = rng.dirichlet(np.ones(A), size=S)
    D = state_visitation(mdp, pi)
    assert D.shape == (S,)
    assert D.sum() == pytest.approx(1 / (1 - g), rel=1e-10)
    P = np.einsum("sa,sat->st", pi, mdp.T.toarray().reshape(S, A, S))
    np.testing.assert_allclose(D, np.linalg.solve(np.eye(S) - g * P.T, mdp.p0), atol=1e-10)
    Dsa = state_action_visitation(mdp, pi)
    assert Dsa.shape == (S, A)
    np.testing.assert_allclose(Dsa.sum(axis=1), D, atol=1e-12)
    # the discounted return is the visitation-weighted reward
    V, _ = policy_evaluation(mdp, pi)
    assert mdp.p0 @ V == pytest.approx((Dsa * mdp.reward_sa).sum(), rel=1e-9)


# --------------------------------------------------------------------------- finite-horizon kernels
# The finite-horizon passes run in preallocated buffers with scipy's CSR kernel called
# directly. Here they are checked against references written independently: dense numpy
# with scipy's logsumexp (1e-12), and the plain sparse expressions they replace (the same
# bits: mIRL*'s expected features, and so the golden table, go through state_visitation).


def sparse_random_mdp(rng: np.random.Generator, S: int, A: int, *, k: int = 4, **kw) -> TabularMDP:
    """A random T with up to ``k`` successors a row (about as sparse as a patroller's)."""
    rows = np.repeat(np.arange(S * A), k)
    cols = rng.integers(0, S, S * A * k)
    T = sp.csr_matrix((rng.random(S * A * k) + 0.05, (rows, cols)), shape=(S * A, S))  # duplicates summed
    T = sp.csr_matrix(T.multiply(1.0 / np.asarray(T.sum(axis=1))))
    sa = kw.pop("sa_reward", True)
    R = 3.0 * rng.normal(size=(S, A) if sa else S)
    return TabularMDP(T, R, rng.dirichlet(np.ones(S)), A, kw.pop("horizon", None), kw.pop("gamma", None))


def plain_soft_vi(mdp: TabularMDP, H: int, dtype=np.float64):
    """The finite-horizon soft backups as plain expressions (a new array a step, the operator)."""
    S, A = mdp.n_states, mdp.n_actions
    g = 1.0 if mdp.gamma is None else float(mdp.gamma)
    R = np.ascontiguousarray(mdp.reward_sa.T)  # R[a, s]
    V, Qs, pi = np.empty((H, S)), np.empty((H, A, S), dtype=dtype), np.empty((H, A, S), dtype=dtype)
    Q = R.copy()
    for t in range(H - 1, -1, -1):
        if t < H - 1:
            Q = (mdp.T_action_major @ V[t + 1]).reshape(A, S)
            if g != 1.0:
                Q = Q * g
            Q = Q + R
        Qs[t] = Q
        m = Q.max(axis=0)
        e = np.exp(Q - m)
        z = e.sum(axis=0)
        V[t] = m + np.log(z)
        pi[t] = e / z
    return V, Qs.transpose(0, 2, 1), pi.transpose(0, 2, 1)


def plain_visitation(mdp: TabularMDP, pi: np.ndarray, H: int, p0: np.ndarray) -> np.ndarray:
    """``D[t + 1] = TT @ (pi[t] * D[t])`` as plain expressions; ``pi`` (S, A) or (>= H, S, A)."""
    TT = mdp.T_action_major_transpose
    D = np.empty((H, mdp.n_states))
    D[0] = p0
    for t in range(H - 1):
        p = pi[t] if pi.ndim == 3 else pi
        D[t + 1] = TT @ (p.T * D[t]).ravel()
    return D


def dense_visitation(mdp: TabularMDP, pi: np.ndarray, H: int, p0: np.ndarray) -> np.ndarray:
    S, A = mdp.n_states, mdp.n_actions
    T = mdp.T.toarray().reshape(S, A, S)
    D = np.empty((H, S))
    D[0] = p0
    for t in range(H - 1):
        p = pi[t] if pi.ndim == 3 else pi
        D[t + 1] = np.einsum("s,sa,sat->t", D[t], p, T)
    return D


#: (S, A, H): a one-state one-action MDP, tiny ones, a horizon of 1 and 2, and ones of
#: patroller sizes.
KERNEL_SIZES = [(1, 1, 4), (2, 3, 1), (2, 3, 2), (7, 2, 9), (40, 5, 30), (300, 5, 25), (800, 5, 12)]


@pytest.fixture(params=[False, True], ids=["private-kernel", "public-operator"])
def kernel_path(request, monkeypatch):
    """Run a test with scipy's private CSR kernel, then with the public operator only."""
    if request.param:
        monkeypatch.setattr(solvers, "_CSR_MATVEC", None)
    elif solvers._CSR_MATVEC is None:
        pytest.skip("this scipy has no private csr_matvec")
    return request.param


@pytest.mark.parametrize(("S", "A", "H"), KERNEL_SIZES)
@pytest.mark.parametrize("gamma", [None, 0.9])
def test_finite_soft_vi_matches_references(kernel_path, S, A, H, gamma):
    rng = np.random.default_rng(1000 * S + A + H)
    for sa in (True, False):
        mdp = sparse_random_mdp(rng, S, A, horizon=H, gamma=gamma, sa_reward=sa)
        res = soft_value_iteration(mdp)
        V, Q, pi = plain_soft_vi(mdp, H)
        for got, want in ((res.V, V), (res.Q, Q), (res.pi, pi)):
            np.testing.assert_array_equal(got, want)  # the same bits as the plain expressions
        if S <= 300:  # an independent dense reference (T[s, a, s'] dense; scipy's logsumexp)
            Vd, Qd, pid = naive_soft_vi(mdp, H)
            np.testing.assert_allclose(res.V, Vd, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(res.Q, Qd, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(res.pi, pid, rtol=0, atol=1e-12)
        lean = soft_value_iteration(mdp, keep_q=False)
        assert lean.Q is None
        np.testing.assert_array_equal(lean.pi, res.pi)
        np.testing.assert_array_equal(lean.V, res.V)


def test_finite_soft_vi_float32_storage_matches_plain(kernel_path):
    mdp = sparse_random_mdp(np.random.default_rng(5), 60, 4, horizon=15)
    res = soft_value_iteration(mdp, dtype=np.float32)
    V, Q, pi = plain_soft_vi(mdp, 15, dtype=np.float32)
    assert res.pi.dtype == res.Q.dtype == np.float32
    for got, want in ((res.V, V), (res.Q, Q), (res.pi, pi)):
        np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize(("S", "A", "H"), KERNEL_SIZES)
def test_finite_visitation_matches_references(kernel_path, S, A, H):
    rng = np.random.default_rng(S + 10 * A + 100 * H)
    mdp = sparse_random_mdp(rng, S, A, horizon=H)
    p0 = rng.dirichlet(np.ones(S))
    policies = {
        "stationary": rng.dirichlet(np.ones(A), size=S),
        "deterministic": rng.integers(0, A, S),
        "time-indexed, [t, s, a] in memory": rng.dirichlet(np.ones(A), size=(H + 2, S)),
        "soft VI's, [t, a, s] in memory": soft_value_iteration(mdp).pi,
        "float32": rng.dirichlet(np.ones(A), size=(H, S)).astype(np.float32),
        "int one-hot": np.eye(A, dtype=np.int64)[rng.integers(0, A, S)],
    }
    for name, pi in policies.items():
        pi_sa = np.eye(A)[pi] if pi.ndim == 1 else pi
        D = state_visitation(mdp, pi, p0=p0)
        assert D.shape == (H, S), name
        np.testing.assert_array_equal(D, plain_visitation(mdp, pi_sa, H, p0), err_msg=name)
        if S <= 300:
            np.testing.assert_allclose(D, dense_visitation(mdp, pi_sa, H, p0), rtol=0, atol=1e-12, err_msg=name)
        Dsa = state_action_visitation(mdp, pi, p0=p0)
        np.testing.assert_array_equal(Dsa, D[:, :, None] * (pi_sa[:H] if pi_sa.ndim == 3 else pi_sa), err_msg=name)


def test_kernel_paths_agree_on_a_patroller_mdp(hallway, monkeypatch):
    """Soft VI and visitation on the hallway, with the private kernel and with the operator."""
    S, A = hallway.patroller.n_poses, hallway.patroller.n_actions
    reward = np.random.default_rng(3).normal(size=(S, A))
    mdp = patroller_mdp(hallway, reward=reward, horizon=40, gamma=None)
    fast = soft_value_iteration(mdp)
    D_fast = state_visitation(mdp, fast.pi)
    monkeypatch.setattr(solvers, "_CSR_MATVEC", None)
    slow = soft_value_iteration(mdp)
    for got, want in zip(fast, slow, strict=True):
        np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(D_fast, state_visitation(mdp, slow.pi))
    np.testing.assert_allclose(D_fast.sum(axis=1), 1.0, atol=1e-12)


@pytest.mark.parametrize("index_dtype", [np.int32, np.int64])
def test_csr_matvec_is_the_operator(kernel_path, index_dtype):
    """``csr_matvec(M)(x, y)`` overwrites ``y`` with ``M @ x``, bit for bit, whatever ``y`` held;
    also for unsorted indices, duplicate entries and empty rows, and into a row of a larger array."""
    rng = np.random.default_rng(11)
    n_row, n_col, nnz = 37, 23, 150
    rows, cols = rng.integers(0, n_row - 3, nnz), rng.integers(0, n_col, nnz)  # the last 3 rows empty
    coo = sp.coo_matrix((rng.normal(size=nnz), (rows, cols)), shape=(n_row, n_col))
    order = np.argsort(rows, kind="stable")  # rows in order, columns within a row not
    indptr = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=n_row))])
    M = sp.csr_matrix((coo.data[order], cols[order], indptr), shape=(n_row, n_col))  # not canonical
    M.indices, M.indptr = M.indices.astype(index_dtype), M.indptr.astype(index_dtype)  # scipy picks int32
    assert not M.has_sorted_indices
    assert M.indices.dtype == index_dtype
    x = rng.normal(size=n_col)
    out = np.full((3, n_row), np.nan)
    solvers.csr_matvec(M)(x, out[1])
    np.testing.assert_array_equal(out[1], M @ x)
    np.testing.assert_allclose(out[1], M.toarray() @ x, rtol=1e-12, atol=1e-12)
    assert np.isnan(out[[0, 2]]).all()
    np.testing.assert_array_equal(out[1, -3:], 0.0)


@pytest.mark.parametrize("offset", [0.0, 5e-6, -5e-6, 1.0999e-5, -1.0999e-5, 1.2e-5, -1.2e-5, np.nan, np.inf, -np.inf])
def test_policy_row_sums_are_checked_as_allclose_would(offset):
    """The check of a policy's row sums decides as ``np.allclose(sums, 1, atol=1e-6)`` does."""
    mdp = chain_mdp(horizon=3)
    pi = np.full((5, 2), 0.5)
    pi[2] = [0.5, 0.5 + offset]
    accepted = bool(np.allclose(pi.sum(axis=1), 1.0, atol=1e-6))
    for form in (pi, np.tile(pi, (3, 1, 1))):
        if accepted:
            assert state_visitation(mdp, form).shape == (3, 5)
        else:
            with pytest.raises(ValueError, match="probability distributions"):
                state_visitation(mdp, form)
    assert accepted == (abs(offset) <= 1.1e-5)


# --------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    ("policy", "match"),
    [
        (np.zeros(6, dtype=int), r"policy has shape \(6,\)"),
        (np.zeros(4, dtype=int), r"policy has shape \(4,\)"),
        (np.full((5, 3), 1 / 3), r"policy has shape \(5, 3\)"),
        (np.full((2, 5), 0.5), r"policy has shape \(2, 5\)"),
        (np.full((5, 2, 1), 0.5), r"policy has shape \(5, 2, 1\)"),
        (np.full((2, 3, 5, 2), 0.5), r"policy has shape \(2, 3, 5, 2\)"),
        (np.zeros(5), "deterministic policy must hold action indices"),  # floats
        (np.array([0, 1, 2, 0, 0]), r"action indices 0\.\.1"),
        (np.array([0, -1, 0, 0, 0]), r"action indices 0\.\.1"),
        (np.full((5, 2), 0.6), "probability distributions"),
        (np.tile([1.5, -0.5], (5, 1)), "probability distributions"),
        (np.full((8, 5, 2), 0.7), "probability distributions"),
        (np.full((3, 5, 2), 0.5), "covers 3 steps; the horizon is 6"),
    ],
)
def test_state_visitation_rejects_bad_policies(policy, match):
    mdp = chain_mdp(horizon=6)
    with pytest.raises(ValueError, match=match):
        state_visitation(mdp, policy)
    with pytest.raises(ValueError, match=match):
        state_action_visitation(mdp, policy)


def test_visitation_other_errors():
    with pytest.raises(ValueError, match=r"p0 has shape \(4,\)"):
        state_visitation(chain_mdp(horizon=3), np.zeros(5, dtype=int), p0=np.full(4, 0.25))
    with pytest.raises(ValueError, match="discounted visitation needs a stationary policy"):
        state_visitation(chain_mdp(), np.full((3, 5, 2), 0.5))


@pytest.mark.parametrize("mdp_kw", [{"horizon": 5, "gamma": None}, {"horizon": 5, "gamma": 1.0}])
def test_discounted_solvers_need_gamma_below_one(mdp_kw):
    mdp = chain_mdp(**mdp_kw)
    with pytest.raises(ValueError, match="needs gamma < 1"):
        value_iteration(mdp)
    with pytest.raises(ValueError, match="needs gamma < 1"):
        policy_evaluation(mdp, np.zeros(5, dtype=int))
    # the finite-horizon solvers accept it
    assert soft_value_iteration(mdp).pi.shape == (5, 5, 2)


def test_policy_evaluation_rejects_time_indexed():
    with pytest.raises(ValueError, match="stationary policy"):
        policy_evaluation(chain_mdp(), np.full((4, 5, 2), 0.5))


# --------------------------------------------------------------------------- extreme rewards

EXTREME = ["1e2", "1e3", "-1e3", "mixed500", "const-1e3"]


def extreme_reward(kind: str, S: int, A: int, *, per_state: bool) -> np.ndarray:
    rng = np.random.default_rng(7)
    shape = (S,) if per_state else (S, A)
    if kind == "mixed500":
        return 500.0 * rng.choice([-1.0, 1.0], size=shape)
    if kind == "const-1e3":
        return np.full(shape, -1e3)
    return float(kind) * (0.5 + rng.random(shape))


def check_soft(res, finite_horizon: bool) -> None:
    for name in ("V", "Q", "pi"):
        arr = getattr(res, name)
        assert np.isfinite(arr).all(), f"{name} has non-finite entries"
    axis = 2 if finite_horizon else 1
    np.testing.assert_allclose(res.pi.sum(axis=axis), 1.0, atol=1e-12)
    assert (res.pi >= 0).all()
    np.testing.assert_allclose(res.V, logsumexp(res.Q, axis=axis), rtol=1e-14, atol=1e-9)


@pytest.mark.parametrize("per_state", [False, True])
@pytest.mark.parametrize("kind", EXTREME)
def test_extreme_rewards_finite_horizon(hallway, kind, per_state):
    S, A = hallway.patroller.n_poses, hallway.patroller.n_actions
    mdp = patroller_mdp(hallway, reward=extreme_reward(kind, S, A, per_state=per_state), horizon=50, gamma=None)
    with warnings.catch_warnings(), np.errstate(over="raise", invalid="raise", divide="raise"):
        warnings.simplefilter("error")
        res = soft_value_iteration(mdp)
        D = state_visitation(mdp, res.pi)
    check_soft(res, True)
    assert res.pi.shape == (50, S, A)
    V, _, pi = naive_soft_vi(mdp, 50)
    np.testing.assert_allclose(res.V, V, rtol=1e-12, atol=1e-8)
    np.testing.assert_allclose(res.pi, pi, atol=1e-9)
    np.testing.assert_allclose(D.sum(axis=1), 1.0, atol=1e-9)


@pytest.mark.parametrize("per_state", [False, True])
@pytest.mark.parametrize("kind", EXTREME)
def test_extreme_rewards_discounted(hallway, kind, per_state):
    S, A = hallway.patroller.n_poses, hallway.patroller.n_actions
    mdp = patroller_mdp(hallway, reward=extreme_reward(kind, S, A, per_state=per_state))
    assert mdp.gamma == 0.95
    with warnings.catch_warnings(), np.errstate(over="raise", invalid="raise", divide="raise"):
        warnings.simplefilter("error")
        res = soft_value_iteration(mdp)
        V_hard, Q_hard = value_iteration(mdp)
        V_pi, _ = policy_evaluation(mdp, greedy_policy(Q_hard))
        D = state_visitation(mdp, res.pi)
    check_soft(res, False)
    assert np.isfinite(V_hard).all()
    assert np.isfinite(Q_hard).all()
    np.testing.assert_allclose(V_pi, V_hard, rtol=1e-9, atol=1e-6)
    # soft >= hard, and the gap is at most log(A) / (1 - gamma)
    assert (res.V - V_hard >= -1e-6).all()
    assert (res.V - V_hard <= np.log(A) / (1 - 0.95) + 1e-6).all()
    assert D.sum() == pytest.approx(1 / (1 - 0.95), rel=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_policy_system_is_the_sparse_products_to_the_bit(seed):
    """``policy_system`` fills a cached pattern; it must give the entries of
    ``I - gamma P_pi`` built by sparse products exactly (the learners' results depend on it)."""
    rng = np.random.default_rng(seed)
    hallway_v1 = world_model(resolve_config(config="hallway-v1"))
    for mdp in (random_mdp(rng, 30, 4), patroller_mdp(hallway_v1)):
        S, A = mdp.n_states, mdp.n_actions
        for _ in range(3):
            pi = rng.dirichlet(np.ones(A), size=S)
            want = (sp.identity(S, format="csc") - 0.95 * systems.policy_matrix(mdp, pi)).tocsc()
            want.sort_indices()
            got = solvers.policy_system(mdp, pi, 0.95)
            assert got.format == "csc"
            np.testing.assert_array_equal(got.indptr, want.indptr)
            np.testing.assert_array_equal(got.indices, want.indices)
            np.testing.assert_array_equal(got.data, want.data)
        V = sp.linalg.spsolve(got, np.ones(S))
        np.testing.assert_allclose(V, 1 / 0.05, rtol=1e-9)  # rows of P sum to one: V = 1 / (1 - gamma)
