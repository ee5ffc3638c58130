"""The planning methods' shared policy: observe, model the patrollers, project, plan, go.

Every planning method observes for ``observe_steps`` steps, models the patrollers
(:meth:`PlanningPolicy.learn`, the one thing the planning methods differ in) and models
them again every ``relearn_every`` steps while it waits on S (with the longer record).
What it does with the model is the planner's (``SubjectSettings.planner``):

* ``react`` (the default): the reacting subject of :mod:`mirl_learn.subject.react`. From the first
  decision on, a particle filter of the patrollers (started from their last sightings,
  conditioned on what L did not see) follows every step's sightings; at every step L
  forecasts from it and re-plans from where it stands: leave S when the forecast success of
  going now passes the go threshold, and once out, go on, wait, or turn back to S. It
  fits only while it has never left S (the paper's learner watches from its vantage
  point; its filter still uses every later sighting).
* ``routes`` and ``mdp``: the paper's loop (Sec. 4): project the patrollers from their last
  sightings, plan over (pose, t) (shortest routes at every start time, or the time-indexed
  MDP); go at the best start time in the window if the start state's value is positive,
  else keep observing and try again every ``replan_every`` steps, until the episode's
  time limit. Once L goes it follows the plan to the end.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from mirl_env.constants import Action
from mirl_env.model import Motion
from mirl_env.world import WorldModel
from mirl_learn.learners.dynamics import estimated_model, with_noise
from mirl_learn.learners.learned import Learned
from mirl_learn.learners.observations import Observations, from_sightings
from mirl_learn.learners.projection import Rollouts, Tracker, occupancy
from mirl_learn.subject.planner import Plan, RoutePlan, plan, plan_routes, watch_from_poses
from mirl_learn.subject.policy import Report, SubjectPolicy, SubjectSettings, SubjectView
from mirl_learn.subject.react import Decision, RouteBook, decide

__all__ = ["PlanningPolicy", "cell_occupancy"]


def cell_occupancy(motion: Motion, occ: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """``cells[..., c]``: the pose probabilities ``occ[..., p]`` (..., P) of ``motion``'s poses
    summed over the poses of each cell (its headings), shape (..., C)."""
    o = np.asarray(occ, dtype=np.float64)
    flat = o.reshape(-1, o.shape[-1])  # (M, P)
    cells = np.zeros((motion.n_cells, flat.shape[0]))  # (C, M)
    np.add.at(cells, motion.pose_cell, flat.T)  # pose by pose, headings in order
    return cells.T.reshape(*o.shape[:-1], motion.n_cells)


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
        policy[: route.go_time] = int(Action.STOP)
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


class PlanningPolicy(SubjectPolicy):
    """L's observe-learn-plan-go loop; a subclass says how L models the patrollers (:meth:`learn`).

    Its :class:`~mirl_learn.subject.policy.Report` holds the last model (``learned``), the fits
    (``rounds``), the plan's value and the projection L went with.
    """

    def __init__(self, **options: Any):
        super().__init__(**options)
        self._forget()

    def learn(self, model: WorldModel, obs: Observations) -> Learned:
        """L's model of the patrollers from what it observed."""
        raise NotImplementedError

    def reset(self, view: SubjectView, *, rng: np.random.Generator, settings: SubjectSettings) -> None:
        self.model = view.model
        self.patrol_model = view.model  # L's model of the patrollers' dynamics (its estimate, if it makes one)
        self.rng = rng
        self.settings = settings
        self.next_decision = settings.observe_steps
        self._forget()

    def _forget(self) -> None:
        """No model, plan, projection or timing yet."""
        self.learned: Learned | None = None
        self.learned_at: int | None = None
        self.plan: Plan | _Schedule | None = None
        self.plan_t0: int | None = None
        self.projection: npt.NDArray[np.float64] | None = None  # cells[k, n, c] from plan_t0
        self.watch: npt.NDArray[np.float64] | None = None
        self.rounds = 0
        self.learn_seconds = 0.0
        self.plan_seconds = 0.0
        self.notes: list[str] = []
        self.tracker: Tracker | None = None
        self.routes: RouteBook | None = None
        self.decision: Decision | None = None
        self.left_start = False
        self.go_value: float | None = None
        self._last_step: tuple[int, npt.NDArray[np.int64], Decision, int] | None = None  # for overlay

    def act(self, view: SubjectView) -> int:
        if self.settings.planner == "react":
            return self._react(view)
        t = view.t
        if self.plan is None or self.plan_t0 is None:
            if t < self.next_decision:
                return int(Action.STOP)
            self._decide(view)
            if self.plan is None:
                self.next_decision = t + self.settings.replan_every
                return int(Action.STOP)
        assert self.plan is not None
        assert self.plan_t0 is not None
        k = t - self.plan_t0
        if k >= self.plan.horizon:
            return int(Action.STOP)
        return int(self.plan.policy[k, view.pose])

    def report(self) -> Report:
        return Report(
            learned=self.learned,
            rounds=self.rounds,
            learn_seconds=self.learn_seconds,
            plan_seconds=self.plan_seconds,
            plan_value=self._plan_value(),
            projection=self.projection,
            projection_t0=self.plan_t0 if self.projection is not None else None,
            notes=tuple(self.notes),
        )

    def _plan_value(self) -> float | None:
        """The value of the plan L went with: react's 2 P(success) - 1 when it left S, else
        the committed plan's value (None: no plan)."""
        if self.settings.planner == "react":
            return self.go_value
        return None if self.plan is None else self.plan.value

    def _refit(self, view: SubjectView) -> tuple[Learned, Observations]:
        """The model of the patrollers at ``view`` (refit every ``relearn_every`` steps) and
        the observations it came from (L's sightings from S, through the vantage view)."""
        model, t = self.model, view.t
        obs = from_sightings(model, view.sightings, model.visible(view.observability))
        t0 = time.perf_counter()
        if self.learned is None or self.learned_at is None or t - self.learned_at >= self.settings.relearn_every:
            if self.settings.dynamics == "estimated":
                self.patrol_model, est = estimated_model(model, obs)
                self.notes.append(
                    "L kept the noise it was told: it saw no patroller move"
                    if est is None
                    else f"t={t}: L estimated the patrollers' noise: success {est.success:.2f}, "
                    f"failure {est.failure} (from {est.pairs} moves)"
                )
            self.learned = self.learn(self.patrol_model, obs)
            if self.learned.noise is not None:  # the learner re-estimated the noise (mirl-em, noise: em)
                self.patrol_model = with_noise(model, *self.learned.noise)
            self.learned_at = t
            self.rounds += 1
        self.learn_seconds += time.perf_counter() - t0
        self.notes.extend(n for n in self.learned.notes if n not in self.notes)
        return self.learned, obs

    def _project(
        self, view: SubjectView, learned: Learned, obs: Observations, steps_ahead: int
    ) -> tuple[Tracker, Rollouts, int]:
        """Rollouts of the patrollers from their last sightings up to ``steps_ahead`` steps
        after now, conditioned on what L did not see from S until now; the tracker is left at
        the end, and ``begin`` is the rollouts' first time. They step by L's model of the
        patrollers (:attr:`patrol_model`)."""
        model, t = self.patrol_model, view.t
        tracker = Tracker.from_sightings(model, learned, obs, n_particles=self.settings.n_rollouts, rng=self.rng, now=t)
        begin = tracker.t
        rollouts = tracker.run(
            t - begin + steps_ahead,
            watched_cells=model.visible_patroller_cells(view.observability),
            condition_until=t,
        )
        return tracker, rollouts, begin

    def _react(self, view: SubjectView) -> int:
        """The ``react`` planner's step (module doc)."""
        model, s, t = self.model, self.settings, view.t
        if self.tracker is None and t < self.next_decision:
            return int(Action.STOP)
        if self.routes is None:
            self.routes = RouteBook(model)
        on_start = self.routes.at_start(view.pose)
        self.left_start |= not on_start
        refit = self.learned_at is None or (not self.left_start and t - self.learned_at >= s.relearn_every)
        learn_before = self.learn_seconds
        t0 = time.perf_counter()
        tracker = self.track(view, refit=refit)
        t0 += self.learn_seconds - learn_before  # the fit's time is learning, not planning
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
        if on_start and d.chosen is not None and self.go_value is None:
            occ = occupancy(forecast, model.patroller.n_poses)
            self.projection = cell_occupancy(model.patroller, occ)
            self.plan_t0 = t
            self.watch = watch_from_poses(model, occ)
            self.go_value = 2.0 * d.chosen.p_success - 1.0
        self.plan_seconds += time.perf_counter() - t0
        return d.action

    def track(self, view: SubjectView, *, refit: bool = False) -> Tracker:
        """L's filter of the patrollers at ``view.t``: on the first call (or with ``refit``)
        fitted (:meth:`learn`) and projected from the last sightings, conditioned on what L
        did not see until now; on every later call stepped once by L's model and conditioned
        on this step's sightings. It must be called at every step from then on (RuntimeError
        otherwise). The reacting planner forecasts from it; so does the RL agent's projected
        watch (:mod:`mirl_learn.bridges.rl.watch`)."""
        model, t = self.model, view.t
        if self.tracker is None or refit:
            learned, obs = self._refit(view)
            self.tracker, _, _ = self._project(view, learned, obs, 0)
        else:
            tracker = self.tracker
            if tracker.t != t - 1:
                raise RuntimeError(f"L's filter must follow every step: it is at t={tracker.t}, now t={t}")
            tracker.step()
            tracker.observe(model.visible_patroller_cells(view.observability, view.pose), view.sightings[:, t])
        if not self.tracker.consistent and not any(n.startswith("filter") for n in self.notes):
            self.notes.append(f"filter: no particle agreed with L's sightings at t={self.tracker.t}; kept them")
        return self.tracker

    def _decide(self, view: SubjectView) -> None:
        model, s = self.model, self.settings
        t = view.t
        learned, obs = self._refit(view)
        t1 = time.perf_counter()
        horizon = s.window + s.plan_horizon
        _, rollouts, begin = self._project(view, learned, obs, horizon)
        occ = occupancy(rollouts, model.patroller.n_poses)[t - begin :]  # (horizon+1, N, P) from now
        watch = watch_from_poses(model, occ)
        candidate: Plan | _Schedule
        if s.planner == "mdp":
            candidate = plan(model, watch, start_pose=view.pose)
        else:
            route = plan_routes(
                model, rollouts.poses[:, t - begin :], rollouts.weights, window=s.window, start_pose=view.pose
            )
            candidate = _Schedule.from_route(model, route, slack=s.plan_horizon)
        self.plan_seconds += time.perf_counter() - t1
        if candidate.should_go():
            self.plan, self.plan_t0, self.watch = candidate, t, watch
            self.projection = cell_occupancy(model.patroller, occ)

    def overlay(self, t: int) -> dict[str, Any]:
        """The predicted watch and L's plan (for ``react``: the watch its last forecast
        predicted for time ``t``, and the route of the option it chose)."""
        if self.settings.planner == "react":
            return self._react_overlay(t)
        out: dict[str, Any] = {}
        if self.plan is not None and self.plan_t0 is not None and self.watch is not None:
            k = t - self.plan_t0
            if 0 <= k < self.watch.shape[0]:
                grid = np.zeros(self.model.grid_map.chars.shape)
                cells = self.model.subject.cells
                grid[cells[:, 0], cells[:, 1]] = self.watch[k]
                out["occupancy"] = np.clip(grid, 0.0, 1.0)
            if k >= 0:
                out["plan"] = [(r, c) for _, r, c in self.plan.path()]
        return out

    def _react_overlay(self, t: int) -> dict[str, Any]:
        if self._last_step is None or self.routes is None:
            return {}
        t_dec, forecast, decision, pose = self._last_step
        k = t - t_dec
        if not 0 <= k < forecast.shape[1]:
            return {}
        model = self.model
        watch = watch_from_poses(model, occupancy(forecast[:, k : k + 1], model.patroller.n_poses))[0]  # (Cs,)
        grid = np.zeros(model.grid_map.chars.shape)
        cells = model.subject.cells
        grid[cells[:, 0], cells[:, 1]] = watch
        out: dict[str, Any] = {"occupancy": np.clip(grid, 0.0, 1.0)}
        chosen = decision.chosen
        if chosen is not None:
            target = -1 if chosen.kind == "back" else chosen.goal
            rc = model.subject.pose_rc
            out["plan"] = [(int(rc[q, 0]), int(rc[q, 1])) for q in self.routes.route(target, pose)]
        return out
