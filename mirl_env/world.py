"""The patrol world: a compiled model (:class:`WorldModel`) and its state (:class:`PatrolWorld`).

:class:`WorldModel` compiles a config once: the patrollers' and subject's motion tables,
the transition matrix, reward features and true policies, the interaction trigger, the
detection table and what L sees (its vantage view from ``S`` and the sight table of every
cell, for the v2 worlds' moving view). :class:`PatrolWorld` steps it. Both envs are thin
adapters over :class:`PatrolWorld`, and mirl_learn reads the same :class:`WorldModel`.

The step, in order: patrollers that face each other within range start an interaction
(their macros override their actions); every robot's intended action is turned into the
executed one by the noise model; all move through ``next_pose``; then detection and the
goal are checked on the new poses. :class:`mirl_env.batch.BatchPatrol` steps B worlds'
patrollers by the same rules at once (the same :class:`~mirl_env.interaction.InteractionRule`
and :class:`~mirl_env.model.NoiseSampler`; a parity test holds the two to identical
trajectories under equal uniforms).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from mirl_env.config import ConfigError, EnvConfig, load_config
from mirl_env.constants import GOAL, HALLWAY, HEADING_DELTA, N_HEADINGS, PATROLLER_CELLS, SUBJECT_CELLS
from mirl_env.features import feature_table
from mirl_env.interaction import InteractionRule, compile_interaction
from mirl_env.maps import GridMap, MapError, load_map
from mirl_env.mdp import value_iteration
from mirl_env.model import Motion, NoiseSampler, action_noise, compile_motion
from mirl_env.sensing import detection_table, sight_table, visible_cells

__all__ = ["Interaction", "PatrolWorld", "StepResult", "WorldModel", "resolve_config", "world_model"]

_HEADING_NAMES = "NESW"


def resolve_config(map: str | None = None, config: str | Path | EnvConfig | None = None, **overrides) -> EnvConfig:
    """The config an env is built from: ``config`` (a name, path or object), else the shipped
    config named ``map``; then ``overrides`` (see :meth:`EnvConfig.with_overrides`)."""
    if config is None:
        cfg = load_config(map or "hallway")
    elif isinstance(config, EnvConfig):
        cfg = config
    else:
        cfg = load_config(config)
    if map is not None and config is not None and map != cfg.map and map != cfg.name:
        overrides.setdefault("map", map)
    return cfg.with_overrides(**overrides) if overrides else cfg


@dataclass(frozen=True, eq=False)
class WorldModel:
    """Everything about a world that does not change while it runs.

    Array axes: ``P`` patroller poses, ``Ps`` subject poses, ``C``/``Cs`` patroller/subject
    cells, ``A`` = 5 actions, ``K`` features, ``N`` patrollers.

    Attributes:
        config: the validated config.
        grid_map: the map.
        patroller, subject: motion tables of each kind of robot.
        T: patroller transitions ``T[p * A + a, p']``, CSR (P*A, P), under L's *model* noise
            (:attr:`model_noise`): what the learner, the projection and the planner assume.
        phi: reward features ``phi[p, a, k]``, (P, A, K).
        true_weights: ``true_weights[n, k]``, (N, K).
        true_Q: ``true_Q[n, p, a]``, (N, P, A), discounted optimal action values under the
            world's *execution* noise (the patrollers plan with their own dynamics).
        true_policy: ``true_policy[n, p]``, (N, P), the greedy (value-iteration) policy.
        interaction: the corridor interaction rule (trigger table, macros, cooldown).
        detects: ``detects[p, cs]``, sparse bool (P, Cs).
        sight: ``sight[cs, c]``, sparse bool (Cs, C): whether L on subject cell ``cs`` sees a
            patroller on patroller cell ``c`` (line of sight between the centres, any
            direction and range; :func:`~mirl_env.sensing.sight_table`). Compiled with the
            model when ``sensing.moving_view`` is on, else on first use (it holds every
            pair of cells, too many on large generated floors).
        patrol_start_poses: (M,) patroller poses on hallway cells, where episodes start.
        subject_start: the subject's start pose.
        goal_cells: subject cell ids of the goals.
    """

    config: EnvConfig
    grid_map: GridMap
    patroller: Motion
    subject: Motion
    T: sp.csr_matrix
    phi: npt.NDArray[np.float64]
    true_weights: npt.NDArray[np.float64]
    true_Q: npt.NDArray[np.float64]
    true_policy: npt.NDArray[np.int64]
    interaction: InteractionRule
    detects: sp.csr_matrix
    patrol_start_poses: npt.NDArray[np.int64]
    subject_start: int
    goal_cells: frozenset[int]
    _visible_cache: dict[tuple[float | None, int | None], npt.NDArray[np.bool_]] = field(
        default_factory=dict, repr=False
    )
    _seen_cache: dict[tuple[float | None, int | None], npt.NDArray[np.bool_]] = field(default_factory=dict, repr=False)

    @property
    def agents(self) -> tuple[str, ...]:
        return self.config.agent_names

    @property
    def feature_names(self) -> tuple[str, ...]:
        return tuple(self.config.patrollers.features)

    @property
    def execution_noise(self) -> npt.NDArray[np.float64]:
        """``M[a, e]``, (A, A): how the world's patrollers act (intended ``a`` executes as ``e``)."""
        pc = self.config.patrollers
        return action_noise(pc.success, failure=pc.failure)

    @property
    def model_noise(self) -> npt.NDArray[np.float64]:
        """``M[a, e]``, (A, A): L's model of the patrollers' noise (``T`` is built from it):
        the execution noise unless the config's ``patrollers.model`` says otherwise."""
        m = self.config.patrollers.model
        return self.execution_noise if m is None else action_noise(m.success, failure=m.failure)

    @property
    def subject_noise(self) -> npt.NDArray[np.float64]:
        """``M[a, e]`` of the subject, (A, A); its STOP never fails."""
        return action_noise(self.config.subject.success, reliable_stop=True)

    @functools.cached_property
    def execution_sampler(self) -> NoiseSampler:
        """How a uniform becomes a world patroller's executed action (the world's sampling rule)."""
        return NoiseSampler.from_noise(self.execution_noise)

    @functools.cached_property
    def model_sampler(self) -> NoiseSampler:
        """The same rule under L's model noise (what L's projections sample)."""
        return NoiseSampler.from_noise(self.model_noise)

    @functools.cached_property
    def subject_sampler(self) -> NoiseSampler:
        """How a uniform becomes the subject's executed action."""
        return NoiseSampler.from_noise(self.subject_noise)

    def start_pose(self, u: npt.ArrayLike) -> npt.NDArray[np.int64]:
        """The random start pose a uniform ``u`` in [0, 1) picks (any shape): one of the
        hallway poses, ``patrol_start_poses[int(u * M)]`` (the rule of both steppers)."""
        M = len(self.patrol_start_poses)
        return self.patrol_start_poses[(np.asarray(u) * M).astype(np.int64)]

    @functools.cached_property
    def sight(self) -> sp.csr_matrix:
        """``sight[cs, c]``, sparse bool (Cs, C): see the class docstring."""
        table = sight_table(self.grid_map, self.subject, self.patroller)
        for arr in (table.data, table.indices, table.indptr):
            arr.setflags(write=False)
        return table

    @property
    def start_cell(self) -> int:
        """The subject cell id of ``S``."""
        return int(self.subject.pose_cell[self.subject_start])

    def view_cell(self, observability: float | None = None, pose: int | None = None) -> int | None:
        """Whose view L has in subject ``pose`` (None: at ``S``): None for the vantage view of
        ``observability``, else the subject cell it sees from (the one rule of
        :meth:`visible`). The vantage view unless ``sensing.moving_view`` is on, ``pose``
        is off S's cell and ``observability`` is below 1."""
        if observability is not None and not 0.0 <= observability <= 1.0:
            raise ValueError(f"observability must be in [0, 1], got {observability}")
        if pose is None:
            return None
        if isinstance(pose, bool) or not isinstance(pose, int | np.integer) or not 0 <= pose < self.subject.n_poses:
            raise ValueError(f"pose must be a subject pose id in 0..{self.subject.n_poses - 1} or None, got {pose!r}")
        if not self.config.sensing.moving_view:
            return None
        cell = int(self.subject.pose_cell[pose])
        if cell == self.start_cell or (observability is not None and observability >= 1.0):
            return None
        return cell

    def visible(self, observability: float | None = None, pose: int | None = None) -> npt.NDArray[np.bool_]:
        """``visible[row, col]``, (H, W), read-only: where L in subject ``pose`` (None: at
        ``S``) sees a patroller at this observability.

        At ``S`` (and always when ``sensing.moving_view`` is off, or at observability 1):
        the vantage view (:func:`~mirl_env.sensing.visible_cells`: line of sight from S for
        None, else the observability's set). With ``moving_view`` on and L off S's cell:
        the patroller cells in :attr:`sight` of L's cell, and L's own cell."""
        key = (observability, self.view_cell(observability, pose))
        v = self._visible_cache.get(key)
        if v is None:
            cell = key[1]
            if cell is None:
                v = visible_cells(self.grid_map, observability)
            else:
                seen = self.sight.indices[self.sight.indptr[cell] : self.sight.indptr[cell + 1]]
                v = np.zeros(self.grid_map.chars.shape, dtype=bool)
                v[self.patroller.cells[seen, 0], self.patroller.cells[seen, 1]] = True
                v[self.subject.cells[cell, 0], self.subject.cells[cell, 1]] = True
            v.setflags(write=False)
            self._visible_cache[key] = v
        return v

    def visible_patroller_cells(
        self, observability: float | None = None, pose: int | None = None
    ) -> npt.NDArray[np.bool_]:
        """``seen[c]``, (C,), read-only: whether L in subject ``pose`` (None: at ``S``) sees a
        patroller standing on patroller cell ``c``: :meth:`visible` on the patroller cells."""
        key = (observability, self.view_cell(observability, pose))
        seen = self._seen_cache.get(key)
        if seen is None:
            v = self.visible(observability, pose)
            seen = v[self.patroller.cells[:, 0], self.patroller.cells[:, 1]]
            seen.setflags(write=False)
            self._seen_cache[key] = seen
        return seen

    def reward(self, n: int) -> npt.NDArray[np.float64]:
        """``R[p, a]`` of patroller ``n``'s true reward, (P, A)."""
        return self.phi @ self.true_weights[n]


@functools.lru_cache(maxsize=32)
def _compile(config_json: str) -> WorldModel:
    config = EnvConfig.model_validate_json(config_json)
    source = f"config {config.name!r}"
    try:
        grid_map = load_map(config.map)
    except (MapError, FileNotFoundError) as exc:
        raise ConfigError(f"{source}: map: {exc}") from None
    patroller = compile_motion(grid_map, frozenset(config.patrollers.cells) & PATROLLER_CELLS)
    subject = compile_motion(grid_map, SUBJECT_CELLS)
    pc = config.patrollers
    try:
        phi = feature_table(grid_map, patroller, pc.features, pc.zones)
    except ValueError as exc:
        raise ConfigError(f"{source}: patrollers.{exc}") from None
    T_world = patroller.transition_matrix(action_noise(pc.success, failure=pc.failure))
    m = pc.model
    T = T_world if m is None else patroller.transition_matrix(action_noise(m.success, failure=m.failure))
    weights = np.array([[a.weights[f] for f in pc.features] for a in pc.agents.values()], dtype=np.float64)
    Qs = []
    for w in weights:  # the patrollers plan with their own dynamics, whatever L assumes
        _, Q = value_iteration(T_world, phi @ w, pc.discount)
        Qs.append(Q)
    true_Q = np.stack(Qs)
    true_policy = true_Q.argmax(axis=2)
    hall = np.isin(grid_map.chars[patroller.cells[:, 0], patroller.cells[:, 1]], [HALLWAY, GOAL])
    start_poses = np.flatnonzero(np.repeat(hall, N_HEADINGS))
    for name, agent in pc.agents.items():
        if agent.start is not None:
            try:
                patroller.pose(*agent.start)
            except ValueError as exc:
                raise ConfigError(f"{source}: patrollers.agents.{name}.start: {exc}") from None
    sr, sc = grid_map.start
    sh = config.subject.start_heading
    heading = _HEADING_NAMES.index(sh) if sh else _facing_nearest(grid_map, patroller, (sr, sc))
    goal_cells = frozenset(int(subject.cell_index[r, c]) for r, c in grid_map.goals)
    model = WorldModel(
        config=config,
        grid_map=grid_map,
        patroller=patroller,
        subject=subject,
        T=T,
        phi=phi,
        true_weights=weights,
        true_Q=true_Q,
        true_policy=true_policy,
        interaction=compile_interaction(
            grid_map,
            patroller,
            enabled=config.interaction.enabled,
            max_range=config.interaction.range,
            cooldown=config.interaction.cooldown,
            macros=config.interaction.macro_actions(),
        ),
        detects=detection_table(
            grid_map, patroller, subject, radius=config.sensing.detection_radius, fov_degrees=config.sensing.fov_degrees
        ),
        patrol_start_poses=start_poses,
        subject_start=subject.pose(sr, sc, heading),
        goal_cells=goal_cells,
    )
    for arr in (phi, weights, true_Q, true_policy, start_poses):
        arr.setflags(write=False)
    if config.sensing.moving_view:
        _ = model.sight  # the moving view reads it at every step: compile it with the model
    return model


def _facing_nearest(grid_map: GridMap, patroller: Motion, start: tuple[int, int]) -> int:
    """The heading from ``start`` that points most directly at the nearest hallway cell."""
    hall = np.argwhere(np.isin(grid_map.chars, [HALLWAY, GOAL]))
    d = hall - np.array(start)
    nearest = d[np.argmin(np.hypot(d[:, 0], d[:, 1]))]
    return int(np.argmax([nearest[0] * dr + nearest[1] * dc for dr, dc in HEADING_DELTA]))


def world_model(config: EnvConfig) -> WorldModel:
    """The compiled model of ``config`` (cached: compiling the same config twice is free)."""
    return _compile(config.model_dump_json())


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
