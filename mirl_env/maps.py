"""ASCII maps: loading, validation and a generator of large office floors.

A map is a text file, one character a cell (legend in :mod:`mirl_env.constants`)::

    #.......G      '#' wall, '.' hallway, 'r' room floor,
    #.#######      'S' the subject's vantage point (exactly one),
    #..rrrSr#      'G' a goal (one or more)

Ragged lines are padded with walls on the right; cells beyond the border count as walls.
Windows line endings and trailing newlines are accepted. Any other defect raises
:class:`MapError` naming the file, the line and the column (both 1-based).
"""

from __future__ import annotations

import hashlib
import itertools
from collections import deque
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
import numpy.typing as npt

from mirl_env.constants import GOAL, HALLWAY, LEGEND, ROOM, START, SUBJECT_CELLS, WALL

__all__ = ["GridMap", "MapError", "config_dir", "load_map", "map_from_text", "office_floor"]


class MapError(ValueError):
    """A map file that cannot be used; the message names the file, line and column."""


def config_dir() -> Path:
    """The directory of shipped configs: ``configs/`` of a checkout, or the wheel's copy."""
    here = Path(__file__).resolve().parent
    for candidate in (here / "configs", here.parent / "configs"):
        if (candidate / "maps").is_dir():
            return candidate
    raise FileNotFoundError(f"mirl's configs directory was not found beside {here}")


@dataclass(frozen=True)
class GridMap:
    """A validated map.

    Attributes:
        name: short name (the file stem, or a generator's description).
        rows: the padded rows, all of length ``width``.
        source: where the map came from (a path, or ``"<generated>"``).
    """

    name: str
    rows: tuple[str, ...]
    source: str = "<text>"

    @property
    def height(self) -> int:
        return len(self.rows)

    @property
    def width(self) -> int:
        return len(self.rows[0])

    @cached_property
    def chars(self) -> npt.NDArray[np.str_]:
        """``chars[row, col]``: the map's characters, shape (height, width)."""
        return np.array([list(r) for r in self.rows], dtype="<U1")

    @cached_property
    def start(self) -> tuple[int, int]:
        """(row, col) of the subject's vantage point ``S``."""
        (r,), (c,) = np.nonzero(self.chars == START)
        return int(r), int(c)

    @cached_property
    def goals(self) -> tuple[tuple[int, int], ...]:
        """(row, col) of every goal, in reading order."""
        rs, cs = np.nonzero(self.chars == GOAL)
        return tuple((int(r), int(c)) for r, c in zip(rs, cs, strict=True))

    @cached_property
    def hash(self) -> str:
        """A short content hash (sha256 of the padded rows); logs record it."""
        return hashlib.sha256("\n".join(self.rows).encode()).hexdigest()[:16]

    def __str__(self) -> str:
        return "\n".join(self.rows)


def _where(source: str, line: int, col: int) -> str:
    return f"{source}, line {line}, column {col}"


def map_from_text(text: str, *, name: str = "map", source: str = "<text>") -> GridMap:
    """Parse and validate a map from its text. Raises :class:`MapError`."""
    lines = text.splitlines()
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise MapError(f"{source}: the map is empty (line 1, column 1)")
    for i, line in enumerate(lines):
        for j, ch in enumerate(line):
            if ch not in LEGEND:
                allowed = ", ".join(f"'{k}' {v}" for k, v in LEGEND.items())
                raise MapError(f"{_where(source, i + 1, j + 1)}: unknown character {ch!r}; allowed: {allowed}")
    width = max(len(line) for line in lines)
    rows = tuple(line.ljust(width, WALL) for line in lines)

    starts = [(i, j) for i, r in enumerate(rows) for j, ch in enumerate(r) if ch == START]
    if not starts:
        raise MapError(f"{_where(source, 1, 1)}: no subject start 'S' in the map")
    if len(starts) > 1:
        (i0, j0), (i1, j1) = starts[:2]
        raise MapError(
            f"{_where(source, i1 + 1, j1 + 1)}: a second 'S' (the first is at line {i0 + 1}, column {j0 + 1}); "
            "a map has exactly one"
        )
    goals = [(i, j) for i, r in enumerate(rows) for j, ch in enumerate(r) if ch == GOAL]
    if not goals:
        raise MapError(f"{_where(source, 1, 1)}: no goal 'G' in the map")
    if not any(HALLWAY in r for r in rows):
        raise MapError(f"{_where(source, 1, 1)}: no hallway '.' cell: the patrollers have nowhere to walk")

    reached = _reachable(rows, starts[0])
    for i, j in goals:
        if not reached[i][j]:
            raise MapError(f"{_where(source, i + 1, j + 1)}: the goal cannot be reached from 'S'")
    return GridMap(name=name, rows=rows, source=source)


