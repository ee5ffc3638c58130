"""The subject's methods behind one interface, selected by name.

A method turns what L observed into a model of the patrollers (:class:`Learned`): their
policies and how they interact. The trial then projects that model forward, plans and acts.
``random`` learns nothing and does not plan: it leaves at a random time along the
shortest path. ``rl`` neither learns nor plans: a trained stable-baselines3 agent
(``mirl train-rl``) chooses L's every action from the env's observation vector
(:attr:`Method.acts`).

Add your own with :func:`register_method`::

    @register_method("my-method")
    class MyMethod(Method):
        learns = True
        def learn(self, model, obs): ...
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
import numpy.typing as npt

from mirl_env.world import WorldModel
from mirl_learn.mirl import mirl_interaction, mirl_star, most_weighted
from mirl_learn.observations import Observations

__all__ = ["Learned", "Method", "available_methods", "get_method", "register_method"]


@dataclass(frozen=True)
class Learned:
    """A model of the patrollers.

    Attributes:
        policies: ``pi[n, p]``, (N, P) intended action of each patroller in each pose.
        interactions: whether projections should simulate interactions at all.
        equilibria: candidate profiles; ``equilibrium_weights`` their probabilities.
        weights: learned reward weights ``theta[n, k]``, or None.
        seconds: time spent learning.
        notes: anything the user should know (a patroller never seen, ...).
    """

    policies: npt.NDArray[np.int64]
    interactions: bool
    equilibria: list[tuple[str, str]] = field(default_factory=list)
    equilibrium_weights: npt.NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    weights: npt.NDArray[np.float64] | None = None
    seconds: float = 0.0
    notes: list[str] = field(default_factory=list)

    @property
    def equilibrium(self) -> tuple[str, str] | None:
        """The most weighted candidate equilibrium, or None."""
        return most_weighted(self.equilibria, self.equilibrium_weights)


class Method:
    """Base class of the subject's methods. ``options`` come from the CLI or a sweep spec."""

    name: ClassVar[str] = ""
    #: Whether the method learns the patrollers' behaviour (its accuracy is then reported).
    learns: ClassVar[bool] = True
    #: Whether the trial projects and plans with what it learned (``random`` does not).
    plans: ClassVar[bool] = True
    #: Whether the method chooses L's actions itself (:meth:`act`), from t=0, instead of the
    #: trial's observe-learn-plan loop.
    acts: ClassVar[bool] = False

    def __init__(self, **options: Any):
        unknown = set(options) - set(self.option_names())
        if unknown:
            raise ValueError(f"method {self.name!r} has no options {sorted(unknown)}; it takes {self.option_names()}")
        self.options = options

    @classmethod
    def option_names(cls) -> list[str]:
        return []

    def learn(self, model: WorldModel, obs: Observations) -> Learned:
        raise NotImplementedError

    def bind(self, model: WorldModel) -> None:
        """Called once by the trial with its world before the episode (methods that act)."""

    def act(self, observation: npt.NDArray[np.float32], action_mask: npt.NDArray[np.int8] | None = None) -> int:
        """L's action from the subject observation (``subject_observation(world)``, the gym
        env's vector) and the action mask; only for methods with ``acts = True``."""
        raise NotImplementedError


_REGISTRY: dict[str, type[Method]] = {}


def register_method(name: str) -> Callable[[type[Method]], type[Method]]:
    """Class decorator registering a :class:`Method` under ``name``."""

    def deco(cls: type[Method]) -> type[Method]:
        if name in _REGISTRY and _REGISTRY[name] is not cls:
            raise ValueError(f"a method named {name!r} is already registered ({_REGISTRY[name].__qualname__})")
        cls.name = name
        _REGISTRY[name] = cls
        return cls

    return deco


def available_methods() -> list[str]:
    return sorted(_REGISTRY)


def get_method(name: str, **options: Any) -> Method:
    """An instance of the method registered as ``name``. Raises ValueError listing the known ones."""
    if name not in _REGISTRY:
        raise ValueError(f"unknown method {name!r}; available: {', '.join(available_methods())}")
    return _REGISTRY[name](**options)


@register_method("known-policy")
class KnownPolicy(Method):
    """The upper bound: the patrollers' true policies and the world's true equilibrium."""

    learns = False

    def learn(self, model: WorldModel, obs: Observations) -> Learned:
        return Learned(
            policies=np.asarray(model.true_policy),
            interactions=model.config.interaction.enabled,
            equilibria=[tuple(model.config.interaction.equilibrium)],  # type: ignore[list-item]
            equilibrium_weights=np.ones(1),
            weights=np.asarray(model.true_weights),
        )


@register_method("random")
class RandomStart(Method):
    """The lower bound: ignores the observations, leaves at a random time on the shortest path."""

    learns = False
    plans = False

    def learn(self, model: WorldModel, obs: Observations) -> Learned:
        return Learned(policies=np.asarray(model.true_policy) * 0, interactions=False)


@register_method("mirl")
class MIRLStar(Method):
    """mIRL* (paper Sec. 3.1): per-patroller MaxEnt IRL restricted to observed states."""

    @classmethod
    def option_names(cls) -> list[str]:
        return ["max_evaluations"]

    def learn(self, model: WorldModel, obs: Observations) -> Learned:
        t0 = time.perf_counter()
        r = mirl_star(model, obs, **self.options)
        return Learned(
            policies=r.policies, interactions=False, weights=r.weights, seconds=time.perf_counter() - t0, notes=r.notes
        )


@register_method("mirl-interaction")
class MIRLInteraction(Method):
    """mIRL*+Interaction (paper Sec. 3.2-3.3): joint IRL with equilibria at interactions."""

    @classmethod
    def option_names(cls) -> list[str]:
        return ["max_evaluations", "rollouts_per_candidate", "seed"]

    def learn(self, model: WorldModel, obs: Observations) -> Learned:
        t0 = time.perf_counter()
        r = mirl_interaction(model, obs, **self.options)
        return Learned(
            policies=r.policies,
            interactions=True,
            equilibria=r.equilibria,
            equilibrium_weights=r.equilibrium_weights,
            weights=r.weights,
            seconds=time.perf_counter() - t0,
            notes=r.notes,
        )


@register_method("rl")
class RLAgent(Method):
    """A model-free agent trained by ``mirl train-rl`` (option ``model``: its output directory).

    It sees what the gym env gives L (the observation vector) and acts from t=0, with
    ``deterministic`` (default True) actions; it decides itself how long to wait at S, so a
    trial's ``observe_steps`` does not hold it back. A model trained for another map,
    observability or time limit than the trial's is refused (ValueError).
    """

    learns = False
    plans = False
    acts = True

    def __init__(self, **options: Any):
        super().__init__(**options)
        if "model" not in options:
            raise ValueError("method 'rl' needs the option model=DIR, a directory written by `mirl train-rl`")
        self._actor: Any = None

    @classmethod
    def option_names(cls) -> list[str]:
        return ["model", "deterministic"]

    def bind(self, model: WorldModel) -> None:
        from mirl_learn.rl import RLActor

        self._actor = RLActor(self.options["model"], model, deterministic=bool(self.options.get("deterministic", True)))

    def act(self, observation: npt.NDArray[np.float32], action_mask: npt.NDArray[np.int8] | None = None) -> int:
        if self._actor is None:
            raise RuntimeError("method 'rl' acts only after bind(model)")
        return int(self._actor.act(observation, action_mask))

    def learn(self, model: WorldModel, obs: Observations) -> Learned:
        return Learned(policies=np.asarray(model.true_policy) * 0, interactions=False)
