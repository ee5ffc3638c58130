"""Tests of mirl_env.maps: the shipped maps, validation errors and the office generator."""

from __future__ import annotations

import re
from collections import deque
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mirl_env.constants import GOAL, HALLWAY, LEGEND, ROOM, START, SUBJECT_CELLS, WALL
from mirl_env.maps import GridMap, MapError, load_map, map_from_text, office_floor

SMALL = "#.G\n#S#\n"


def _write(tmp_path: Path, text: str, name: str = "bad_map.txt") -> Path:
    path = tmp_path / name
    path.write_bytes(text.encode("utf-8"))
    return path


def _reachable_from(grid_map: GridMap, origin: tuple[int, int]) -> set[tuple[int, int]]:
    """Independent BFS over the subject's cells (4-connected)."""
    seen = {origin}
    queue = deque([origin])
    while queue:
        r, c = queue.popleft()
        for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
            nr, nc = r + dr, c + dc
            if (
                0 <= nr < grid_map.height
                and 0 <= nc < grid_map.width
                and (nr, nc) not in seen
                and grid_map.rows[nr][nc] in SUBJECT_CELLS
            ):
                seen.add((nr, nc))
                queue.append((nr, nc))
    return seen


def _assert_names_location(exc: MapError, path: Path, line: int, column: int) -> None:
    msg = str(exc)
    assert str(path) in msg, msg
    assert re.search(rf"\bline {line}\b", msg), msg
    assert re.search(rf"\bcolumn {column}\b", msg), msg


# --- the shipped hallway map --------------------------------------------------------------


def test_hallway_dimensions_and_name() -> None:
    m = load_map("hallway")
    assert m.height == 17
    assert m.width == 9
    assert len(m.rows) == 17
    assert all(len(r) == 9 for r in m.rows)
    assert m.chars.shape == (17, 9)
    assert m.name == "hallway"
    assert m.source.endswith("hallway.txt")


def test_hallway_patrolled_cells_form_the_bracket() -> None:
    m = load_map("hallway")
    patrolled = np.isin(m.chars, [HALLWAY, GOAL])
    expected = np.zeros((17, 9), dtype=bool)
    expected[0:17, 1] = True
    expected[0, 1:9] = True
    expected[16, 1:9] = True
    np.testing.assert_array_equal(patrolled, expected)
    assert int(patrolled.sum()) == 31


def test_hallway_goals_and_start() -> None:
    m = load_map("hallway")
    assert m.goals == ((0, 8), (16, 8))
    assert int((m.chars == START).sum()) == 1
    r, c = m.start
    assert m.chars[r, c] == START
    # the vantage point lies in the side room, off the patrolled hallway
    assert c > 1
    assert 0 < r < 16
    neighbours = {m.chars[r + dr, c + dc] for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1))}
    assert HALLWAY not in neighbours
    assert GOAL not in neighbours


def test_hallway_goals_reachable_and_hash_stable() -> None:
    m = load_map("hallway")
    reach = _reachable_from(m, m.start)
    assert all(g in reach for g in m.goals)
    assert m.hash == load_map("hallway").hash
    assert re.fullmatch(r"[0-9a-f]{16}", m.hash)
    assert str(m) == "\n".join(m.rows)


def test_office_map_loads() -> None:
    m = load_map("office")
    assert m.name == "office"
    assert int((m.chars == START).sum()) == 1
    assert len(m.goals) >= 1
    assert set(np.unique(m.chars)) <= set(LEGEND)
    assert int((m.chars == HALLWAY).sum()) > 31
    assert int((m.chars == ROOM).sum()) > 0
    reach = _reachable_from(m, m.start)
    assert all(g in reach for g in m.goals)
    assert m.hash != load_map("hallway").hash


def test_load_map_by_path_equals_by_name(tmp_path: Path) -> None:
    shipped = load_map("hallway")
    path = _write(tmp_path, "\n".join(shipped.rows) + "\n", "copy.txt")
    copy = load_map(path)
    assert copy.rows == shipped.rows
    assert copy.hash == shipped.hash
    assert copy.name == "copy"
    assert copy.source == str(path)


def test_load_map_unknown_name_raises() -> None:
    with pytest.raises(FileNotFoundError, match="no_such_map"):
        load_map("no_such_map")


# --- validation errors: file, line and column in the message ----------------------------


def test_unknown_character_exact_location(tmp_path: Path) -> None:
    text = "#.......G\n#.#######\n#.#rxrS##\n"
    path = _write(tmp_path, text)
    with pytest.raises(MapError) as info:
        load_map(path)
    _assert_names_location(info.value, path, 3, 5)
    assert "'x'" in str(info.value)


@pytest.mark.parametrize(
    ("text", "line", "column", "char"),
    [
        ("x.G\n#S#\n", 1, 1, "x"),
        ("#.G\n#S#\n##?\n", 3, 3, "?"),
        ("#.G\n#S# \n", 2, 4, " "),
        ("#.G\n\t#S\n", 2, 1, "\t"),
    ],
)
def test_unknown_character_locations(tmp_path: Path, text: str, line: int, column: int, char: str) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(MapError) as info:
        load_map(path)
    _assert_names_location(info.value, path, line, column)
    assert repr(char) in str(info.value)


def test_no_start(tmp_path: Path) -> None:
    path = _write(tmp_path, "#.G\n#r#\n")
    with pytest.raises(MapError, match="'S'") as info:
        load_map(path)
    msg = str(info.value)
    assert str(path) in msg
    assert "line" in msg
    assert "column" in msg


def test_two_starts_names_the_second(tmp_path: Path) -> None:
    path = _write(tmp_path, "#.G\n#S#\n#.#\n##S\n")
    with pytest.raises(MapError) as info:
        load_map(path)
    _assert_names_location(info.value, path, 4, 3)
    assert "line 2, column 2" in str(info.value)  # where the first one is


