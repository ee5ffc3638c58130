"""Tests of mirl_env.render: text, RGB, GIF and the pygame window."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np
import pytest
from gymnasium.error import DependencyNotInstalled
from PIL import Image

from mirl_env.constants import HALLWAY, HEADING_ARROW, ROOM, WALL
from mirl_env.maps import GridMap, load_map
from mirl_env.render import HumanWindow, render_ansi, render_rgb, write_gif

PX = 16


@pytest.fixture(scope="module")
def grid_map() -> GridMap:
    return load_map("hallway")


def cells_of(grid_map: GridMap, ch: str) -> list[tuple[int, int]]:
    rs, cs = np.nonzero(grid_map.chars == ch)
    return [(int(r), int(c)) for r, c in zip(rs, cs, strict=True)]


def centre(img: np.ndarray, cell: tuple[int, int], px: int = PX) -> np.ndarray:
    return img[cell[0] * px + px // 2, cell[1] * px + px // 2].astype(int)


# --- text ---------------------------------------------------------------------------------------


def test_ansi_lines_arrows_and_subject(grid_map: GridMap) -> None:
    hall = cells_of(grid_map, HALLWAY)
    (r0, c0), (r1, c1) = hall[0], hall[-1]
    subj = grid_map.start
    text = render_ansi(grid_map, patrollers=[(r0, c0, 0), (r1, c1, 1)], subject=(*subj, 3))
    lines = text.split("\n")
    assert len(lines) == grid_map.height + 1
    assert all(len(line) == grid_map.width for line in lines[:-1])
    assert lines[r0][c0] == HEADING_ARROW[0]
    assert lines[r1][c1] == HEADING_ARROW[1]
    assert lines[subj[0]][subj[1]] == "L"
    assert "\x1b" not in text
    assert lines[-1] == f"patroller_0 ({r0},{c0}) N  patroller_1 ({r1},{c1}) E  subject ({subj[0]},{subj[1]}) W"


def test_ansi_without_legend_is_the_map(grid_map: GridMap) -> None:
    text = render_ansi(grid_map, patrollers=None, legend=False)
    assert text.split("\n") == list(grid_map.rows)


def test_ansi_shared_cell_detected_and_hidden(grid_map: GridMap) -> None:
    r, c = cells_of(grid_map, HALLWAY)[3]
    text = render_ansi(grid_map, patrollers=[(r, c, 0), None, (r, c, 2)], subject=(*grid_map.start, 0), detected=True)
    lines = text.split("\n")
    assert lines[r][c] == "*"
    assert lines[grid_map.start[0]][grid_map.start[1]] == "X"
    assert "patroller_1 (not shown)" in lines[-1]
    assert "DETECTED" in lines[-1]


def test_ansi_visible_cells(grid_map: GridMap) -> None:
    hall, room, wall = cells_of(grid_map, HALLWAY)[0], cells_of(grid_map, ROOM)[0], cells_of(grid_map, WALL)[0]
    vis = np.zeros((grid_map.height, grid_map.width), dtype=bool)
    for cell in (hall, room, wall):
        vis[cell] = True
    lines = render_ansi(grid_map, patrollers=[], visible=vis, legend=False).split("\n")
    assert lines[hall[0]][hall[1]] == ":"
    assert lines[room[0]][room[1]] not in (ROOM, HALLWAY, WALL)
    assert lines[wall[0]][wall[1]] == WALL
    unseen = cells_of(grid_map, HALLWAY)[1]
    assert lines[unseen[0]][unseen[1]] == HALLWAY


def test_ansi_rejects_bad_inputs(grid_map: GridMap) -> None:
    shape = re.escape(str((grid_map.height, grid_map.width)))
    with pytest.raises(ValueError, match=shape + r".*\(3, 3\)"):
        render_ansi(grid_map, patrollers=[], visible=np.zeros((3, 3), bool))
    with pytest.raises(ValueError, match=r"patroller_0.*outside"):
        render_ansi(grid_map, patrollers=[(grid_map.height, 0, 0)])
    with pytest.raises(ValueError, match="heading"):
        render_ansi(grid_map, patrollers=[], subject=(*grid_map.start, 4))


# --- RGB ----------------------------------------------------------------------------------------


def test_rgb_shape_colours_and_patroller(grid_map: GridMap) -> None:
    wall, hall = cells_of(grid_map, WALL)[0], cells_of(grid_map, HALLWAY)[0]
    empty = render_rgb(grid_map, patrollers=[])
    assert empty.shape == (grid_map.height * PX, grid_map.width * PX, 3)
    assert empty.dtype == np.uint8
    assert not np.array_equal(centre(empty, wall), centre(empty, hall))
    assert centre(empty, wall).sum() < centre(empty, hall).sum()  # walls darker than hallway
    goal = grid_map.goals[0]
    assert not np.array_equal(centre(empty, goal), centre(empty, hall))
    with_p = render_rgb(grid_map, patrollers=[(*hall, 1)])
    assert not np.array_equal(centre(with_p, hall), centre(empty, hall))
    rows_elsewhere = np.s_[(hall[0] + 1) * PX :]  # the patroller changes nothing outside its cell's row
    assert np.array_equal(with_p[rows_elsewhere], empty[rows_elsewhere])


def test_rgb_patroller_colours_and_heading(grid_map: GridMap) -> None:
    hall = cells_of(grid_map, HALLWAY)[0]
    p0 = centre(render_rgb(grid_map, patrollers=[(*hall, 0)]), hall)
    p1 = centre(render_rgb(grid_map, patrollers=[None, (*hall, 0)]), hall)
    assert not np.array_equal(p0, p1)
    assert p0[2] > max(p0[0], p0[1])  # dark blue
    north = render_rgb(grid_map, patrollers=[(*hall, 0)])
    south = render_rgb(grid_map, patrollers=[(*hall, 2)])
    tile = np.s_[hall[0] * PX : (hall[0] + 1) * PX, hall[1] * PX : (hall[1] + 1) * PX]
    assert not np.array_equal(north[tile], south[tile])


def test_rgb_subject_and_detected(grid_map: GridMap) -> None:
    s = grid_map.start
    ok = centre(render_rgb(grid_map, patrollers=[], subject=(*s, 0)), s)
    caught = centre(render_rgb(grid_map, patrollers=[], subject=(*s, 0), detected=True), s)
    assert ok[1] > max(ok[0], ok[2])  # green
    assert caught[0] > max(caught[1], caught[2])  # red


def test_rgb_occupancy_makes_cell_redder(grid_map: GridMap) -> None:
    hall = cells_of(grid_map, HALLWAY)[0]
    occ = np.zeros((grid_map.height, grid_map.width))
    occ[hall] = 1.0
    before = centre(render_rgb(grid_map, patrollers=[]), hall)
    after = centre(render_rgb(grid_map, patrollers=[], occupancy=occ), hall)

    def redness(rgb: np.ndarray) -> int:
        return int(rgb[0]) - (int(rgb[1]) + int(rgb[2])) // 2

    assert redness(after) > redness(before) + 50
    half = occ * 0.5
    mid = centre(render_rgb(grid_map, patrollers=[], occupancy=half), hall)
    assert redness(before) < redness(mid) < redness(after)


def test_rgb_visible_and_plan_change_pixels(grid_map: GridMap) -> None:
    hall = cells_of(grid_map, HALLWAY)
    vis = np.zeros((grid_map.height, grid_map.width), dtype=bool)
    vis[hall[0]] = True
    base = render_rgb(grid_map, patrollers=[])
    seen = render_rgb(grid_map, patrollers=[], visible=vis)
    assert not np.array_equal(centre(seen, hall[0]), centre(base, hall[0]))
    assert np.array_equal(centre(seen, hall[1]), centre(base, hall[1]))
    planned = render_rgb(grid_map, patrollers=[], plan=[hall[1], hall[2]])
    dot = centre(planned, hall[1])
    assert dot[1] > max(dot[0], dot[2])  # green


def test_rgb_deterministic_and_cache_not_corrupted(grid_map: GridMap) -> None:
    occ = np.random.default_rng(0).random((grid_map.height, grid_map.width))
    vis = occ > 0.5
    kwargs = {"patrollers": [(*cells_of(grid_map, HALLWAY)[0], 2)], "subject": (*grid_map.start, 1)}
    a = render_rgb(grid_map, visible=vis, occupancy=occ, plan=[grid_map.start], **kwargs)
    b = render_rgb(grid_map, visible=vis, occupancy=occ, plan=[grid_map.start], **kwargs)
    assert np.array_equal(a, b)
    plain = render_rgb(grid_map, patrollers=[])
    a[:] = 0  # mutating an output must not leak into later renders
    assert np.array_equal(render_rgb(grid_map, patrollers=[]), plain)
    assert render_rgb(grid_map, patrollers=[], cell_px=5).shape == (grid_map.height * 5, grid_map.width * 5, 3)


def test_rgb_rejects_bad_inputs(grid_map: GridMap) -> None:
    h, w = grid_map.height, grid_map.width
    shape = re.escape(str((h, w)))
    with pytest.raises(ValueError, match=r"visible.*" + shape + r".*" + re.escape(str((w, h)))):
        render_rgb(grid_map, patrollers=[], visible=np.zeros((w, h), bool))
    with pytest.raises(ValueError, match=r"occupancy.*" + shape + r".*" + re.escape(str((h,)))):
        render_rgb(grid_map, patrollers=[], occupancy=np.zeros(h))
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        render_rgb(grid_map, patrollers=[], occupancy=np.full((h, w), 2.0))
    with pytest.raises(ValueError, match=r"patroller_1.*outside"):
        render_rgb(grid_map, patrollers=[(1, 1, 0), (-1, 0, 0)])
    with pytest.raises(ValueError, match=r"subject.*outside"):
        render_rgb(grid_map, patrollers=[], subject=(0, grid_map.width, 0))
    with pytest.raises(ValueError, match=r"plan\[1\]"):
        render_rgb(grid_map, patrollers=[], plan=[(1, 1), (99, 99)])


# --- GIF ----------------------------------------------------------------------------------------


def test_write_gif_round_trip(grid_map: GridMap, tmp_path: Path) -> None:
    hall = cells_of(grid_map, HALLWAY)
    frames = [render_rgb(grid_map, patrollers=[(*cell, 1)], cell_px=8) for cell in hall[:5]]
    target = tmp_path / "sub" / "dir" / "episode.gif"
    out = write_gif(frames, target, fps=5)
    assert out == target
    assert out.exists()
    with Image.open(out) as im:
        assert im.format == "GIF"
        assert im.n_frames == 5
        assert im.size == (grid_map.width * 8, grid_map.height * 8)
        assert im.info.get("loop") == 0
        assert im.info.get("duration") == 200
    assert sorted(p.name for p in out.parent.iterdir()) == ["episode.gif"]  # no temporary file left


def test_write_gif_overwrites_atomically(tmp_path: Path) -> None:
    target = tmp_path / "a.gif"
    target.write_bytes(b"old")
    write_gif([np.zeros((4, 6, 3), np.uint8)], target)
    with Image.open(target) as im:
        assert im.size == (6, 4)


def test_write_gif_errors(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="empty"):
        write_gif([], tmp_path / "x.gif")
    frames = [np.zeros((4, 4, 3), np.uint8), np.zeros((4, 4, 3), np.uint8), np.zeros((5, 4, 3), np.uint8)]
    with pytest.raises(ValueError, match=r"frame 2.*\(5, 4, 3\)"):
        write_gif(frames, tmp_path / "x.gif")
    with pytest.raises(ValueError, match=r"frame 0.*uint8"):
        write_gif([np.zeros((4, 4, 3), np.float32)], tmp_path / "x.gif")
    assert list(tmp_path.iterdir()) == []


# --- pygame window ------------------------------------------------------------------------------


def test_human_window_dummy_driver(grid_map: GridMap, monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("pygame")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    frame = render_rgb(grid_map, patrollers=[], cell_px=4)
    window = HumanWindow("mirl test", fps=0)
    assert not window.is_open
    try:
        window.show(frame)
        assert window.is_open
        import pygame

        surface = pygame.display.get_surface()
        assert surface.get_size() == (frame.shape[1], frame.shape[0])
        assert tuple(surface.get_at((0, 0)))[:3] == tuple(int(v) for v in frame[0, 0])
        window.show(frame)
    finally:
        window.close()
    assert not window.is_open
    window.close()  # idempotent


def test_human_window_missing_pygame(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "pygame", None)
    window = HumanWindow("mirl", fps=4)  # constructing does not need pygame
    with pytest.raises(DependencyNotInstalled, match=r"pip install 'mirl\[human\]' \(pygame-ce\)"):
        window.show(np.zeros((4, 4, 3), np.uint8))
