"""The subject's native Gymnasium vector environment, on the batch stepper."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from mirl_env.batch import BatchPatrol
from mirl_env.config import EnvConfig
from mirl_env.constants import N_ACTIONS, Action
from mirl_env.envs._common import RENDER_FPS, ResetNeeded, feature_rows, reset_options, subject_space
from mirl_env.model import PairLookup
from mirl_env.render import render_ansi, render_rgb
from mirl_env.world import resolve_config, world_model

__all__ = ["PenetrateVectorEnv"]

IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]
FloatArray = npt.NDArray[np.float32]


#: The keys ``reset(options=...)`` takes.
RESET_OPTIONS = ("reset_mask",)


class PenetrateVectorEnv(VectorEnv[FloatArray, IntArray, npt.NDArray[Any]]):
    """``num_envs`` copies of :class:`~mirl_env.envs.penetrate.PenetrateEnv`, stepped at once.

    ## Description

    The subject L alone against two patrollers on their true policies, as in
    :class:`~mirl_env.envs.penetrate.PenetrateEnv`, but ``num_envs`` worlds advance in one
    numpy step: the patrollers through :class:`~mirl_env.batch.BatchPatrol` (the batch
    stepper, held to :class:`~mirl_env.world.PatrolWorld`'s trajectories), L through the
    same noise sampler and ``next_pose`` table, detection, goal and sightings through
    lookups of the world's compiled tables. Each sub-env's episode is the single env's
    episode under the same uniforms (a test replays it through ``PatrolWorld``).

    ## Action Space

    ``MultiDiscrete([5] * num_envs)`` (``single_action_space = Discrete(5)``): 0 FORWARD,
    1 STOP, 2 TURN_LEFT, 3 TURN_RIGHT, 4 TURN_AROUND per sub-env. Actions must be an array
    of shape (num_envs,) of integers in 0..4 (integral floats pass; booleans do not), else
    ValueError (also for sub-envs that autoreset on this step, whose action is ignored). :meth:`action_masks` gives the
    (num_envs, 5) int8 masks (FORWARD into a wall masked), for MaskablePPO.

    ## Observation Space

    ``Box(0, 1, (num_envs, 7 + 9 N), float32)``, so (num_envs, 25) with N = 2 patrollers:
    row ``b`` is sub-env ``b``'s observation, bit for bit the vector of
    ``mirl_env.envs.subject_observation`` (own row, column, heading one-hot, time; per
    patroller seen now, ever seen, last seen pose, age).

    ## Starting State

    L at S; each patroller on a uniformly random hallway pose (or the config's ``start``).

    ## Rewards

    ``subject.goal_reward`` (+1) on reaching a goal, ``subject.detection_reward`` (-1) when
    detected (detection wins if both happen), 0 otherwise; float64 (num_envs,).

    ## Episode End

    A sub-env terminates when L reaches a goal or is detected, and truncates at
    ``t >= max_steps`` (hallway 400, office 600); both can be true on the same step.

    ## Autoreset

    ``metadata["autoreset_mode"] = AutoresetMode.NEXT_STEP`` (the default of Gymnasium's own
    vector envs): after a sub-env's episode ends, the *next* :meth:`step` resets it and
    ignores its action; that step returns its first observation, reward 0 and
    terminated = truncated = False. ``reset(options={"reset_mask": mask})`` resets only the
    sub-envs where the bool (num_envs,) ``mask`` is True; ``"reset_mask"`` is the only reset
    option.

    ## Randomness

    One ``np.random.Generator`` per vector env (``reset(seed=s)`` makes
    ``np.random.default_rng(s)``), drawn in this order, with N patrollers and M =
    ``len(model.patrol_start_poses)``:

    * :meth:`reset`: ``u = rng.random((num_envs, N))``; patroller ``i`` of sub-env ``b``
      starts on ``patrol_start_poses[int(u[b, i] * M)]`` (the config's ``start`` instead,
      if it has one; the draw is then unused); with a ``reset_mask`` the same block is drawn
      and only the masked rows are used;
    * each :meth:`step`: ``u = rng.random((num_envs, N + 1))``. A sub-env that steps uses
      ``u[b]`` exactly as ``PatrolWorld.step(..., uniforms=u[b])`` does (patroller ``i``'s
      noise at column ``i``, unused while it runs a macro, L's in the last column); a
      sub-env that autoresets on this step takes its start poses from ``u[b, :N]`` by the
      rule of :meth:`reset`.

    ## Info

    A dict of arrays, each with its ``_key`` mask as Gymnasium's vector envs do: ``t``
    (num_envs,), ``seen`` (num_envs, N) bool, ``detected``, ``at_goal``, ``interacting``
    (num_envs,) bool and ``patroller_poses`` (num_envs, N, 3) (row, col, heading; ground
    truth for evaluation only).

    ## Arguments

    ``gymnasium.make_vec("mirl/Penetrate-Hallway-v2", num_envs=1024,
    vectorization_mode="vector_entry_point", observability=0.3)``

    * ``num_envs``: the number of sub-envs;
    * ``map``, ``config``, ``observability``, ``max_steps`` and any other override of
      :meth:`EnvConfig.with_overrides`, as for :class:`~mirl_env.envs.penetrate.PenetrateEnv`;
    * ``render_mode``: ``"rgb_array"`` or ``"ansi"``, of sub-env 0 only (:meth:`render`
      returns one frame, not one per sub-env, so Gymnasium's vector video wrappers do not
      apply); ``"human"`` is not supported.

    ## Errors

    As for ``PenetrateEnv``: an unknown keyword argument ``UnknownOptionError`` (a
    ``ConfigError`` and a ``TypeError``); ``options`` not None or a dict ``TypeError``; an
    unknown option key or a bad ``reset_mask`` ``ValueError``; bad actions ``ValueError``
    naming the sub-envs; :meth:`step` before the first :meth:`reset`
    :class:`~mirl_env.envs.ResetNeeded` (a ``RuntimeError`` and ``gymnasium.error.ResetNeeded``;
    after an episode ends the sub-env autoresets instead).

    ## Version History

    * v2 (current): L's view moves with it once it leaves S; the default (``map=None``:
      ``hallway-v2``; the bare names ``hallway``, ``office`` are the v2 configs too). v1 and
      v0 stay registered, unchanged; what each is and what changed between them:
      docs/environments.md.
    """

    metadata: dict[str, Any] = {  # noqa: RUF012
        "render_modes": ["ansi", "rgb_array"],
        "render_fps": RENDER_FPS,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        num_envs: int = 1,
        map: str | None = None,
        config: str | Path | EnvConfig | None = None,
        *,
        observability: float | None = None,
        render_mode: str | None = None,
        max_steps: int | None = None,
        **overrides: Any,
    ):
        if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive int, got {num_envs!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r} "
                "(the vector env renders sub-env 0 only; use PenetrateEnv for a window)"
            )
        if observability is not None:
            overrides["observability"] = observability
        if max_steps is not None:
            overrides["max_steps"] = max_steps
        self.config = resolve_config(map, config, **overrides)
        self.model = model = world_model(self.config)
        self.num_envs = B = int(num_envs)
        self.render_mode = render_mode
        cfg = self.config
        self.n_patrollers = N = len(cfg.agent_names)
        self.max_steps = T = cfg.max_steps
        self.observability = cfg.sensing.observability

        self.single_observation_space = subject_space(N)
        self.single_action_space = spaces.Discrete(N_ACTIONS)
        self.observation_space = batch_space(self.single_observation_space, B)
        self.action_space = batch_space(self.single_action_space, B)

        # --- compiled tables (read once; the step only indexes them) --------------------
        P = model.patroller.n_poses
        self._P = P
        self._patrol = BatchPatrol(model, B)
        self._policy_flat: IntArray = model.true_policy.reshape(-1)  # [i * P + p]
        self._policy_offset: IntArray = np.arange(N, dtype=np.int64) * P
        self._subject_next: IntArray = model.subject.next_pose.reshape(-1)  # [s * A + e]
        self._subject_cell: IntArray = model.subject.pose_cell
        self._subject_sampler = model.subject_sampler
        self._detects = PairLookup(model.detects)  # (patroller pose, subject cell)
        goal = np.zeros(model.subject.n_cells, dtype=bool)
        goal[list(model.goal_cells)] = True
        self._goal_pose: BoolArray = goal[model.subject.pose_cell]
        self._seen_pose: BoolArray = model.visible_patroller_cells(self.observability)[model.patroller.pose_cell]
        # the moving view (sensing.moving_view): seen[cs * P + p], whether L on subject cell cs
        # sees a patroller in pose p, the single env's view of that cell; None: always the view from S
        self._seen_cell_pose: BoolArray | None = None
        if cfg.sensing.moving_view:
            views = [
                model.visible_patroller_cells(self.observability, model.subject.pose_of(cs, 0))
                for cs in range(model.subject.n_cells)
            ]
            self._seen_cell_pose = np.stack(views)[:, model.patroller.pose_cell].reshape(-1)
        # observation pieces, float32 casts of the single env's float64 values
        self._own_rows = np.array(feature_rows(model, True), dtype=np.float32)  # (Ps, 6)
        # a patroller's first 8 values [seen now, ever seen, last row, col, heading one-hot] at row
        # 2 * last_seen + seen_now; last_seen = P (never seen) gives zeros
        pat = np.zeros((P + 1, 2, 8), dtype=np.float32)
        pat[:P, :, 1] = 1.0
        pat[:P, :, 2:] = np.array(feature_rows(model, False), dtype=np.float32)[:, None, :]
        pat[:P, 1, 0] = 1.0
        self._sighting_rows = pat.reshape(2 * (P + 1), 8)
        self._frac = (np.minimum(np.arange(T + 1), T) / T).astype(np.float32)  # min(x, T) / T
        self._never_t = -(T + 1)  # last_t of a patroller never seen: its age is always T
        self._goal_reward = float(cfg.subject.goal_reward)
        self._detection_reward = float(cfg.subject.detection_reward)
        starts = [cfg.patrollers.agents[a].start for a in cfg.agent_names]
        self._fixed = np.array([s is not None for s in starts])
        self._fixed_pose = np.array([model.patroller.pose(*s) if s is not None else -1 for s in starts], dtype=np.int64)

        # --- state, (B,) or (B, N) ------------------------------------------------------
        self._subject: IntArray = np.full(B, model.subject_start, dtype=np.int64)
        self._t: IntArray = np.zeros(B, dtype=np.int64)
        self._last_seen: IntArray = np.full((B, N), P, dtype=np.int64)  # pose, P if never seen
        self._last_t: IntArray = np.full((B, N), self._never_t, dtype=np.int64)
        self._seen_now: BoolArray = np.zeros((B, N), dtype=bool)
        self._detected: BoolArray = np.zeros(B, dtype=bool)
        self._at_goal: BoolArray = np.zeros(B, dtype=bool)
        self._autoreset: BoolArray = np.zeros(B, dtype=bool)
        self._needs_reset = True

    # --- episode --------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[FloatArray, dict[str, Any]]:
        """Reset every sub-env (or those of ``options["reset_mask"]``); see the class docstring."""
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int | np.integer)):
            raise ValueError(f"seed must be an int or None (one Generator for all sub-envs), got {seed!r}")
        mask = reset_options(options, RESET_OPTIONS, "PenetrateVectorEnv").get("reset_mask")
        B = self.num_envs
        if mask is None:
            worlds = np.arange(B)
            info_mask = np.ones(B, dtype=bool)
        else:
            m = np.asarray(mask)
            if m.shape != (B,) or m.dtype != np.bool_:
                raise ValueError(f"options['reset_mask'] must be a bool array of shape ({B},), got {m.dtype} {m.shape}")
            if self._needs_reset and not m.all():
                raise ValueError("the first reset() must reset every sub-env (no reset_mask)")
            worlds = np.flatnonzero(m)
            info_mask = m.copy()
        super().reset(seed=None if seed is None else int(seed))
        u = self.np_random.random((B, self.n_patrollers))
        self._reset_worlds(worlds, u[worlds])
        self._autoreset[worlds] = False
        self._needs_reset = False
        return self._observation(), self._info(np.zeros(B, dtype=bool), info_mask)

    def _reset_worlds(self, worlds: IntArray, u: npt.NDArray[np.float64]) -> None:
        """Start new episodes in ``worlds`` (indices), patroller start poses from ``u[k, i]``."""
        poses = self.model.start_pose(u)
        poses = np.where(self._fixed, self._fixed_pose, poses)
        patrol = self._patrol
        patrol.poses[worlds] = poses
        patrol.reset(worlds)
        self._subject[worlds] = self.model.subject_start
        self._t[worlds] = 0
        self._detected[worlds] = False
        self._at_goal[worlds] = False
        seen = self._sightings(self._subject[worlds], poses)
        self._seen_now[worlds] = seen
        self._last_seen[worlds] = np.where(seen, poses, self._P)
        self._last_t[worlds] = np.where(seen, 0, self._never_t)

    def step(
        self, actions: npt.ArrayLike
    ) -> tuple[FloatArray, npt.NDArray[np.float64], BoolArray, BoolArray, dict[str, Any]]:
        """Step every sub-env (autoresetting those that ended on the previous step)."""
        if self._needs_reset:
            raise ResetNeeded("step() called before reset(); call reset() first")
        a = self._check_actions(actions)
        N = self.n_patrollers
        u = self.np_random.random((self.num_envs, N + 1))
        patrol = self._patrol
        # patrollers: their true policies' actions, then the batch stepper's rule
        intended = self._policy_flat[patrol.poses + self._policy_offset]
        _, in_macro = patrol.step(intended, u[:, :N])
        # the subject: the noise sampler on its own uniform, then next_pose
        executed = self._subject_sampler.sample(a, u[:, N])
        subject = self._subject_next[self._subject * N_ACTIONS + executed]
        self._subject = subject
        t = self._t
        t += 1
        poses = patrol.poses
        cell = self._subject_cell[subject]
        detected = np.zeros(self.num_envs, dtype=bool)
        for i in range(N):
            detected |= self._detects(poses[:, i], cell)
        at_goal = self._goal_pose[subject]
        self._detected, self._at_goal = detected, at_goal
        seen = self._sightings(subject, poses)
        self._seen_now = seen
        np.copyto(self._last_seen, poses, where=seen)
        np.copyto(self._last_t, t[:, None], where=seen)
        reward = np.zeros(self.num_envs, dtype=np.float64)
        reward[at_goal] = self._goal_reward
        reward[detected] = self._detection_reward
        terminated = detected | at_goal
        truncated = t >= self.max_steps
        interacting = np.zeros(self.num_envs, dtype=bool)
        for i in range(N):  # in_macro.any(axis=1), without the reduction's overhead
            interacting |= in_macro[:, i]
        if self._autoreset.any():
            worlds = np.flatnonzero(self._autoreset)
            self._reset_worlds(worlds, u[worlds, :N])
            reward[worlds] = 0.0
            terminated[worlds] = False
            truncated[worlds] = False
            interacting[worlds] = False
        self._autoreset = terminated | truncated
        info = self._info(interacting, np.ones(self.num_envs, dtype=bool))
        return self._observation(), reward, terminated, truncated, info

    def _sightings(self, subject: IntArray, poses: IntArray) -> BoolArray:
        """``seen[k, i]``: whether L in pose ``subject[k]`` sees patroller ``i`` in ``poses[k, i]``."""
        if self._seen_cell_pose is None:
            return self._seen_pose[poses]
        return self._seen_cell_pose.take(self._subject_cell[subject][:, None] * self._P + poses)

    def _check_actions(self, actions: npt.ArrayLike) -> IntArray:
        B = self.num_envs
        try:
            a = np.asarray(actions)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"invalid actions {actions!r}: expected ints in 0..4 of shape ({B},)") from exc
        names = ", ".join(f"{m.value}={m.name}" for m in Action)
        if a.shape != (B,):
            raise ValueError(f"actions must have shape (num_envs,) = ({B},), got shape {a.shape}")
        if a.dtype.kind not in "iu":
            integral = a.dtype.kind == "f" and bool(np.all(np.isfinite(a) & (a == np.floor(a))))
            if not integral:
                raise ValueError(f"actions must be integers in 0..4 ({names}), got dtype {a.dtype}")
        bad = np.flatnonzero((a < 0) | (a >= N_ACTIONS))
        if len(bad):
            shown = ", ".join(f"env {b}: {a[b].item()!r}" for b in bad[:5].tolist())
            more = f" and {len(bad) - 5} more" if len(bad) > 5 else ""
            raise ValueError(f"invalid actions ({shown}{more}): expected ints in 0..4 ({names})")
        return a.astype(np.int64, copy=False)

    # --- views ----------------------------------------------------------------------
    def _observation(self) -> FloatArray:
        """``obs[b, :]``, (B, 7 + 9 N) float32: :func:`~mirl_env.envs.subject_observation` of each world."""
        B, N = self.num_envs, self.n_patrollers
        obs = np.empty((B, 7 + 9 * N), dtype=np.float32)
        t = self._t
        obs[:, :6] = self._own_rows.take(self._subject, axis=0)  # take: faster than fancy indexing
        obs[:, 6] = self._frac.take(np.minimum(t, self.max_steps))
        blocks = obs[:, 7:].reshape(B, N, 9)  # a view: patroller i's 9 values
        blocks[:, :, :8] = self._sighting_rows.take(2 * self._last_seen + self._seen_now, axis=0)
        blocks[:, :, 8] = self._frac.take(np.minimum(t[:, None] - self._last_t, self.max_steps))
        return obs

    def _info(self, interacting: BoolArray, mask: BoolArray) -> dict[str, Any]:
        rc = self.model.patroller.pose_rc
        info: dict[str, Any] = {
            "t": self._t.copy(),
            "seen": self._seen_now.copy(),
            "detected": self._detected.copy(),
            "at_goal": self._at_goal.copy(),
            "interacting": interacting,
            "patroller_poses": rc.take(self._patrol.poses, axis=0),
        }
        for key in list(info):
            info[f"_{key}"] = mask.copy()
        return info

    def action_masks(self) -> npt.NDArray[np.int8]:
        """``mask[b, a]``, (num_envs, 5) int8: FORWARD masked where sub-env b's L faces a wall."""
        return self.model.subject.action_masks[self._subject]

    @property
    def subject_poses(self) -> IntArray:
        """``pose[b]``, (num_envs,): L's pose id in each sub-env (a copy)."""
        return self._subject.copy()

    @property
    def patroller_poses(self) -> IntArray:
        """``pose[b, n]``, (num_envs, N): the patrollers' pose ids (ground truth; a copy)."""
        return self._patrol.poses.copy()

    def render(self) -> Any:
        """Sub-env 0 as an (H, W, 3) uint8 frame (``"rgb_array"``) or text (``"ansi"``)."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'ansi'")
            return None
        m = self.model
        patrollers = [tuple(int(x) for x in m.patroller.pose_rc[p]) for p in self._patrol.poses[0]]
        subject = tuple(int(x) for x in m.subject.pose_rc[self._subject[0]])
        kwargs: dict[str, Any] = {
            "patrollers": patrollers,
            "subject": subject,
            "visible": m.visible(self.observability, int(self._subject[0])),
            "detected": bool(self._detected[0]),
        }
        if self.render_mode == "ansi":
            return render_ansi(m.grid_map, **kwargs) + f"\nt={int(self._t[0])}"
        return render_rgb(m.grid_map, **kwargs)
