"""The subject's policy protocol: what L may see, and the one interface every method implements.

A method is a :class:`SubjectPolicy`. For each episode the trial calls

* ``foresee(future)`` once, before the episode, with its realised future
  (:class:`~mirl_learn.subject.clairvoyant.EpisodeFuture`: the patrollers' trajectories and the
  outcomes of L's noisy actions); every method but the ``clairvoyant`` bound ignores it;
* ``reset(view, rng=..., settings=...)`` once, at t = 0, with L's first :class:`SubjectView`,
  its own random generator and the trial's :class:`SubjectSettings`;
* ``act(view) -> action`` at every step, t = 0, 1, ..., until the episode ends;
* ``report()`` after it, for the metrics: the :class:`Report` of what the policy learned of
  the patrollers (None for a method that learns nothing: no accuracy is then reported),
  planned and noted.

Before a sweep runs any trial, it calls ``check_world(config, grid_map)`` of each of its
methods for each of its worlds, so that a method that cannot run in one (``rl``: no model,
or one trained for another world) is refused up front rather than in every trial.

The loop never asks a method what kind it is. :class:`SubjectDriver` is the only code that
turns the running world into views: L's own pose, the time, the sightings so far, the
visible cells, the gym env's observation and action mask, and the compiled
:class:`~mirl_env.world.WorldModel` (L knows the map, the kinematics and the detection
rule). No :class:`~mirl_env.world.PatrolWorld` reaches a method, so no patroller's true
pose does either, but for the future ``foresee`` hands over, which only the clairvoyant
bound reads. (The compiled model also holds the patrollers' true rewards and
policies; only the known-policy upper bound reads them, by definition.)

A minimal policy of your own (register it with :func:`mirl_learn.subject.methods.register_method`)::

    class WaitThenRun(SubjectPolicy):
        def reset(self, view, *, rng, settings):
            self.route = shortest_path_policy(view.model)
            self.leave = settings.observe_steps

        def act(self, view):
            return int(Action.STOP) if view.t < self.leave else int(self.route[view.pose])
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import numpy.typing as npt

from mirl_env.config import EnvConfig
from mirl_env.constants import Action
from mirl_env.envs import subject_observation
from mirl_env.maps import GridMap
from mirl_env.world import PatrolWorld, WorldModel
from mirl_learn.errors import UsageError
from mirl_learn.learners.learned import Learned
from mirl_learn.subject.clairvoyant import EpisodeFuture
from mirl_learn.subject.settings import DYNAMICS, PLANNERS, SubjectSettings

__all__ = ["DYNAMICS", "PLANNERS", "Report", "SubjectDriver", "SubjectPolicy", "SubjectSettings", "SubjectView"]


@dataclass(frozen=True, eq=False)
class SubjectView:
    """What L may see at time ``t``, and nothing else.

    Attributes:
        model: the compiled world: map, kinematics, noise, detection rule.
        t: the time step.
        pose: L's own pose (a subject pose id of ``model.subject``).
        sightings: ``seen[n, t']``, (N, t+1) int64, read-only: patroller ``n``'s pose at time
            ``t'`` if L saw it then, else -1.
        observability: the degree of observability (None: line of sight).
        visible: ``visible[row, col]``, (H, W) bool: where L sees a patroller now (the view
            from S, or from its own cell once it has left S in a world with a moving view).
        observation: L's observation vector of the gym env
            (:func:`mirl_env.envs.subject_observation`), (7 + 9 N,) float32.
        action_mask: (A,) int8: 1 for each action of L that is not a FORWARD into a wall.
    """

    model: WorldModel
    t: int
    pose: int
    sightings: npt.NDArray[np.int64]
    observability: float | None
    visible: npt.NDArray[np.bool_]
    observation: npt.NDArray[np.float32]
    action_mask: npt.NDArray[np.int8]


@dataclass(frozen=True, eq=False)
class Report:
    """What a policy learned and planned in one episode, for the trial's metrics.

    Attributes:
        learned: its model of the patrollers; None for a method that learned nothing (then
            no accuracy and no equilibrium are reported).
        rounds: fits made.
        learn_seconds: time spent fitting; plan_seconds: time spent projecting and planning.
        plan_value: the value of the plan L followed (None: it never had one).
        projection: ``cells[k, n, c]``, (K, N, C): the predicted probability that patroller
            ``n`` stands on patroller cell ``c`` ``k`` steps after ``projection_t0``; None
            without one.
        projection_t0: the time of ``projection[0]``.
        notes: anything the user should know.
    """

    learned: Learned | None = None
    rounds: int = 0
    learn_seconds: float = 0.0
    plan_seconds: float = 0.0
    plan_value: float | None = None
    projection: npt.NDArray[np.float64] | None = None
    projection_t0: int | None = None
    notes: tuple[str, ...] = ()


class SubjectPolicy:
    """Base class of the subject's methods. ``options`` come from the CLI or a sweep spec and
    must be among :meth:`option_names` (else UsageError)."""

    name: ClassVar[str] = ""

    def __init__(self, **options: Any):
        unknown = set(options) - set(self.option_names())
        if unknown:
            raise UsageError(f"method {self.name!r} has no options {sorted(unknown)}; it takes {self.option_names()}")
        self.options = options

    @classmethod
    def option_names(cls) -> list[str]:
        """The options this method takes."""
        return []

    @classmethod
    def option_defaults(cls) -> dict[str, Any]:
        """The value each of its options takes when left out (an option without one, such as
        ``rl``'s ``model``, is required): a sweep's resolved spec writes them out. Passing an
        option its default acts as leaving it out. Default: none."""
        return {}

    def check_world(self, config: EnvConfig, grid_map: GridMap) -> None:
        """Raise UsageError (or FileNotFoundError) if this method cannot run in the world of
        ``config`` on ``grid_map``, e.g. a trained agent's files are missing or were made for
        another world. A sweep asks each of its methods about each of its worlds before it
        runs any trial. Default: every world will do."""

    def foresee(self, future: EpisodeFuture) -> None:
        """The episode's realised future, handed over before :meth:`reset` (default: ignored;
        only the ``clairvoyant`` bound reads it)."""

    def reset(self, view: SubjectView, *, rng: np.random.Generator, settings: SubjectSettings) -> None:
        """Start an episode at ``view`` (t = 0). ``rng`` is L's own randomness."""

    def act(self, view: SubjectView) -> int:
        """L's intended action at ``view``: an :class:`~mirl_env.constants.Action`."""
        raise NotImplementedError

    def report(self) -> Report:
        """What the episode's policy learned and planned (default: nothing)."""
        return Report()

    def overlay(self, t: int) -> dict[str, Any]:
        """Drawing extras for the frame at time ``t`` (``render_rgb`` keywords; default none)."""
        return {}


class SubjectDriver:
    """A :class:`SubjectPolicy` as the subject of :func:`mirl_env.rollout.run_episode`.

    At every step it builds L's :class:`SubjectView` from the world (reading a patroller's
    pose only where L sees it), calls the policy, and notes the go time: the first step at
    which L did not STOP.
    """

    def __init__(
        self, model: WorldModel, policy: SubjectPolicy, *, rng: np.random.Generator, settings: SubjectSettings
    ):
        self.model = model
        self.policy = policy
        self.rng = rng
        self.settings = settings
        self.go_time: int | None = None
        self._seen = np.full((len(model.agents), model.config.max_steps + 1), -1, dtype=np.int64)
        self._t = -1
        self._started = False

    @property
    def sightings(self) -> npt.NDArray[np.int64]:
        """``seen[n, t]``, (N, steps): what L saw at each step it acted."""
        return self._seen[:, : self._t + 1].copy()

    def view(self, world: PatrolWorld) -> SubjectView:
        """L's view of ``world`` now (records this step's sightings)."""
        t = world.t
        if t >= self._seen.shape[1]:
            grown = np.full((self._seen.shape[0], 2 * t + 1), -1, dtype=np.int64)
            grown[:, : self._seen.shape[1]] = self._seen
            self._seen = grown
        self._seen[:, t] = [p if s else -1 for p, s in zip(world.patrollers, world.seen_now, strict=True)]
        self._t = t
        seen = self._seen[:, : t + 1]
        seen.flags.writeable = False
        return SubjectView(
            model=self.model,
            t=t,
            pose=world.subject,
            sightings=seen,
            observability=world.observability,
            visible=world.visible_now,
            observation=subject_observation(world),
            action_mask=self.model.subject.action_mask(world.subject),
        )

    def __call__(self, world: PatrolWorld) -> int:
        view = self.view(world)
        if not self._started:
            self.policy.reset(view, rng=self.rng, settings=self.settings)
            self._started = True
        action = int(self.policy.act(view))
        if self.go_time is None and action != Action.STOP:
            self.go_time = view.t
        return action

    def overlay(self, world: PatrolWorld) -> dict[str, Any]:
        """The policy's drawing extras for the frame of ``world`` (none before it started)."""
        return self.policy.overlay(world.t) if self._started else {}
