"""Sensing, compiled once per map: what L sees (from its vantage point, and from any cell),
and who detects L.

* :func:`line_of_sight` is the one sight rule: the segment between two cell centres must
  not touch a wall cell (its closed square); grazing a wall's corner counts as blocked.
* :func:`visibility_order` ranks the patrolled (hallway) cells: first those L sees from
  ``S`` by line of sight, nearest first, then the rest grown outward along the hallways.
  A degree of observability ``f`` makes the first ``round(f * n)`` of them visible (and
  only them; ``f = 1`` makes every cell visible).
* :func:`sight_table` gives ``sight[cs, c]``: whether L on subject cell ``cs`` sees a
  patroller on patroller cell ``c`` by :func:`line_of_sight` (omnidirectional, unlimited
  range): the view that moves with L in the v2 worlds (``sensing.moving_view``).
* :func:`detection_table` gives ``detects[pose, cell]``: a patroller in ``pose`` detects
  the subject at ``cell`` when it is within ``radius`` (Euclidean, in cells), inside the
  patroller's forward field of view, with a clear line of sight.
"""

from __future__ import annotations

from collections import deque

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from mirl_env.constants import GOAL, HALLWAY, HEADING_DELTA, N_HEADINGS, WALL
from mirl_env.maps import GridMap
from mirl_env.model import Motion

__all__ = ["detection_table", "line_of_sight", "sight_table", "visibility_order", "visible_cells"]

_EPS = 1e-9


def line_of_sight(
    wall: npt.NDArray[np.bool_], a: npt.ArrayLike, b: npt.ArrayLike, *, chunk: int = 8192
) -> npt.NDArray[np.bool_]:
    """Whether each segment from cell ``a[i]`` to cell ``b[i]`` is clear of walls.

    The segment joins the two cell centres; it is blocked when it touches the closed square
    of any wall cell other than its endpoints' own cells (so grazing a wall's corner, or
    squeezing diagonally between two walls, blocks sight). Exact: candidate cells are the
    3 x 3 neighbourhoods of points every half cell along the segment, and each candidate
    square is clipped against the segment (Liang-Barsky).

    Args:
        wall: ``wall[row, col]``, shape (H, W); cells outside the grid count as walls.
        a, b: (N, 2) integer (row, col) endpoints.

    Returns:
        (N,) bool.
    """
    a = np.atleast_2d(np.asarray(a, dtype=np.int64))
    b = np.atleast_2d(np.asarray(b, dtype=np.int64))
    out = np.ones(len(a), dtype=bool)
    h, w = wall.shape
    padded = np.ones((h + 2, w + 2), dtype=bool)
    padded[1:-1, 1:-1] = wall
    offsets = np.array([(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1)])  # (9, 2)
    for lo in range(0, len(a), chunk):
        pa, pb = a[lo : lo + chunk], b[lo : lo + chunk]
        if not len(pa):
            continue
        d = (pb - pa).astype(np.float64)  # (N, 2)
        n = int(np.ceil(np.abs(d).max() * 2)) + 1
        s = np.linspace(0.0, 1.0, n + 1)[None, :, None]  # (1, K, 1)
        pts = np.rint(pa[:, None, :] + s * d[:, None, :]).astype(np.int64)  # (N, K, 2) nearest cells
        # a sample point lies in its nearest cell's closed square: a wall there blocks for sure
        on_wall = padded[np.clip(pts[..., 0] + 1, 0, h + 1), np.clip(pts[..., 1] + 1, 0, w + 1)]
        on_wall &= ~((pts == pa[:, None, :]).all(-1) | (pts == pb[:, None, :]).all(-1))
        blocked = on_wall.any(axis=1)
        out[lo + np.flatnonzero(blocked)] = False
        open_ = np.flatnonzero(~blocked)  # the rest: every square the segment may touch, exactly
        if not len(open_):
            continue
        pa, pb, d, pts = pa[open_], pb[open_], d[open_], pts[open_]
        cand = (pts[:, :, None, :] + offsets[None, None]).reshape(len(pa), -1, 2)  # (N, K*9, 2)
        is_wall = padded[np.clip(cand[..., 0] + 1, 0, h + 1), np.clip(cand[..., 1] + 1, 0, w + 1)]
        own = (cand == pa[:, None, :]).all(-1) | (cand == pb[:, None, :]).all(-1)
        is_wall &= ~own
        rows = np.flatnonzero(is_wall.any(axis=1))
        if not len(rows):
            continue
        hit = _touches(pa[rows].astype(np.float64), d[rows], cand[rows].astype(np.float64)) & is_wall[rows]
        out[lo + open_[rows]] = ~hit.any(axis=1)
    return out


