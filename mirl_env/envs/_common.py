"""What the envs share: observation vectors, action masks, rendering, and the checks of
actions, reset options and the order of calls."""

from __future__ import annotations

import functools
import reprlib
from collections.abc import Collection, Mapping, Sequence
from typing import Any

import gymnasium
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
def feature_rows(model: WorldModel, subject: bool) -> list[list[float]]:
    """Per pose: row / (H-1), col / (W-1), heading one-hot; computed once per model."""
    motion = model.subject if subject else model.patroller
    h, w = model.grid_map.height, model.grid_map.width
    rc = motion.pose_rc
    onehot = np.eye(N_HEADINGS)[rc[:, 2]]
    table = np.column_stack([rc[:, 0] / max(h - 1, 1), rc[:, 1] / max(w - 1, 1), onehot])
    return table.tolist()


def _pose_features(world: PatrolWorld, pose: int, *, subject: bool = False) -> list[float]:
    return feature_rows(world.model, subject)[pose][:]  # a copy: callers extend it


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
    """An action as an int, or ValueError saying what is allowed.

    Taken: a Python or numpy integer (an :class:`~mirl_env.constants.Action`, ``np.int64``),
    an integral float (``4.0``), or a 0-d array or tensor holding one. Refused: booleans
    (``True`` is not action 1), other floats (``1.5``, NaN, infinity), strings, None, and
    arrays of any shape but ``()``.
    """
    value = action
    if getattr(action, "shape", ()) == () and callable(getattr(action, "item", None)):
        value = action.item()  # a numpy scalar, a 0-d array or tensor: its Python number
    ok = False
    if not isinstance(value, bool) and getattr(value, "shape", ()) == ():
        try:
            a = int(value)
            ok = bool(a == value)
        except (TypeError, ValueError, OverflowError):
            pass
    if not ok or not 0 <= a < N_ACTIONS:
        names = ", ".join(f"{m.value}={m.name}" for m in Action)
        raise ValueError(f"invalid action {action!r} for {who}: expected an int in 0..4 ({names})")
    return a


class ResetNeeded(RuntimeError, gymnasium.error.ResetNeeded):
    """``step()`` on an env whose episode has not begun (no ``reset()`` yet) or has ended.

    A ``RuntimeError``, and Gymnasium's own ``gymnasium.error.ResetNeeded`` (which the
    order-enforcing wrapper of ``gymnasium.make`` raises for a step before any reset), so
    catching either catches every env's refusal.
    """


def reset_options(options: Any, known: Collection[str], who: str, *, ignored: Collection[str] = ()) -> dict[str, Any]:
    """A ``reset(options=...)`` argument as a dict of the ``known`` keys it holds.

    None and ``{}`` give ``{}``. Anything but a mapping is a ``TypeError``; a key neither in
    ``known`` nor in ``ignored`` is a ``ValueError`` that lists the known ones. Keys in
    ``ignored`` are dropped. ``who`` names the env in the messages.
    """
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise TypeError(
            f"{who}.reset: options must be None or a dict of option names, "
            f"got {type(options).__name__} {reprlib.repr(options)}"
        )
    unknown = [k for k in options if k not in known and k not in ignored]
    if unknown:
        raise ValueError(f"{who}.reset: unsupported reset options {unknown}; the known ones are {sorted(known)}")
    return {k: v for k, v in options.items() if k in known}


def _as_list(x: Any) -> list[Any] | None:
    """A list or tuple (or numpy array) as a list, else None (a string or mapping is None too)."""
    if isinstance(x, np.ndarray):
        x = x.tolist()
    if isinstance(x, Sequence) and not isinstance(x, str | bytes):
        return list(x)
    return None


def start_poses(model: WorldModel, given: Any, who: str) -> list[int] | None:
    """The patrollers' start pose ids for ``reset(options={"patrollers": given})``.

    ``given`` holds one ``(row, col, heading)`` per patroller, in the config's order: ints,
    a cell of the map the patrollers may stand on (``patrollers.cells``), heading 0..3
    (N, E, S, W). None gives None (random starts, or the config's ``start``). Anything else
    is a ``ValueError`` naming the pose at fault; ``who`` names the env.
    """
    if given is None:
        return None
    n = len(model.config.agent_names)
    what = f"{who}.reset: options['patrollers']"
    rows = _as_list(given)
    if rows is None:
        raise ValueError(f"{what} must be a list of {n} (row, col, heading) poses, got {reprlib.repr(given)}")
    if len(rows) != n:
        raise ValueError(f"{what} needs {n} (row, col, heading) poses, one per patroller, got {len(rows)}")
    grid = model.grid_map
    cells = model.patroller.cell_index
    poses = []
    for i, pose in enumerate(rows):
        at = f"{what}[{i}]"
        xs = _as_list(pose)
        if (
            xs is None
            or len(xs) != 3
            or not all(isinstance(x, int | np.integer) and not isinstance(x, bool) for x in xs)
        ):
            raise ValueError(f"{at} must be a (row, col, heading) triple of ints, got {pose!r}")
        row, col, heading = (int(x) for x in xs)
        if not (0 <= row < grid.height and 0 <= col < grid.width):
            raise ValueError(
                f"{at} = {pose!r}: ({row}, {col}) is outside the map ({grid.height} rows, {grid.width} columns)"
            )
        if cells[row, col] < 0:
            raise ValueError(
                f"{at} = {pose!r}: ({row}, {col}) is {grid.rows[row][col]!r}, not a cell patrollers may stand on "
                f"({model.config.patrollers.cells!r})"
            )
        if not 0 <= heading < N_HEADINGS:
            raise ValueError(f"{at} = {pose!r}: heading must be 0..3 (N, E, S, W), got {heading}")
        poses.append(model.patroller.pose(row, col, heading))
    return poses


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
