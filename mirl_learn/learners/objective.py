"""mIRL*'s objective (Bogert & Doshi 2014, Eqs. 5 and 8) for one patroller, and the pieces
of it that do not depend on the weights.

:class:`StarObjective` is ``f(x) = sqrt(z_5^2 + |z_8|^2)`` at weights ``x``: ``z_5``, how far
the greedy policy's Q-values favour the moves L saw (noise-corrected), and ``z_8``, the
expected minus the observed seen features. :mod:`mirl_learn.learners.mirl` searches it
(:mod:`mirl_learn.learners.search`) and checks the end against the start by the sightings'
likelihood (:func:`explains_better`).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from mirl_env.world import WorldModel
from mirl_learn.learners.chains import SightingCheck
from mirl_learn.learners.maxent import maxent_irl
from mirl_learn.learners.mdp import patroller_mdp
from mirl_learn.learners.observations import Observations, identifiable_actions
from mirl_learn.learners.solvers import deterministic_visitation, policy_iteration

__all__ = ["PatrollerTerms", "StarObjective", "explains_better", "initial_weights", "unit", "unit_or"]

FloatArray = npt.NDArray[np.float64]


class PatrollerTerms:
    """One patroller's data and the pieces of its objective that do not depend on theta."""

    def __init__(self, model: WorldModel, obs: Observations, n: int, *, without_interactions: bool):
        self.model = model
        self.mdp = patroller_mdp(model, n)
        self.pairs = obs.policy_pairs(n, without_interactions=without_interactions)
        self.first = obs.first_seen(n)
        self.n_steps = obs.n_steps
        phi = model.phi
        obs_mask = obs.observed_states
        nxt = model.patroller.next_pose
        M = model.model_noise
        self.identifiable = identifiable_actions(nxt)  # (P, A): the moves the observed pairs keep
        # (P, A): executed e is a move L sees and tells apart (observed pose to observed pose,
        # no other action landing there): the moves the observed counts keep
        self.seen_move = obs_mask[:, None] & obs_mask[nxt] & self.identifiable
        self.phi_seen = phi * self.seen_move[:, :, None]  # (P, A_exec, K)
        self.f_obs = np.einsum("ae,sek->sak", M, self.phi_seen)  # expected seen features of intended a
        self.phi_hat = (
            phi[self.pairs[:, 0], self.pairs[:, 1]].sum(axis=0) if len(self.pairs) else np.zeros(phi.shape[2])
        )
        self.feature_scale = np.sqrt(self.phi_hat + 1.0)
        self.mu_hat = obs.visit_counts(n) * obs_mask
        self.obs_mask = obs_mask
        self.noise = M
        self.pi: npt.NDArray[np.int64] | None = None

    def solve(self, theta: FloatArray) -> tuple[npt.NDArray[np.int64], FloatArray]:
        """Greedy policy (P,) and the noise-corrected Eq. 5 term ``z_5`` for unit weights ``theta``."""
        V, Q, pi = policy_iteration(self.mdp.with_reward(self.model.phi @ theta), pi0=self.pi)
        self.pi = pi
        s, e = self.pairs[:, 0], self.pairs[:, 1]
        if not len(s):
            return pi, np.zeros(1)
        gap = Q - V[:, None]  # (P, A), <= 0
        w = self.noise[pi] * self.identifiable  # (P, A): what L would see the policy execute
        w /= np.maximum(w.sum(axis=1, keepdims=True), 1e-300)
        expected = (w * gap).sum(axis=1)
        var = (w * (gap - expected[:, None]) ** 2).sum(axis=1)
        z = float((gap[s, e] - expected[s]).sum()) / np.sqrt(float(var[s].sum()) + 1e-12)
        return pi, np.array([z])

    def feature_residual(self, expected: FloatArray) -> FloatArray:
        """``z_8``: (K,) expected minus observed seen features, each on its Poisson scale."""
        return np.asarray((expected - self.phi_hat) / self.feature_scale, dtype=np.float64)

    def exact_expected(self, pi: npt.NDArray[np.int64]) -> FloatArray:
        """Expected seen features over the window, from the first sighting (Eq. 8)."""
        return self.expected_many(pi[None])[0]

    def expected_many(self, pis: npt.NDArray[np.int64]) -> FloatArray:
        """:meth:`exact_expected` of each policy ``pis[b]`` (B, P): (B, K), in one forward
        pass for all of them (:func:`deterministic_visitation`, the same bits as one at a time)."""
        K = self.model.phi.shape[2]
        if self.first is None or self.n_steps - self.first[1] <= 0 or not len(pis):
            return np.zeros((len(pis), K))
        pose, t = self.first
        p0 = np.zeros(self.mdp.n_states)
        p0[pose] = 1.0
        mu = deterministic_visitation(self.mdp, pis, horizon=self.n_steps - t, p0=p0, total=True)
        rows = np.arange(pis.shape[1])
        return np.array([mu[b] @ self.f_obs[rows, pi] for b, pi in enumerate(pis)])


