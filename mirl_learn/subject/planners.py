"""The planners of the planning methods, behind one protocol, chosen by name.

A :class:`~mirl_learn.subject.planning.PlanningPolicy` models the patrollers; what L does
with the model is its planner's (``SubjectSettings.planner``). A :class:`Planner` is made
once per episode, at ``reset``, by the factory its name has in :data:`PLANNER_FACTORIES`
(:func:`make_planner`), from the compiled world and the trial's settings. At every step it
gets

* L's :class:`~mirl_learn.subject.policy.SubjectView` (its pose, the time ``view.t``, the
  sightings so far), and
* the policy that runs it, as a :class:`Forecaster`: L's model of the patrollers, fitted
  (:meth:`Forecaster.fit`, refitted every ``relearn_every`` steps), projected from their last
  sightings (:meth:`Forecaster.project`) or filtered step by step (:meth:`Forecaster.track`,
  whose tracker forecasts),

and returns L's intended action. When L goes with a plan it holds a :class:`Commitment`
(the plan's value, the time and the projection it went with) for the policy's report, and it
draws its forecast and route for the frames (:meth:`Planner.overlay`). The policy times
each step: what it spends fitting is learning, the rest planning.

The planners:

* ``react`` (:class:`ReactPlanner`, the default): the reacting subject of
  :mod:`mirl_learn.subject.react`, which re-plans from L's filter at every step;
* ``routes`` (:class:`RoutesPlanner`): a shortest route to each goal at every start time,
  scored rollout by rollout (:func:`~mirl_learn.subject.routes.plan_routes`);
* ``mdp`` (:class:`MDPPlanner`): the paper's time-indexed MDP
  (:func:`~mirl_learn.subject.planner.plan`).

``routes`` and ``mdp`` share the paper's loop (:class:`CommittingPlanner`) and differ only in
the plan they make of a projection.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from mirl_env.constants import Action
from mirl_env.model import Motion
from mirl_env.world import WorldModel
from mirl_learn.errors import UsageError
from mirl_learn.learners.learned import Learned
from mirl_learn.learners.observations import Observations
from mirl_learn.learners.projection import Rollouts, Tracker, occupancy
from mirl_learn.subject.planner import Plan, RoutePlan, plan, plan_routes, watch_from_poses
from mirl_learn.subject.policy import SubjectSettings, SubjectView
from mirl_learn.subject.react import Decision, RouteBook, decide

__all__ = [
    "PLANNER_FACTORIES",
    "Commitment",
    "CommittingPlanner",
    "Forecaster",
    "MDPPlanner",
    "Planner",
    "ReactPlanner",
    "RoutesPlanner",
    "cell_occupancy",
    "make_planner",
]

_STOP = int(Action.STOP)


def cell_occupancy(motion: Motion, occ: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """``cells[..., c]``: the pose probabilities ``occ[..., p]`` (..., P) of ``motion``'s poses
    summed over the poses of each cell (its headings), shape (..., C)."""
    o = np.asarray(occ, dtype=np.float64)
    flat = o.reshape(-1, o.shape[-1])  # (M, P)
    cells = np.zeros((motion.n_cells, flat.shape[0]))  # (C, M)
    np.add.at(cells, motion.pose_cell, flat.T)  # pose by pose, headings in order
    return cells.T.reshape(*o.shape[:-1], motion.n_cells)


@dataclass(frozen=True, eq=False)
class Commitment:
    """The plan L went with.

    Attributes:
        value: its value: the committed plan's (``routes``: ``2 P(success) - 1``; ``mdp``:
            ``V[0, S]``), or ``react``'s ``2 P(success) - 1`` of the route it left S on.
        t0: the time L committed (the time of ``projection[0]``).
        projection: ``cells[k, n, c]``, (K, N, C): the predicted probability that patroller
            ``n`` stands on patroller cell ``c`` ``k`` steps after ``t0``.
    """

    value: float
    t0: int
    projection: npt.NDArray[np.float64]


class Forecaster(Protocol):
    """What a planner may ask of the planning policy that runs it: L's model of the
    patrollers and what it predicts (:class:`~mirl_learn.subject.planning.PlanningPolicy`)."""

    @property
    def learned_at(self) -> int | None:
        """The time of the last fit (None: none yet this episode)."""
        ...

    def fit(self, view: SubjectView) -> tuple[Learned, Observations]:
        """L's model of the patrollers at ``view`` (refitted every ``relearn_every`` steps)
        and the observations it came from."""
        ...

    def project(
        self, view: SubjectView, learned: Learned, obs: Observations, steps_ahead: int
    ) -> tuple[Tracker, Rollouts, int]:
        """Rollouts of the patrollers from their last sightings to ``steps_ahead`` steps after
        ``view.t``, conditioned on what L did not see; the tracker left at their end, and
        the rollouts' first time."""
        ...

    def track(self, view: SubjectView, *, refit: bool = False) -> Tracker:
        """L's filter of the patrollers at ``view.t`` (fitted on the first call or with
        ``refit``); it must be called at every step from then on."""
        ...


