"""The subject's methods, selected by name: each a :class:`~mirl_learn.subject.policy.SubjectPolicy`.

* ``known-policy``, ``maxent``, ``mirl``, ``mirl-interaction``, ``mirl-em``: the
  observe-learn-plan-go loop (:class:`~mirl_learn.subject.planning.PlanningPolicy`); they differ
  only in how they model the patrollers: the truth (the upper bound, which learns
  nothing), MaxEnt IRL on the pairs L saw (the start of the other learners), mIRL* (Sec.
  3.1), mIRL*+Interaction (Sec. 3.2-3.3), or EM with the occluded steps and the
  equilibrium as hidden data (:mod:`mirl_learn.learners.em`, the authors' AAMAS 2016 follow-up).
* ``random``: the lower bound; it ignores the observations and leaves at a random time along
  the shortest path.
* ``clairvoyant``: the bound on any subject; it knows the episode's realised future (the
  patrollers' trajectories and the outcomes of its own noisy actions, handed over by
  :meth:`~mirl_learn.subject.policy.SubjectPolicy.foresee`), needs no observation and follows the
  earliest-arriving undetected route (:func:`mirl_learn.subject.clairvoyant.undetected_route`); it
  succeeds exactly when the episode admits one (the trial's ``bound``).
* ``rl``: a stable-baselines3 agent trained by ``mirl train-rl``, acting on the gym env's
  observation (:class:`mirl_learn.bridges.rl.policy.RLPolicy`). It registers itself when
  :mod:`mirl_learn.bridges.rl` is imported; this registry imports it on the first lookup of ``rl``
  (:data:`PLUGINS`), so that asking for another method never imports the optional extra.

Add your own with :func:`register_method`.
"""

from __future__ import annotations

import importlib
import inspect
import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from mirl_env.constants import Action
from mirl_env.world import WorldModel
from mirl_learn.errors import UsageError
from mirl_learn.learners.dynamics import NOISE, em_with_noise
from mirl_learn.learners.em import em_fit, mirl_em
from mirl_learn.learners.learned import Learned
from mirl_learn.learners.mirl import EQUILIBRIUM_WEIGHTS, SEARCHES, maxent_fit, mirl_interaction, mirl_star
from mirl_learn.learners.observations import Observations
from mirl_learn.subject.clairvoyant import EpisodeFuture, Route, undetected_route
from mirl_learn.subject.paths import shortest_path_policy
from mirl_learn.subject.planning import PlanningPolicy
from mirl_learn.subject.policy import Report, SubjectPolicy, SubjectSettings, SubjectView

__all__ = [
    "MIRLEM",
    "PLUGINS",
    "Clairvoyant",
    "KnownPolicy",
    "MIRLInteraction",
    "MIRLStar",
    "MaxEnt",
    "RandomStart",
    "available_methods",
    "get_method",
    "register_method",
]

_REGISTRY: dict[str, type[SubjectPolicy]] = {}

#: Methods registered by a module that is imported only when the method is first asked for:
#: name -> module. Importing the module registers the method (with :func:`register_method`).
PLUGINS: dict[str, str] = {"rl": "mirl_learn.bridges.rl.policy"}


def register_method(name: str) -> Callable[[type[SubjectPolicy]], type[SubjectPolicy]]:
    """Class decorator registering a :class:`~mirl_learn.subject.policy.SubjectPolicy` under ``name``.

    Registering the same class twice is harmless; another class under a taken name raises
    ValueError. A new way of modelling the patrollers needs only ``learn``; the planning
    loop does the rest (a policy of another kind subclasses ``SubjectPolicy`` itself)::

        import numpy as np
        from mirl_learn import Learned, PlanningPolicy, register_method, run_trial

        @register_method("stand-still")
        class StandStill(PlanningPolicy):
            \"\"\"Believes that every patroller always stops.\"\"\"

            def learn(self, model, obs):
                policies = np.ones((len(model.agents), model.patroller.n_poses), dtype=np.int64)
                return Learned(policies=policies, interactions=False, method=self.name)

        result = run_trial("hallway-v2", "stand-still", observability=0.3, observe_steps=60)
        print(result.outcome, result.lba)  # its accuracy against the true policies
    """

    def deco(cls: type[SubjectPolicy]) -> type[SubjectPolicy]:
        if name in _REGISTRY and _REGISTRY[name] is not cls:
            raise ValueError(f"a method named {name!r} is already registered ({_REGISTRY[name].__qualname__})")
        cls.name = name
        _REGISTRY[name] = cls
        return cls

    return deco


