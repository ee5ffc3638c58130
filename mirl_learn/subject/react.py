"""The reacting subject: at every step L updates what it believes from what it sees now,
re-plans from where it stands, and goes on, waits, turns back or stays at S.

:class:`~mirl_learn.subject.planners.ReactPlanner` is the per-episode machinery behind the
``react`` planner of :class:`~mirl_learn.subject.planning.PlanningPolicy` (the default): a particle filter over the
patrollers' joint state (:class:`~mirl_learn.learners.projection.Tracker`, L's model of them:
the policies and equilibria it knows or learned, the model noise), advanced one step per
time step and conditioned on the step's sightings and on the cells L watched (which move
with L in a world with ``sensing.moving_view``), and a forecast from it at every decision.

The decision (:func:`decide`) scores timed routes against the forecast rollout by rollout
(:meth:`~mirl_learn.subject.routes.Exposure.caught_on`: a patroller that would see L on five steps counts
once), all with noiseless walks along shortest paths:

* **go**: the shortest route from L's pose to each goal, leaving now;
* **wait**: stay where L is for ``tau = 1 .. window`` steps (being seen there counts), then
  that route;
* **back** (only once L has left S): the shortest way back to S, wait there ``tau = 0 ..
  window`` steps, then the route from S.

A route whose arrival would come after the episode's last step scores 0 (a timeout is a
failure). On S, L leaves when the best *go* has ``P(success) >= threshold(t)``, the go
rule with a deadline term::

    threshold(t) = threshold * min(1, slack / deadline),   slack = max_steps - t - L_route

so that in the last ``deadline`` steps in which the route still fits, L accepts less and
less (any chance beats a certain timeout); ``deadline = 0`` keeps the threshold fixed.
Off S, L takes the best of go, wait and back (ties in that order). L's own slips are not
modelled in the scores: it re-plans from wherever they put it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mirl_env.constants import Action
from mirl_env.world import WorldModel
from mirl_learn.subject.paths import shortest_path_policy, walk
from mirl_learn.subject.routes import Exposure, dense_detects

__all__ = ["Decision", "Option", "RouteBook", "decide", "go_threshold"]

_STOP = int(Action.STOP)
_TIE = 1e-12
KINDS = ("go", "wait", "back")


class RouteBook:
    """The subject's shortest routes (noiseless walks), to each goal and back to S, from any
    pose; computed once per target and cached per pose."""

    def __init__(self, model: WorldModel):
        self.model = model
        self.goals = sorted(model.goal_cells)
        self.start_cell = int(model.subject.pose_cell[model.subject_start])
        self._policy = {g: shortest_path_policy(model, frozenset({g})) for g in self.goals}
        self._policy[-1] = shortest_path_policy(model, frozenset({self.start_cell}))
        self._cache: dict[tuple[int, int], list[int]] = {}
        self._detects: npt.NDArray[np.bool_] | None = None
        self._bits: dict[bytes, npt.NDArray[np.uint64]] = {}

    def route(self, target: int, pose: int) -> list[int]:
        """The poses of the walk from ``pose`` to goal cell ``target`` (-1: back to S's cell),
        ``pose`` first and the arrival last; ``[pose]`` if it is already there."""
        key = (target, int(pose))
        if key not in self._cache:
            cell = self.start_cell if target < 0 else target
            if int(self.model.subject.pose_cell[pose]) == cell:
                poses = [int(pose)]
            else:
                poses = walk(self.model.subject, self._policy[target], int(pose), {cell})
                if int(self.model.subject.pose_cell[poses[-1]]) != cell:
                    raise ValueError(f"no route from subject pose {pose} to cell {cell}")
            self._cache[key] = poses
        return self._cache[key]

    def action(self, target: int, pose: int) -> int:
        """The route's first intended action from ``pose`` (STOP when already there)."""
        return _STOP if len(self.route(target, pose)) == 1 else int(self._policy[target][pose])

    def horizon(self, pose: int, window: int) -> int:
        """Forecast steps every option of :func:`decide` from ``pose`` needs."""
        longest = max(len(self.route(g, pose)) - 1 for g in self.goals)
        if self.at_start(pose):
            return max(longest, 1)
        back = self.route(-1, pose)
        via = max(len(self.route(g, back[-1])) - 1 for g in self.goals)
        return max(window + longest, len(back) - 1 + window + via)

    def at_start(self, pose: int) -> bool:
        return int(self.model.subject.pose_cell[pose]) == self.start_cell

    def detects_of(self, model: WorldModel) -> npt.NDArray[np.bool_]:
        """``model.detects`` as a dense (P, Cs) bool array (:func:`dense_detects`), kept for
        the book's own model."""
        if model is not self.model:
            return dense_detects(model)
        if self._detects is None:
            self._detects = dense_detects(model)
        return self._detects

    def bit_cache(self, model: WorldModel) -> dict[bytes, npt.NDArray[np.uint64]] | None:
        """Where :class:`~mirl_learn.subject.routes.Exposure` keeps the routes' bit tables
        of :meth:`detects_of` (None for another model than the book's)."""
        return self._bits if model is self.model else None


@dataclass(frozen=True)
class Option:
    """A timed route L may take now.

    Attributes:
        kind: ``"go"``, ``"wait"`` or ``"back"`` (module doc).
        goal: the goal cell it ends on.
        wait: steps waited (where L is for go and wait, at S for back).
        p_success: the forecast probability of arriving undetected by the episode's limit.
        action: L's first intended action on it.
    """

    kind: str
    goal: int
    wait: int
    p_success: float
    action: int


@dataclass(frozen=True)
class Decision:
    """What L does at one step, and why.

    Attributes:
        action: the intended action.
        chosen: the option it follows (None: it stays on S, below the threshold).
        best: the best option of each kind scored, by kind.
        threshold: the go threshold in force (on S), else None.
    """

    action: int
    chosen: Option | None
    best: dict[str, Option]
    threshold: float | None


def go_threshold(threshold: float, deadline: int, slack: int) -> float:
    """The go rule's threshold with ``slack`` steps to spare after the route: ``threshold *
    min(1, slack / deadline)`` (module doc); ``threshold`` itself when ``deadline`` is 0."""
    if deadline <= 0:
        return threshold
    return threshold * min(1.0, max(slack, 0) / deadline)


def decide(
    model: WorldModel,
    forecast: npt.ArrayLike,
    *,
    pose: int,
    t: int,
    routes: RouteBook,
    window: int,
    threshold: float,
    deadline: int,
    weights: npt.ArrayLike | None = None,
    detects: npt.NDArray[np.bool_] | None = None,
) -> Decision:
    """L's decision at time ``t`` in subject pose ``pose``.

    Args:
        forecast: ``poses[b, i, n]``, (B, H+1, N): patroller poses ``i`` steps from now in
            rollout ``b`` (:meth:`~mirl_learn.learners.projection.Tracker.forecast`; -1 inactive),
            with ``H >= routes.horizon(pose, window)`` (shorter: the options past it score 0).
        weights: ``w[b]``, (B,) (default uniform).
        window: the longest wait scored.
        threshold, deadline: the go rule on S (module doc).
        detects: ``model.detects`` as a dense (P, Cs) bool array (computed if None).
    """
    roll = np.asarray(forecast, dtype=np.int64)
    B = roll.shape[0]
    w = np.full(B, 1.0 / B) if weights is None else np.asarray(weights, dtype=np.float64)
    D = routes.detects_of(model) if detects is None else detects
    seen = Exposure(D, roll, bit_cache=routes.bit_cache(model) if detects is None else None)
    cell_of = model.subject.pose_cell
    here = int(cell_of[pose])
    limit = model.config.max_steps
    on_start = routes.at_start(pose)
    waits = np.arange(1) if on_start else np.arange(window + 1)
    best: dict[str, Option] = {}

    def consider(kind: str, option: Option) -> None:
        if kind not in best or option.p_success > best[kind].p_success + _TIE:
            best[kind] = option

    for g in routes.goals:
        route = routes.route(g, pose)
        cells = cell_of[route[1:]]
        caught, valid = seen.caught_on(cells, waits=waits, wait_cell=here)
        fits = valid & (t + waits + len(cells) <= limit)
        p = (w[:, None] * ~caught).sum(axis=0) * fits  # (W,)
        consider("go", Option("go", g, 0, float(p[0]), routes.action(g, pose)))
        if len(p) > 1:
            k = 1 + int(np.argmax(p[1:]))
            consider("wait", Option("wait", g, k, float(p[k]), _STOP))
    if not on_start:
        back = routes.route(-1, pose)
        back_cells = cell_of[back[1:]]
        caught_back, valid_back = seen.caught_on(back_cells, waits=[0])
        at_s = back[-1]
        for g in routes.goals:
            cells = cell_of[routes.route(g, at_s)[1:]]
            caught, valid = seen.caught_on(cells, waits=waits, offset=len(back_cells), wait_cell=routes.start_cell)
            fits = valid & valid_back[0] & (t + len(back_cells) + waits + len(cells) <= limit)
            p = (w[:, None] * ~(caught | caught_back)).sum(axis=0) * fits
            k = int(np.argmax(p))
            consider("back", Option("back", g, k, float(p[k]), routes.action(-1, pose)))

    go = best["go"]
    if on_start:
        steps = len(routes.route(go.goal, pose)) - 1
        th = go_threshold(threshold, deadline, limit - t - steps)
        leave = go.p_success > 0.0 and go.p_success >= th
        return Decision(go.action if leave else _STOP, go if leave else None, best, th)
    chosen = go
    for kind in ("wait", "back"):
        if kind in best and best[kind].p_success > chosen.p_success + _TIE:
            chosen = best[kind]
    return Decision(chosen.action, chosen, best, None)
