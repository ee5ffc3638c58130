"""The solvers' fast paths give the plain expressions' bits: a deterministic policy's
evaluation gathered from T's rows, the visitation of many deterministic policies in one
pass, and the objective's screen evaluated in one batch. The learners' results (and the
golden tables) depend on every bit of these."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from mirl_env.world import resolve_config, world_model
from mirl_learn.learners import search, solvers, systems
from mirl_learn.learners.mdp import TabularMDP, patroller_mdp
from mirl_learn.learners.objective import StarObjective
from mirl_learn.learners.observations import watch_from_start
from mirl_learn.learners.sphere import sphere_points


def sparse_random_mdp(rng: np.random.Generator, S: int, A: int) -> TabularMDP:
    """Random transitions with most entries zero, some rows with a self-transition, some
    without, and explicit zeros stored in T (which the sparse product drops)."""
    T = rng.random((S * A, S)) * (rng.random((S * A, S)) < 0.15)
    T[np.arange(S * A), rng.integers(0, S, S * A)] += 0.5  # every row somewhere to go
    T /= T.sum(axis=1, keepdims=True)
    r, c = np.nonzero(T)
    zr, zc = np.nonzero(T == 0)
    pick = rng.random(len(zr)) < 0.05  # explicit zeros: entries stored with the value 0
    rows, cols = np.concatenate([r, zr[pick]]), np.concatenate([c, zc[pick]])
    M = sp.coo_matrix((np.concatenate([T[r, c], np.zeros(pick.sum())]), (rows, cols)), shape=T.shape).tocsr()
    assert (M.data == 0).any()
    return TabularMDP(M, rng.normal(size=(S, A)), np.full(S, 1.0 / S), A, None, 0.93)


def mdps() -> list[TabularMDP]:
    rng = np.random.default_rng(7)
    out = [sparse_random_mdp(rng, 40, 3), sparse_random_mdp(rng, 25, 5)]
    for config in ("hallway-v2", "hallway-v1-misspecified", "office-v2"):
        model = world_model(resolve_config(config=config))
        out.append(patroller_mdp(model).with_reward(model.phi @ rng.normal(size=model.phi.shape[2])))
    return out


@pytest.fixture(scope="module")
def all_mdps() -> list[TabularMDP]:
    return mdps()


def test_deterministic_system_is_the_sparse_expression_to_the_bit(all_mdps):
    rng = np.random.default_rng(0)
    for mdp in all_mdps:
        S, A, g = mdp.n_states, mdp.n_actions, mdp.gamma
        for _ in range(10):
            pi = rng.integers(0, A, S)
            one_hot = np.eye(A)[pi]
            want = (sp.identity(S, format="csc") - g * systems.policy_matrix(mdp, one_hot)).tocsc()
            data, indices, indptr = systems.deterministic_system(mdp, pi, g)
            np.testing.assert_array_equal(indptr, want.indptr)
            np.testing.assert_array_equal(indices, want.indices)
            np.testing.assert_array_equal(data, want.data)
            assert not (data == 0).any()


def test_policy_evaluation_of_actions_is_that_of_the_one_hot_policy(all_mdps):
    """The gathered system and the direct SuperLU call against spsolve on the sparse
    expression: the same V and Q bits."""
    rng = np.random.default_rng(1)
    for mdp in all_mdps:
        S, A = mdp.n_states, mdp.n_actions
        for _ in range(5):
            pi = rng.integers(0, A, S)
            one_hot = np.eye(A)[pi]
            V, Q = solvers.policy_evaluation(mdp, pi)
            V1, Q1 = solvers.policy_evaluation(mdp, one_hot)  # the sparse expression and spsolve
            np.testing.assert_array_equal(V, V1)
            np.testing.assert_array_equal(Q, Q1)


def test_fallbacks_without_scipys_private_kernels_agree(all_mdps, monkeypatch):
    mdp = all_mdps[2]
    pi = np.random.default_rng(2).integers(0, mdp.n_actions, mdp.n_states)
    fast = solvers.policy_evaluation(mdp, pi)
    monkeypatch.setattr(systems, "_ROW_INDEX", None)
    monkeypatch.setattr(systems, "_GSSV", None)
    slow = solvers.policy_evaluation(mdp, pi)
    np.testing.assert_array_equal(fast[0], slow[0])
    np.testing.assert_array_equal(fast[1], slow[1])


def test_csc_solve_of_a_singular_matrix_is_nan_like_spsolve():
    M = sp.csc_matrix(np.array([[1.0, 1.0], [1.0, 1.0]]))
    x = systems.csc_solve(M.data, M.indices.astype(np.intc), M.indptr.astype(np.intc), np.ones(2))
    with pytest.warns(spla.MatrixRankWarning):
        want = spla.spsolve(M, np.ones(2))
    assert np.isnan(x).all()
    assert np.isnan(want).all()


@pytest.mark.parametrize("horizon", [1, 2, 40, 700])
def test_deterministic_visitation_is_state_visitation_to_the_bit(all_mdps, horizon):
    rng = np.random.default_rng(horizon)
    for mdp in all_mdps:
        S, A = mdp.n_states, mdp.n_actions
        pis = rng.integers(0, A, (4, S))
        p0 = rng.dirichlet(np.ones(S)) if S < 50 else np.eye(S)[rng.integers(S)]
        D = solvers.deterministic_visitation(mdp, pis, horizon=horizon, p0=p0)
        mu = solvers.deterministic_visitation(mdp, pis, horizon=horizon, p0=p0, total=True)
        assert D.shape == (horizon, 4, S)
        assert mu.shape == (4, S)
        for b in range(4):
            want = solvers.state_visitation(mdp, pis[b], horizon=horizon, p0=p0)
            np.testing.assert_array_equal(D[:, b], want)
            np.testing.assert_array_equal(mu[b], want.sum(axis=0))


def test_deterministic_visitation_rejects_bad_input(all_mdps):
    mdp = all_mdps[0]
    S, A = mdp.n_states, mdp.n_actions
    with pytest.raises(ValueError, match="action indices"):
        solvers.deterministic_visitation(mdp, np.full((2, S), A), horizon=3, p0=np.eye(S)[0])
    with pytest.raises(ValueError, match="p0"):
        solvers.deterministic_visitation(mdp, np.zeros((2, S), dtype=int), horizon=3, p0=np.ones(3))
    with pytest.raises(ValueError, match="horizon"):
        solvers.deterministic_visitation(mdp, np.zeros((2, S), dtype=int), horizon=0, p0=np.eye(S)[0])


@pytest.mark.parametrize(("config", "obs", "steps", "seed"), [("hallway-v2", 0.14, 50, 3), ("office-v2", 1.0, 60, 4)])
def test_the_screen_in_one_batch_is_the_screen_one_at_a_time(config, obs, steps, seed):
    """``StarObjective.many`` (the screen's path) against fresh objectives called point by
    point: the same values, the same warm-start chain, the same screened point."""
    model = world_model(resolve_config(config=config))
    watched = watch_from_start(model, obs, steps, seed)
    K = model.phi.shape[2]
    points = sphere_points(K, 24, seed)
    x0 = np.eye(K)[0]
    xs = np.vstack([x0, np.zeros(K), points])  # the origin scores 1e12 on both paths
    for n in range(watched.n_patrollers):
        batch, single = StarObjective(model, watched, n), StarObjective(model, watched, n)
        values = batch.many(xs)
        np.testing.assert_array_equal(values, np.array([single(x) for x in xs]))
        np.testing.assert_array_equal(batch.patroller.pi, single.patroller.pi)
        one_by_one = StarObjective(model, watched, n)
        got = search.screen(StarObjective(model, watched, n), x0, points)
        want = search.screen(lambda x, f=one_by_one: f(x), x0, points)  # a plain callable: no ``many``
        np.testing.assert_array_equal(got[0], want[0])
        assert got[1] == want[1]
