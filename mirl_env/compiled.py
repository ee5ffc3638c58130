"""The compiled world model: a config resolved and compiled once (:class:`WorldModel`).

:class:`WorldModel` holds the patrollers' and subject's motion tables, the transition
matrix, reward features and true policies, the interaction trigger, the detection table and
what L sees (its vantage view from ``S`` and the sight table of every cell, for the v2
worlds' moving view). :func:`world_model` compiles a config once and caches it; the envs,
the learners, the batch stepper and the planner all read the same tables.
:mod:`mirl_env.world` steps it (and re-exports these names).
"""

from __future__ import annotations

import functools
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
from mirl_env.names import DEFAULT_CONFIG
from mirl_env.sensing import detection_table, sight_table, visible_cells

__all__ = ["WorldModel", "resolve_config", "world_model"]

_HEADING_NAMES = "NESW"


def resolve_config(map: str | None = None, config: str | Path | EnvConfig | None = None, **overrides) -> EnvConfig:
    """The config an env is built from: ``config`` (a name, path or object), else the shipped
    config named ``map``, else :data:`~mirl_env.names.DEFAULT_CONFIG` (``hallway-v2``); then
    ``overrides`` (see :meth:`EnvConfig.with_overrides`)."""
    if config is None:
        cfg = load_config(map or DEFAULT_CONFIG)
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
