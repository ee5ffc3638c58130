"""Tests of mirl_env.render_gif: which frames an episode GIF keeps, and the counter, legend and caption around the map."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from mirl_env.constants import HALLWAY
from mirl_env.maps import GridMap, load_map
from mirl_env.render import PATROLLER_COLORS, render_rgb
from mirl_env.render_gif import HEADER_HEIGHT, MARKER_Y, PAD, select_frames, write_episode_gif

PX = 16


def test_a_long_wait_keeps_one_frame_in_stride_and_the_lead_before_l_moves() -> None:
    # L still for t = 0..29, moving from t = 29 (its pose changes at 30): t = 0..28 is a wait
    # of 29 frames, of which the last 4 (25..28) are the lead; 25 frames in the long wait,
    # 8 others, a budget of max(8, 8 // 2) = 8 frames: stride ceil(25 / 8) = 4.
    poses = [0] * 30 + [1, 2, 3]
    kept, stride = select_frames(poses)
    assert stride == 4
    assert kept == [0, 4, 8, 12, 16, 20, 24, *range(25, 33)]


def test_short_waits_are_kept_whole() -> None:
    poses = [0] * 5 + [1, 2] + [2] * 12 + [3]  # waits of 5 and 12 frames: none over 12
    assert select_frames(poses) == (list(range(len(poses))), 1)


def test_the_moving_part_is_most_of_the_gif() -> None:
    poses = [0] * 214 + list(range(1, 26))  # the first run's shape: a long observation, then L goes
    kept, stride = select_frames(poses)
    moving = [t for t in kept if t >= 213]
    assert len(moving) > len(kept) / 2
    assert len(kept) < len(poses) / 3
    assert kept[0] == 0
    assert kept[-1] == len(poses) - 1
    assert all(t in kept for t in range(209, len(poses)))  # the lead and every moving frame
    # an episode L spends waiting (a timeout at S) still starts, ends and is short
    kept, stride = select_frames([7] * 400)
    assert kept[0] == 0
    assert kept[-1] == 399
    assert len(kept) <= 10
    assert stride >= 40


def test_select_frames_needs_a_pose() -> None:
    with pytest.raises(ValueError, match="at least one frame"):
        select_frames([])


@pytest.fixture(scope="module")
def grid_map() -> GridMap:
    return load_map("hallway")


def _episode(grid_map: GridMap) -> tuple[list[np.ndarray], list[int], list[str]]:
    """40 frames: L waits at S for t = 0..29 while a patroller walks, then steps through the hallway."""
    hall = [(int(r), int(c)) for r, c in zip(*np.nonzero(grid_map.chars == HALLWAY), strict=True)]
    frames, poses, phases = [], [], []
    for t in range(40):
        me = (*grid_map.start, 0) if t < 30 else (*hall[t - 30], 0)
        frames.append(render_rgb(grid_map, patrollers=[(*hall[t % len(hall)], 1)], subject=me))
        poses.append(0 if t < 30 else t)
        phases.append("observing" if t < 30 else "going")
    return frames, poses, phases


def _frames(path: Path) -> list[np.ndarray]:
    out = []
    with Image.open(path) as im:
        for k in range(im.n_frames):
            im.seek(k)
            out.append(np.asarray(im.convert("RGB")))
    return out


def test_the_gif_has_a_header_a_legend_and_fewer_frames(grid_map: GridMap, tmp_path: Path) -> None:
    frames, poses, phases = _episode(grid_map)
    h, w = grid_map.height * PX, grid_map.width * PX
    gif = write_episode_gif(
        frames, tmp_path / "e.gif", subject_poses=poses, phases=phases, outcome="goal",
        agents=["patroller_0"], caption="hallway, a test", scale=1,
    )  # fmt: skip
    # waits of t = 0..28: 25 frames in the long wait, 15 others, stride ceil(25 / 8) = 4
    assert (gif.stride, gif.kept) == (4, (0, 4, 8, 12, 16, 20, 24, *range(25, 40)))
    shown = _frames(gif.path)
    assert len(shown) == len(gif.kept) < len(frames)  # the held last frame merges into one
    H, W, _ = shown[0].shape
    assert w + 200 <= W
    assert HEADER_HEIGHT + h <= H
    # the map sits below the header, at scale 1 (GIF quantisation may move a colour slightly)
    for k, t in ((0, 0), (-1, 39)):
        shown_map = shown[k][HEADER_HEIGHT : HEADER_HEIGHT + h, PAD : PAD + w].astype(int)
        assert np.abs(shown_map - frames[t]).mean() < 3
    # the counter changes from frame to frame; the legend panel does not (but for each
    # frame's own GIF palette)
    counter = (slice(0, MARKER_Y), slice(0, w))
    assert all(not np.array_equal(a[counter], b[counter]) for a, b in itertools.pairwise(shown))
    panel = (slice(HEADER_HEIGHT, H), slice(PAD + w + PAD, W))
    assert np.abs(shown[0][panel].astype(int) - shown[-1][panel]).mean() < 0.5
    assert (shown[0][panel].astype(int).sum(axis=2) < 200).sum() > 500  # and it holds text
    # the legend draws patroller_0's glyph in its colour
    near = np.abs(shown[0][panel].astype(int) - PATROLLER_COLORS[0]).sum(axis=2) < 30
    assert near.sum() > 20


def test_the_fast_forward_marker_shows_where_frames_are_skipped(grid_map: GridMap, tmp_path: Path) -> None:
    frames, poses, phases = _episode(grid_map)
    gif = write_episode_gif(
        frames, tmp_path / "e.gif", subject_poses=poses, phases=phases, outcome="detected",
        agents=["patroller_0"], caption="c", scale=1,
    )  # fmt: skip
    marker = [f[MARKER_Y : HEADER_HEIGHT - PAD] for f in _frames(gif.path)]
    inked = [bool((m.astype(int).sum(axis=2) < 500).any()) for m in marker]
    skipped_after = [b > a + 1 for a, b in zip(gif.kept, gif.kept[1:], strict=False)] + [False]
    assert inked == skipped_after
    assert inked[:6] == [True] * 6
    assert not any(inked[6:])


def test_write_episode_gif_checks_its_inputs(grid_map: GridMap, tmp_path: Path) -> None:
    frames, poses, phases = _episode(grid_map)
    common = {"outcome": "goal", "agents": ["patroller_0"], "caption": ""}
    with pytest.raises(ValueError, match="40 frames need 40 subject poses"):
        write_episode_gif(frames, tmp_path / "x.gif", subject_poses=poses[:-1], phases=phases, **common)
    with pytest.raises(ValueError, match="empty"):
        write_episode_gif([], tmp_path / "x.gif", subject_poses=[], phases=[], **common)
    with pytest.raises(ValueError, match="scale"):
        write_episode_gif(frames, tmp_path / "x.gif", subject_poses=poses, phases=phases, scale=0, **common)
    with pytest.raises(ValueError, match="legend entry"):
        write_episode_gif(frames, tmp_path / "x.gif", subject_poses=poses, phases=phases, legend=["x"], **common)
    assert list(tmp_path.iterdir()) == []
