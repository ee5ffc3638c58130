"""The patrol world: its state (:class:`PatrolWorld`) stepping a compiled model
(:class:`~mirl_env.compiled.WorldModel`, compiled once per config by :func:`world_model`;
both are re-exported here). Both envs are thin adapters over :class:`PatrolWorld`, and
mirl_learn reads the same :class:`WorldModel`.

The step, in order: patrollers that face each other within range start an interaction
(their macros override their actions); every robot's intended action is turned into the
executed one by the noise model; all move through ``next_pose``; then detection and the
goal are checked on the new poses. :class:`mirl_env.batch.BatchPatrol` steps B worlds'
patrollers by the same rules at once (the same :class:`~mirl_env.interaction.InteractionRule`
and :class:`~mirl_env.model.NoiseSampler`; a parity test holds the two to identical
trajectories under equal uniforms).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mirl_env.compiled import WorldModel, resolve_config, world_model

__all__ = ["Interaction", "PatrolWorld", "StepResult", "WorldModel", "resolve_config", "world_model"]

_HEADING_NAMES = "NESW"


@dataclass(frozen=True)
class Interaction:
    """An interaction in progress: who, under which profile, and the step of the macro."""

    agents: tuple[int, int]
    profile: tuple[str, str]
    step: int
    length: int


@dataclass
class StepResult:
    """What one step did (plain Python values; the envs turn them into spaces and infos).

    ``subject_uniform`` is the uniform that turned the subject's intended action into the
    executed one (what the subject's noise did this step, whatever it intended)."""

    intended: list[int]
    executed: list[int]
    interactions: list[Interaction]
    detected: bool
    at_goal: bool
    truncated: bool
    subject_uniform: float = 0.0


class PatrolWorld:
    """The state of a running world and its step (the scalar stepper).

    Randomness comes only from the Generator given to :meth:`reset`; uniforms are drawn
    from it in blocks (the same seed gives the same episode): at reset one per patroller
    without a fixed start, at each step one per patroller not running a macro (in order),
    then one for the subject. :meth:`step` can instead be handed those uniforms.
    """

    _BLOCK = 512

    def __init__(self, model: WorldModel, *, observability: float | None = None):
        self.model = model
        cfg = model.config
        self.n = len(cfg.agent_names)
        self.max_steps = cfg.max_steps
        self.observability = cfg.sensing.observability if observability is None else observability
        # Python views of the compiled tables, for a fast scalar step (not a second copy of any rule)
        self._next_p = model.patroller.next_pose.tolist()
        self._next_s = model.subject.next_pose.tolist()
        self._policy = model.true_policy.tolist()
        self._rewards = [model.reward(i).tolist() for i in range(self.n)]
        rule = model.interaction
        self._partners = rule.partner_sets
        dt = model.detects
        self._detects = [frozenset(dt.indices[dt.indptr[p] : dt.indptr[p + 1]].tolist()) for p in range(dt.shape[0])]
        self._seen_cell = model.visible_patroller_cells(self.observability).tolist()  # at S
        # the moving view (sensing.moving_view): the seen cells of each subject cell, filled
        # on L's first visit; None: the view never leaves S
        self._views: list[list[bool] | None] | None = (
            [None] * model.subject.n_cells if cfg.sensing.moving_view else None
        )
        self._pose_cell = model.patroller.pose_cell.tolist()
        self._subject_cell = model.subject.pose_cell.tolist()
        self._rc_p: list[tuple[int, int, int]] = [(int(r), int(c), int(h)) for r, c, h in model.patroller.pose_rc]
        self._rc_s: list[tuple[int, int, int]] = [(int(r), int(c), int(h)) for r, c, h in model.subject.pose_rc]
        self._p_cdf = model.execution_sampler.rows()
        self._s_cdf = model.subject_sampler.rows()
        ic = cfg.interaction
        self._interact = rule.enabled
        self._profile: tuple[str, str] = (ic.equilibrium[0], ic.equilibrium[1])
        table = rule.macro_table.tolist()
        self._macro = [table[rule.strategy_index(s)] for s in self._profile]
        self._macro_len = rule.length(self._profile)
        self._cooldown_len = rule.cooldown
        self._starts = [cfg.patrollers.agents[a].start for a in cfg.agent_names]
        self.rng: np.random.Generator = np.random.default_rng()
        self._u: list[float] = []
        self._ui = 0
        self.reset(np.random.default_rng(0))

    # --- randomness -----------------------------------------------------------------
    def _uniform(self) -> float:
        if self._ui >= len(self._u):
            self._u = self.rng.random(self._BLOCK).tolist()
            self._ui = 0
        u = self._u[self._ui]
        self._ui += 1
        return u

    @staticmethod
    def _noisy(a: int, u: float, cdf: list[list[tuple[float, int]]]) -> int:
        """The executed action for intended ``a`` and uniform ``u`` (:class:`NoiseSampler`'s rule)."""
        for threshold, e in cdf[a]:
            if u < threshold:
                return e
        raise AssertionError("unreachable: the last threshold is infinite")

    # --- episode ----------------------------------------------------------------------
    def reset(self, rng: np.random.Generator, *, patroller_poses: Sequence[int] | None = None) -> None:
        """Start an episode: patrollers on random hallway poses (or the config's starts), L at S."""
        self.rng = rng
        self._u, self._ui = [], 0
        m = self.model
        if patroller_poses is None:
            poses = []
            for start in self._starts:
                if start is not None:
                    poses.append(m.patroller.pose(*start))
                else:
                    poses.append(int(m.start_pose(self._uniform())))
        else:
            poses = [int(p) for p in patroller_poses]
        self.patrollers: list[int] = poses
        self.subject = m.subject_start
        self.t = 0
        # interaction state per patroller: (partner, role, step) or None; cooldown per pair
        self._in_macro: list[tuple[int, int, int] | None] = [None] * self.n
        self._cooldown: dict[tuple[int, int], int] = {}
        self.last_seen: list[int] = [-1] * self.n  # pose when last seen, -1 never
        self.last_seen_t: list[int] = [-1] * self.n
        self.seen_now: list[bool] = [False] * self.n
        self.detected = False
        self.at_goal = False
        self._observe()

    def _observe(self) -> None:
        seen_cell = self._seen_cell
        if self._views is not None:  # the moving view: what L sees from its own cell
            cell = self._subject_cell[self.subject]
            view = self._views[cell]
            if view is None:
                view = self._views[cell] = self.model.visible_patroller_cells(self.observability, self.subject).tolist()
            seen_cell = view
        for i, p in enumerate(self.patrollers):
            s = seen_cell[self._pose_cell[p]]
            self.seen_now[i] = s
            if s:
                self.last_seen[i] = p
                self.last_seen_t[i] = self.t

    @property
    def visible_now(self) -> npt.NDArray[np.bool_]:
        """``visible[row, col]``, (H, W), read-only: where L sees a patroller now (its vantage
        view, or with ``sensing.moving_view`` the view from its current cell; see
        :meth:`WorldModel.visible`)."""
        return self.model.visible(self.observability, self.subject)

    def policy_actions(self) -> list[int]:
        """Each patroller's true-policy action in its current pose."""
        return [self._policy[i][p] for i, p in enumerate(self.patrollers)]

    def patroller_reward(self, i: int, pose: int, action: int) -> float:
        return self._rewards[i][pose][action]

    def step(
        self,
        patroller_actions: Sequence[int] | None,
        subject_action: int,
        *,
        uniforms: Sequence[float] | None = None,
    ) -> StepResult:
        """Advance one step. ``patroller_actions=None`` uses the true policies.

        ``uniforms``: N + 1 numbers in [0, 1), patroller ``i``'s at ``i`` (unused while it
        runs a macro) and the subject's last, instead of draws from the episode's stream.
        """
        n = self.n
        if uniforms is not None and len(uniforms) != n + 1:
            raise ValueError(
                f"uniforms needs {n + 1} numbers (one per patroller, then the subject's), got {len(uniforms)}"
            )
        intended = list(patroller_actions) if patroller_actions is not None else self.policy_actions()
        executed = [0] * n
        interactions: list[Interaction] = []
        if self._interact:
            self._trigger()
        for i in range(n):
            state = self._in_macro[i]
            if state is None:
                u = self._uniform() if uniforms is None else uniforms[i]
                executed[i] = self._noisy(intended[i], u, self._p_cdf)
            else:
                partner, role, k = state
                intended[i] = executed[i] = self._macro[role][k]  # STOP-padded to the profile's length
                if role == 0:
                    pair = (i, partner)
                    interactions.append(Interaction(pair, self._profile, k, self._macro_len))
                if k + 1 >= self._macro_len:
                    self._in_macro[i] = None
                    # +1: the count goes down at the end of this very step, so the pair then
                    # sits out exactly `cooldown` steps
                    self._cooldown[(min(i, partner), max(i, partner))] = self._cooldown_len + 1
                else:
                    self._in_macro[i] = (partner, role, k + 1)
        nxt = self._next_p
        self.patrollers = [nxt[p][e] for p, e in zip(self.patrollers, executed, strict=True)]
        u_s = self._uniform() if uniforms is None else uniforms[n]
        self.subject = self._next_s[self.subject][self._noisy(int(subject_action), u_s, self._s_cdf)]
        self.t += 1
        cell = self._subject_cell[self.subject]
        self.detected = any(cell in self._detects[p] for p in self.patrollers)
        self.at_goal = cell in self.model.goal_cells
        self._observe()
        if self._cooldown:
            self._cooldown = {k: v - 1 for k, v in self._cooldown.items() if v > 1}
        truncated = self.t >= self.max_steps
        return StepResult(intended, executed, interactions, self.detected, self.at_goal, truncated, u_s)

    def _trigger(self) -> None:
        free = [i for i in range(self.n) if self._in_macro[i] is None]
        for a_i, i in enumerate(free):
            if self._in_macro[i] is not None:
                continue
            partners_i = self._partners[self.patrollers[i]]
            if not partners_i:
                continue
            for j in free[a_i + 1 :]:
                if self._in_macro[j] is None and self.patrollers[j] in partners_i and (i, j) not in self._cooldown:
                    self._in_macro[i] = (j, 0, 0)
                    self._in_macro[j] = (i, 1, 0)
                    break

    def interaction_of(self, i: int) -> tuple[int, int, int] | None:
        """(partner, role, next macro step) of patroller ``i``, or None."""
        return self._in_macro[i]

    def pose_rc(self, pose: int, *, subject: bool = False) -> tuple[int, int, int]:
        """(row, col, heading) of a patroller pose, or of a subject pose with ``subject=True``."""
        return (self._rc_s if subject else self._rc_p)[pose]