def available_methods() -> list[str]:
    """The names :func:`get_method` knows, sorted (plug-ins included, imported or not)."""
    return sorted(set(_REGISTRY) | set(PLUGINS))


def get_method(name: str, **options: Any) -> SubjectPolicy:
    """An instance of the method registered as ``name``. UsageError listing the known ones."""
    if name not in _REGISTRY and name in PLUGINS:
        importlib.import_module(PLUGINS[name])
    if name not in _REGISTRY:
        raise UsageError(f"unknown method {name!r}; available: {', '.join(available_methods())}")
    return _REGISTRY[name](**options)


@register_method("known-policy")
class KnownPolicy(PlanningPolicy):
    """The upper bound: plans with the patrollers' true policies and the world's true
    equilibrium. It learns nothing, so its report holds no learned model (no accuracy)."""

    def learn(self, model: WorldModel, obs: Observations) -> Learned:
        return Learned(
            policies=np.asarray(model.true_policy),
            interactions=model.config.interaction.enabled,
            equilibria=[tuple(model.config.interaction.equilibrium)],  # type: ignore[list-item]
            equilibrium_weights=np.ones(1),
            weights=np.asarray(model.true_weights),
            method=self.name,
        )

    def report(self) -> Report:
        return replace(super().report(), learned=None)


@register_method("random")
class RandomStart(SubjectPolicy):
    """The lower bound: ignores the observations; after ``observe_steps`` it leaves at a time
    drawn uniformly from the next ``window + 1`` steps and takes the shortest path."""

    def reset(self, view: SubjectView, *, rng: np.random.Generator, settings: SubjectSettings) -> None:
        self.rng = rng
        self.settings = settings
        self.shortest = shortest_path_policy(view.model)
        self.go_at: int | None = None

    def act(self, view: SubjectView) -> int:
        if self.go_at is None and view.t >= self.settings.observe_steps:
            self.go_at = view.t + int(self.rng.integers(0, self.settings.window + 1))
        if self.go_at is None or view.t < self.go_at:
            return int(Action.STOP)
        return int(self.shortest[view.pose])


def _keyword_defaults(func: Callable[..., Any], names: list[str]) -> dict[str, Any]:
    """The defaults of ``func``'s keyword parameters ``names`` (each must have one)."""
    params = inspect.signature(func).parameters
    return {name: params[name].default for name in names}


def _check_search(options: dict[str, Any]) -> None:
    if "search" in options and options["search"] not in SEARCHES:
        raise UsageError(f"search must be one of {list(SEARCHES)}, got {options['search']!r}")
    _check_samples(options)


def _check_samples(options: dict[str, Any]) -> None:
    samples = options.get("samples", 0)
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 0:
        raise UsageError(f"samples must be a whole number >= 0, got {samples!r}")


@register_method("mirl")
class MIRLStar(PlanningPolicy):
    """mIRL* (paper Sec. 3.1): per-patroller MaxEnt IRL restricted to observed states."""

    @classmethod
    def option_names(cls) -> list[str]:
        return ["max_evaluations", "search", "samples", "seed"]

    @classmethod
    def option_defaults(cls) -> dict[str, Any]:
        return _keyword_defaults(mirl_star, cls.option_names())

    def __init__(self, **options: Any):
        super().__init__(**options)
        _check_search(options)

    def learn(self, model: WorldModel, obs: Observations) -> Learned:
        return mirl_star(model, obs, **self.options)


@register_method("maxent")
class MaxEnt(PlanningPolicy):
    """MaxEnt IRL on the pairs L saw, each patroller alone, no interaction model: the fit
    both mIRL* methods start their search from (:func:`~mirl_learn.learners.mirl.maxent_fit`)."""

    def learn(self, model: WorldModel, obs: Observations) -> Learned:
        return maxent_fit(model, obs)


