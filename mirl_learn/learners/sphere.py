"""Quasi-random directions on the unit sphere, for the learners' screens of starting
weights (:func:`mirl_learn.learners.mirl.search_weights`, :func:`mirl_learn.learners.em.em_fit`)."""

from __future__ import annotations

import warnings

import numpy as np
import numpy.typing as npt
from scipy.special import ndtri
from scipy.stats import qmc

__all__ = ["sphere_points"]


def sphere_points(dim: int, n: int, seed: int) -> npt.NDArray[np.float64]:
    """``n`` quasi-random directions on the unit sphere in ``dim`` dimensions, (n, dim):
    a scrambled Sobol sequence (scipy.stats.qmc, scrambled by a Generator of ``seed``)
    pushed through the normal quantile and normalised, so they cover the sphere evenly
    (best for ``n`` a power of 2; any ``n`` is taken without scipy's warning about it)."""
    if n == 0:
        return np.zeros((0, dim))
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="The balance properties of Sobol", category=UserWarning)
        u = qmc.Sobol(dim, scramble=True, seed=np.random.default_rng(seed)).random(n)
    z = ndtri(np.clip(u, 1e-12, 1.0 - 1e-12))
    return np.asarray(z / np.maximum(np.linalg.norm(z, axis=1, keepdims=True), 1e-12), dtype=np.float64)
