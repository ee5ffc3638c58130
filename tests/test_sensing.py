"""Tests of mirl_env.sensing: line of sight, L's visible cells and the detection table.

The sight rule under test is the module's documented one: the segment between two cell
centres must not touch a wall cell; a segment that grazes a wall's corner counts as
blocked. ``_exact_clear`` below implements that rule exactly (rational arithmetic, closed
cell squares) and serves as the oracle.
"""

from __future__ import annotations

import itertools
from fractions import Fraction

import numpy as np
import pytest
import scipy.sparse as sp

from mirl_env.constants import GOAL, HALLWAY, HEADING_DELTA, PATROLLER_CELLS, SUBJECT_CELLS, WALL, Heading
from mirl_env.maps import GridMap, load_map, map_from_text
from mirl_env.model import compile_motion
from mirl_env.sensing import detection_table, line_of_sight, visibility_order, visible_cells

HALF = Fraction(1, 2)


def _touches(a: tuple[int, int], b: tuple[int, int], cell: tuple[int, int]) -> bool:
    """Whether the closed segment a-b meets the closed unit square centred on ``cell``."""
    t0, t1 = Fraction(0), Fraction(1)
    for k in range(2):
        d = Fraction(b[k] - a[k])
        lo, hi = cell[k] - HALF, cell[k] + HALF
        if d == 0:
            if not lo <= a[k] <= hi:
                return False
            continue
        ta, tb = (lo - a[k]) / d, (hi - a[k]) / d
        if ta > tb:
            ta, tb = tb, ta
        t0, t1 = max(t0, ta), min(t1, tb)
        if t0 > t1:
            return False
    return True


def _exact_clear(wall: np.ndarray, a: tuple[int, int], b: tuple[int, int]) -> bool:
    """The documented sight rule, exactly; cells off the grid are walls."""
    h, w = wall.shape
    (r0, r1), (c0, c1) = sorted((a[0], b[0])), sorted((a[1], b[1]))
    for cell in itertools.product(range(r0 - 1, r1 + 2), range(c0 - 1, c1 + 2)):
        if cell in (tuple(a), tuple(b)):
            continue
        is_wall = not (0 <= cell[0] < h and 0 <= cell[1] < w) or bool(wall[cell])
        if is_wall and _touches(a, b, cell):
            return False
    return True


def _los(wall: np.ndarray, a: tuple[int, int], b: tuple[int, int]) -> bool:
    out = line_of_sight(wall, np.array([a]), np.array([b]))
    assert out.shape == (1,)
    assert out.dtype == bool
    return bool(out[0])


def _patrolled(m: GridMap) -> np.ndarray:
    return np.isin(m.chars, [HALLWAY, GOAL])


# --- line_of_sight -----------------------------------------------------------------------


def test_los_open_room_is_clear() -> None:
    wall = np.zeros((7, 7), dtype=bool)
    pairs = [((0, 0), (6, 6)), ((3, 0), (3, 6)), ((0, 3), (6, 3)), ((1, 2), (5, 3)), ((6, 0), (0, 5))]
    a = np.array([p[0] for p in pairs])
    b = np.array([p[1] for p in pairs])
    assert line_of_sight(wall, a, b).all()


@pytest.mark.parametrize(
    ("a", "b", "wall_cell"),
    [
        ((2, 0), (2, 4), (2, 2)),  # straight along a row
        ((0, 3), (4, 3), (1, 3)),  # straight along a column
        ((0, 0), (4, 4), (2, 2)),  # through a wall's centre diagonally
        ((0, 0), (2, 4), (1, 2)),
    ],
)
def test_los_wall_in_between_blocks(a: tuple[int, int], b: tuple[int, int], wall_cell: tuple[int, int]) -> None:
    wall = np.zeros((5, 5), dtype=bool)
    assert _los(wall, a, b)
    wall[wall_cell] = True
    assert not _los(wall, a, b)
    assert not _los(wall, b, a)


@pytest.mark.parametrize("wall_cell", [(0, 1), (1, 0)])
def test_los_diagonal_corner_graze_is_blocked(wall_cell: tuple[int, int]) -> None:
    """The segment (0,0)-(1,1) touches the corner of (0,1) and of (1,0): documented as blocked."""
    wall = np.zeros((3, 3), dtype=bool)
    wall[wall_cell] = True
    assert not _los(wall, (0, 0), (1, 1))
    assert not _los(wall, (1, 1), (0, 0))


