"""ASCII maps: loading, validation and a generator of large office floors.

A map is a text file, one character a cell (legend in :mod:`mirl_env.constants`)::

    #.......G      '#' wall, '.' hallway, 'r' room floor,
    #.#######      'S' the subject's vantage point (exactly one),
    #..rrrSr#      'G' a goal (one or more)

Ragged lines are padded with walls on the right; cells beyond the border count as walls.
Windows line endings and trailing newlines are accepted. Any other defect raises
:class:`MapError` naming the file, the line and the column (both 1-based). A map has at
most :data:`MAX_MAP_CELLS` cells.

A map argument is a shipped name or a path, never a guess between the two
(:func:`is_shipped_name`): a string without a path separator and without the ``.txt``
suffix is a shipped name (``configs/maps/NAME.txt``), whatever the working directory holds;
anything else (``./hallway``, ``maps/x.txt``, ``x.txt``, a :class:`pathlib.Path`) is a path.
"""

from __future__ import annotations

import hashlib
import itertools
import os
from collections import deque
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
import numpy.typing as npt

from mirl_env.constants import GOAL, HALLWAY, LEGEND, ROOM, START, SUBJECT_CELLS, WALL
from mirl_env.errors import MapError
from mirl_env.files import InputLimitError, read_regular_file

__all__ = [
    "MAX_MAP_CELLS",
    "GridMap",
    "MapError",
    "config_dir",
    "is_shipped_name",
    "load_map",
    "map_from_text",
    "map_path",
    "office_floor",
]

#: The most cells (height x width, walls included) a map may have: 100,000 (e.g. 316 x 316).
#: Why: compiling a world (:func:`mirl_env.world_model`) grows faster than its tables. The
#: patroller tables have 4 poses per cell (``next_pose``, sparse transitions,
#: ``phi[pose, action, k]``, ``true_Q[n, pose, action]``), and L's line of sight from ``S``
#: to every hallway cell is checked in chunks whose size grows with the map's diameter.
#: Measured on office floors: 200 x 200 (40,000 cells, 100,000 poses) 37 s and 3.3 GB at the
#: peak, 300 x 300 (90,000 cells, 226,000 poses) 105 s and 4.9 GB; a 1000 x 1000 map ran
#: out of memory. The limit keeps the 200 x 200 and 210 x 210 floors of the tests and
#: benchmarks and refuses, before any table is built, maps that would not compile in a
#: workstation's memory.
MAX_MAP_CELLS = 100_000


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
    height, width = len(lines), max(len(line) for line in lines)
    if height * width > MAX_MAP_CELLS:
        raise MapError(
            f"{source}: {height} lines x {width} columns = {height * width:,} cells; a map has at most "
            f"{MAX_MAP_CELLS:,} (mirl_env.maps.MAX_MAP_CELLS: larger worlds do not compile in reasonable memory)"
        )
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


def is_shipped_name(value: str | os.PathLike[str], suffixes: tuple[str, ...]) -> bool:
    """Whether a config or map argument names a shipped file rather than a path: a ``str``
    with no path separator that does not end in one of ``suffixes`` (``(".txt",)`` for maps,
    ``(".yaml", ".yml")`` for configs). A :class:`os.PathLike` is always a path."""
    if not isinstance(value, str):
        return False
    separators = [sep for sep in ("/", os.sep, os.altsep) if sep]
    return not any(sep in value for sep in separators) and not value.lower().endswith(suffixes)


def _names(directory: Path, pattern: str) -> list[str]:
    return sorted(p.stem for p in directory.glob(pattern))


def map_path(name_or_path: str | os.PathLike[str]) -> Path:
    """The file of a map argument (see :func:`is_shipped_name`): ``configs/maps/NAME.txt`` for a
    shipped name, else the path itself. Raises FileNotFoundError naming both readings when
    there is no such shipped map or file, and MapError for a directory."""
    if is_shipped_name(name_or_path, (".txt",)):
        name = str(name_or_path)
        shipped = config_dir() / "maps" / f"{name}.txt"
        if not shipped.is_file():
            here = (
                f"; to read the file {name!r} in the working directory, write ./{name}" if Path(name).exists() else ""
            )
            raise FileNotFoundError(
                f"no shipped map {name!r} (shipped: {_names(config_dir() / 'maps', '*.txt')}); "
                f"a map file's path has a / or ends in .txt{here}"
            )
        return shipped
    path = Path(name_or_path)
    if path.is_dir():
        raise MapError(f"{path}: a directory, not a map file")
    if not path.exists():
        stem = path.name.removesuffix(".txt")
        shipped_too = path.name != stem and str(path) == path.name and (config_dir() / "maps" / path.name).is_file()
        hint = f" (the shipped map is named without .txt: {stem})" if shipped_too else ""
        raise FileNotFoundError(f"{path}: no such map file{hint}")
    return path


def load_map(name_or_path: str | os.PathLike[str]) -> GridMap:
    """Load a map by shipped name (``"hallway"``, ``"office"``) or from a path; which of the
    two an argument is follows :func:`is_shipped_name` (``"hallway"`` is always the shipped
    map; ``"./hallway"`` or ``"hallway.txt"`` a file).

    Raises:
        MapError: the file is not a valid map (message names file, line and column), is a
            directory or another kind of file than a regular one (a FIFO, a device), or is
            larger than :data:`MAX_MAP_CELLS` cells.
        FileNotFoundError: no such shipped map, or no such file.
    """
    if isinstance(name_or_path, GridMap):
        return name_or_path
    path = map_path(name_or_path)
    try:  # a cell is a byte, plus up to two of line ending per line
        raw = read_regular_file(
            path, 3 * MAX_MAP_CELLS, limit=f"a map has at most {MAX_MAP_CELLS:,} cells (mirl_env.maps.MAX_MAP_CELLS)"
        )
        text = raw.decode("utf-8")
    except InputLimitError as exc:
        raise MapError(str(exc)) from None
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
    if width * height > MAX_MAP_CELLS:
        raise ValueError(f"an office floor has at most MAX_MAP_CELLS = {MAX_MAP_CELLS:,} cells, got {width}x{height}")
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
