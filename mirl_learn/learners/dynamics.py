"""L's estimate of the patrollers' transition model, from its own sightings.

The paper's learner is told the patrollers' transition function (Sec. 2). A wrong one is
costly: L assuming the paper's uniform 33% failure on robots that stall made known-policy
no better than random. The authors' follow-up (IJCAI 2015, AIJ 2018) learns it instead.
:func:`estimate_noise` does the part that decides success here: the probability
``success`` that an intended action happens, and what a failed one does (``stall``: STOP;
``uniform``: one of the other actions), by maximum likelihood over the moves L saw.

Each observed pair is a pose ``s`` and the executed action ``e`` that explains the next
sighting (only moves L can tell apart; :func:`~mirl_learn.learners.observations.identifiable_actions`).
Given a policy ``pi`` for the intended actions, its likelihood under a noise model ``M`` is

    P(e | s) = M_eps[pi(s), e] / sum_{e' L could tell apart at s} M_eps[pi(s), e']

conditioned on the move being one L can tell apart (the others were dropped from both
sides), with ``M_eps = (1 - eps) M + eps / A`` so that a pose where ``pi`` is wrong costs a
little likelihood instead of all of it. The estimate is the best (``failure``, ``success``)
on a grid of ``success`` in steps of 0.01. :func:`estimated_model` alternates it with a
fit of the policies (MaxEnt on the observed pairs under the current estimate), starting
from the noise the config tells L.

:func:`em_with_noise` goes on inside EM (``mirl-em`` with ``noise: em``): the success
probability re-estimated from EM's expected moves, the occluded ones included.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

from mirl_env.model import action_noise
from mirl_env.world import WorldModel, world_model
from mirl_learn.learners.em import EMFit, em_fit
from mirl_learn.learners.mirl import maxent_fit
from mirl_learn.learners.observations import Observations, identifiable_actions

__all__ = [
    "FAILURES",
    "NOISE",
    "SUCCESS_GRID",
    "NoiseEstimate",
    "em_with_noise",
    "estimate_noise",
    "estimated_model",
    "noise_step",
    "with_noise",
]

#: What a failed action may do (``mirl_env.model.action_noise``'s ``failure``).
FAILURES = ("stall", "uniform")
#: Where ``mirl-em``'s noise model comes from: L's model as given (or estimated
#: beforehand, ``dynamics: estimated``), or re-estimated within EM (:func:`em_with_noise`).
NOISE = ("given", "em")
#: The success probabilities an estimate chooses from.
SUCCESS_GRID = np.round(np.arange(0.50, 0.995, 0.01), 2)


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
        ll = np.empty(len(SUCCESS_GRID))
        for i, p in enumerate(SUCCESS_GRID):
            M = (1.0 - eps) * action_noise(float(p), failure=failure) + eps / A  # (A, A)
            num = M[intended, executed]
            den = (M[intended] * told[pose]).sum(axis=1)
            ll[i] = float(np.log(num / den).sum())
        table[failure] = (SUCCESS_GRID.astype(np.float64), ll)
        k = int(np.argmax(ll))
        if best is None or ll[k] > best[0]:
            best = (float(ll[k]), failure, float(SUCCESS_GRID[k]))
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


def noise_step(moves: npt.ArrayLike, *, failures: Sequence[str] | None = None, eps: float = 1e-6) -> tuple[float, str]:
    """The noise model's M-step: the (``success``, ``failure``) on :data:`SUCCESS_GRID`
    (``failures`` default :data:`FAILURES`) that maximises ``sum m[a, e] log M_eps[a, e]``
    for expected moves ``m[a, e]`` (A, A) of intended ``a`` executed as ``e``
    (:attr:`mirl_learn.learners.em.EMFit.moves`), ``M_eps = (1 - eps) M + eps / A`` (``eps`` only
    keeps the logs finite: the moves are posterior expectations, not a greedy policy's
    guesses as in :func:`estimate_noise`)."""
    m = np.asarray(moves, dtype=np.float64)
    A = m.shape[0]
    best: tuple[float, float, str] | None = None
    for failure in FAILURES if failures is None else failures:
        for p in SUCCESS_GRID:
            M = (1.0 - eps) * action_noise(float(p), A, failure=failure) + eps / A
            value = float((m * np.log(M)).sum())
            if best is None or value > best[0]:
                best = (value, float(p), failure)
    if best is None:
        raise ValueError("no failure model to choose from")
    return best[1], best[2]


def em_with_noise(model: WorldModel, obs: Observations, *, rounds: int = 3, **options: object) -> EMFit:
    """:func:`~mirl_learn.learners.em.em_fit` (``options`` are its) with the noise's success
    probability as a parameter too (expectation-conditional maximisation). What a failure
    does, and a first success probability, come from the consecutive sightings
    (:func:`estimated_model`); then, at most ``rounds`` times: the success probability that
    best explains the E-step's expected moves (:func:`noise_step` within that failure model:
    the occluded steps count, weighted by their posterior), a refit under it, kept only if
    the sightings' likelihood ``log p(y | theta, noise)`` rose. The policy depends on the
    noise (the patrollers plan with it), so the noise step alone does not guarantee the
    rise: the refit and the comparison do. The fit's ``learned.noise`` is the noise it
    ended with; without a seen move it is ``em_fit`` under ``model``'s noise."""
    if rounds < 0:
        raise ValueError(f"rounds must be >= 0, got {rounds}")
    t0 = time.perf_counter()
    current, est = estimated_model(model, obs)
    fit = em_fit(current, obs, **options)  # type: ignore[arg-type]
    if est is None:
        notes = ["EM kept the noise model it was told: L saw no patroller move"]
        return replace(fit, learned=replace(fit.learned, notes=[*fit.learned.notes, *notes]))
    success, failure = est.success, est.failure
    for _ in range(rounds):
        step, _ = noise_step(fit.moves, failures=(failure,))
        if step == success:
            break
        refit = em_fit(with_noise(model, step, failure), obs, **options)  # type: ignore[arg-type]
        if not refit.log_likelihood > fit.log_likelihood:
            break
        fit, success = refit, step
    notes = [
        f"EM re-estimated the patrollers' noise: success {success:.2f}, failure {failure} "
        f"(the consecutive sightings alone: {est.success:.2f})"
    ]
    learned = replace(
        fit.learned, noise=(success, failure), seconds=time.perf_counter() - t0, notes=[*fit.learned.notes, *notes]
    )
    return replace(fit, learned=learned)