def test_los_diagonal_squeeze_between_two_walls_is_blocked() -> None:
    """Two walls meeting at a corner form a closed wall; no sight through the seam."""
    wall = np.zeros((3, 3), dtype=bool)
    wall[0, 1] = wall[1, 0] = True
    assert not _los(wall, (0, 0), (1, 1))
    assert not _los(wall, (0, 0), (2, 2))


def test_los_clipping_a_wall_corner_is_blocked() -> None:
    """(0,0)-(3,4) passes through the lower-right part of cell (0,1) (columns 0.5..0.67)."""
    wall = np.zeros((4, 5), dtype=bool)
    assert _los(wall, (0, 0), (3, 4))
    wall[0, 1] = True
    assert _touches((0, 0), (3, 4), (0, 1))
    assert not _los(wall, (0, 0), (3, 4))


def test_los_near_miss_is_clear() -> None:
    """(0,0)-(2,1) passes beside the walls (0,1) and (2,0) without touching them."""
    wall = np.zeros((3, 3), dtype=bool)
    wall[2, 0] = True
    wall[0, 1] = True
    assert not _touches((0, 0), (2, 1), (2, 0))
    assert not _touches((0, 0), (2, 1), (0, 1))
    assert _los(wall, (0, 0), (2, 1))


def test_los_matches_exact_rule_single_wall_exhaustive() -> None:
    """Every segment from (0,0) in a 6x6 grid with one wall cell anywhere else."""
    h, w = 6, 6
    origin = (0, 0)
    targets = [t for t in itertools.product(range(h), range(w)) if t != origin]
    mismatches = []
    for cell in itertools.product(range(h), range(w)):
        if cell == origin:
            continue
        wall = np.zeros((h, w), dtype=bool)
        wall[cell] = True
        got = line_of_sight(wall, np.array([origin] * len(targets)), np.array(targets))
        for t, g in zip(targets, got, strict=True):
            if t == cell:
                continue
            want = _exact_clear(wall, origin, t)
            if bool(g) != want:
                mismatches.append((origin, t, cell, bool(g), want))
    assert not mismatches, f"{len(mismatches)} segments disagree with the rule, e.g. {mismatches[:5]}"


def test_los_vectorised_matches_pairwise() -> None:
    rng = np.random.default_rng(7)
    wall = rng.random((8, 8)) < 0.25
    a = rng.integers(0, 8, size=(50, 2))
    b = rng.integers(0, 8, size=(50, 2))
    batch = line_of_sight(wall, a, b)
    assert batch.shape == (50,)
    single = [_los(wall, tuple(x), tuple(y)) for x, y in zip(a, b, strict=True)]
    np.testing.assert_array_equal(batch, single)
    # symmetric
    np.testing.assert_array_equal(batch, line_of_sight(wall, b, a))


# --- visible cells from the vantage point ---------------------------------------------------


def test_hallway_line_of_sight_sees_three_patrolled_cells() -> None:
    m = load_map("hallway")
    v = visible_cells(m)
    assert v.shape == (m.height, m.width)
    assert v.dtype == bool
    seen = v & _patrolled(m)
    assert int(_patrolled(m).sum()) == 31
    assert int(seen.sum()) == 3
    assert sorted(map(tuple, np.argwhere(seen).tolist())) == [(7, 1), (8, 1), (9, 1)]
    assert v[m.start]
    assert not (v & (m.chars == WALL)).any()


@pytest.mark.parametrize("name", ["hallway", "office"])
def test_visible_cells_none_is_exact_line_of_sight(name: str) -> None:
    m = load_map(name)
    wall = m.chars == WALL
    v = visible_cells(m)
    for r, c in np.argwhere(~wall).tolist():
        want = (r, c) == m.start or _exact_clear(wall, m.start, (r, c))
        assert bool(v[r, c]) == want, (r, c)


