"""An episode as an annotated GIF: a step counter, a legend, a caption, and waits fast-forwarded.

:func:`write_episode_gif` takes the map frames of one episode (:func:`mirl_env.render.render_rgb`
pictures, one per time step) and writes a GIF whose every frame shows, around the map,

* a header: the step counter ``t = k / total``, the phase the caller names for the frame
  (``observing``, ``waiting``, ``going``; the last frame says the outcome) and, inside a
  fast-forwarded stretch, the marker ``>> fast-forward: 1 frame in n``;
* a legend beside the map: the glyphs and tints of :func:`~mirl_env.render.render_rgb`,
  each drawn by ``render_rgb`` itself on a one-cell map, so the legend cannot drift from
  the picture;
* a caption below the legend: the caller's lines and a note on the frames skipped.

Which frames are kept is :func:`select_frames`: every frame in which the subject moves (its
pose changes into or out of it), short waits whole, and long waits (the observation
phase among them) one frame in ``stride`` plus the few frames before the subject moves
again, with ``stride`` chosen so that the moving part is most of the GIF.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from PIL import Image, ImageDraw, ImageFont

from mirl_env.constants import GOAL, HALLWAY, START
from mirl_env.maps import GridMap
from mirl_env.render import render_rgb, write_gif

__all__ = ["EpisodeGif", "select_frames", "write_episode_gif"]

#: Colours of the annotation: the background, text, the fast-forward marker, and each phase's word.
PAPER, INK, FAST_FORWARD = (250, 250, 247), (25, 25, 30), (200, 90, 0)
PHASE_COLORS = {"observing": (30, 70, 170), "waiting": (95, 95, 100), "going": (0, 120, 30)}
OUTCOME_COLORS = {"goal": (0, 120, 30), "detected": (200, 20, 20), "timeout": (95, 95, 100)}
#: What the last frame's header says, by outcome.
OUTCOME_WORDS = {"goal": "GOAL: reached undetected", "detected": "DETECTED", "timeout": "TIMEOUT: out of time"}
SWATCH, PAD, PANEL_WIDTH = 20, 8, 260
#: The header above the map: the counter's line (``PAD`` down) and the fast-forward marker's
#: (``PAD + 24`` down, 18 high).
HEADER_HEIGHT, MARKER_Y = 2 * PAD + 40, PAD + 24
#: Maps whose frames are at most this many pixels on each side are drawn at twice the size.
SMALL_MAP_PX = 320


@dataclass(frozen=True)
class EpisodeGif:
    """What :func:`write_episode_gif` wrote.

    Attributes:
        path: the GIF.
        kept: the episode's time steps shown, in order (the frames' ``t``).
        stride: long waits show one frame in ``stride`` (1: no frame was skipped).
    """

    path: Path
    kept: tuple[int, ...]
    stride: int

    @property
    def skipped(self) -> bool:
        return self.stride > 1


def select_frames(
    subject_poses: Sequence[int], *, long_wait: int = 12, lead: int = 4, min_budget: int = 8
) -> tuple[list[int], int]:
    """The time steps a GIF of the episode shows, and the stride of its long waits.

    Frame ``t`` is *moving* if the subject's pose at ``t`` differs from that at ``t - 1`` or
    ``t + 1``; a *wait* is a maximal run of frames that are not. Every moving frame, every
    wait of at most ``long_wait`` frames and the first and last frame are kept; a longer
    wait keeps its first frame, one in ``stride`` after it, and its last ``lead`` frames
    when the subject moves after it (what it saw before it went). ``stride`` is the
    smallest at which the long waits' frames number at most ``max(min_budget, rest // 2)``,
    ``rest`` being every other frame kept: the moving part is then most of the GIF.

    Returns:
        (kept, stride): the time steps in increasing order, and 1 if no frame is skipped.
    """
    poses = list(subject_poses)
    n = len(poses)
    if n == 0:
        raise ValueError("select_frames needs the subject's pose of at least one frame")
    moving = [(t > 0 and poses[t] != poses[t - 1]) or (t + 1 < n and poses[t + 1] != poses[t]) for t in range(n)]
    runs: list[tuple[int, int]] = []  # long waits: [a, b) with the lead frames taken out
    t = 0
    while t < n:
        if moving[t]:
            t += 1
            continue
        a = t
        while t < n and not moving[t]:
            t += 1
        if t - a > long_wait:
            runs.append((a, t - lead if t < n else t))
    in_runs = sum(b - a for a, b in runs)
    if in_runs == 0:
        return list(range(n)), 1
    rest = n - in_runs
    budget = max(min_budget, rest // 2)
    stride = max(2, math.ceil(in_runs / budget))
    skipped = {t for a, b in runs for t in range(a, b) if (t - a) % stride}
    skipped -= {0, n - 1}
    return [t for t in range(n) if t not in skipped], stride


@lru_cache(maxsize=8)
def _font(size: int) -> Any:
    try:
        return ImageFont.load_default(size=size)  # Pillow >= 10.1 with FreeType: a scalable font
    except TypeError:  # older Pillow: the fixed bitmap font
        return ImageFont.load_default()


def _swatch(rows: tuple[str, ...], **kwargs: Any) -> Image.Image:
    return Image.fromarray(render_rgb(GridMap(name="legend", rows=rows), cell_px=SWATCH, **kwargs))


def _legend(agents: Sequence[str], entries: Sequence[str]) -> list[tuple[Image.Image, str]]:
    """(swatch, text) per legend entry, in order; ``entries`` picks among
    ``visible``, ``watch``, ``plan``, ``subject``, ``patrollers``, ``cells``."""
    one = (HALLWAY,)
    items: list[tuple[Image.Image, str]] = []
    for entry in entries:
        if entry == "visible":
            items.append((_swatch(one, patrollers=None, visible=[[True]]), "blue tint: cells L sees now"))
        elif entry == "watch":
            swatch = _swatch(one, patrollers=None, occupancy=[[1.0]])
            items.append((swatch, "red: predicted watch (darker:\nmore likely a patroller sees it)"))
        elif entry == "plan":
            swatch = _swatch((HALLWAY * 2,), patrollers=None, plan=[(0, 0), (0, 1)])
            items.append((swatch, "green dots: L's planned route"))
        elif entry == "subject":
            items.append((_swatch(one, patrollers=None, subject=(0, 0, 0)), "green disc: L, the subject"))
            items.append((_swatch(one, patrollers=None, subject=(0, 0, 0), detected=True), "red disc: L detected"))
        elif entry == "patrollers":
            for i, name in enumerate(agents):
                swatch = _swatch(one, patrollers=[*([None] * i), (0, 0, 1)])
                items.append((swatch, f"{name} (its tip: where it faces)"))
        elif entry == "cells":
            items.append((_swatch((START,), patrollers=None), "S: L's start, where it observes"))
            items.append((_swatch((GOAL,), patrollers=None), "G: a goal L tries to reach"))
        else:
            raise ValueError(f"unknown legend entry {entry!r}")
    return items


def _wrap(draw: ImageDraw.ImageDraw, text: str, font: Any, width: int) -> list[str]:
    lines: list[str] = []
    for paragraph in text.split("\n"):
        line = ""
        for word in paragraph.split(" "):
            trial = f"{line} {word}".strip()
            if line and draw.textlength(trial, font=font) > width:
                lines.append(line)
                line = word
            else:
                line = trial
        lines.append(line)
    return lines


class _Layout:
    """The canvas around a map of ``(h, w)`` pixels (after scaling): header, map, panel."""

    def __init__(self, map_hw: tuple[int, int], legend: list[tuple[Image.Image, str]], caption: str) -> None:
        self.header_h = HEADER_HEIGHT
        self.map_xy = (PAD, self.header_h)
        scratch = ImageDraw.Draw(Image.new("RGB", (1, 1)))
        self.panel_x = PAD + map_hw[1] + 2 * PAD
        self.text_x = self.panel_x + 2 * SWATCH + PAD
        text_w = PANEL_WIDTH - 2 * SWATCH - PAD
        self.legend = [(img, _wrap(scratch, text, _font(13), text_w)) for img, text in legend]
        self.caption = _wrap(scratch, caption, _font(13), PANEL_WIDTH)
        legend_h = sum(max(SWATCH, 16 * len(lines)) + 6 for _, lines in self.legend)
        panel_h = 18 + legend_h + PAD + 16 * len(self.caption)
        self.size = (self.panel_x + PANEL_WIDTH + PAD, self.header_h + max(map_hw[0], panel_h) + PAD)
        self.base = Image.new("RGB", self.size, PAPER)
        draw = ImageDraw.Draw(self.base)
        y = self.header_h
        draw.text((self.panel_x, y), "legend", fill=INK, font=_font(14))
        y += 18
        for img, lines in self.legend:
            self.base.paste(img, (self.panel_x, y))
            draw.multiline_text((self.text_x, y + 2), "\n".join(lines), fill=INK, font=_font(13))
            y += max(SWATCH, 16 * len(lines)) + 6
        y += PAD
        draw.line([(self.panel_x, y - PAD // 2), (self.panel_x + PANEL_WIDTH, y - PAD // 2)], fill=(200, 200, 200))
        draw.multiline_text((self.panel_x, y), "\n".join(self.caption), fill=INK, font=_font(13))

    def frame(
        self, map_img: npt.NDArray[np.uint8], counter: str, phase: str, color: tuple[int, int, int], ff: str
    ) -> npt.NDArray[np.uint8]:
        img = self.base.copy()
        img.paste(Image.fromarray(map_img), self.map_xy)
        draw = ImageDraw.Draw(img)
        draw.text((PAD, PAD), counter, fill=INK, font=_font(20))
        x = PAD + draw.textlength(counter, font=_font(20)) + 12
        draw.text((x, PAD), phase, fill=color, font=_font(20))
        if ff:
            draw.text((PAD, MARKER_Y), ff, fill=FAST_FORWARD, font=_font(15))
        return np.asarray(img, dtype=np.uint8)


def write_episode_gif(
    frames: Sequence[npt.NDArray[np.uint8]],
    path: str | os.PathLike[str],
    *,
    subject_poses: Sequence[int],
    phases: Sequence[str],
    outcome: str,
    agents: Sequence[str],
    caption: str,
    legend: Sequence[str] = ("visible", "watch", "plan", "subject", "patrollers", "cells"),
    fps: float = 6.0,
    scale: int | None = None,
    hold_last_s: float = 1.5,
    long_wait: int = 12,
) -> EpisodeGif:
    """Write one episode's frames as an annotated GIF, long waits fast-forwarded (:func:`select_frames`).

    Parameters
    ----------
    frames : the map frame at each time step ``t = 0 .. T``, uint8 of one shape (h, w, 3).
    path : destination (written atomically, parents created).
    subject_poses : the subject's pose (any comparable id) at each frame: what decides the waits.
    phases : the word the counter shows at each frame (``"observing"``, ``"waiting"``, ``"going"``).
    outcome : ``"goal"``, ``"detected"`` or ``"timeout"``: what the last frame says.
    agents : the patrollers' names, for the legend's glyphs (patroller ``i`` in its colour).
    caption : text under the legend (config, method, outcome; ``\\n`` breaks a line); a note
        of the frames skipped is added when some are.
    legend : which entries the legend shows (see the module docstring's list).
    scale : each map pixel becomes ``scale x scale`` pixels; default 2 for frames of at most
        :data:`SMALL_MAP_PX` pixels a side (the hallway), else 1.
    hold_last_s : the last frame stays this long (it is repeated; Pillow merges repeats).
    long_wait : waits longer than this many frames are fast-forwarded (:func:`select_frames`).

    Returns
    -------
    EpisodeGif : the path, the time steps shown and the stride of the skipped waits.
    """
    n = len(frames)
    if n == 0:
        raise ValueError("write_episode_gif needs at least one frame, got an empty sequence")
    if len(subject_poses) != n or len(phases) != n:
        raise ValueError(f"{n} frames need {n} subject poses and phases, got {len(subject_poses)} and {len(phases)}")
    first = np.asarray(frames[0])
    if scale is None:
        scale = 2 if max(first.shape[:2]) <= SMALL_MAP_PX else 1
    if int(scale) < 1:
        raise ValueError(f"scale must be at least 1, got {scale}")
    kept, stride = select_frames(subject_poses, long_wait=long_wait)
    total = n - 1
    if stride > 1:
        note = (
            f"Frames skipped: waits of over {long_wait} steps (the observation among them) show 1 frame in {stride}; "
            f"{len(kept)} of {n} frames shown."
        )
        caption = f"{caption}\n{note}"
    layout = _Layout((first.shape[0] * scale, first.shape[1] * scale), _legend(agents, legend), caption)
    out = []
    for i, t in enumerate(kept):
        big = np.repeat(np.repeat(np.asarray(frames[t], dtype=np.uint8), scale, axis=0), scale, axis=1)
        fast = i + 1 < len(kept) and kept[i + 1] > t + 1  # frames are skipped after this one
        ff = f">> fast-forward: 1 frame in {stride}" if fast else ""
        if t == total:
            word, color = OUTCOME_WORDS.get(outcome, outcome.upper()), OUTCOME_COLORS.get(outcome, INK)
        else:
            word, color = phases[t], PHASE_COLORS.get(phases[t], INK)
        out.append(layout.frame(big, f"t = {t} / {total}", word, color, ff))
    out += [out[-1]] * max(0, round(hold_last_s * fps) - 1)
    return EpisodeGif(path=write_gif(out, path, fps=fps), kept=tuple(kept), stride=stride)