def test_no_goal(tmp_path: Path) -> None:
    path = _write(tmp_path, "#..\n#S#\n")
    with pytest.raises(MapError, match="'G'") as info:
        load_map(path)
    msg = str(info.value)
    assert str(path) in msg
    assert "line" in msg
    assert "column" in msg


def test_unreachable_goal_names_the_goal(tmp_path: Path) -> None:
    path = _write(tmp_path, "#.G#G\n#S###\n")
    with pytest.raises(MapError, match="reached") as info:
        load_map(path)
    _assert_names_location(info.value, path, 1, 5)


def test_no_hallway(tmp_path: Path) -> None:
    path = _write(tmp_path, "#rG\n#S#\n")
    with pytest.raises(MapError, match="hallway") as info:
        load_map(path)
    msg = str(info.value)
    assert str(path) in msg
    assert "line" in msg
    assert "column" in msg


@pytest.mark.parametrize("text", ["", "\n", "   \n\n", "\r\n\r\n", " \t \n"])
def test_empty_or_blank_file(tmp_path: Path, text: str) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(MapError, match="empty") as info:
        load_map(path)
    _assert_names_location(info.value, path, 1, 1)


def test_map_error_is_a_value_error() -> None:
    assert issubclass(MapError, ValueError)
    with pytest.raises(ValueError, match="'S'"):
        map_from_text("#.G\n")


def test_map_from_text_reports_given_source() -> None:
    with pytest.raises(MapError, match=r"^somewhere\.txt, line 1, column 2"):
        map_from_text("#x\n", source="somewhere.txt")


# --- tolerated variations ------------------------------------------------------------------


@pytest.mark.parametrize(
    "variant",
    [
        "#.G\r\n#S#\r\n",
        "#.G\r\n#S#",
        "#.G\n#S#",
        "#.G\n#S#\n\n\n",
        "#.G\r\n#S#\r\n\r\n",
    ],
)
def test_line_endings_and_trailing_newlines(tmp_path: Path, variant: str) -> None:
    plain = map_from_text(SMALL)
    assert map_from_text(variant).rows == plain.rows
    loaded = load_map(_write(tmp_path, variant, "variant.txt"))
    assert loaded.rows == plain.rows
    assert loaded.hash == plain.hash


def test_ragged_lines_are_padded_with_walls() -> None:
    m = map_from_text("#.......G\n#.\n#S\n#..")
    assert m.width == 9
    assert m.height == 4
    assert m.rows == ("#.......G", "#.#######", "#S#######", "#..######")
    assert all(len(r) == 9 for r in m.rows)
    assert int((m.chars == WALL).sum()) == 1 + 8 + 8 + 7


def test_chars_matches_rows() -> None:
    m = map_from_text("#.G\n#S\n")
    assert m.chars.shape == (m.height, m.width)
    for r, row in enumerate(m.rows):
        assert "".join(m.chars[r]) == row


def test_start_and_goals_in_reading_order() -> None:
    m = map_from_text("G.G\n#S#\n#.G\n")
    assert m.start == (1, 1)
    assert m.goals == ((0, 0), (0, 2), (2, 2))


# --- the office floor generator ----------------------------------------------------------


def _check_office_floor(m: GridMap, width: int, height: int) -> None:
    assert m.width == width
    assert m.height == height
    assert int((m.chars == START).sum()) == 1
    assert int((m.chars == GOAL).sum()) >= 1
    assert int((m.chars == HALLWAY).sum()) > 0
    assert set(np.unique(m.chars)) <= set(LEGEND)
    reach = _reachable_from(m, m.start)
    for g in m.goals:
        assert g in reach, f"goal {g} unreachable from {m.start}"


def test_office_floor_200_by_200() -> None:
    m = office_floor(200, 200, seed=0)
    _check_office_floor(m, 200, 200)
    assert m.source == "<generated>"
    # the generated text round-trips through the validator
    assert map_from_text(str(m)).rows == m.rows


def test_office_floor_deterministic_per_seed() -> None:
    a = office_floor(200, 200, seed=3)
    b = office_floor(200, 200, seed=3)
    assert a.rows == b.rows
    assert a.hash == b.hash


def test_office_floor_seeds_differ() -> None:
    a = office_floor(200, 200, seed=0)
    b = office_floor(200, 200, seed=1)
    assert a.rows != b.rows
    assert a.hash != b.hash


@settings(max_examples=40, deadline=None)
@given(
    width=st.integers(min_value=10, max_value=60),
    height=st.integers(min_value=10, max_value=60),
    seed=st.integers(min_value=0, max_value=2**31 - 1),
)
def test_office_floor_invariants_small(width: int, height: int, seed: int) -> None:
    _check_office_floor(office_floor(width, height, seed=seed), width, height)


@settings(max_examples=20, deadline=None)
@given(
    spacing=st.integers(min_value=5, max_value=9),
    extra_w=st.integers(min_value=0, max_value=30),
    extra_h=st.integers(min_value=0, max_value=30),
    seed=st.integers(min_value=0, max_value=1000),
)
def test_office_floor_invariants_spacing(spacing: int, extra_w: int, extra_h: int, seed: int) -> None:
    width, height = spacing + 3 + extra_w, spacing + 3 + extra_h
    _check_office_floor(office_floor(width, height, seed=seed, spacing=spacing), width, height)


@pytest.mark.parametrize(("width", "height", "spacing"), [(9, 20, 7), (20, 9, 7), (20, 20, 4)])
def test_office_floor_rejects_bad_sizes(width: int, height: int, spacing: int) -> None:
    with pytest.raises(ValueError, match="at least"):
        office_floor(width, height, seed=0, spacing=spacing)