@pytest.mark.parametrize("name", ["hallway", "office"])
@pytest.mark.parametrize("f", [0.0, 0.05, 0.1, 0.3, 0.5, 0.7, 0.9, 1.0])
def test_observability_counts(name: str, f: float) -> None:
    m = load_map(name)
    pat = _patrolled(m)
    n = int(pat.sum())
    v = visible_cells(m, f)
    assert int((v & pat).sum()) == round(f * n)
    assert v[m.start]
    free = m.chars != "#"
    if f < 1.0:
        # below full observability L sees exactly the chosen patrolled cells (and its own cell)
        assert int((v & ~pat).sum()) == 1
    else:
        np.testing.assert_array_equal(v, free)


@pytest.mark.parametrize("name", ["hallway", "office"])
def test_observability_levels_are_nested(name: str) -> None:
    m = load_map(name)
    pat = _patrolled(m)
    levels = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.75, 0.9, 1.0]
    sets = [visible_cells(m, f) & pat for f in levels]
    for lo, hi in itertools.pairwise(sets):
        assert not (lo & ~hi).any()
    np.testing.assert_array_equal(sets[-1], pat)
    # the specific levels of the brief
    v3, v5, v10 = (visible_cells(m, f) & pat for f in (0.3, 0.5, 1.0))
    assert not (v3 & ~v5).any()
    assert not (v5 & ~v10).any()
    assert int(v3.sum()) < int(v5.sum()) < int(v10.sum())


def test_low_observability_is_grown_from_what_l_sees() -> None:
    m = load_map("hallway")
    pat = _patrolled(m)
    los = visible_cells(m) & pat
    small = visible_cells(m, 2 / 31) & pat
    assert int(small.sum()) == 2
    assert not (small & ~los).any()
    exact = visible_cells(m, 3 / 31) & pat
    np.testing.assert_array_equal(exact, los)


@pytest.mark.parametrize("f", [-0.01, 1.5, 2.0, float("nan")])
def test_observability_out_of_range(f: float) -> None:
    with pytest.raises(ValueError, match="observability"):
        visible_cells(load_map("hallway"), f)


@pytest.mark.parametrize("name", ["hallway", "office"])
def test_visibility_order(name: str) -> None:
    m = load_map(name)
    pat = _patrolled(m)
    order, n_sight = visibility_order(m)
    assert order.shape == (int(pat.sum()), 2)
    cells = [tuple(x) for x in order.tolist()]
    assert len(set(cells)) == len(cells)
    assert set(cells) == set(map(tuple, np.argwhere(pat).tolist()))
    los = visible_cells(m) & pat
    assert n_sight == int(los.sum())
    assert set(cells[:n_sight]) == set(map(tuple, np.argwhere(los).tolist()))
    # sight cells nearest first
    d = [np.hypot(r - m.start[0], c - m.start[1]) for r, c in cells[:n_sight]]
    assert d == sorted(d)
    # the rest grows outward: each cell touches one placed before it (hallways are connected)
    placed = set(cells[: max(n_sight, 1)])
    for r, c in cells[max(n_sight, 1) :]:
        assert any((r + dr, c + dc) in placed for dr, dc in HEADING_DELTA), (r, c)
        placed.add((r, c))


def test_hallway_visibility_order_sees_three() -> None:
    _, n_sight = visibility_order(load_map("hallway"))
    assert n_sight == 3


# --- detection ---------------------------------------------------------------------------

ROOM11 = map_from_text(
    "\n".join(["###########", "#G........#", *["#.........#"] * 7, "#........S#", "###########"]),
    name="room11",
)
PILLAR = map_from_text(
    "\n".join(["#########", "#G......#", "#.......#", "#...#...#", "#.......#", "#......S#", "#########"]),
    name="pillar",
)
ELL = map_from_text(
    "\n".join(["#######", "#S....#", "#####.#", "#####.#", "#####G#", "#######"]),
    name="ell",
)
DOOR = map_from_text("\n".join(["#####", "##.S#", "#...#", "#..G#", "#####"]), name="door")


def _detects(m: GridMap, pat: tuple[int, int], heading: int, sub: tuple[int, int], **kw: float) -> bool:
    pm = compile_motion(m, PATROLLER_CELLS)
    sm = compile_motion(m, SUBJECT_CELLS)
    table = detection_table(m, pm, sm, **kw)
    return bool(table[pm.pose(*pat, heading), int(sm.cell_index[sub])])


