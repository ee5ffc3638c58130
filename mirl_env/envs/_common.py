"""What both envs share: observation vectors, action masks, rendering and action checks."""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
import numpy.typing as npt
from gymnasium import spaces

from mirl_env.constants import N_ACTIONS, N_HEADINGS, Action
from mirl_env.render import HumanWindow, render_ansi, render_rgb
from mirl_env.world import PatrolWorld, WorldModel

RENDER_MODES = ["ansi", "rgb_array", "human"]
RENDER_FPS = 4
SUBJECT_OWN = 7  # row, col, heading one-hot (4), time
SUBJECT_PER_PATROLLER = 9  # seen now, ever seen, row, col, heading one-hot (4), age


def subject_space(n_patrollers: int) -> spaces.Box:
    """The subject's observation: a float32 Box in [0, 1]; layout in :func:`subject_observation`."""
    n = SUBJECT_OWN + SUBJECT_PER_PATROLLER * n_patrollers
    return spaces.Box(0.0, 1.0, shape=(n,), dtype=np.float32)


def patroller_space(n_patrollers: int) -> spaces.Box:
    """A patroller's observation: own pose, time, interacting flag, the others' poses."""
    n = 8 + 6 * (n_patrollers - 1)
    return spaces.Box(0.0, 1.0, shape=(n,), dtype=np.float32)


@functools.lru_cache(maxsize=64)
def _feature_rows(model: WorldModel, subject: bool) -> list[list[float]]:
    """Per pose: row / (H-1), col / (W-1), heading one-hot; computed once per model."""
    motion = model.subject if subject else model.patroller
    h, w = model.grid_map.height, model.grid_map.width
    rc = motion.pose_rc
    onehot = np.eye(N_HEADINGS)[rc[:, 2]]
    table = np.column_stack([rc[:, 0] / max(h - 1, 1), rc[:, 1] / max(w - 1, 1), onehot])
    return table.tolist()


def _pose_features(world: PatrolWorld, pose: int, *, subject: bool = False) -> list[float]:
    return _feature_rows(world.model, subject)[pose][:]  # a copy: callers extend it


def subject_observation(world: PatrolWorld) -> npt.NDArray[np.float32]:
    """The subject's view, shape (7 + 9 N,), all in [0, 1].

    ``[0:2]`` own row / (H-1), col / (W-1); ``[2:6]`` own heading one-hot (N, E, S, W);
    ``[6]`` time / max_steps. Then for each patroller ``i``, 9 values from ``7 + 9 i``:
    seen now, ever seen, last seen row / (H-1), col / (W-1), heading one-hot (zeros if
    never seen), and the age of that sighting / max_steps (1 if never seen).
    """
    T = world.max_steps
    out = _pose_features(world, world.subject, subject=True)
    out.append(min(world.t, T) / T)
    zeros = [0.0] * (2 + N_HEADINGS)
    for i in range(world.n):
        last = world.last_seen[i]
        if last < 0:
            out += [0.0, 0.0, *zeros, 1.0]
        else:
            out += [
                float(world.seen_now[i]),
                1.0,
                *_pose_features(world, last),
                min(world.t - world.last_seen_t[i], T) / T,
            ]
    return np.array(out, dtype=np.float32)


def patroller_observation(world: PatrolWorld, i: int) -> npt.NDArray[np.float32]:
    """Patroller ``i``'s view, shape (8 + 6 (N-1),): own pose (6), time, interacting flag,
    then each other patroller's pose (6), with the layout of :func:`subject_observation`."""
    out = _pose_features(world, world.patrollers[i])
    out += [min(world.t, world.max_steps) / world.max_steps, float(world.interaction_of(i) is not None)]
    for j in range(world.n):
        if j != i:
            out += _pose_features(world, world.patrollers[j])
    return np.array(out, dtype=np.float32)


def check_action(action: Any, who: str) -> int:
    """An action as int, or ValueError saying what is allowed."""
    try:
        a = int(action)
        ok = a == action or (isinstance(action, np.ndarray) and action.shape == ())
    except (TypeError, ValueError):
        ok = False
    if not ok or not 0 <= a < N_ACTIONS:
        names = ", ".join(f"{m.value}={m.name}" for m in Action)
        raise ValueError(f"invalid action {action!r} for {who}: expected an int in 0..4 ({names})")
    return a


class Renderer:
    """Draws a world in one of :data:`RENDER_MODES`; owns the pygame window in human mode."""

    def __init__(self, render_mode: str | None, title: str):
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be one of {RENDER_MODES} or None, got {render_mode!r}")
        self.mode = render_mode
        self.title = title
        self._window: HumanWindow | None = None

    def frame(self, world: PatrolWorld, **overlays: Any) -> npt.NDArray[np.uint8]:
        return render_rgb(
            world.model.grid_map,
            patrollers=[world.pose_rc(p) for p in world.patrollers],
            subject=world.pose_rc(world.subject, subject=True),
            visible=world.visible_now,
            detected=world.detected,
            **overlays,
        )

    def text(self, world: PatrolWorld) -> str:
        return (
            render_ansi(
                world.model.grid_map,
                patrollers=[world.pose_rc(p) for p in world.patrollers],
                subject=world.pose_rc(world.subject, subject=True),
                visible=world.visible_now,
                detected=world.detected,
            )
            + f"\nt={world.t}"
        )

    def render(self, world: PatrolWorld) -> Any:
        if self.mode is None:
            return None
        if self.mode == "ansi":
            return self.text(world)
        frame = self.frame(world)
        if self.mode == "rgb_array":
            return frame
        if self._window is None:
            self._window = HumanWindow(self.title, RENDER_FPS)
        self._window.show(frame)
        return None

    def close(self) -> None:
        if self._window is not None:
            self._window.close()
            self._window = None
