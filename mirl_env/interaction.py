"""Corridor interactions: the trigger, the paper's Table 1 game, the macros, and the one rule.

Two patrollers *interact* when they stand on the same row or column, face each other,
only free cells lie between them, and they are at most ``range`` cells apart. They then
play the corridor game of Table 1 (Bogert & Doshi 2014) and follow one equilibrium
profile as a short macro of primitive actions that overrides their own policies; after it
their policies resume.

Everything about that is compiled once per world into an :class:`InteractionRule`: who
triggers with whom (``partners[pose, pose']``), each strategy's macro padded with STOP,
the length of each profile's macro, the cooldown, and which first action identifies which
strategy. The scalar stepper (:class:`mirl_env.world.PatrolWorld`), the batch stepper
(:class:`mirl_env.batch.BatchPatrol`) and L's reading of its sightings
(``mirl_learn.learners.observations``) all read this one rule.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from mirl_env.constants import HEADING_DELTA, N_HEADINGS, WALL, Action
from mirl_env.maps import GridMap
from mirl_env.model import Motion, PairLookup

__all__ = [
    "MACROS",
    "MAX_MACRO_LENGTH",
    "STRATEGIES",
    "TABLE1_PAYOFFS",
    "InteractionRule",
    "compile_interaction",
    "interaction_partners",
    "is_pure_equilibrium",
    "macro_length",
]

#: Strategies of the corridor game, in the order of the paper's Table 1.
STRATEGIES: tuple[str, ...] = ("sidestep", "turn_left", "turn_right", "turn_around", "stop")

#: ``TABLE1_PAYOFFS[player, i, j]``: payoff to player 0 (the row player, patroller I) and
#: player 1 (the column player, J) when I plays ``STRATEGIES[i]`` and J ``STRATEGIES[j]``.
#: Shape (2, 5, 5). Its pure equilibria are (SS, SS), (SS, TA), (SS, Stop), (TA, SS), (Stop, SS).
TABLE1_PAYOFFS: npt.NDArray[np.float64] = np.array(
    [
        [[5, 5, 5, 5, 5], [1, 1, 1, 1, 1], [1, 1, 1, 1, 1], [5, 2, 2, 2, 2], [5, 0, 0, 0, 0]],
        [[5, 1, 1, 5, 5], [5, 1, 1, 2, 0], [5, 1, 1, 2, 0], [5, 1, 1, 2, 0], [5, 1, 1, 2, 0]],
    ],
    dtype=np.float64,
)
TABLE1_PAYOFFS.setflags(write=False)

#: The primitive actions each strategy executes, one per step (at most 3 steps). They
#: are executed without noise through the same ``next_pose`` table as every other move;
#: during a sidestep two robots may share or pass through a cell.
MACROS: dict[str, tuple[Action, ...]] = {
    "sidestep": (Action.FORWARD, Action.FORWARD, Action.FORWARD),
    "turn_left": (Action.TURN_LEFT, Action.STOP, Action.TURN_RIGHT),
    "turn_right": (Action.TURN_RIGHT, Action.STOP, Action.TURN_LEFT),
    "turn_around": (Action.TURN_AROUND, Action.FORWARD, Action.FORWARD),
    "stop": (Action.STOP, Action.STOP, Action.STOP),
}


#: The longest macro a strategy may have.
MAX_MACRO_LENGTH = 3


def macro_length(profile: tuple[str, ...], macros: Mapping[str, Sequence[int]] = MACROS) -> int:
    """Steps an interaction under ``profile`` lasts: the longest of its macros."""
    return max(len(macros[s]) for s in profile)


def is_pure_equilibrium(profile: tuple[str, str], payoffs: npt.NDArray[np.float64] = TABLE1_PAYOFFS) -> bool:
    """Whether ``profile`` (strategy names of player 0 and 1) is a pure Nash equilibrium."""
    i, j = (STRATEGIES.index(s) for s in profile)
    return bool(payoffs[0, i, j] >= payoffs[0, :, j].max() and payoffs[1, i, j] >= payoffs[1, i, :].max())


def interaction_partners(grid_map: GridMap, motion: Motion, *, max_range: int = 2) -> sp.csr_matrix:
    """``partners[p, q]``: sparse bool (P, P), True when poses ``p`` and ``q`` trigger an interaction.

    ``p`` faces ``q`` along a row or column at distance 1..``max_range``, ``q`` faces back,
    and every cell strictly between them is free (not a wall).
    """
    if max_range < 1:
        raise ValueError(f"interaction range must be at least 1, got {max_range}")
    wall = grid_map.chars == WALL
    h, w = wall.shape
    rows: list[int] = []
    cols: list[int] = []
    for c, (r0, c0) in enumerate(motion.cells.tolist()):
        for heading, (dr, dc) in enumerate(HEADING_DELTA):
            for d in range(1, max_range + 1):
                r, cc = r0 + dr * d, c0 + dc * d
                if not (0 <= r < h and 0 <= cc < w) or wall[r, cc]:
                    break
                other = motion.cell_index[r, cc]
                if other >= 0:
                    rows.append(c * N_HEADINGS + heading)
                    cols.append(int(other) * N_HEADINGS + (heading + 2) % N_HEADINGS)
    data = np.ones(len(rows), dtype=bool)
    return sp.csr_matrix((data, (rows, cols)), shape=(motion.n_poses, motion.n_poses), dtype=bool)


@dataclass(frozen=True, eq=False)
class InteractionRule:
    """The corridor interaction of one world, compiled once.

    Array axes: ``P`` patroller poses, ``S`` strategies (Table 1's five), ``L`` the longest
    macro (at most :data:`MAX_MACRO_LENGTH`), ``A`` actions.

    Attributes:
        enabled: whether patrollers interact at all.
        partners: ``partners[p, q]``, sparse bool (P, P): a patroller in pose ``p`` and one
            in pose ``q`` trigger an interaction.
        strategies: strategy names, in Table 1's order.
        macro_table: ``macro[s, k]``, (S, L) int64: the action strategy ``s`` executes at
            step ``k`` of an interaction, STOP once its own macro has ended.
        macro_lengths: ``len[s]``, (S,): steps of strategy ``s``'s own macro (1 to L).
        cooldown: steps after an interaction during which the same pair does not
            interact again.
        first_action_strategy: ``strategy[a]``, (A,): the strategy whose macro starts with
            action ``a``, or -1 (how L tells a strategy from what it sees first).
    """

    enabled: bool
    partners: sp.csr_matrix
    strategies: tuple[str, ...]
    macro_table: npt.NDArray[np.int64]
    macro_lengths: npt.NDArray[np.int64]
    cooldown: int
    first_action_strategy: npt.NDArray[np.int64]

    def strategy_index(self, name: str) -> int:
        """The index of strategy ``name``; ValueError naming the known ones."""
        if name not in self.strategies:
            raise ValueError(f"unknown strategy {name!r}; strategies: {', '.join(self.strategies)}")
        return self.strategies.index(name)

    def profile_indices(self, profiles: Sequence[Sequence[str]]) -> npt.NDArray[np.int64]:
        """``idx[e, i]``, (E, 2): the strategy indices of each profile (player 0 first)."""
        return np.array([[self.strategy_index(s) for s in p] for p in profiles], dtype=np.int64).reshape(-1, 2)

    def length(self, profile: Sequence[str]) -> int:
        """Steps an interaction under ``profile`` lasts: the longest of its two macros."""
        return int(max(self.macro_lengths[self.strategy_index(s)] for s in profile))

    def profile_lengths(self, profiles: Sequence[Sequence[str]]) -> npt.NDArray[np.int64]:
        """``len[e]``, (E,): :meth:`length` of each profile."""
        return self.macro_lengths[self.profile_indices(profiles)].max(axis=1)

    def identify(self, first_actions: Sequence[int]) -> tuple[str, str] | None:
        """The profile whose macros start with ``first_actions`` (of player 0, 1), or None."""
        idx = [
            int(self.first_action_strategy[int(a)]) if 0 <= int(a) < len(self.first_action_strategy) else -1
            for a in first_actions
        ]
        if min(idx) < 0:
            return None
        return (self.strategies[idx[0]], self.strategies[idx[1]])

    @cached_property
    def partner_sets(self) -> list[frozenset[int]]:
        """``partner_sets[p]``: the poses that trigger with pose ``p`` (the scalar stepper's view)."""
        pt = self.partners
        return [frozenset(pt.indices[pt.indptr[p] : pt.indptr[p + 1]].tolist()) for p in range(pt.shape[0])]

    @cached_property
    def _lookup(self) -> PairLookup:
        return PairLookup(self.partners)

    def triggers(self, p: npt.NDArray[np.int64], q: npt.NDArray[np.int64]) -> npt.NDArray[np.bool_]:
        """``hit[b] = partners[p[b], q[b]]`` for arrays of poses (the batch stepper's view)."""
        return self._lookup(p, q)


def compile_interaction(
    grid_map: GridMap,
    motion: Motion,
    *,
    enabled: bool = True,
    max_range: int = 2,
    cooldown: int = 3,
    macros: Mapping[str, Sequence[int]] = MACROS,
) -> InteractionRule:
    """Compile the interaction rule of a map for patrollers moving by ``motion``.

    ``macros`` maps every strategy of Table 1 to its 1 to :data:`MAX_MACRO_LENGTH`
    actions; the first actions must differ (L identifies a strategy by its first action).
    """
    missing = [s for s in STRATEGIES if s not in macros]
    if missing:
        raise ValueError(f"macros lack the strategies {missing}")
    lengths = np.array([len(macros[s]) for s in STRATEGIES], dtype=np.int64)
    if lengths.min() < 1 or lengths.max() > MAX_MACRO_LENGTH:
        raise ValueError(f"every macro must have 1 to {MAX_MACRO_LENGTH} actions, got lengths {lengths.tolist()}")
    L = int(lengths.max())
    table = np.full((len(STRATEGIES), L), int(Action.STOP), dtype=np.int64)
    for s, name in enumerate(STRATEGIES):
        table[s, : lengths[s]] = [int(a) for a in macros[name]]
    first = np.full(len(Action), -1, dtype=np.int64)
    for s in range(len(STRATEGIES)):
        a = table[s, 0]
        if first[a] >= 0:
            raise ValueError(
                f"the macros of {STRATEGIES[first[a]]!r} and {STRATEGIES[s]!r} both start with {Action(a).name}: "
                "L could not tell them apart"
            )
        first[a] = s
    for arr in (table, lengths, first):
        arr.setflags(write=False)
    return InteractionRule(
        enabled=enabled,
        partners=interaction_partners(grid_map, motion, max_range=max_range),
        strategies=STRATEGIES,
        macro_table=table,
        macro_lengths=lengths,
        cooldown=cooldown,
        first_action_strategy=first,
    )
