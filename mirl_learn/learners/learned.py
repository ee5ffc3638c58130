"""A model of the patrollers, as a method learned it (the one result type of the learners)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

__all__ = ["Learned", "most_weighted"]


@dataclass(frozen=True)
class Learned:
    """A model of the patrollers: what :func:`~mirl_learn.learners.mirl.mirl_star`,
    :func:`~mirl_learn.learners.mirl.mirl_interaction` and every planning method's ``learn`` return.

    Attributes:
        policies: ``pi[n, p]``, (N, P) intended action of each patroller in each pose.
        interactions: whether projections should simulate interactions at all.
        equilibria: candidate profiles (first patroller's strategy first).
        equilibrium_weights: (E,), their probabilities, summing to one (empty without candidates).
        weights: learned reward weights ``theta[n, k]``, (N, K), unit norm per patroller, or None.
        objective: the final value of the fit's objective (None: no fit).
        evaluations: objective evaluations of the fit.
        seconds: wall time of the fit.
        method: the learner's name (``"mirl"``, ``"mirl-interaction"``, ...).
        notes: anything the user should know (a patroller never seen, ...).
        noise: ``(success, failure)``, the patrollers' noise model the learner ended with
            when it re-estimated it (``mirl-em`` with ``noise: em``): the model to project
            the patrollers with (:func:`mirl_learn.learners.dynamics.with_noise`); None when the
            learner kept the model it was given.
    """

    policies: npt.NDArray[np.int64]
    interactions: bool
    equilibria: list[tuple[str, str]] = field(default_factory=list)
    equilibrium_weights: npt.NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    weights: npt.NDArray[np.float64] | None = None
    objective: float | None = None
    evaluations: int = 0
    seconds: float = 0.0
    method: str = ""
    notes: list[str] = field(default_factory=list)
    noise: tuple[float, str] | None = None

    @property
    def equilibrium(self) -> tuple[str, str] | None:
        """The most weighted candidate equilibrium, or None."""
        return most_weighted(self.equilibria, self.equilibrium_weights)


def most_weighted(equilibria: Sequence[tuple[str, str]], weights: npt.ArrayLike) -> tuple[str, str] | None:
    """The candidate with the largest weight (None without candidates)."""
    if not len(equilibria):
        return None
    return equilibria[int(np.argmax(np.asarray(weights)))]