@pytest.mark.parametrize("heading", list(Heading))
@pytest.mark.parametrize(
    ("forward", "right", "want"),
    [
        (1, 0, True),  # straight ahead at 1, 2, 3
        (2, 0, True),
        (3, 0, True),
        (4, 0, False),  # too far
        (-1, 0, False),  # behind
        (-3, 0, False),
        (0, 1, False),  # beside: 90 degrees off a 90-degree field of view
        (0, -1, False),
        (0, 2, False),
        (1, 1, True),  # 45 degrees: the boundary of the field of view counts
        (1, -1, True),
        (2, 2, True),
        (2, -2, True),
        (3, 3, False),  # 45 degrees but 4.24 cells away
        (2, 1, True),
        (1, 2, False),  # 63 degrees off
        (3, 1, False),  # 3.16 cells away
        (0, 0, True),  # the same cell
    ],
)
def test_detection_open_room(heading: int, forward: int, right: int, want: bool) -> None:
    fr, fc = HEADING_DELTA[heading]
    rr, rc = HEADING_DELTA[(heading + 1) % 4]
    pat = (5, 5)
    sub = (pat[0] + forward * fr + right * rr, pat[1] + forward * fc + right * rc)
    assert _detects(ROOM11, pat, heading, sub) is want


@pytest.mark.parametrize("heading", list(Heading))
def test_detection_same_cell_any_heading(heading: int) -> None:
    assert _detects(ROOM11, (3, 7), heading, (3, 7))


def test_detection_wall_between() -> None:
    assert _detects(PILLAR, (3, 3), Heading.E, (3, 3))
    assert not _detects(PILLAR, (3, 3), Heading.E, (3, 5))  # pillar at (3, 4)
    assert not _detects(PILLAR, (3, 2), Heading.E, (3, 5))
    assert _detects(PILLAR, (2, 3), Heading.E, (2, 5))  # the row above is open
    assert _detects(PILLAR, (4, 2), Heading.E, (4, 5))


def test_detection_around_a_corner() -> None:
    # corridor along row 1 turning south at column 5
    assert not _detects(ELL, (1, 3), Heading.E, (3, 5))  # 2.83 cells at 45 degrees, behind the corner
    assert not _detects(ELL, (1, 3), Heading.E, (2, 5))  # 2.24 cells at 27 degrees, behind the corner
    assert _detects(ELL, (1, 3), Heading.E, (1, 5))  # along the corridor: seen
    assert _detects(ELL, (1, 5), Heading.S, (3, 5))  # from the bend: seen
    assert _detects(ELL, (1, 4), Heading.E, (1, 5))


@pytest.mark.parametrize(
    ("m", "pat", "heading", "sub", "corner"),
    [
        (DOOR, (2, 1), Heading.N, (1, 2), (1, 1)),
        (DOOR, (2, 1), Heading.E, (1, 2), (1, 1)),
        (ELL, (1, 4), Heading.E, (2, 5), (2, 4)),  # the inside corner of the bend
        (ELL, (1, 4), Heading.S, (2, 5), (2, 4)),
    ],
    ids=["door-N", "door-E", "ell-E", "ell-S"],
)
def test_detection_through_a_grazed_wall_corner_is_blocked(
    m: GridMap, pat: tuple[int, int], heading: int, sub: tuple[int, int], corner: tuple[int, int]
) -> None:
    """The subject one diagonal step away, the segment touching only the corner of a wall:
    blocked by the documented sight rule, whichever way the patroller faces."""
    assert m.rows[corner[0]][corner[1]] == WALL
    assert abs(pat[0] - sub[0]) == abs(pat[1] - sub[1]) == 1
    assert not _detects(m, pat, heading, sub)


