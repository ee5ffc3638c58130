"""Corridor interactions: the trigger, the paper's Table 1 game and the macros.

Two patrollers *interact* when they stand on the same row or column, face each other,
only free cells lie between them, and they are at most ``range`` cells apart. They then
play the corridor game of Table 1 (Bogert & Doshi 2014) and follow one equilibrium
profile as a short macro of primitive actions that overrides their own policies; after it
their policies resume. The trigger is compiled once per map into ``partners[pose, pose']``.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from mirl_env.constants import HEADING_DELTA, N_HEADINGS, WALL, Action
from mirl_env.maps import GridMap
from mirl_env.model import Motion

__all__ = [
    "MACROS",
    "STRATEGIES",
    "TABLE1_PAYOFFS",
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


def macro_length(profile: tuple[str, ...]) -> int:
    """Steps an interaction under ``profile`` lasts: the longest of its macros."""
    return max(len(MACROS[s]) for s in profile)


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
