"""How the trial asks L to proceed (:class:`SubjectSettings`) and the names its fields take
(:data:`PLANNERS`, :data:`DYNAMICS`): plain values, in a module that imports no world and no
learner, so that the command line can show them without loading either.
:mod:`mirl_learn.subject.policy` re-exports them.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from mirl_learn.errors import UsageError

__all__ = ["DYNAMICS", "PLANNERS", "SubjectSettings"]

#: The planners of the planning methods: the reacting subject first (the default).
PLANNERS = ("react", "routes", "mdp")
#: How L comes by the patrollers' transition model.
DYNAMICS = ("given", "estimated")


@dataclass(frozen=True)
class SubjectSettings:
    """How the trial asks L to proceed: the same for every method (a method may ignore some).

    Attributes:
        observe_steps: steps L watches before its first decision (``rl`` decides for itself
            when to leave S; it was trained to).
        window: how far ahead of a decision a start time may lie (``random`` leaves within
            it); for ``react``, the longest wait it scores.
        plan_horizon: steps a plan allows after its start time (``routes``, ``mdp``).
        replan_every: steps between two plans while L waits (``routes``, ``mdp``; ``react``
            re-plans at every step).
        relearn_every: steps between two fits while L waits at S.
        n_rollouts: projections per plan (``react``: particles of its filter).
        planner: ``"react"``, the reacting subject (:mod:`mirl_learn.subject.react`: filter what it
            sees at every step, re-plan, go on, wait, turn back or stay at S);
            ``"routes"``, the shortest route to each goal at every start time, scored
            rollout by rollout, committed to once L goes (:func:`~mirl_learn.subject.planner.plan_routes`);
            or ``"mdp"``, the paper's time-indexed MDP (:func:`~mirl_learn.subject.planner.plan`).
        threshold: ``react``'s go rule: leave S when the forecast P(success) of going now
            is at least this (lowered by the deadline term).
        deadline: ``react``'s deadline term: in the last ``deadline`` steps in which a route
            still fits, the threshold falls linearly to 0 (0: no deadline term).
        dynamics: ``"given"``, L models the patrollers' noise as the config tells it
            (``patrollers.model``, the world's own by default); ``"estimated"``, it estimates
            the noise from its sightings at every fit (:func:`mirl_learn.learners.dynamics.estimated_model`)
            and learns, projects and plans with the estimate.
    """

    observe_steps: int = 200
    window: int = 40
    plan_horizon: int = 60
    replan_every: int = 5
    relearn_every: int = 100
    n_rollouts: int = 400
    planner: str = "react"
    threshold: float = 0.8
    deadline: int = 40
    dynamics: str = "given"

    def __post_init__(self) -> None:
        if self.planner not in PLANNERS:
            raise UsageError(f"planner must be one of {list(PLANNERS)}, got {self.planner!r}")
        if self.dynamics not in DYNAMICS:
            raise UsageError(f"dynamics must be one of {list(DYNAMICS)}, got {self.dynamics!r}")
        th = self.threshold
        if isinstance(th, bool) or not isinstance(th, int | float) or not 0.0 <= th <= 1.0:
            raise UsageError(f"threshold must be a probability in [0, 1], got {th!r}")
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name in ("planner", "threshold", "dynamics"):
                continue
            low = 1 if f.name == "n_rollouts" else 0
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
                raise UsageError(f"{f.name} must be a whole number >= {low}, got {value!r}")

    @classmethod
    def from_options(cls, observe_steps: int, options: dict[str, Any] | None = None) -> SubjectSettings:
        """The settings with ``observe_steps`` and the fields named in ``options``; UsageError
        naming the allowed fields on any other."""
        allowed = [f.name for f in dataclasses.fields(cls) if f.name != "observe_steps"]
        unknown = sorted(set(options or {}) - set(allowed))
        if unknown:
            raise UsageError(f"unknown subject settings {unknown}; allowed: {allowed}")
        return cls(observe_steps=observe_steps, **(options or {}))