def test_detection_parameters() -> None:
    assert _detects(ROOM11, (5, 5), Heading.N, (2, 5))
    assert not _detects(ROOM11, (5, 5), Heading.N, (2, 5), radius=2.0)
    assert _detects(ROOM11, (5, 5), Heading.N, (3, 5), radius=2.0)
    assert _detects(ROOM11, (5, 5), Heading.N, (6, 5), fov_degrees=360.0)
    assert _detects(ROOM11, (5, 5), Heading.N, (5, 6), fov_degrees=180.0)
    assert not _detects(ROOM11, (5, 5), Heading.N, (4, 6), fov_degrees=60.0)
    assert _detects(ROOM11, (5, 5), Heading.N, (5, 5), radius=0.0)
    assert not _detects(ROOM11, (5, 5), Heading.N, (4, 5), radius=0.0)


@pytest.mark.parametrize(("kw"), [{"radius": -1.0}, {"fov_degrees": 0.0}, {"fov_degrees": 361.0}])
def test_detection_rejects_bad_parameters(kw: dict[str, float]) -> None:
    pm = compile_motion(ROOM11, PATROLLER_CELLS)
    sm = compile_motion(ROOM11, SUBJECT_CELLS)
    with pytest.raises(ValueError, match=r"radius|field of view"):
        detection_table(ROOM11, pm, sm, **kw)


def _rule_table(m: GridMap, radius: float = 3.0, fov_degrees: float = 90.0) -> np.ndarray:
    """The documented detection rule, computed cell by cell with the exact sight rule."""
    pm = compile_motion(m, PATROLLER_CELLS)
    sm = compile_motion(m, SUBJECT_CELLS)
    wall = m.chars == WALL
    out = np.zeros((pm.n_poses, sm.n_cells), dtype=bool)
    cos_half = np.cos(np.deg2rad(fov_degrees) / 2)
    for pc, (pr, pcol) in enumerate(pm.cells.tolist()):
        for sc, (sr, scol) in enumerate(sm.cells.tolist()):
            dr, dc = sr - pr, scol - pcol
            dist = float(np.hypot(dr, dc))
            if dist > radius + 1e-9:
                continue
            if dist > 0 and not _exact_clear(wall, (pr, pcol), (sr, scol)):
                continue
            for h in range(4):
                hr, hc = HEADING_DELTA[h]
                if dist == 0 or (dr * hr + dc * hc) / dist >= cos_half - 1e-9:
                    out[pc * 4 + h, sc] = True
    return out


@pytest.mark.parametrize("m", [ROOM11, PILLAR, ELL, DOOR], ids=lambda m: m.name)
def test_detection_table_matches_rule_small_maps(m: GridMap) -> None:
    pm = compile_motion(m, PATROLLER_CELLS)
    sm = compile_motion(m, SUBJECT_CELLS)
    table = detection_table(m, pm, sm)
    assert sp.issparse(table)
    assert table.shape == (pm.n_poses, sm.n_cells)
    assert table.dtype == bool
    np.testing.assert_array_equal(table.toarray(), _rule_table(m))


def test_detection_table_matches_rule_hallway() -> None:
    m = load_map("hallway")
    pm = compile_motion(m, PATROLLER_CELLS)
    sm = compile_motion(m, SUBJECT_CELLS)
    got = detection_table(m, pm, sm).toarray()
    want = _rule_table(m)
    extra = np.argwhere(got & ~want)
    missing = np.argwhere(want & ~got)
    examples = [(pm.pose_rc[p].tolist(), sm.cells[c].tolist()) for p, c in extra[:5]]
    assert len(extra) == 0, f"{len(extra)} detections through walls, e.g. (row, col, heading) -> cell {examples}"
    assert len(missing) == 0


@pytest.mark.parametrize("name", ["hallway", "office"])
def test_vantage_point_is_safe_from_the_hallway(name: str) -> None:
    m = load_map(name)
    pm = compile_motion(m, PATROLLER_CELLS)
    sm = compile_motion(m, SUBJECT_CELLS)
    table = detection_table(m, pm, sm).tocsc()
    start = int(sm.cell_index[m.start])
    hall = np.isin(m.chars[pm.cells[:, 0], pm.cells[:, 1]], [HALLWAY, GOAL])
    hall_poses = np.flatnonzero(np.repeat(hall, 4))
    assert len(hall_poses) == 4 * int(_patrolled(m).sum())
    column = table[:, start].toarray().ravel()
    assert not column[hall_poses].any()
    # the start is not undetectable altogether: a patroller standing in the room sees it
    assert column.any()
