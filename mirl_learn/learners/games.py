"""Finite normal-form games and their pure Nash equilibria.

When two patrollers meet head-on in a corridor they play the small game of the paper's
Table 1 (Bogert & Doshi 2014) and follow one of its pure Nash equilibria. The learner L
needs only *pure* profiles: every interaction behaviour the paper considers is a pure
profile. The paper has L, when it saw an interaction, "construct an example game whose sole
equilibrium is the observed one"; the learners skip that detour and take the observed
profile itself as the only candidate (:func:`mirl_learn.learners.mirl.candidate_equilibria`).
:func:`observed_equilibrium_game` builds such a game for readers who want it; no learner
calls it.

A game with ``N`` players, player ``p`` having ``n_p`` strategies, is held as one array
``payoffs[player, a_0, ..., a_{N-1}]`` of shape ``(N, n_0, ..., n_{N-1})``: the payoff
to ``player`` when every player ``p`` plays strategy ``a_p``. Pure equilibria are found
by vectorised best responses (:func:`pure_nash_equilibria`), with no Python loop over
profiles.

Mixed equilibria are out of scope: for mixed equilibria of two-player games use a
maintained library such as ``nashpy`` (support enumeration, Lemke-Howson) or
``pygambit``; mirl only needs pure profiles.

The corridor game's numbers live once, in :data:`mirl_env.interaction.TABLE1_PAYOFFS`;
:func:`corridor_game` wraps them rather than copying them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from mirl_env.interaction import STRATEGIES, TABLE1_PAYOFFS

if TYPE_CHECKING:
    from mirl_learn.learners.observations import Observations

__all__ = [
    "DEFAULT_TOL",
    "NormalFormGame",
    "best_response_mask",
    "candidate_equilibria",
    "corridor_game",
    "observed_equilibrium_game",
    "pure_nash_equilibria",
    "random_game",
]

#: Default absolute tolerance when comparing a payoff with a best-response payoff: a
#: strategy within ``tol`` of the best reply counts as a best reply (ties are equilibria).
DEFAULT_TOL: float = 1e-12


@dataclass(frozen=True, eq=False)
class NormalFormGame:
    """A finite ``N``-player game in normal (strategic) form.

    Attributes:
        payoffs: ``payoffs[player, a_0, ..., a_{N-1}]``, float64 of shape
            ``(N, n_0, ..., n_{N-1})``: the payoff to ``player`` under the pure profile
            ``(a_0, ..., a_{N-1})``. Stored as a read-only copy; all values finite.
        strategy_names: optional ``strategy_names[player][a]``, the name of strategy
            ``a`` of ``player``; one tuple of ``n_p`` distinct strings per player.

    Instances compare and hash by identity (``eq=False``) since the payoffs are an array.
    """

    payoffs: npt.NDArray[np.float64]
    strategy_names: tuple[tuple[str, ...], ...] | None = None

    def __post_init__(self) -> None:
        payoffs = np.array(self.payoffs, dtype=np.float64, copy=True)
        if payoffs.ndim < 2:
            raise ValueError(
                f"payoffs must have shape (N, n_0, ..., n_{{N-1}}) with N >= 1 players, got shape {payoffs.shape}"
            )
        n_players = payoffs.shape[0]
        if payoffs.ndim != n_players + 1:
            raise ValueError(
                f"payoffs of shape {payoffs.shape} have first axis {n_players} (players) but "
                f"{payoffs.ndim - 1} strategy axes; shape must be (N, n_0, ..., n_{{N-1}}) "
                f"with ndim N+1 = {n_players + 1}"
            )
        if any(n < 1 for n in payoffs.shape[1:]):
            raise ValueError(f"every player needs at least one strategy, got payoffs of shape {payoffs.shape}")
        if not np.isfinite(payoffs).all():
            bad = int(np.size(payoffs) - np.count_nonzero(np.isfinite(payoffs)))
            raise ValueError(f"payoffs of shape {payoffs.shape} must be finite, found {bad} NaN/inf value(s)")
        payoffs.setflags(write=False)
        object.__setattr__(self, "payoffs", payoffs)

        if self.strategy_names is not None:
            names = tuple(tuple(player_names) for player_names in self.strategy_names)
            n_strategies = payoffs.shape[1:]
            if len(names) != n_players:
                raise ValueError(
                    f"strategy_names has {len(names)} players but payoffs of shape {payoffs.shape} have {n_players}"
                )
            for p, (player_names, n) in enumerate(zip(names, n_strategies, strict=True)):
                if len(player_names) != n:
                    raise ValueError(
                        f"strategy_names[{p}] has {len(player_names)} names but player {p} has {n} strategies "
                        f"(payoffs shape {payoffs.shape})"
                    )
                if not all(isinstance(s, str) for s in player_names):
                    raise ValueError(f"strategy_names[{p}] must be strings, got {player_names!r}")
                if len(set(player_names)) != len(player_names):
                    raise ValueError(f"strategy_names[{p}] must be distinct, got {player_names!r}")
            object.__setattr__(self, "strategy_names", names)

    @property
    def n_players(self) -> int:
        """Number of players ``N`` (the first axis of ``payoffs``)."""
        return int(self.payoffs.shape[0])

    @property
    def n_strategies(self) -> tuple[int, ...]:
        """``(n_0, ..., n_{N-1})``: the number of pure strategies of each player."""
        return tuple(int(n) for n in self.payoffs.shape[1:])

    def _check_profile(self, profile: Sequence[int]) -> tuple[int, ...]:
        prof = tuple(int(a) for a in profile)
        if len(prof) != self.n_players:
            raise ValueError(
                f"profile {tuple(profile)!r} has {len(prof)} entries, the game has {self.n_players} players"
            )
        for p, (a, n) in enumerate(zip(prof, self.n_strategies, strict=True)):
            if not 0 <= a < n:
                raise ValueError(f"profile {prof!r}: strategy {a} of player {p} is outside 0..{n - 1}")
        return prof

    def is_equilibrium(self, profile: Sequence[int], *, tol: float = DEFAULT_TOL) -> bool:
        """Whether the pure ``profile`` ``(a_0, ..., a_{N-1})`` is a pure Nash equilibrium.

        It is when no player gains more than ``tol`` by a unilateral deviation.
        """
        prof = self._check_profile(profile)
        for p in range(self.n_players):
            # payoffs[p, a_0, .., :, .., a_{N-1}]: player p's payoffs over its own strategies
            own_line: tuple[int | slice, ...] = (p, *prof[:p], slice(None), *prof[p + 1 :])
            line = self.payoffs[own_line]
            if self.payoffs[(p, *prof)] < line.max() - tol:
                return False
        return True

    def named(self, profile: Sequence[int]) -> tuple[str, ...]:
        """The strategy names of the pure ``profile`` (requires ``strategy_names``)."""
        if self.strategy_names is None:
            raise ValueError("this game has no strategy_names")
        prof = self._check_profile(profile)
        return tuple(self.strategy_names[p][a] for p, a in enumerate(prof))

    def index(self, names: Sequence[str]) -> tuple[int, ...]:
        """The pure profile (strategy indices) named by ``names``, one name per player."""
        if self.strategy_names is None:
            raise ValueError("this game has no strategy_names")
        if isinstance(names, str) or len(names) != self.n_players:
            raise ValueError(f"names {names!r} must give one strategy name for each of the {self.n_players} players")
        out: list[int] = []
        for p, name in enumerate(names):
            player_names = self.strategy_names[p]
            if name not in player_names:
                raise ValueError(f"unknown strategy {name!r} for player {p}; strategies: {', '.join(player_names)}")
            out.append(player_names.index(name))
        return tuple(out)


def best_response_mask(game: NormalFormGame, *, tol: float = DEFAULT_TOL) -> npt.NDArray[np.bool_]:
    """``mask[a_0, ..., a_{N-1}]``: True where the pure profile is a Nash equilibrium.

    For each player ``p``, ``payoffs[p]`` is compared against its maximum over axis ``p``
    (player ``p``'s own strategy), broadcast back; a profile is an equilibrium where every
    player is within ``tol`` of that maximum. Shape ``(n_0, ..., n_{N-1})``.
    """
    if not (np.isfinite(tol) and tol >= 0):
        raise ValueError(f"tol must be a finite non-negative number, got {tol}")
    mask = np.ones(game.n_strategies, dtype=bool)
    for p in range(game.n_players):  # a loop over players, never over profiles
        own = game.payoffs[p]
        mask &= own >= own.max(axis=p, keepdims=True) - tol
    return mask


def pure_nash_equilibria(game: NormalFormGame, *, tol: float = DEFAULT_TOL) -> list[tuple[int, ...]]:
    """All pure Nash equilibria of ``game``, as profiles ``(a_0, ..., a_{N-1})``.

    A strategy within ``tol`` (absolute) of a player's best reply counts as a best
    reply, so ties give several equilibria. Returned sorted lexicographically; empty
    when the game has no pure equilibrium (e.g. matching pennies).
    """
    mask = best_response_mask(game, tol=tol)
    # argwhere lists indices in C order, which is lexicographic order of the profiles
    return [tuple(int(a) for a in row) for row in np.argwhere(mask)]


def corridor_game() -> NormalFormGame:
    """The corridor game of the paper's Table 1, with strategy names for both players.

    ``payoffs[player, i, j]`` with player 0 the row player (patroller I) and player 1 the
    column player (J), strategies :data:`mirl_env.interaction.STRATEGIES`. Its pure
    equilibria are (SS, SS), (SS, TA), (SS, Stop), (TA, SS) and (Stop, SS).
    """
    return NormalFormGame(TABLE1_PAYOFFS, strategy_names=(tuple(STRATEGIES), tuple(STRATEGIES)))


def observed_equilibrium_game(game: NormalFormGame, profile: Sequence[int]) -> NormalFormGame:
    """A game of ``game``'s shape (and names) whose sole pure equilibrium is ``profile``.

    Construction: ``payoffs[p, a_0, ..., a_{N-1}] = 1`` if ``a_p == profile[p]`` else 0,
    i.e. each player's observed strategy strictly dominates its others (whenever it has
    others). ``profile`` is then the unique pure (indeed unique Nash) equilibrium: at any
    other profile some player ``p`` with ``a_p != profile[p]`` gains 1 by switching.

    Giving 1 only *at* the profile and 0 elsewhere would not do: with two or more
    players, a profile differing from ``profile`` in two coordinates would also be an
    equilibrium (no unilateral deviation reaches the 1).
    """
    prof = game._check_profile(profile)
    payoffs = np.zeros((game.n_players, *game.n_strategies), dtype=np.float64)
    for p, a in enumerate(prof):
        index: list[slice | int] = [slice(None)] * game.n_players
        index[p] = a
        payoffs[(p, *index)] = 1.0
    return NormalFormGame(payoffs, strategy_names=game.strategy_names)


def random_game(
    n_strategies: Sequence[int],
    rng: np.random.Generator,
    *,
    integer: bool = True,
    high: float = 5,
) -> NormalFormGame:
    """A random game with ``n_strategies[p]`` strategies for player ``p`` (for tests).

    Payoffs have shape ``(N, n_0, ..., n_{N-1})`` with ``N = len(n_strategies)``. With
    ``integer`` they are drawn uniformly from the integers ``0..high`` (inclusive), so ties
    and hence multiple equilibria are common; otherwise uniformly from ``[0, high)``.
    """
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    shape = tuple(int(n) for n in n_strategies)
    if len(shape) < 1 or any(n < 1 for n in shape):
        raise ValueError(f"n_strategies must be a non-empty sequence of positive ints, got {tuple(n_strategies)!r}")
    full = (len(shape), *shape)
    if integer:
        if high < 0 or high != int(high):
            raise ValueError(f"integer payoffs need a non-negative integer high, got {high}")
        payoffs = rng.integers(0, int(high), size=full, endpoint=True).astype(np.float64)
    else:
        if not (np.isfinite(high) and high > 0):
            raise ValueError(f"high must be a finite positive number, got {high}")
        payoffs = rng.uniform(0.0, float(high), size=full)
    return NormalFormGame(payoffs)


def candidate_equilibria(obs: Observations) -> list[tuple[str, str]]:
    """The equilibria L considers: the profiles of the interactions it saw, else every pure
    equilibrium of the corridor game (Table 1)."""
    seen = sorted({i.profile for i in obs.interactions})
    if seen:
        return [(a, b) for a, b in seen]
    game = corridor_game()
    return [(str(a), str(b)) for a, b in (game.named(p) for p in pure_nash_equilibria(game))]