def _reachable(rows: tuple[str, ...], origin: tuple[int, int]) -> list[list[bool]]:
    """Cells the subject can reach from ``origin`` by 4-connected steps."""
    h, w = len(rows), len(rows[0])
    seen = [[False] * w for _ in range(h)]
    seen[origin[0]][origin[1]] = True
    queue = deque([origin])
    while queue:
        i, j = queue.popleft()
        for di, dj in ((-1, 0), (1, 0), (0, -1), (0, 1)):
            a, b = i + di, j + dj
            if 0 <= a < h and 0 <= b < w and not seen[a][b] and rows[a][b] in SUBJECT_CELLS:
                seen[a][b] = True
                queue.append((a, b))
    return seen


def load_map(name_or_path: str | Path) -> GridMap:
    """Load a map by shipped name (``"hallway"``, ``"office"``) or from a path.

    Raises:
        MapError: the file is not a valid map (message names file, line and column).
        FileNotFoundError: neither a shipped name nor an existing file.
    """
    if isinstance(name_or_path, GridMap):
        return name_or_path
    path = Path(name_or_path)
    if not path.exists():
        shipped = config_dir() / "maps" / f"{name_or_path}.txt"
        if not shipped.exists():
            names = sorted(p.stem for p in (config_dir() / "maps").glob("*.txt"))
            raise FileNotFoundError(
                f"no map file {str(name_or_path)!r} and no shipped map of that name; shipped: {names}"
            )
        path = shipped
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise MapError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    return map_from_text(text, name=path.stem, source=str(path))


def office_floor(width: int, height: int, seed: int = 0, *, spacing: int = 7) -> GridMap:
    """Generate an office floor for scale tests.

    Hallways form a lattice every ``spacing`` cells; each block between them is a walled
    room with one to three doors, placed at random. The subject starts in the top-left
    room (on the outer rim) and the goal is the hallway cell nearest the centre.

    Args:
        width, height: size in cells, at least ``spacing + 3`` each (200 x 200 and more work).
        seed: seeds the door placement (``numpy.random.default_rng(seed)``).
        spacing: distance between parallel hallways, at least 5.
    """
    if spacing < 5:
        raise ValueError(f"spacing must be at least 5, got {spacing}")
    if width < spacing + 3 or height < spacing + 3:
        raise ValueError(f"an office floor needs width and height of at least {spacing + 3}, got {width}x{height}")
    rng = np.random.default_rng(seed)
    grid = np.full((height, width), WALL, dtype="<U1")
    lines_r = _hallway_lines(height, spacing)
    lines_c = _hallway_lines(width, spacing)
    for r in lines_r:
        grid[r, 1 : lines_c[-1] + 1] = HALLWAY
    for c in lines_c:
        grid[1 : lines_r[-1] + 1, c] = HALLWAY
    for r0, r1 in itertools.pairwise(lines_r):
        for c0, c1 in itertools.pairwise(lines_c):
            grid[r0 + 2 : r1 - 1, c0 + 2 : c1 - 1] = ROOM
            sides = rng.permutation(4)[: rng.integers(1, 4)]
            for side in sides:
                if side == 0:  # door in the wall below the upper hallway
                    grid[r0 + 1, rng.integers(c0 + 2, c1 - 1)] = ROOM
                elif side == 1:
                    grid[r1 - 1, rng.integers(c0 + 2, c1 - 1)] = ROOM
                elif side == 2:
                    grid[rng.integers(r0 + 2, r1 - 1), c0 + 1] = ROOM
                else:
                    grid[rng.integers(r0 + 2, r1 - 1), c1 - 1] = ROOM
    if len(lines_r) > 1 and len(lines_c) > 1:
        grid[lines_r[0] + 2, lines_c[0] + 2] = START
        grid[lines_r[0] + 1, lines_c[0] + 2] = ROOM  # make sure the start room has a door
    else:
        grid[lines_r[0], lines_c[0]] = START
    hall_r, hall_c = np.nonzero(grid == HALLWAY)
    d = (hall_r - height / 2) ** 2 + (hall_c - width / 2) ** 2
    k = int(np.argmin(d))
    grid[hall_r[k], hall_c[k]] = GOAL
    text = "\n".join("".join(row) for row in grid)
    return map_from_text(text, name=f"office_floor-{width}x{height}-s{seed}", source="<generated>")


def _hallway_lines(size: int, spacing: int) -> list[int]:
    """Positions of parallel hallways from 1 to ``size - 2``, about ``spacing`` apart."""
    n = max(2, round((size - 3) / spacing) + 1)
    return [int(x) for x in np.linspace(1, size - 2, n).round()]
