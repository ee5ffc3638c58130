"""L's estimate of the patrollers' transition model, from its own sightings.

The paper's learner is told the patrollers' transition function (Sec. 2). Issue 11's
study showed what a wrong one costs: L assuming the paper's uniform 33% failure on robots
that stall made known-policy no better than random. The authors' follow-up (IJCAI 2015,
AIJ 2018) learns it instead. :func:`estimate_noise` does the part that decides success
here: the probability ``success`` that an intended action happens, and what a failed one
does (``stall``: STOP; ``uniform``: one of the other actions), by maximum likelihood over
the moves L saw.

Each observed pair is a pose ``s`` and the executed action ``e`` that explains the next
sighting (only moves L can tell apart; :func:`~mirl_learn.observations.identifiable_actions`).
Given a policy ``pi`` for the intended actions, its likelihood under a noise model ``M`` is

    P(e | s) = M_eps[pi(s), e] / sum_{e' L could tell apart at s} M_eps[pi(s), e']

conditioned on the move being one L can tell apart (the others were dropped from both
sides), with ``M_eps = (1 - eps) M + eps / A`` so that a pose where ``pi`` is wrong costs a
little likelihood instead of all of it. The estimate is the best (``failure``, ``success``)
on a grid of ``success`` in steps of 0.01. :func:`estimated_model` alternates it with a
fit of the policies (MaxEnt on the observed pairs under the current estimate), starting
from the noise the config tells L.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mirl_env.model import action_noise
from mirl_env.world import WorldModel, world_model
from mirl_learn.mirl import maxent_fit
from mirl_learn.observations import Observations, identifiable_actions

__all__ = ["FAILURES", "SUCCESS_GRID", "NoiseEstimate", "estimate_noise", "estimated_model", "with_noise"]

#: What a failed action may do (``mirl_env.model.action_noise``'s ``failure``).
FAILURES = ("stall", "uniform")
#: The success probabilities an estimate chooses from.
SUCCESS_GRID = np.round(np.arange(0.50, 0.995, 0.01), 2)
_GRID = SUCCESS_GRID


@dataclass(frozen=True)
class NoiseEstimate:
    """The noise model that best explains the moves L saw.

    Attributes:
        success: the estimated probability that an intended action happens.
        failure: ``"stall"`` or ``"uniform"``.
        log_likelihood: of the pairs under the estimate.
        pairs: how many observed moves it rests on.
        table: ``{failure: (success grid, log-likelihood per grid point)}``, for inspection.
    """

    success: float
    failure: str
    log_likelihood: float
    pairs: int
    table: dict[str, tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]]


def estimate_noise(
    model: WorldModel, obs: Observations, policies: npt.ArrayLike, *, eps: float = 0.02
) -> NoiseEstimate | None:
    """The maximum-likelihood (``success``, ``failure``) for the moves in ``obs`` under
    ``policies`` (``pi[n, p]``, (N, P), the intended actions); None without a pair."""
    if not 0.0 < eps < 1.0:
        raise ValueError(f"eps must be in (0, 1), got {eps}")
    pi = np.asarray(policies, dtype=np.int64)
    told = identifiable_actions(model.patroller.next_pose)  # (P, A)
    A = told.shape[1]
    rows: list[npt.NDArray[np.int64]] = []
    for n in range(obs.n_patrollers):
        pairs = obs.policy_pairs(n, without_interactions=True)  # moves inside seen interactions are macros
        if len(pairs):
            rows.append(np.column_stack([pi[n, pairs[:, 0]], pairs[:, 1], pairs[:, 0]]))
    if not rows:
        return None
    data = np.concatenate(rows)  # (M, 3): intended, executed, pose
    intended, executed, pose = data[:, 0], data[:, 1], data[:, 2]
    table: dict[str, tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]] = {}
    best: tuple[float, str, float] | None = None
    for failure in FAILURES:
        ll = np.empty(len(_GRID))
        for i, p in enumerate(_GRID):
            M = (1.0 - eps) * action_noise(float(p), failure=failure) + eps / A  # (A, A)
            num = M[intended, executed]
            den = (M[intended] * told[pose]).sum(axis=1)
            ll[i] = float(np.log(num / den).sum())
        table[failure] = (_GRID.astype(np.float64), ll)
        k = int(np.argmax(ll))
        if best is None or ll[k] > best[0]:
            best = (float(ll[k]), failure, float(_GRID[k]))
    assert best is not None
    return NoiseEstimate(success=best[2], failure=best[1], log_likelihood=best[0], pairs=len(data), table=table)


def estimated_model(
    model: WorldModel, obs: Observations, *, rounds: int = 2
) -> tuple[WorldModel, NoiseEstimate | None]:
    """``model`` with L's noise model (``patrollers.model``) replaced by its estimate from
    ``obs``: ``rounds`` times, fit the policies (MaxEnt on the observed pairs, under the
    current model) and re-estimate. Without an observed move the model is returned as it is."""
    current, estimate = model, None
    for _ in range(rounds):
        fit = maxent_fit(current, obs)
        found = estimate_noise(current, obs, fit.policies)
        if found is None:
            break
        estimate = found
        current = with_noise(model, found.success, found.failure)
    return current, estimate


def with_noise(model: WorldModel, success: float, failure: str) -> WorldModel:
    """``model`` with L's noise model of the patrollers (``patrollers.model``) set to
    (``success``, ``failure``); the world itself unchanged."""
    return world_model(model.config.with_overrides(patrollers__model={"success": success, "failure": failure}))
