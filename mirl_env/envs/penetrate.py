"""The subject's Gymnasium environment."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from gymnasium import spaces

from mirl_env.config import EnvConfig
from mirl_env.constants import N_ACTIONS
from mirl_env.envs._common import (
    RENDER_FPS,
    RENDER_MODES,
    Renderer,
    ResetNeeded,
    check_action,
    reset_options,
    start_poses,
    subject_observation,
    subject_space,
)
from mirl_env.world import PatrolWorld, resolve_config, world_model

#: The keys ``reset(options=...)`` takes.
RESET_OPTIONS = ("patrollers",)


class PenetrateEnv(gym.Env):
    """Penetrate a two-robot patrol: the subject robot L alone, patrollers on their true policies.

    ## Description

    The domain of Bogert & Doshi (AAMAS 2014). Two patrollers walk the hallways on the
    value-iteration optimum of their true rewards, with the config's execution noise (v2: an
    action stalls with probability 0.1; docs/environments.md for the other versions); when
    they meet head-on in a corridor they follow the world's equilibrium of the corridor
    game for up to 3 steps. L starts at its vantage point ``S``, from which it sees only
    part of the building, and must reach a goal ``G`` without being detected. Waiting at
    ``S`` (STOP) is how L observes.

    ## Action Space

    ``Discrete(5)``: 0 FORWARD, 1 STOP, 2 TURN_LEFT, 3 TURN_RIGHT, 4 TURN_AROUND. L's
    intended action happens with probability ``subject.success`` (default 0.95), else
    one of the other four; a STOP never fails. :meth:`action_masks` masks a FORWARD into
    a wall (for sb3-contrib's MaskablePPO).

    ## Observation Space

    ``Box(0, 1, (7 + 9 N,), float32)`` with N = 2 patrollers, so shape (25,):
    own row and column (scaled), heading one-hot, time / max_steps; then for each patroller:
    seen now, ever seen, its last seen row, column and heading one-hot, and how long ago
    (/ max_steps). A patroller is seen when it stands on a visible cell (line of sight
    from S, or the ``observability`` option; on v2, once L has left S's cell, the cells in
    line of sight from L's own cell, see ``WorldModel.visible``). See
    ``mirl_env.envs._common.subject_observation``.

    ## Starting State

    L at S facing the door; each patroller on a uniformly random hallway pose (or the
    config's ``start``), or the poses given as ``options={"patrollers": [(r, c, h), ...]}``
    (one int triple per patroller, on a cell it may stand on, heading 0..3; None: random).
    ``"patrollers"`` is the only reset option.

    ## Rewards

    ``subject.goal_reward`` (+1) on reaching a goal, ``subject.detection_reward`` (-1) when
    detected, 0 otherwise.

    ## Episode End

    Terminated when L reaches a goal or is detected (a patroller within 3 cells, L inside
    its 90 degree forward field of view, clear line of sight). Truncated at ``max_steps``
    (hallway 400, office 600). After either, :meth:`step` raises ``ResetNeeded`` until
    :meth:`reset`.

    ## Info

    ``t``, ``seen`` (per patroller, seen now), ``detected``, ``at_goal``, ``interacting``
    (whether an interaction macro ran this step) and ``patroller_poses`` (ground truth,
    for evaluation only: the observation is what L may use).

    ## Arguments

    ``gymnasium.make("mirl/Penetrate-Hallway-v2", observability=0.3)``

    * ``map``: a shipped config name (``"hallway-v2"``, ``"office-v1"``; a bare ``"hallway"``
      is ``"hallway-v2"``); default None: ``hallway-v2``;
    * ``config``: a config name, YAML path or :class:`~mirl_env.config.EnvConfig` (overrides ``map``);
    * ``observability``: fraction of the patrolled cells L sees, or None for line of sight;
    * ``render_mode``: ``"ansi"``, ``"rgb_array"`` or ``"human"`` (needs ``mirl[human]``);
      the frame tints the cells L sees now (``world.visible_now``: on v2, its current view);
    * ``max_steps`` and any other override of :meth:`EnvConfig.with_overrides`.

    ## Errors

    * a keyword argument that names no config field: ``UnknownOptionError``, both a
      ``ConfigError`` and a ``TypeError`` (what Python raises for an unexpected keyword);
      a bad config value: ``ConfigError``;
    * ``reset(options=...)`` not None or a dict: ``TypeError``; an unknown option key, or
      ``"patrollers"`` poses of the wrong number, length, type or place: ``ValueError``;
    * an action that is not an int in 0..4 (a bool, ``1.5``, a string, an array of shape
      other than ``()``): ``ValueError``; numpy integers and 0-d integer arrays are actions;
    * :meth:`step` before the first :meth:`reset` or after the episode ended:
      :class:`~mirl_env.envs.ResetNeeded`, both a ``RuntimeError`` and
      ``gymnasium.error.ResetNeeded`` (what ``gymnasium.make``'s order-enforcing wrapper
      raises for a step before reset).

    ## Version History

    * v2 (current): L's view moves with it once it leaves S; the default (``map=None``:
      ``hallway-v2``; the bare names ``hallway``, ``office`` are the v2 configs too). v1 and
      v0 stay registered, unchanged; what each is and what changed between them:
      docs/environments.md.
    """

    metadata: dict[str, Any] = {"render_modes": RENDER_MODES, "render_fps": RENDER_FPS}  # noqa: RUF012

    def __init__(
        self,
        map: str | None = None,
        config: str | Path | EnvConfig | None = None,
        *,
        observability: float | None = None,
        render_mode: str | None = None,
        max_steps: int | None = None,
        **overrides: Any,
    ):
        if observability is not None:
            overrides["observability"] = observability
        if max_steps is not None:
            overrides["max_steps"] = max_steps
        self.config = resolve_config(map, config, **overrides)
        self.model = world_model(self.config)
        self.world = PatrolWorld(self.model)
        self.render_mode = render_mode
        self._renderer = Renderer(render_mode, f"mirl: {self.config.name}")
        self.observation_space = subject_space(self.world.n)
        self.action_space = spaces.Discrete(N_ACTIONS)
        #: why step() must wait for reset(), or None while an episode runs
        self._reset_needed: str | None = "step() called before reset()"

    @property
    def observability(self) -> float | None:
        return self.world.observability

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[npt.NDArray[np.float32], dict[str, Any]]:
        opts = reset_options(options, RESET_OPTIONS, "PenetrateEnv")
        poses = start_poses(self.model, opts.get("patrollers"), "PenetrateEnv")
        super().reset(seed=seed)
        self.world.reset(self.np_random, patroller_poses=poses)
        self._reset_needed = None
        return subject_observation(self.world), self._info(False)

    def step(self, action: Any) -> tuple[npt.NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        if self._reset_needed is not None:
            raise ResetNeeded(f"{self._reset_needed}; call reset() first")
        world = self.world
        result = world.step(None, check_action(action, "the subject"))
        sc = self.config.subject
        reward = sc.detection_reward if result.detected else sc.goal_reward if result.at_goal else 0.0
        terminated = result.detected or result.at_goal
        if terminated or result.truncated:
            self._reset_needed = "step() called after the episode terminated or was truncated"
        if self.render_mode == "human":
            self.render()
        return subject_observation(world), reward, terminated, result.truncated, self._info(bool(result.interactions))

    def _info(self, interacting: bool) -> dict[str, Any]:
        w = self.world
        return {
            "t": w.t,
            "seen": tuple(w.seen_now),
            "detected": w.detected,
            "at_goal": w.at_goal,
            "interacting": interacting,
            "patroller_poses": tuple(w.pose_rc(p) for p in w.patrollers),
        }

    def action_masks(self) -> npt.NDArray[np.int8]:
        """Flat int8 mask over the 5 actions (FORWARD masked when facing a wall)."""
        return self.model.subject.action_mask(self.world.subject)

    def render(self) -> Any:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='ansi', 'rgb_array' or 'human'")
            return None
        return self._renderer.render(self.world)

    def close(self) -> None:
        self._renderer.close()
