"""TabularMDP: validation, the .npz round trip, and the patroller's MDP from the env."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

import mirl_env
from mirl_learn.learners.mdp import TabularMDP, patroller_mdp
from mirl_learn.learners.solvers import greedy_policy, value_iteration

DATA = Path(__file__).resolve().parent / "data"
NPZ_KEYS = {"T_data", "T_indices", "T_indptr", "n_states", "n_actions", "reward", "p0", "horizon", "gamma"}


def small_T() -> sp.csr_matrix:
    """Three states, two actions; row ``s*2 + a``."""
    return sp.csr_matrix(
        np.array(
            [
                [0.0, 1.0, 0.0],  # s0, a0 -> s1
                [1.0, 0.0, 0.0],  # s0, a1 -> s0
                [0.0, 0.5, 0.5],  # s1, a0 -> s1 or s2, evenly
                [0.3, 0.7, 0.0],  # s1, a1 -> s0 (0.3) or s1 (0.7)
                [0.0, 0.0, 1.0],  # s2, a0 -> s2
                [0.0, 0.0, 1.0],  # s2, a1 -> s2
            ]
        )
    )


def small_mdp(**kw) -> TabularMDP:
    args = {"T": small_T(), "reward": np.array([0.0, 1.0, 2.0]), "p0": np.array([1.0, 0.0, 0.0]), "n_actions": 2}
    args.update(kw)
    if "horizon" not in kw and "gamma" not in kw:
        args["gamma"] = 0.9
    return TabularMDP(**args)


@pytest.fixture(scope="module")
def hallway():
    return mirl_env.world_model(mirl_env.load_config("hallway-v0"))


# --------------------------------------------------------------------------- construction


def test_valid_mdp_is_normalised():
    mdp = small_mdp(T=small_T().tocoo(), reward=[0, 1, 2], p0=[1, 0, 0])
    assert mdp.T.format == "csr"
    assert mdp.T.dtype == np.float64
    assert mdp.reward.dtype == np.float64
    assert mdp.p0.dtype == np.float64
    assert mdp.n_states == 3
    assert mdp.n_actions == 2
    np.testing.assert_array_equal(mdp.T.toarray(), small_T().toarray())


def test_reward_sa_broadcasts_state_reward():
    mdp = small_mdp()
    assert mdp.reward_sa.shape == (3, 2)
    np.testing.assert_array_equal(mdp.reward_sa, [[0, 0], [1, 1], [2, 2]])
    R = np.arange(6.0).reshape(3, 2)
    np.testing.assert_array_equal(small_mdp(reward=R).reward_sa, R)


def test_with_reward_keeps_dynamics():
    mdp = small_mdp(horizon=4, gamma=0.5)
    value_iteration(mdp)  # fill any cache of T before deriving
    new = mdp.with_reward([5.0, 6.0, 7.0])
    np.testing.assert_array_equal(new.reward, [5, 6, 7])
    np.testing.assert_array_equal(mdp.reward, [0, 1, 2])
    assert (new.horizon, new.gamma, new.n_actions) == (4, 0.5, 2)
    np.testing.assert_array_equal(new.p0, mdp.p0)
    np.testing.assert_array_equal(new.T.toarray(), mdp.T.toarray())
    fresh = TabularMDP(small_T(), np.array([5.0, 6.0, 7.0]), mdp.p0, 2, 4, 0.5)
    np.testing.assert_allclose(value_iteration(new)[1], value_iteration(fresh)[1], atol=1e-12)
    with pytest.raises(ValueError, match="reward has shape"):
        mdp.with_reward([1.0, 2.0])
    with pytest.raises(ValueError, match="non-finite"):
        mdp.with_reward([1.0, np.nan, 2.0])


def test_horizon_with_gamma_one_is_valid():
    mdp = small_mdp(horizon=3, gamma=1.0)
    assert mdp.horizon == 3
    assert mdp.gamma == 1.0


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        # T with rows != S*A: 5 rows for 3 states and 2 actions
        ({"T": sp.csr_matrix(np.eye(3)[[0, 1, 2, 0, 1]])}, r"T has shape \(5, 3\).*\(6, 3\)"),
        # T with 3 rows for 3 states and 2 actions
        ({"T": sp.csr_matrix(np.eye(3))}, r"\(S\*A, S\) = \(6, 3\)"),
        # a dense array for T
        ({"T": small_T().toarray()}, r"scipy\.sparse.*ndarray"),
        ({"n_actions": 0}, "n_actions must be at least 1"),
        ({"reward": np.zeros(4)}, re.escape("reward has shape (4,)")),
        ({"reward": np.zeros((3, 3))}, re.escape("reward has shape (3, 3)")),
        ({"reward": np.zeros((2, 3))}, re.escape("reward has shape (2, 3); expected (S,) = (3,) or (S, A) = (3, 2)")),
        ({"reward": [0.0, np.nan, 0.0]}, "reward has non-finite"),
        ({"reward": [0.0, np.inf, 0.0]}, "reward has non-finite"),
        ({"p0": [0.5, 0.5]}, re.escape("p0 has shape (2,)")),
        ({"p0": [0.5, 0.5, 0.5, 0.5]}, re.escape("p0 has shape (4,)")),
        ({"p0": [0.5, 0.2, 0.2]}, "p0 must be a distribution.*sums to 0.9"),
        ({"p0": [1.5, -0.5, 0.0]}, "p0 must be a distribution"),
        ({"horizon": 0}, "horizon must be a positive integer.*got 0"),
        ({"horizon": -3}, "horizon must be a positive integer.*got -3"),
        ({"horizon": 2.5}, "horizon must be a positive integer.*got 2.5"),
        ({"gamma": 1.5}, r"gamma must be in \(0, 1\], got 1.5"),
        ({"gamma": 0.0}, r"gamma must be in \(0, 1\], got 0.0"),
        ({"gamma": -0.5}, r"gamma must be in \(0, 1\]"),
        ({"horizon": 5, "gamma": 1.5}, r"gamma must be in \(0, 1\]"),
        ({"horizon": None, "gamma": None}, "needs a horizon, or a discount gamma < 1"),
        ({"horizon": None, "gamma": 1.0}, "needs a horizon, or a discount gamma < 1"),
    ],
)
def test_invalid_mdp_raises(kw, match):
    with pytest.raises(ValueError, match=match):
        small_mdp(**kw)


def test_rows_not_summing_to_one_name_the_row():
    T = small_T().toarray()
    T[3] = [0.3, 0.5, 0.0]  # s1, a1 sums to 0.8
    T[5] = [0.0, 0.0, 2.0]  # s2, a1 sums to 2
    with pytest.raises(ValueError, match=r"2 do not, e\.g\. row 3 \(state 1, action 1\) sums to 0\.8"):
        small_mdp(T=sp.csr_matrix(T))


def test_all_zero_row_is_rejected():
    T = small_T().toarray()
    T[4] = 0.0  # s2, a0 leads nowhere
    with pytest.raises(ValueError, match=r"row 4 \(state 2, action 0\) sums to 0"):
        small_mdp(T=sp.csr_matrix(T))


def test_negative_entries_are_rejected():
    T = small_T().toarray()
    T[2] = [-0.5, 1.0, 0.5]  # sums to one, but with a negative probability
    with pytest.raises(ValueError, match=r"negative entry -0\.5"):
        small_mdp(T=sp.csr_matrix(T))


def test_non_finite_transitions_are_rejected():
    T = small_T().toarray()
    T[2] = [np.nan, 0.5, 0.5]
    with pytest.raises(ValueError, match="T has non-finite"):
        small_mdp(T=sp.csr_matrix(T))


def test_row_tolerance_accepts_rounding():
    T = small_T().toarray()
    T[2] = [0.0, 0.5 + 1e-12, 0.5]
    small_mdp(T=sp.csr_matrix(T))  # within 1e-8: accepted


# --------------------------------------------------------------------------- npz round trip


@pytest.mark.parametrize(
    ("horizon", "gamma"),
    [(None, 0.9), (7, None), (7, 0.5), (7, 1.0)],
)
@pytest.mark.parametrize("sa_reward", [False, True])
def test_npz_round_trip(tmp_path, horizon, gamma, sa_reward):
    reward = np.array([[0.25, -1.0], [3.5, 2.0], [1e-9, -7.0]]) if sa_reward else np.array([0.25, -3.5, 1e6])
    mdp = TabularMDP(small_T(), reward, np.array([0.2, 0.3, 0.5]), 2, horizon, gamma)
    path = tmp_path / "mdp.npz"
    assert mdp.save_npz(path) == path
    back = TabularMDP.load_npz(path)
    np.testing.assert_array_equal(back.T.toarray(), mdp.T.toarray())
    np.testing.assert_array_equal(back.reward, mdp.reward)
    assert back.reward.shape == mdp.reward.shape
    np.testing.assert_array_equal(back.p0, mdp.p0)
    assert back.n_actions == 2
    assert back.n_states == 3
    assert back.horizon == horizon
    assert back.gamma == gamma
    assert (back.horizon is None) == (horizon is None)
    assert (back.gamma is None) == (gamma is None)
    with np.load(path, allow_pickle=False) as z:
        assert set(z.files) == NPZ_KEYS
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mdp.npz"]


def test_npz_save_overwrites_and_accepts_str(tmp_path):
    path = tmp_path / "sub" / "m.npz"
    small_mdp(reward=[1.0, 2.0, 3.0]).save_npz(str(path))
    small_mdp(reward=[4.0, 5.0, 6.0]).save_npz(str(path))
    np.testing.assert_array_equal(TabularMDP.load_npz(str(path)).reward, [4, 5, 6])
    assert [p.name for p in path.parent.iterdir()] == ["m.npz"]


def test_npz_round_trip_of_patroller_mdp(tmp_path, hallway):
    mdp = patroller_mdp(hallway)
    back = TabularMDP.load_npz(mdp.save_npz(tmp_path / "h.npz"))
    assert (back.T != mdp.T).nnz == 0
    np.testing.assert_array_equal(back.reward, mdp.reward)
    assert back.gamma == mdp.gamma
    assert back.horizon is None


@pytest.mark.parametrize("drop", [["gamma"], ["T_data", "p0"], sorted(NPZ_KEYS)])
def test_npz_missing_keys(tmp_path, drop):
    path = tmp_path / "m.npz"
    small_mdp().save_npz(path)
    with np.load(path) as z:
        kept = {k: z[k] for k in z.files if k not in drop}
    bad = tmp_path / "bad.npz"
    np.savez(bad, **(kept or {"other": np.zeros(1)}))
    with pytest.raises(ValueError, match="missing keys") as info:
        TabularMDP.load_npz(bad)
    for k in drop:
        assert repr(k) in str(info.value)
    for k in NPZ_KEYS - set(drop):
        assert repr(k) not in str(info.value)


def test_fixture_is_the_hallway_patroller(hallway):
    mdp = TabularMDP.load_npz(DATA / "imitation_hallway.npz")
    assert (mdp.T != hallway.T).nnz == 0
    assert mdp.horizon == 12
    assert mdp.gamma is None
    assert mdp.reward.shape == (hallway.patroller.n_poses,)


# --------------------------------------------------------------------------- patroller_mdp


def test_patroller_mdp_uses_env_tables(hallway):
    mdp = patroller_mdp(hallway)
    assert mdp.T.shape == hallway.T.shape
    assert (mdp.T != hallway.T).nnz == 0
    np.testing.assert_array_equal(mdp.T.toarray(), hallway.T.toarray())
    np.testing.assert_array_equal(mdp.reward, hallway.reward(0))
    assert mdp.n_actions == hallway.patroller.n_actions
    assert mdp.n_states == hallway.patroller.n_poses
    assert mdp.gamma == hallway.config.patrollers.discount == 0.95
    assert mdp.horizon is None


def test_patroller_mdp_p0_uniform_over_start_poses(hallway):
    p0 = patroller_mdp(hallway).p0
    start = hallway.patrol_start_poses
    assert len(start) > 0
    np.testing.assert_allclose(p0[start], 1.0 / len(start))
    others = np.setdiff1d(np.arange(len(p0)), start)
    assert (p0[others] == 0).all()
    assert p0.sum() == pytest.approx(1.0)


def test_patroller_mdp_greedy_policy_is_true_policy(hallway):
    for n in range(len(hallway.true_weights)):
        mdp = patroller_mdp(hallway, n)
        _, Q = value_iteration(mdp)
        np.testing.assert_array_equal(greedy_policy(Q), hallway.true_policy[n])
        np.testing.assert_array_equal(mdp.reward, hallway.reward(n))


def test_patroller_mdp_overrides(hallway):
    S = hallway.patroller.n_poses
    reward = np.linspace(-1, 1, S)
    p0 = np.zeros(S)
    p0[3] = 1.0
    mdp = patroller_mdp(hallway, reward=reward, horizon=20, p0=p0)
    assert mdp.horizon == 20
    assert mdp.gamma is None  # a horizon given: no default discount
    np.testing.assert_array_equal(mdp.reward, reward)
    np.testing.assert_array_equal(mdp.p0, p0)
    assert patroller_mdp(hallway, horizon=20, gamma=0.5).gamma == 0.5
    assert patroller_mdp(hallway, gamma=0.5).gamma == 0.5
    with pytest.raises(ValueError, match="reward has shape"):
        patroller_mdp(hallway, reward=np.zeros(S + 1))
