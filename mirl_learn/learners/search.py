"""The searches over a patroller's reward weights that mIRL* runs on its objective: the
paper's one Nelder-Mead run, the authors' restarts, and the global search (a quasi-random
screen of directions first)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import numpy.typing as npt
from scipy.optimize import minimize

from mirl_learn.learners.sphere import sphere_points

__all__ = ["SCREEN_SAMPLES", "SEARCHES", "screen", "search_weights"]

FloatArray = npt.NDArray[np.float64]


#: The searches over weights: ``"global"`` (the default), ``"best"`` and ``"paper"``
#: (:func:`search_weights`).
SEARCHES = ("global", "best", "paper")

#: Quasi-random unit directions the ``"global"`` search screens before Nelder-Mead.
SCREEN_SAMPLES = 128


def screen(f: Callable[[FloatArray], float], x0: FloatArray, points: FloatArray) -> tuple[FloatArray, float]:
    """The best of ``x0`` and ``points`` (rows) by ``f``: ``(x, f(x))``; ``x0`` is kept
    unless a point is better by Nelder-Mead's tolerance (1e-3, relative). An ``f`` with a
    ``many`` method (:class:`~mirl_learn.learners.objective.StarObjective`) is evaluated on
    ``x0`` and the points in one call, which must give what calling ``f`` on each in turn does."""
    many = getattr(f, "many", None)
    if many is not None:
        both = many(
            np.vstack(
                [np.asarray(x0, dtype=np.float64)[None], np.asarray(points, dtype=np.float64).reshape(-1, len(x0))]
            )
        )
        best_x, best_f, values = np.asarray(x0, dtype=np.float64), float(both[0]), np.asarray(both[1:])
    else:
        best_x, best_f = np.asarray(x0, dtype=np.float64), float(f(x0))
        values = np.array([f(x) for x in points])
    if len(values):
        j = int(np.argmin(values))
        if values[j] < best_f - 1e-3 * max(1.0, abs(best_f)):
            best_x, best_f = np.asarray(points[j], dtype=np.float64), float(values[j])
    return best_x, best_f


def search_weights(
    f: Callable[[FloatArray], float],
    x0: FloatArray,
    *,
    max_evaluations: int,
    search: str = "global",
    samples: int = SCREEN_SAMPLES,
    seed: int = 0,
) -> tuple[FloatArray, float, int]:
    """Minimise ``f`` from ``x0``; returns ``(x, f(x), evaluations)``.

    ``"paper"``: one run from scipy's default simplex (5% steps), its best vertex whatever
    it is. The objective is a step function of the weights almost everywhere (it reads
    them through a greedy policy), so that run stalls on the plateau around ``x0`` and may
    end on another point of equal value, i.e. another policy: it made the MaxEnt start
    worse as often as better (``research/diagnose_objective.py``). ``"best"``: the authors'
    restarts (three runs, the evaluations split between them, each from the best point so
    far with a simplex of steps of 0.25 on unit-norm weights, wide enough to cross policy
    changes), and a point replaces the best only if it is better by more than Nelder-Mead's
    own tolerance (1e-3, relative): ties keep the earlier point, the start first, so the
    search does not trade a fit for another policy that its objective barely tells apart.
    It stays near its start: on the v1 hallway its ends are often spurious minima that
    score between the start and the truth (docs/results/learners-v1.md).
    ``"global"``: first a screen of ``samples`` quasi-random unit directions
    (:func:`sphere_points` of ``seed``) beside ``x0``, then ``"best"`` from the best of
    them (``x0`` kept on ties), with ``max_evaluations`` of its own: the truth's basin is
    usually away from the start, and the screen finds it. mIRL*'s methods check its end
    against the start by the sightings' likelihood (:func:`mirl_star`).
    """
    if search not in SEARCHES:
        raise ValueError(f"search must be one of {list(SEARCHES)}, got {search!r}")
    if search == "global":
        if samples < 0:
            raise ValueError(f"samples must be >= 0, got {samples}")
        x1, _ = screen(f, x0, sphere_points(len(x0), samples, seed))
        x, fx, used = search_weights(f, x1, max_evaluations=max_evaluations, search="best")
        return x, fx, used + samples + 1
    options = {"xatol": 1e-3, "fatol": 1e-3}
    if search == "paper":
        res = minimize(f, x0, method="Nelder-Mead", options={"maxfev": max_evaluations, **options})
        return np.asarray(res.x), float(res.fun), int(res.nfev)
    best_x, best_f, used = np.asarray(x0, dtype=np.float64), float(f(x0)), 1
    K = len(best_x)
    restarts = 3
    for r in range(restarts):
        budget = (max_evaluations - used) // (restarts - r)
        if budget < K + 2:
            break
        simplex = np.vstack([best_x, best_x + 0.25 * np.eye(K)])
        res = minimize(
            f, best_x, method="Nelder-Mead", options={"maxfev": budget, "initial_simplex": simplex, **options}
        )
        used += int(res.nfev)
        if float(res.fun) < best_f - 1e-3 * max(1.0, abs(best_f)):
            best_x, best_f = np.asarray(res.x), float(res.fun)
    return best_x, best_f, used
