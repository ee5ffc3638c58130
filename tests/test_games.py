"""Normal-form games: pure Nash equilibria against brute force, the corridor game, validation."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mirl_env.interaction import STRATEGIES, TABLE1_PAYOFFS
from mirl_learn.learners.games import (
    NormalFormGame,
    best_response_mask,
    corridor_game,
    observed_equilibrium_game,
    pure_nash_equilibria,
    random_game,
)


def brute_force_equilibria(payoffs: np.ndarray) -> set[tuple[int, ...]]:
    """Every pure profile where no player strictly gains by any unilateral deviation."""
    n_players = payoffs.shape[0]
    shape = payoffs.shape[1:]
    found = set()
    for profile in itertools.product(*(range(n) for n in shape)):
        stable = True
        for p in range(n_players):
            for dev in range(shape[p]):
                deviated = (*profile[:p], dev, *profile[p + 1 :])
                if payoffs[(p, *deviated)] > payoffs[(p, *profile)]:
                    stable = False
        if stable:
            found.add(profile)
    return found


def test_corridor_game_has_exactly_the_papers_five_pure_equilibria():
    game = corridor_game()
    assert game.n_players == 2
    assert game.n_strategies == (5, 5)
    assert game.strategy_names == (STRATEGIES, STRATEGIES)
    named = {game.named(p) for p in pure_nash_equilibria(game)}
    assert named == {
        ("sidestep", "sidestep"),
        ("sidestep", "turn_around"),
        ("sidestep", "stop"),
        ("turn_around", "sidestep"),
        ("stop", "sidestep"),
    }
    assert len(pure_nash_equilibria(game)) == 5


def test_corridor_game_wraps_table1_read_only():
    game = corridor_game()
    np.testing.assert_array_equal(game.payoffs, TABLE1_PAYOFFS)
    assert not game.payoffs.flags.writeable


def test_named_and_index_round_trip():
    game = corridor_game()
    for profile in itertools.product(range(5), repeat=2):
        assert game.index(game.named(profile)) == profile
    assert game.index(("turn_around", "sidestep")) == (3, 0)
    assert game.is_equilibrium(game.index(("stop", "sidestep")))
    assert not game.is_equilibrium(game.index(("stop", "stop")))


@pytest.mark.parametrize(
    ("n_players", "sizes", "n_games"),
    [(2, (1, 2, 3, 4, 5), 200), (3, (2, 3, 4), 200), (4, (2, 3), 100)],
)
def test_pure_equilibria_match_brute_force_on_random_integer_games(n_players, sizes, n_games):
    rng = np.random.default_rng(20140505 + n_players)
    n_with_ties = 0
    for _ in range(n_games):
        shape = tuple(int(n) for n in rng.choice(sizes, size=n_players))
        game = random_game(shape, rng, integer=True, high=3)
        assert game.payoffs.shape == (n_players, *shape)
        expected = brute_force_equilibria(game.payoffs)
        got = pure_nash_equilibria(game)
        assert got == sorted(got)
        assert len(set(got)) == len(got)
        assert set(got) == expected, (shape, game.payoffs)
        for profile in itertools.product(*(range(n) for n in shape)):
            assert game.is_equilibrium(profile) == (profile in expected)
        n_with_ties += len(expected) > 1
    assert n_with_ties > 0  # integer payoffs in 0..3 should produce multiple-equilibrium games


@settings(max_examples=100, deadline=None)
@given(
    shape=st.lists(st.integers(1, 3), min_size=1, max_size=4).map(tuple),
    seed=st.integers(0, 2**32 - 1),
    integer=st.booleans(),
)
def test_pure_equilibria_match_brute_force_hypothesis(shape, seed, integer):
    game = random_game(shape, np.random.default_rng(seed), integer=integer, high=2)
    assert set(pure_nash_equilibria(game)) == brute_force_equilibria(game.payoffs)


def test_matching_pennies_has_no_pure_equilibrium():
    a = np.array([[1.0, -1.0], [-1.0, 1.0]])
    game = NormalFormGame(np.stack([a, -a]))
    assert pure_nash_equilibria(game) == []
    assert not best_response_mask(game).any()


def test_constant_payoffs_make_every_profile_an_equilibrium():
    shape = (2, 3, 2)
    game = NormalFormGame(np.full((3, *shape), 7.0))
    expected = list(itertools.product(range(2), range(3), range(2)))
    assert pure_nash_equilibria(game) == expected  # all of them, in lexicographic order


def test_tolerance_treats_near_ties_as_ties():
    a = np.array([[1.0, 1.0 + 1e-14], [0.0, 0.0]])
    game = NormalFormGame(np.stack([a, a]))  # player 1 almost indifferent in row 0
    assert pure_nash_equilibria(game) == [(0, 0), (0, 1)]
    assert pure_nash_equilibria(game, tol=0.0) == [(0, 1)]
    with pytest.raises(ValueError, match="tol"):
        pure_nash_equilibria(game, tol=-1.0)


def test_single_player_game_equilibria_are_its_maxima():
    game = NormalFormGame(np.array([[3.0, 1.0, 3.0, 2.0]]))
    assert pure_nash_equilibria(game) == [(0,), (2,)]


def test_observed_equilibrium_game_on_corridor_profiles():
    game = corridor_game()
    for profile in itertools.product(range(5), repeat=2):
        example = observed_equilibrium_game(game, profile)
        assert example.payoffs.shape == game.payoffs.shape
        assert example.strategy_names == game.strategy_names
        assert pure_nash_equilibria(example) == [profile]
        assert pure_nash_equilibria(example, tol=0.5) == [profile]


def test_observed_equilibrium_game_sole_equilibrium_in_random_shapes():
    rng = np.random.default_rng(7)
    for _ in range(50):
        n_players = int(rng.integers(1, 5))
        shape = tuple(int(n) for n in rng.integers(1, 4, size=n_players))
        profile = tuple(int(rng.integers(n)) for n in shape)
        example = observed_equilibrium_game(random_game(shape, rng), profile)
        assert pure_nash_equilibria(example) == [profile]
        assert brute_force_equilibria(example.payoffs) == {profile}


def test_observed_equilibrium_game_rejects_bad_profiles():
    game = corridor_game()
    with pytest.raises(ValueError, match="outside"):
        observed_equilibrium_game(game, (0, 5))
    with pytest.raises(ValueError, match="2 players"):
        observed_equilibrium_game(game, (0,))


def test_random_game_is_reproducible_and_in_range():
    a = random_game((3, 4), np.random.default_rng(1), high=3)
    b = random_game((3, 4), np.random.default_rng(1), high=3)
    np.testing.assert_array_equal(a.payoffs, b.payoffs)
    assert set(np.unique(a.payoffs)) <= {0.0, 1.0, 2.0, 3.0}
    c = random_game((3, 4), np.random.default_rng(1), integer=False, high=2.0)
    assert ((c.payoffs >= 0) & (c.payoffs < 2)).all()
    with pytest.raises(ValueError, match="n_strategies"):
        random_game((3, 0), np.random.default_rng(1))
    with pytest.raises(TypeError, match="Generator"):
        random_game((3, 4), 1)  # type: ignore[arg-type]


def test_payoffs_are_copied_and_read_only():
    raw = np.zeros((2, 2, 2))
    game = NormalFormGame(raw)
    raw[0, 0, 0] = 9.0
    assert game.payoffs[0, 0, 0] == 0.0
    with pytest.raises(ValueError, match="read-only"):
        game.payoffs[0, 0, 0] = 1.0


def test_wrong_first_axis_length_is_rejected():
    with pytest.raises(ValueError, match=r"shape \(3, 5, 5\)"):
        NormalFormGame(np.zeros((3, 5, 5)))
    with pytest.raises(ValueError, match=r"shape \(5,\)"):
        NormalFormGame(np.zeros(5))
    with pytest.raises(ValueError, match="at least one strategy"):
        NormalFormGame(np.zeros((2, 0, 3)))


def test_nan_payoffs_are_rejected():
    payoffs = np.zeros((2, 2, 2))
    payoffs[1, 0, 1] = np.nan
    with pytest.raises(ValueError, match="finite"):
        NormalFormGame(payoffs)
    payoffs[1, 0, 1] = np.inf
    with pytest.raises(ValueError, match="finite"):
        NormalFormGame(payoffs)


def test_names_of_the_wrong_length_are_rejected():
    with pytest.raises(ValueError, match=r"strategy_names\[1\] has 4 names but player 1 has 5"):
        NormalFormGame(TABLE1_PAYOFFS, strategy_names=(STRATEGIES, STRATEGIES[:4]))
    with pytest.raises(ValueError, match="strategy_names has 1 players"):
        NormalFormGame(TABLE1_PAYOFFS, strategy_names=(STRATEGIES,))
    with pytest.raises(ValueError, match="distinct"):
        NormalFormGame(np.zeros((1, 2)), strategy_names=(("a", "a"),))


def test_names_are_required_for_named_and_index():
    game = NormalFormGame(np.zeros((2, 2, 2)))
    with pytest.raises(ValueError, match="no strategy_names"):
        game.named((0, 0))
    with pytest.raises(ValueError, match="no strategy_names"):
        game.index(("a", "b"))
    with pytest.raises(ValueError, match="unknown strategy 'jump'"):
        corridor_game().index(("sidestep", "jump"))
