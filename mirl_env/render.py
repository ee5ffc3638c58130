"""Renderings of the patrol world: monochrome text, RGB arrays, animated GIFs and a pygame window.

Everything here is a pure function of plain inputs (a :class:`~mirl_env.maps.GridMap`, poses,
optional masks), so environments, replays and notebooks share one drawing code. A pose is a
``(row, col, heading)`` triple with headings N=0, E=1, S=2, W=3; arrays are indexed ``[row, col]``.

pygame is imported only inside :class:`HumanWindow` (the optional ``mirl[human]`` extra).
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Sequence
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from gymnasium.error import DependencyNotInstalled
from PIL import Image

from mirl_env.constants import GOAL, HALLWAY, HEADING_ARROW, ROOM, START, WALL, Heading
from mirl_env.files import atomic_open
from mirl_env.maps import GridMap

__all__ = ["PATROLLER_COLORS", "HumanWindow", "render_ansi", "render_rgb", "write_gif"]

Pose = tuple[int, int, int]

#: Text character of a visible cell, by map character (walls and unknown characters keep theirs).
VISIBLE_CHAR = {HALLWAY: ":", ROOM: "R", START: "S", GOAL: "G"}

RGB = tuple[int, int, int]
CELL_COLORS: dict[str, RGB] = {WALL: (64, 64, 68), HALLWAY: (205, 205, 205), ROOM: (232, 218, 184)}
CELL_COLORS |= {GOAL: (238, 190, 40), START: (140, 205, 200)}  # goals gold, the start teal
VISIBLE_TINT, VISIBLE_ALPHA = (110, 170, 255), 0.4
OCCUPANCY_COLOR, OCCUPANCY_MAX_ALPHA = (225, 25, 25), 0.75
PLAN_COLOR, SUBJECT_COLOR, DETECTED_COLOR = (0, 120, 30), (40, 185, 70), (215, 20, 20)
#: Patroller ``i`` is drawn in ``PATROLLER_COLORS[i % 5]``: dark blue, purple, orange, teal, brown.
PATROLLER_COLORS: tuple[RGB, ...] = ((20, 45, 150), (120, 40, 160), (200, 100, 10), (0, 120, 120), (120, 70, 30))
GRID_SHADE = 0.85


def _check_pose(pose: Any, grid_map: GridMap, what: str) -> Pose:
    try:
        r, c, h = (int(v) for v in pose)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a (row, col, heading) triple of ints, got {pose!r}") from None
    _check_cell((r, c), grid_map, what)
    if not 0 <= h < len(HEADING_ARROW):
        raise ValueError(f"{what} has heading {h}, expected 0..3 (N, E, S, W)")
    return r, c, h


def _check_cell(cell: Any, grid_map: GridMap, what: str) -> tuple[int, int]:
    try:
        r, c = (int(v) for v in cell)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a (row, col) pair of ints, got {cell!r}") from None
    if not (0 <= r < grid_map.height and 0 <= c < grid_map.width):
        raise ValueError(f"{what} at ({r},{c}) is outside the {grid_map.height}x{grid_map.width} map")
    return r, c


def _check_mask(arr: Any, grid_map: GridMap, name: str, dtype: type) -> np.ndarray:
    a: np.ndarray = np.asarray(arr, dtype=dtype)
    expected = (grid_map.height, grid_map.width)
    if a.shape != expected:
        raise ValueError(f"{name} must have shape {expected} (height, width), got {a.shape}")
    return a


def _poses(patrollers: Sequence[Pose | None] | None, grid_map: GridMap) -> list[Pose | None]:
    if patrollers is None:
        return []
    return [None if p is None else _check_pose(p, grid_map, f"patroller_{i}") for i, p in enumerate(patrollers)]


def render_ansi(
    grid_map: GridMap,
    *,
    patrollers: Sequence[Pose | None] | None,
    subject: Pose | None = None,
    visible: npt.ArrayLike | None = None,
    detected: bool = False,
    legend: bool = True,
) -> str:
    """Monochrome text picture of the world, one line per map row (no trailing newline).

    Parameters
    ----------
    grid_map : the map, H rows by W columns, drawn with its own characters (``#``, ``.``, ``r``, ``S``, ``G``).
    patrollers : ``(row, col, heading)`` per patroller; a ``None`` entry (or ``None`` for all) is not drawn.
        A patroller is its heading arrow ``^ > v <``, drawn over the subject; two or more on a cell are ``*``.
    subject : ``(row, col, heading)`` of the subject, drawn as ``L`` (``X`` when ``detected``).
    visible : bool array of shape (H, W), the cells the subject sees; visible free cells are drawn
        with :data:`VISIBLE_CHAR` (``:`` hallway, ``R`` room), walls stay ``#``.
    legend : append one line naming every agent's pose, e.g.
        ``patroller_0 (3,1) N  patroller_1 (16,4) E  subject (8,6) W``.

    Returns
    -------
    str : ``H`` lines, plus the legend line when ``legend`` is true.
    """
    poses = _poses(patrollers, grid_map)
    me = None if subject is None else _check_pose(subject, grid_map, "subject")
    grid = [list(row) for row in grid_map.rows]
    if visible is not None:
        vis = _check_mask(visible, grid_map, "visible", bool)
        for r, c in zip(*np.nonzero(vis), strict=True):
            grid[r][c] = VISIBLE_CHAR.get(grid[r][c], grid[r][c])
    if me is not None:
        grid[me[0]][me[1]] = "X" if detected else "L"
    counts: dict[tuple[int, int], int] = {}
    for p in poses:
        if p is not None:
            r, c, h = p
            counts[r, c] = counts.get((r, c), 0) + 1
            grid[r][c] = "*" if counts[r, c] > 1 else HEADING_ARROW[h]
    lines = ["".join(row) for row in grid]
    if legend:
        parts = [
            f"patroller_{i} " + ("(not shown)" if p is None else f"({p[0]},{p[1]}) {Heading(p[2]).name}")
            for i, p in enumerate(poses)
        ]
        if me is not None:
            parts.append(f"subject ({me[0]},{me[1]}) {Heading(me[2]).name}" + (" DETECTED" if detected else ""))
        lines.append("  ".join(parts) if parts else "(no agents)")
    return "\n".join(lines)


@lru_cache(maxsize=32)
def _base_colors(rows: tuple[str, ...]) -> npt.NDArray[np.float32]:
    """Cell colours of a map, shape (H, W, 3), float32 in [0, 255]; read-only (cached)."""
    chars = np.array([list(r) for r in rows], dtype="<U1")
    out = np.empty((*chars.shape, 3), dtype=np.float32)
    out[...] = CELL_COLORS[HALLWAY]
    for ch, color in CELL_COLORS.items():
        out[chars == ch] = color
    out.flags.writeable = False
    return out


@lru_cache(maxsize=8)
def _sprites(px: int) -> dict[str, npt.NDArray[np.bool_]]:
    """Bool masks of shape (px, px): ``tri0..tri3`` (triangle per heading), ``disc`` and ``dot``."""
    yy, xx = np.mgrid[0:px, 0:px].astype(np.float64) + 0.5
    m = 0.12 * px
    # Triangle pointing north: apex top-centre, base along the bottom; inside = same side of every edge.
    (ax, ay), (bx, by), (cx, cy) = (px / 2, m), (m, px - m), (px - m, px - m)

    def side(x0: float, y0: float, x1: float, y1: float) -> npt.NDArray[np.float64]:
        return (x1 - x0) * (yy - y0) - (y1 - y0) * (xx - x0)

    edges = np.stack([side(ax, ay, bx, by), side(bx, by, cx, cy), side(cx, cy, ax, ay)])
    north = np.all(edges >= 0, axis=0) | np.all(edges <= 0, axis=0)
    d2 = (yy - px / 2) ** 2 + (xx - px / 2) ** 2
    masks = {f"tri{h}": np.rot90(north, k=-h).copy() for h in range(4)}
    masks["disc"] = d2 <= (0.38 * px) ** 2
    masks["dot"] = d2 <= max(0.13 * px, 0.5) ** 2
    centre = px // 2
    for mask in masks.values():
        mask[centre, centre] = True  # never empty, even for tiny cells
        mask.flags.writeable = False
    return masks


def _stamp(img: np.ndarray, cell: tuple[int, int], mask: np.ndarray, color: RGB, px: int) -> None:
    r, c = cell
    img[r * px : (r + 1) * px, c * px : (c + 1) * px][mask] = color


def render_rgb(
    grid_map: GridMap,
    *,
    patrollers: Sequence[Pose | None] | None,
    subject: Pose | None = None,
    visible: npt.ArrayLike | None = None,
    occupancy: npt.ArrayLike | None = None,
    plan: Sequence[tuple[int, int]] | None = None,
    detected: bool = False,
    cell_px: int = 16,
) -> npt.NDArray[np.uint8]:
    """RGB picture of the world, deterministic, one ``cell_px`` square per cell.

    Layers, bottom to top: cell colours (walls dark grey, hallway light grey, rooms beige, goals
    gold, the start teal), the visible tint, the occupancy overlay, grid lines, the plan, the
    subject, the patrollers.

    Parameters
    ----------
    grid_map : the map, H rows by W columns.
    patrollers : ``(row, col, heading)`` per patroller or ``None`` (not drawn); patroller ``i`` is a
        triangle pointing along its heading in ``PATROLLER_COLORS[i % 5]`` (0 dark blue, 1 purple).
    subject : ``(row, col, heading)``, a green disc (red when ``detected``).
    visible : bool array (H, W), cells the subject sees, tinted light blue (walls excepted).
    occupancy : float array (H, W) in [0, 1], predicted probability that a patroller watches or
        occupies a cell; a red overlay of alpha ``0.75 * occupancy``.
    plan : ``(row, col)`` cells, a green dot each, joined by a line between 4-adjacent successors.
    cell_px : side of a cell in pixels, at least 1.

    Returns
    -------
    numpy.ndarray : uint8 of shape (H * cell_px, W * cell_px, 3), axes (y, x, RGB).

    Raises
    ------
    ValueError : a mask of the wrong shape, occupancy outside [0, 1], or a pose or plan cell off the map.
    """
    px = int(cell_px)
    if px < 1:
        raise ValueError(f"cell_px must be at least 1, got {cell_px}")
    poses = _poses(patrollers, grid_map)
    me = None if subject is None else _check_pose(subject, grid_map, "subject")
    cells = [_check_cell(cell, grid_map, f"plan[{k}]") for k, cell in enumerate(plan or ())]

    colors = _base_colors(grid_map.rows)
    if visible is not None or occupancy is not None:
        colors = colors.copy()
    if visible is not None:
        vis = _check_mask(visible, grid_map, "visible", bool) & (grid_map.chars != WALL)
        colors[vis] += VISIBLE_ALPHA * (np.asarray(VISIBLE_TINT, np.float32) - colors[vis])
    if occupancy is not None:
        occ = _check_mask(occupancy, grid_map, "occupancy", np.float32)
        if not np.all(np.isfinite(occ)) or occ.min() < -1e-6 or occ.max() > 1 + 1e-6:
            raise ValueError(f"occupancy must lie in [0, 1], got values in [{occ.min()}, {occ.max()}]")
        alpha = (OCCUPANCY_MAX_ALPHA * np.clip(occ, 0.0, 1.0))[..., None]
        colors += alpha * (np.asarray(OCCUPANCY_COLOR, np.float32) - colors)
    cell_img = np.rint(colors).astype(np.uint8)
    img = np.repeat(np.repeat(cell_img, px, axis=0), px, axis=1)
    if px >= 4:  # grid lines: darken the first pixel row and column of every cell
        img[::px] = (img[::px] * GRID_SHADE).astype(np.uint8)
        img[:, ::px] = (img[:, ::px] * GRID_SHADE).astype(np.uint8)

    sprites = _sprites(px)
    half, thick = px // 2, max(1, px // 8)
    for (r0, c0), (r1, c1) in itertools.pairwise(cells):
        if abs(r0 - r1) + abs(c0 - c1) == 1:  # a line between the two centres
            y0, y1 = sorted((r0 * px + half, r1 * px + half))
            x0, x1 = sorted((c0 * px + half, c1 * px + half))
            img[y0 - thick // 2 : y1 + (thick + 1) // 2, x0 - thick // 2 : x1 + (thick + 1) // 2] = PLAN_COLOR
    for cell in cells:
        _stamp(img, cell, sprites["dot"], PLAN_COLOR, px)
    if me is not None:
        _stamp(img, me[:2], sprites["disc"], DETECTED_COLOR if detected else SUBJECT_COLOR, px)
    for i, p in enumerate(poses):
        if p is not None:
            _stamp(img, p[:2], sprites[f"tri{p[2]}"], PATROLLER_COLORS[i % len(PATROLLER_COLORS)], px)
    return img


def write_gif(frames: Sequence[npt.NDArray[np.uint8]], path: str | os.PathLike[str], *, fps: float = 4) -> Path:
    """Write frames as an animated GIF that loops forever; atomic (temporary file, then ``os.replace``).

    Parameters
    ----------
    frames : uint8 arrays of one shape (h, w, 3), axes (y, x, RGB). Pillow merges identical
        consecutive frames into one longer frame.
    path : destination; missing parent directories are created.
    fps : frames per second (GIF stores delays in 10 ms steps).

    Returns
    -------
    pathlib.Path : the path written.
    """
    if len(frames) == 0:
        raise ValueError("write_gif needs at least one frame, got an empty sequence")
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps}")
    arrays = [np.asarray(f) for f in frames]
    shape = arrays[0].shape
    for k, a in enumerate(arrays):
        if a.ndim != 3 or a.shape[2] != 3 or a.dtype != np.uint8:
            raise ValueError(f"frame {k} must be uint8 of shape (h, w, 3), got {a.dtype} {a.shape}")
        if a.shape != shape:
            raise ValueError(f"frame {k} has shape {a.shape}, but frame 0 has shape {shape}")
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    images = [Image.fromarray(a) for a in arrays]
    with atomic_open(out) as fh:
        images[0].save(fh, format="GIF", save_all=True, append_images=images[1:], duration=round(1000 / fps), loop=0)
    return out


def _import_pygame() -> Any:
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    try:
        import pygame
    except ImportError:
        raise DependencyNotInstalled("pygame is not installed: pip install 'mirl[human]' (pygame-ce)") from None
    return pygame


class HumanWindow:
    """A pygame window for ``render_mode="human"``, opened on the first :meth:`show`.

    Parameters
    ----------
    title : window caption.
    fps : frames per second :meth:`show` is throttled to (0 for no limit).
    """

    def __init__(self, title: str = "mirl", fps: float = 4) -> None:
        self.title, self.fps = title, fps
        self._pygame: Any = None
        self._screen: Any = None
        self._clock: Any = None

    @property
    def is_open(self) -> bool:
        return self._screen is not None

    def show(self, frame: npt.NDArray[np.uint8]) -> None:
        """Display a uint8 frame of shape (h, w, 3), axes (y, x, RGB); resizes the window if needed."""
        a = np.asarray(frame)
        if a.ndim != 3 or a.shape[2] != 3:
            raise ValueError(f"frame must have shape (h, w, 3), got {a.shape}")
        pg = self._pygame or _import_pygame()
        if self._screen is None or self._screen.get_size() != (a.shape[1], a.shape[0]):
            if self._pygame is None:
                pg.display.init()
                self._pygame, self._clock = pg, pg.time.Clock()
            pg.display.set_caption(self.title)
            self._screen = pg.display.set_mode((a.shape[1], a.shape[0]))
        surface = pg.surfarray.make_surface(np.ascontiguousarray(a.astype(np.uint8).swapaxes(0, 1)))
        self._screen.blit(surface, (0, 0))
        pg.event.pump()
        pg.display.flip()
        self._clock.tick(self.fps)

    def close(self) -> None:
        """Close the window (idempotent)."""
        if self._pygame is not None:
            self._pygame.display.quit()
        self._pygame = self._screen = self._clock = None
