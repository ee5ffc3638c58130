"""The world's vocabulary: cell characters, headings and actions.

Headings and actions are small IntEnums so that they index the compiled tables directly
(``next_pose[pose, Action.FORWARD]``) and print readably in assertion messages.
"""

from __future__ import annotations

from enum import IntEnum

WALL = "#"
HALLWAY = "."
ROOM = "r"
START = "S"
GOAL = "G"

#: Every character a map may hold, with its meaning (the legend of DESIGN.md).
LEGEND: dict[str, str] = {
    WALL: "wall",
    HALLWAY: "hallway (patrollers and subject)",
    ROOM: "room floor (subject; patrollers may enter but dislike it)",
    START: "the subject's vantage point and start (exactly one)",
    GOAL: "a goal of the subject (one or more)",
}

#: Characters a patroller may stand on. The vantage point belongs to the subject alone.
PATROLLER_CELLS = frozenset({HALLWAY, ROOM, GOAL})
#: Characters the subject may stand on.
SUBJECT_CELLS = frozenset({HALLWAY, ROOM, GOAL, START})


class Heading(IntEnum):
    """Compass heading. ``(heading + 1) % 4`` is a right turn."""

    N = 0
    E = 1
    S = 2
    W = 3


#: Row and column step of one cell forward, indexed by heading.
HEADING_DELTA: tuple[tuple[int, int], ...] = ((-1, 0), (0, 1), (1, 0), (0, -1))
#: Arrow drawn for each heading in text renderings.
HEADING_ARROW = "^>v<"


class Action(IntEnum):
    """The five actions shared by patrollers and the subject (paper Sec. 4)."""

    FORWARD = 0
    STOP = 1
    TURN_LEFT = 2
    TURN_RIGHT = 3
    TURN_AROUND = 4


N_HEADINGS = len(Heading)
N_ACTIONS = len(Action)