@register_method("mirl-interaction")
class MIRLInteraction(PlanningPolicy):
    """mIRL*+Interaction (paper Sec. 3.2-3.3): joint IRL with equilibria at interactions."""

    @classmethod
    def option_names(cls) -> list[str]:
        return ["max_evaluations", "rollouts_per_candidate", "seed", "search", "samples", "weights"]

    @classmethod
    def option_defaults(cls) -> dict[str, Any]:
        return _keyword_defaults(mirl_interaction, cls.option_names())

    def __init__(self, **options: Any):
        super().__init__(**options)
        _check_search(options)
        if "weights" in options and options["weights"] not in EQUILIBRIUM_WEIGHTS:
            raise UsageError(f"weights must be one of {list(EQUILIBRIUM_WEIGHTS)}, got {options['weights']!r}")

    def learn(self, model: WorldModel, obs: Observations) -> Learned:
        return mirl_interaction(model, obs, **self.options)


@register_method("mirl-em")
class MIRLEM(PlanningPolicy):
    """mirl-em: EM over what L did not see (:func:`~mirl_learn.learners.em.em_fit`): forward-backward
    on each patroller's pose chain through the occluded stretches, the interaction's
    equilibrium a latent variable over the candidates, MaxEnt M-steps (L-BFGS, exact
    gradient) on the expected counts; started from the best of ``maxent`` and ``samples``
    screened directions by the sightings' likelihood; ``noise: em`` re-estimates the
    patrollers' noise model within EM (the planner then projects with it)."""

    @classmethod
    def option_names(cls) -> list[str]:
        return ["max_iter", "tol", "l2", "jump", "m_iter", "samples", "seed", "noise"]

    @classmethod
    def option_defaults(cls) -> dict[str, Any]:
        """:func:`~mirl_learn.learners.em.em_fit`'s defaults (``noise: em`` passes them on
        too), and ``noise: given``."""
        return {**_keyword_defaults(em_fit, [n for n in cls.option_names() if n != "noise"]), "noise": "given"}

    def __init__(self, **options: Any):
        super().__init__(**options)
        _check_samples(options)
        if "noise" in options and options["noise"] not in NOISE:
            raise UsageError(f"noise must be one of {list(NOISE)}, got {options['noise']!r}")

    def learn(self, model: WorldModel, obs: Observations) -> Learned:
        options = dict(self.options)
        if options.pop("noise", "given") == "em":
            return em_with_noise(model, obs, **options).learned
        return mirl_em(model, obs, **options)


@register_method("clairvoyant")
class Clairvoyant(SubjectPolicy):
    """The bound: knows the episode's realised future and follows the earliest undetected
    route to a goal in it from t = 0 (none: it holds still at S). It ignores the settings
    (it needs no observation) and learns nothing; its report's plan value is 1 with a route,
    0 without."""

    def __init__(self, **options: Any):
        super().__init__(**options)
        self._future: EpisodeFuture | None = None
        self.route: Route | None = None
        self._seconds = 0.0

    def foresee(self, future: EpisodeFuture) -> None:
        self._future = future

    def reset(self, view: SubjectView, *, rng: np.random.Generator, settings: SubjectSettings) -> None:
        if self._future is None:
            raise UsageError(
                "method 'clairvoyant' needs the episode's future before each episode (SubjectPolicy.foresee); "
                "run it through mirl_learn.subject.trial.run_trial"
            )
        t0 = time.perf_counter()
        self.route = undetected_route(view.model, self._future, pose=view.pose, t0=view.t)
        self._rc = view.model.subject.pose_rc
        self._seconds = time.perf_counter() - t0
        self._future = None  # one future, one episode

    def act(self, view: SubjectView) -> int:
        route = self.route
        if route is None:
            return int(Action.STOP)
        k = view.t - route.t0
        if not 0 <= k < len(route.actions) or route.poses[k] != view.pose:
            raise RuntimeError(
                f"the episode left its foreseen future at t={view.t}: L is at pose {view.pose}, "
                f"the route expected {route.poses[k] if 0 <= k < len(route.poses) else 'none'}"
            )
        return route.actions[k]

    def report(self) -> Report:
        route = self.route
        notes = () if route is not None else ("no undetected route in this episode",)
        return Report(plan_seconds=self._seconds, plan_value=float(route is not None), notes=notes)

    def overlay(self, t: int) -> dict[str, Any]:
        """The route's cells from time ``t`` on."""
        if self.route is None:
            return {}
        k = max(t - self.route.t0, 0)
        return {"plan": [(int(self._rc[p, 0]), int(self._rc[p, 1])) for p in self.route.poses[k:]]}
