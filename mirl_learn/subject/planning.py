"""The planning methods' shared policy: observe, model the patrollers, and let a planner act.

Every planning method observes for ``observe_steps`` steps, models the patrollers
(:meth:`PlanningPolicy.learn`, the one thing the planning methods differ in) and models
them again every ``relearn_every`` steps while it waits on S (with the longer record).
What it does with the model is its planner's (``SubjectSettings.planner``), chosen by name
at every ``reset`` from :data:`~mirl_learn.subject.planners.PLANNER_FACTORIES`: the policy
hands the planner each step's view and itself, as the
:class:`~mirl_learn.subject.planners.Forecaster` through which the planner fits
(:meth:`PlanningPolicy.fit`), projects (:meth:`PlanningPolicy.project`) and filters
(:meth:`PlanningPolicy.track`) L's model of the patrollers.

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
from typing import Any

import numpy as np

from mirl_env.world import WorldModel
from mirl_learn.learners.dynamics import estimated_model, with_noise
from mirl_learn.learners.learned import Learned
from mirl_learn.learners.observations import Observations, from_sightings
from mirl_learn.learners.projection import Rollouts, Tracker
from mirl_learn.subject.planners import Planner, cell_occupancy, make_planner
from mirl_learn.subject.policy import Report, SubjectPolicy, SubjectSettings, SubjectView

__all__ = ["PlanningPolicy", "cell_occupancy"]


class PlanningPolicy(SubjectPolicy):
    """L's observe-learn-plan-go loop; a subclass says how L models the patrollers (:meth:`learn`).

    Its :class:`~mirl_learn.subject.policy.Report` holds the last model (``learned``), the fits
    (``rounds``), the value of the plan L went with and the projection it went with (the
    planner's :class:`~mirl_learn.subject.planners.Commitment`).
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
        self._forget(make_planner(settings.planner, view.model, settings))

    def _forget(self, planner: Planner | None = None) -> None:
        """No model, filter or timing yet; ``planner`` for the episode (None: before reset)."""
        self.learned: Learned | None = None
        self.learned_at: int | None = None
        self.planner = planner
        self.rounds = 0
        self.learn_seconds = 0.0
        self.plan_seconds = 0.0
        self.notes: list[str] = []
        self.tracker: Tracker | None = None

    def act(self, view: SubjectView) -> int:
        """The planner's action at ``view``; the step's time, but for fitting, is planning."""
        if self.planner is None:
            raise RuntimeError("act() before reset(): the planning policy has no planner yet")
        t0, learned_before = time.perf_counter(), self.learn_seconds
        action = self.planner.act(view, self)
        self.plan_seconds += time.perf_counter() - t0 - (self.learn_seconds - learned_before)
        return action

    def report(self) -> Report:
        c = None if self.planner is None else self.planner.commitment
        return Report(
            learned=self.learned,
            rounds=self.rounds,
            learn_seconds=self.learn_seconds,
            plan_seconds=self.plan_seconds,
            plan_value=None if c is None else c.value,
            projection=None if c is None else c.projection,
            projection_t0=None if c is None else c.t0,
            notes=tuple(self.notes),
        )

    def fit(self, view: SubjectView) -> tuple[Learned, Observations]:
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

    def project(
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

    def track(self, view: SubjectView, *, refit: bool = False) -> Tracker:
        """L's filter of the patrollers at ``view.t``: on the first call (or with ``refit``)
        fitted (:meth:`learn`) and projected from the last sightings, conditioned on what L
        did not see until now; on every later call stepped once by L's model and conditioned
        on this step's sightings. It must be called at every step from then on (RuntimeError
        otherwise). The reacting planner forecasts from it; so does the RL agent's projected
        watch (:mod:`mirl_learn.bridges.rl.watch`)."""
        model, t = self.model, view.t
        if self.tracker is None or refit:
            learned, obs = self.fit(view)
            self.tracker, _, _ = self.project(view, learned, obs, 0)
        else:
            tracker = self.tracker
            if tracker.t != t - 1:
                raise RuntimeError(f"L's filter must follow every step: it is at t={tracker.t}, now t={t}")
            tracker.step()
            tracker.observe(model.visible_patroller_cells(view.observability, view.pose), view.sightings[:, t])
        if not self.tracker.consistent and not any(n.startswith("filter") for n in self.notes):
            self.notes.append(f"filter: no particle agreed with L's sightings at t={self.tracker.t}; kept them")
        return self.tracker

    def overlay(self, t: int) -> dict[str, Any]:
        """The planner's drawing extras: the watch it predicted for time ``t`` and L's route."""
        return {} if self.planner is None else self.planner.overlay(t)