class Planner(Protocol):
    """How L uses its model of the patrollers in one episode (module doc).

    It gets, at every step, L's view (pose, time ``view.t``, sightings) and the
    :class:`Forecaster` of the policy that runs it, and returns L's intended action (an
    :class:`~mirl_env.constants.Action`). Made by a :data:`PlannerFactory` from the compiled
    world and the trial's settings at the start of each episode.
    """

    def act(self, view: SubjectView, forecaster: Forecaster) -> int:
        """L's intended action at ``view``."""
        ...

    @property
    def commitment(self) -> Commitment | None:
        """The plan L went with (None: it has not gone with one)."""
        ...

    def overlay(self, t: int) -> dict[str, Any]:
        """Drawing extras for the frame at time ``t`` (``render_rgb`` keywords): the
        predicted watch (``occupancy``) and L's route (``plan``)."""
        ...


#: Makes a planner for one episode from the compiled world and the trial's settings.
PlannerFactory = Callable[[WorldModel, SubjectSettings], Planner]


def _watch_grid(model: WorldModel, watch: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """``watch[c]`` (Cs,) over subject cells as a map-shaped grid, clipped to [0, 1]."""
    grid = np.zeros(model.grid_map.chars.shape)
    cells = model.subject.cells
    grid[cells[:, 0], cells[:, 1]] = watch
    return np.clip(grid, 0.0, 1.0)


@dataclass(frozen=True)
class _Schedule:
    """A route plan as a time-indexed policy: STOP at S until the go time, then the route's
    shortest-path policy (which also recovers from L's own slips)."""

    policy: npt.NDArray[np.int64]  # (H, Ps)
    value: float
    cells: list[tuple[int, int, int]]

    @classmethod
    def from_route(cls, model: WorldModel, route: RoutePlan, *, slack: int) -> _Schedule:
        H = route.go_time + len(route.poses) + slack
        policy = np.tile(route.policy, (H, 1))
        policy[: route.go_time] = _STOP
        rc = model.subject.pose_rc
        cells = [(route.go_time + k, int(rc[p, 0]), int(rc[p, 1])) for k, p in enumerate(route.poses)]
        return cls(policy, route.value, cells)

    @property
    def horizon(self) -> int:
        return int(self.policy.shape[0])

    def should_go(self) -> bool:
        return self.value > 0.0

    def path(self) -> list[tuple[int, int, int]]:
        return self.cells


class CommittingPlanner:
    """The paper's loop (Sec. 4), shared by ``routes`` and ``mdp``: from ``observe_steps``
    on, every ``replan_every`` steps, fit, project the patrollers ``window + plan_horizon``
    steps ahead from their last sightings, and plan (:meth:`make_plan`); go at the plan's
    start time if its value is positive, else keep observing. Once L goes it follows the
    plan to its end, then stops."""

    def __init__(self, model: WorldModel, settings: SubjectSettings):
        self.model = model
        self.settings = settings
        self.next_decision = settings.observe_steps
        self.plan: Plan | _Schedule | None = None
        self.watch: npt.NDArray[np.float64] | None = None  # watch[k, c] from the commitment's t0
        self._commitment: Commitment | None = None

    @property
    def commitment(self) -> Commitment | None:
        return self._commitment

    def make_plan(
        self, view: SubjectView, rollouts: Rollouts, begin: int, watch: npt.NDArray[np.float64]
    ) -> Plan | _Schedule:
        """The plan from ``view`` given the projection: ``rollouts`` (first time ``begin``)
        and the watch ``watch[k, c]`` (horizon + 1, Cs) it predicts ``k`` steps from now."""
        raise NotImplementedError

    def act(self, view: SubjectView, forecaster: Forecaster) -> int:
        t = view.t
        if self.plan is None or self._commitment is None:
            if t < self.next_decision:
                return _STOP
            self._decide(view, forecaster)
            if self.plan is None:
                self.next_decision = t + self.settings.replan_every
                return _STOP
        assert self.plan is not None
        assert self._commitment is not None
        k = t - self._commitment.t0
        if k >= self.plan.horizon:
            return _STOP
        return int(self.plan.policy[k, view.pose])

    def _decide(self, view: SubjectView, forecaster: Forecaster) -> None:
        model, s, t = self.model, self.settings, view.t
        learned, obs = forecaster.fit(view)
        _, rollouts, begin = forecaster.project(view, learned, obs, s.window + s.plan_horizon)
        occ = occupancy(rollouts, model.patroller.n_poses)[t - begin :]  # (horizon+1, N, P) from now
        watch = watch_from_poses(model, occ)
        candidate = self.make_plan(view, rollouts, begin, watch)
        if candidate.should_go():
            self.plan, self.watch = candidate, watch
            self._commitment = Commitment(candidate.value, t, cell_occupancy(model.patroller, occ))

    def overlay(self, t: int) -> dict[str, Any]:
        """The watch the projection predicted for time ``t`` and the plan's noiseless route."""
        out: dict[str, Any] = {}
        c = self._commitment
        if self.plan is not None and c is not None and self.watch is not None:
            k = t - c.t0
            if 0 <= k < self.watch.shape[0]:
                out["occupancy"] = _watch_grid(self.model, self.watch[k])
            if k >= 0:
                out["plan"] = [(r, col) for _, r, col in self.plan.path()]
        return out


class RoutesPlanner(CommittingPlanner):
    """``routes``: the shortest route to each goal at every start time in the window, scored
    rollout by rollout (:func:`~mirl_learn.subject.routes.plan_routes`), as a schedule that
    waits at S until its start time and allows ``plan_horizon`` steps after the route."""

    def make_plan(
        self, view: SubjectView, rollouts: Rollouts, begin: int, watch: npt.NDArray[np.float64]
    ) -> Plan | _Schedule:
        s, now = self.settings, view.t - begin
        route = plan_routes(
            self.model, rollouts.poses[:, now:], rollouts.weights, window=s.window, start_pose=view.pose
        )
        return _Schedule.from_route(self.model, route, slack=s.plan_horizon)


class MDPPlanner(CommittingPlanner):
    """``mdp``: the paper's time-indexed MDP over (pose, t) against the predicted watch
    (:func:`~mirl_learn.subject.planner.plan`)."""

    def make_plan(
        self, view: SubjectView, rollouts: Rollouts, begin: int, watch: npt.NDArray[np.float64]
    ) -> Plan | _Schedule:
        return plan(self.model, watch, start_pose=view.pose)


class ReactPlanner:
    """``react``: the reacting subject (:mod:`mirl_learn.subject.react`). From the first
    decision (``observe_steps``) on, L's filter (:meth:`Forecaster.track`) follows every
    step's sightings, refitted every ``relearn_every`` steps while L has never left S; at
    every step L forecasts from it and :func:`~mirl_learn.subject.react.decide` re-plans
    from where it stands. The commitment is the forecast with which it first left S."""

    def __init__(self, model: WorldModel, settings: SubjectSettings):
        self.model = model
        self.settings = settings
        self.routes: RouteBook | None = None
        self.decision: Decision | None = None
        self.left_start = False
        self._tracking = False
        self._commitment: Commitment | None = None
        self._last_step: tuple[int, npt.NDArray[np.int64], Decision, int] | None = None  # for overlay

    @property
    def commitment(self) -> Commitment | None:
        return self._commitment

    def act(self, view: SubjectView, forecaster: Forecaster) -> int:
        model, s, t = self.model, self.settings, view.t
        if not self._tracking and t < s.observe_steps:
            return _STOP
        if self.routes is None:
            self.routes = RouteBook(model)
        on_start = self.routes.at_start(view.pose)
        self.left_start |= not on_start
        learned_at = forecaster.learned_at
        refit = learned_at is None or (not self.left_start and t - learned_at >= s.relearn_every)
        tracker = forecaster.track(view, refit=refit)
        self._tracking = True
        forecast = tracker.forecast(self.routes.horizon(view.pose, s.window))
        d = decide(
            model,
            forecast,
            pose=view.pose,
            t=t,
            routes=self.routes,
            window=s.window,
            threshold=s.threshold,
            deadline=s.deadline,
        )
        self.decision = d
        self._last_step = (t, forecast, d, view.pose)
        if on_start and d.chosen is not None and self._commitment is None:
            occ = occupancy(forecast, model.patroller.n_poses)
            self._commitment = Commitment(2.0 * d.chosen.p_success - 1.0, t, cell_occupancy(model.patroller, occ))
        return d.action

    def overlay(self, t: int) -> dict[str, Any]:
        """The watch L's last forecast predicted for time ``t`` and the route of the option
        it chose."""
        if self._last_step is None or self.routes is None:
            return {}
        t_dec, forecast, decision, pose = self._last_step
        k = t - t_dec
        if not 0 <= k < forecast.shape[1]:
            return {}
        model = self.model
        watch = watch_from_poses(model, occupancy(forecast[:, k : k + 1], model.patroller.n_poses))[0]  # (Cs,)
        out: dict[str, Any] = {"occupancy": _watch_grid(model, watch)}
        chosen = decision.chosen
        if chosen is not None:
            target = -1 if chosen.kind == "back" else chosen.goal
            rc = model.subject.pose_rc
            out["plan"] = [(int(rc[q, 0]), int(rc[q, 1])) for q in self.routes.route(target, pose)]
        return out


#: The planners by name (``SubjectSettings.planner``), the default first; the names are
#: :data:`mirl_learn.subject.policy.PLANNERS`.
PLANNER_FACTORIES: dict[str, PlannerFactory] = {
    "react": ReactPlanner,
    "routes": RoutesPlanner,
    "mdp": MDPPlanner,
}


def make_planner(name: str, model: WorldModel, settings: SubjectSettings) -> Planner:
    """The planner ``name`` for one episode in ``model`` under ``settings``; UsageError
    naming the planners on any other name."""
    try:
        factory = PLANNER_FACTORIES[name]
    except KeyError:
        raise UsageError(f"planner must be one of {list(PLANNER_FACTORIES)}, got {name!r}") from None
    return factory(model, settings)