def _touches(a: np.ndarray, d: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """Whether segments ``a + t d`` (t in [0, 1]; a, d of shape (N, 2)) touch the closed unit
    squares around ``centre`` (N, M, 2). Returns (N, M) bool."""
    t_lo = np.zeros(centre.shape[:2])
    t_hi = np.ones(centre.shape[:2])
    for k in range(2):
        ak, dk = a[:, k, None], d[:, k, None]
        lo_edge, hi_edge = centre[..., k] - 0.5, centre[..., k] + 0.5
        moving = np.abs(dk) > 0
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = np.where(moving, (lo_edge - ak) / dk, -np.inf)
            t2 = np.where(moving, (hi_edge - ak) / dk, np.inf)
        inside = (lo_edge - _EPS <= ak) & (ak <= hi_edge + _EPS)  # used where the segment is parallel
        t_lo = np.where(moving, np.maximum(t_lo, np.minimum(t1, t2)), np.where(inside, t_lo, np.inf))
        t_hi = np.where(moving, np.minimum(t_hi, np.maximum(t1, t2)), t_hi)
    return t_lo <= t_hi + _EPS


def _patrolled(grid_map: GridMap) -> npt.NDArray[np.bool_]:
    return np.isin(grid_map.chars, [HALLWAY, GOAL])


def visibility_order(grid_map: GridMap) -> tuple[npt.NDArray[np.int64], int]:
    """Rank the patrolled cells by how readily L sees them from ``S``.

    Returns:
        ``order``: (n, 2) (row, col) of every patrolled cell, best seen first;
        ``n_sight``: how many of them L sees from ``S`` by line of sight (they come first).
    """
    patrolled = _patrolled(grid_map)
    rs, cs = np.nonzero(patrolled)
    cells = np.column_stack([rs, cs])
    start = np.array(grid_map.start)
    wall = grid_map.chars == WALL
    seen = line_of_sight(wall, np.broadcast_to(start, cells.shape), cells)
    dist = np.hypot(*(cells - start).T)
    sight = [(int(cells[i, 0]), int(cells[i, 1])) for i in np.lexsort((cs, rs, dist)) if seen[i]]
    # grow outward along the hallways (4-connected BFS over patrolled cells)
    nearest = cells[int(np.argmin(dist))]
    order: list[tuple[int, int]] = list(sight) or [(int(nearest[0]), int(nearest[1]))]
    placed = set(order)
    queue = deque(order)
    h, w = patrolled.shape
    while queue:
        r, c = queue.popleft()
        for dr, dc in HEADING_DELTA:
            nb = (r + dr, c + dc)
            if 0 <= nb[0] < h and 0 <= nb[1] < w and patrolled[nb] and nb not in placed:
                placed.add(nb)
                order.append(nb)
                queue.append(nb)
    rest = sorted(set(map(tuple, cells.tolist())) - placed)  # hallway pieces not connected to the seeds
    order.extend((int(r), int(c)) for r, c in rest)
    return np.array(order, dtype=np.int64).reshape(-1, 2), len(sight)


def visible_cells(grid_map: GridMap, observability: float | None = None) -> npt.NDArray[np.bool_]:
    """``visible[row, col]``: the cells in which L sees a patroller, shape (H, W).

    With ``observability=None``, the cells in line of sight from ``S`` (room cells
    included). With a degree of observability ``f`` in [0, 1), exactly the first
    ``round(f * n)`` of the n patrolled (hallway) cells of :func:`visibility_order`, and
    ``S`` itself: the degree is the fraction of patrolled cells L sees, as in the paper.
    With ``f = 1`` every free cell is visible (full observability).
    """
    wall = grid_map.chars == WALL
    rs, cs = np.nonzero(~wall)
    free = np.column_stack([rs, cs])
    start = np.array(grid_map.start)
    visible = np.zeros(wall.shape, dtype=bool)
    in_sight = line_of_sight(wall, np.broadcast_to(start, free.shape), free)
    visible[rs[in_sight], cs[in_sight]] = True
    visible[grid_map.start] = True
    if observability is None:
        return visible
    if not 0.0 <= observability <= 1.0:
        raise ValueError(f"observability must be in [0, 1], got {observability}")
    if observability >= 1.0:
        return ~wall
    order, _ = visibility_order(grid_map)
    visible[:] = False
    visible[grid_map.start] = True
    k = round(observability * len(order))
    visible[order[:k, 0], order[:k, 1]] = True
    return visible


def sight_table(grid_map: GridMap, subject: Motion, patroller: Motion, *, block: int = 65536) -> sp.csr_matrix:
    """``sight[cs, c]``: sparse bool (Cs, C), whether L standing on subject cell ``cs`` sees a
    patroller standing on patroller cell ``c``.

    The rule is :func:`line_of_sight` between the two cell centres (the segment from
    ``cs`` to ``c``), in every direction and at any range; a cell always sees itself. It
    holds every pair, so it costs O(Cs C) sight tests: fine on the shipped maps (69 x 31 and
    197 x 196 pairs), not on generated floors of tens of thousands of cells.

    Args:
        grid_map: the map (its walls block sight).
        subject, patroller: the motion tables whose cells index the rows and the columns.
        block: how many pairs to test at once (bounds the memory).
    """
    wall = grid_map.chars == WALL
    Cs, C = subject.n_cells, patroller.n_cells
    same = subject.cell_index[patroller.cells[:, 0], patroller.cells[:, 1]]  # (C,) subject cell of c, or -1
    rows_out: list[npt.NDArray[np.int64]] = []
    cols_out: list[npt.NDArray[np.int64]] = []
    step = max(1, block // max(C, 1))
    for lo in range(0, Cs, step):
        rows = np.arange(lo, min(lo + step, Cs))
        r = np.repeat(rows, C)
        c = np.tile(np.arange(C), len(rows))
        a, b = subject.cells[r], patroller.cells[c]
        order = np.argsort(np.abs(b - a).max(axis=1), kind="stable")  # similar lengths share a chunk
        clear = np.empty(len(r), dtype=bool)
        clear[order] = line_of_sight(wall, a[order], b[order], chunk=1024)
        clear |= same[c] == r
        rows_out.append(r[clear])
        cols_out.append(c[clear])
    rows_all = np.concatenate(rows_out) if rows_out else np.zeros(0, dtype=np.int64)
    cols_all = np.concatenate(cols_out) if cols_out else np.zeros(0, dtype=np.int64)
    table = sp.csr_matrix((np.ones(len(rows_all), dtype=bool), (rows_all, cols_all)), shape=(Cs, C), dtype=bool)
    table.sum_duplicates()
    return table


def detection_table(
    grid_map: GridMap,
    patroller: Motion,
    subject: Motion,
    *,
    radius: float = 3.0,
    fov_degrees: float = 90.0,
) -> sp.csr_matrix:
    """``detects[pose, cell]``: sparse bool (P_patroller, C_subject).

    A patroller in ``pose`` detects the subject in subject-cell ``cell`` when the distance
    between centres is at most ``radius``, the direction to it is within ``fov_degrees / 2``
    of the heading (the patroller's own cell always counts), and the line of sight is clear.
    """
    if radius < 0:
        raise ValueError(f"detection radius must be >= 0, got {radius}")
    if not 0 < fov_degrees <= 360:
        raise ValueError(f"field of view must be in (0, 360] degrees, got {fov_degrees}")
    R = int(np.floor(radius))
    dr, dc = np.mgrid[-R : R + 1, -R : R + 1]
    dr, dc = dr.ravel(), dc.ravel()
    near = dr**2 + dc**2 <= radius**2 + _EPS
    dr, dc = dr[near], dc[near]
    norm = np.hypot(dr, dc)
    rows_out: list[npt.NDArray[np.int64]] = []
    cols_out: list[npt.NDArray[np.int64]] = []
    cos_half = np.cos(np.deg2rad(fov_degrees) / 2)
    wall = grid_map.chars == WALL
    h, w = wall.shape
    for heading in range(N_HEADINGS):
        hr, hc = HEADING_DELTA[heading]
        with np.errstate(invalid="ignore", divide="ignore"):
            cos = np.where(norm > 0, (dr * hr + dc * hc) / norm, 1.0)
        ok = cos >= cos_half - _EPS
        odr, odc = dr[ok], dc[ok]
        src = np.repeat(patroller.cells, len(odr), axis=0)  # (C*K, 2)
        tgt = src + np.tile(np.column_stack([odr, odc]), (patroller.n_cells, 1))
        inside = (tgt[:, 0] >= 0) & (tgt[:, 0] < h) & (tgt[:, 1] >= 0) & (tgt[:, 1] < w)
        src, tgt = src[inside], tgt[inside]
        tcell = subject.cell_index[tgt[:, 0], tgt[:, 1]]
        keep = tcell >= 0
        src, tgt, tcell = src[keep], tgt[keep], tcell[keep]
        clear = line_of_sight(wall, src, tgt)
        pose = patroller.cell_index[src[:, 0], src[:, 1]] * N_HEADINGS + heading
        rows_out.append(pose[clear])
        cols_out.append(tcell[clear])
    rows = np.concatenate(rows_out)
    cols = np.concatenate(cols_out)
    table = sp.csr_matrix(
        (np.ones(len(rows), dtype=bool), (rows, cols)), shape=(patroller.n_poses, subject.n_cells), dtype=bool
    )
    table.sum_duplicates()
    return table