def unit(x: FloatArray) -> FloatArray | None:
    norm = float(np.linalg.norm(x))
    return None if norm < 1e-9 else x / norm


def unit_or(x: FloatArray, fallback: FloatArray) -> FloatArray:
    u = unit(x)
    return fallback if u is None else u


def explains_better(check: SightingCheck, n: int, p: PatrollerTerms, w: FloatArray, w0: FloatArray) -> bool:
    """Whether patroller ``n``'s greedy policy at ``w`` explains its sightings strictly better
    than at the start ``w0`` (a tie keeps the start). A record the chain cannot produce
    under the start either (log-likelihood -inf: a step unseen where L watches every pose,
    as in a log whose view changed) says nothing, and the search's end is kept."""
    pi, pi0 = p.solve(w)[0], p.solve(w0)[0]
    if np.array_equal(pi, pi0):
        return True
    start = check.log_likelihood(n, pi0)
    return not np.isfinite(start) or check.log_likelihood(n, pi) > start


def initial_weights(model: WorldModel, p: PatrollerTerms, use_maxent: bool) -> FloatArray:
    K = model.phi.shape[2]
    prior = np.zeros(K)
    names = model.feature_names
    if "moved" in names:
        prior[names.index("moved")] = 1.0
    if not use_maxent or len(p.pairs) < 2:
        return prior
    return unit_or(maxent_irl(p.mdp, model.phi, p.pairs).weights, prior)


class StarObjective:
    """mIRL*'s objective for one patroller, ``f(x) = sqrt(z_5^2 + |z_8|^2)`` at weights ``x``
    (scaled to unit norm; 1e12 at the origin), with the pieces it is made of, for the fit and
    for diagnosis (``research/diagnose_objective.py``)."""

    def __init__(self, model: WorldModel, obs: Observations, n: int, *, without_interactions: bool = False):
        self.patroller = PatrollerTerms(model, obs, n, without_interactions=without_interactions)

    def __call__(self, x: FloatArray) -> float:
        return self.terms(x)[0]

    def many(self, xs: FloatArray) -> FloatArray:
        """``f`` at each row of ``xs`` (B, K): (B,), the same values as calling it on each
        row in turn (the greedy policies are solved in that order, each warm-started from
        the one before, and their visitations then computed in one pass)."""
        p = self.patroller
        values = np.full(len(xs), 1e12)
        solved = []
        for i, x in enumerate(xs):
            th = unit(x)
            if th is not None:
                solved.append((i, *p.solve(th)))
        if solved:
            expected = p.expected_many(np.array([pi for _, pi, _ in solved]))
            for (i, _, qv), e in zip(solved, expected, strict=True):
                diff = p.feature_residual(e)
                values[i] = float(np.sqrt(qv[0] ** 2 + diff @ diff))
        return values

    def terms(self, x: FloatArray) -> tuple[float, float, FloatArray, npt.NDArray[np.int64]]:
        """``(f, z_5, z_8 (K,), greedy policy (P,))`` at ``x``."""
        p = self.patroller
        th = unit(x)
        if th is None:
            return 1e12, 0.0, np.zeros(p.model.phi.shape[2]), np.zeros(p.mdp.n_states, dtype=np.int64)
        pi, qv = p.solve(th)
        diff = p.feature_residual(p.exact_expected(pi))
        return float(np.sqrt(qv[0] ** 2 + diff @ diff)), float(qv[0]), diff, pi
