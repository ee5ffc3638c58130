"""mirl-em: maximum-entropy IRL with the occluded stretches as hidden data, by EM.

The paper's learners (:mod:`mirl_learn.learners.mirl`) use only what L saw: the pairs of consecutive
sightings, and visitation compared on the watched states. The authors' follow-up (Bogert,
Lin, Doshi and Kulic, AAMAS 2016, "Expectation-Maximization for Inverse Reinforcement
Learning with Hidden Data") treats what L did not see as missing data. This module does
that on mirl's exact tables.

**The model of one patroller.** A hidden chain over (phase, pose). In phase 0 the patroller
is *free*: it draws an intended action ``a ~ pi_theta(. | s)`` (the soft-optimal policy of
the reward ``phi @ theta``, :func:`~mirl_learn.learners.solvers.soft_value_iteration`), L's model
noise executes it as ``e ~ M[a, .]``, and it moves to ``next_pose[s, e]``. An interaction
may start instead: with probability ``h_t(s)`` (the *hazard*: the probability that a partner
stands, free, on a pose facing it in range) it runs its strategy's macro for the profile's
length, noise-free, then ``cooldown`` steps acting by its policy with no new interaction
(the world's rule, :mod:`mirl_env.interaction`). With a small probability ``jump`` any step
is unexplained and lands on a uniformly random pose, so that no record is impossible under
a model that is not the truth. At t = 0 the pose is uniform. L sees the pose when it stands
on a watched cell and nothing otherwise: the emission is 1 on the sighting (or on every
unwatched pose, for a step L saw nothing) and 0 elsewhere.

**The equilibrium is latent.** Each candidate profile (:func:`~mirl_learn.learners.mirl.candidate_equilibria`:
the profiles L saw, else Table 1's pure equilibria) gives every patroller its macro. The
patrollers are coupled only through the hazards, which are fixed for the whole fit from a
first smoothing pass without interactions (each partner's posterior pose marginal): given a
profile, the patrollers' chains are independent, and the sightings' likelihood is

    p(y | theta) = (1 / E) sum_e prod_n p(y_n | theta_n, e).

**E-step** (:func:`smooth`): forward-backward on every (patroller, candidate) chain, all of
them batched in one sparse system, exact. It returns each chain's log-likelihood, the
posterior over candidates, and the expected counts ``n[s, a]`` of intended actions at the
steps where the policy acted (free or cooling down, not jumping), seen or not.

**M-step:** MaxEnt with the exact gradient (:func:`~mirl_learn.learners.maxent.soft_policy_gradient`,
L-BFGS from the current weights) on those counts: ``max sum n[s, a] log pi_theta(a | s) -
l2 / 2 |theta|^2``. Each M-step raises that, so the penalised log-likelihood never
decreases (Dempster, Laird and Rubin 1977; tests/test_em.py checks the trace).

**The start** (:func:`screen_starts`): EM climbs to the peak nearest its start, so each
patroller starts from the best, by the likelihood of its sightings, of the MaxEnt fit on
its observed pairs (at EM's ridge, :data:`EM_L2`) and :data:`EM_SCREEN_SAMPLES`
quasi-random directions at :data:`SCREEN_RADIUS` times that fit's norm. With every step
seen and noise-free moves, the counts are the observed pairs and EM is that MaxEnt fit.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.optimize import minimize
from scipy.special import logsumexp

from mirl_env.world import WorldModel
from mirl_learn.learners.chains import TREMBLE, Block, Chains, SightingCheck, Smoothed, smooth
from mirl_learn.learners.games import candidate_equilibria
from mirl_learn.learners.learned import Learned
from mirl_learn.learners.maxent import maxent_irl, soft_policy_gradient
from mirl_learn.learners.mdp import TabularMDP, patroller_mdp
from mirl_learn.learners.observations import Observations
from mirl_learn.learners.solvers import greedy_policy, soft_value_iteration, value_iteration
from mirl_learn.learners.sphere import sphere_points

__all__ = [
    "EM_L2",
    "EM_SCREEN_SAMPLES",
    "SCREEN_RADIUS",
    "TREMBLE",
    "Block",
    "Chains",
    "EMFit",
    "SightingCheck",
    "Smoothed",
    "em_fit",
    "mirl_em",
    "screen_starts",
    "smooth",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


@dataclass(frozen=True)
class EMFit:
    """An EM fit (:func:`em_fit`).

    Attributes:
        learned: the model of the patrollers (what the ``mirl-em`` method plans with).
        theta: ``theta[n, k]``, (N, K): the fitted weights, unscaled (the soft policy's).
        trace: the penalised log-likelihood ``log p(y | theta) - l2 / 2 |theta|^2`` after
            the start and after each M-step (non-decreasing).
        log_likelihood: ``log p(y | theta)`` of the final weights.
        iterations: M-steps run.
        converged: whether the last M-step gained less than ``tol``.
        moves: ``m[a, e]``, (A, A): the final E-step's expected (intended, executed)
            actions, seen or not (what :func:`~mirl_learn.learners.dynamics.noise_step` fits a noise
            model to).
        model: the world model of the fit: the one given, or with the noise EM chose.
    """

    learned: Learned
    theta: FloatArray
    trace: list[float]
    log_likelihood: float
    iterations: int
    converged: bool
    moves: FloatArray
    model: WorldModel


@dataclass(frozen=True)
class _Point:
    """Weights and their E-step: log-likelihood, penalised, candidate posterior, counts."""

    theta: FloatArray
    log_likelihood: float
    penalised: float
    weights: FloatArray
    counts: list[FloatArray]
    moves: FloatArray


def _soft_policy(mdp: TabularMDP, phi: FloatArray, theta: FloatArray) -> FloatArray:
    S, A, K = phi.shape
    return soft_value_iteration(mdp.with_reward((phi.reshape(S * A, K) @ theta).reshape(S, A))).pi


#: EM's ridge penalty: smaller than MaxEnt's (0.1) on the seen pairs, because the soft
#: policy must be sharp to explain deterministic patrols through long occlusions.
EM_L2 = 0.01
#: Directions :func:`em_fit` screens for its start beside the MaxEnt fit.
EM_SCREEN_SAMPLES = 32
#: The screened starts' norm, in units of the MaxEnt start's (at least 1): the soft policy
#: of a reward at the start's own scale is too flat to explain deterministic patrols.
SCREEN_RADIUS = 2.0


def screen_starts(
    model: WorldModel,
    obs: Observations,
    mdps: Sequence[TabularMDP],
    theta: FloatArray,
    *,
    samples: int,
    seed: int,
    l2: float,
    jump: float,
) -> FloatArray:
    """EM's starts, ``theta[n, k]`` (N, K): each seen patroller's best among its start
    ``theta[n]`` (the MaxEnt fit) and ``samples`` quasi-random directions
    (:func:`~mirl_learn.learners.sphere.sphere_points` of ``seed``) at :data:`SCREEN_RADIUS` times
    the start's norm (at least 1), by the penalised log-likelihood (ridge ``l2``) of its
    sightings on its chain without interactions (the forward pass only, all candidates
    batched in one :class:`Chains` with unexplained steps of probability ``jump``);
    ``theta[n]`` is kept unless a point is better by 1e-3, relative, and a patroller never
    seen keeps its row. ``mdps``: the patrollers' MDPs, one each."""
    N, K = theta.shape
    phi = model.phi
    seen = [n for n in range(N) if obs.first_seen(n) is not None]
    if not seen:
        return theta
    dirs = sphere_points(K, samples, seed)
    points = []
    for n in seen:
        r = max(float(np.linalg.norm(theta[n])), 1.0)
        points.append(np.concatenate([theta[n][None], SCREEN_RADIUS * r * dirs]))
    C = len(points[0])
    blocks = [Block(obs.sightings[n]) for n in seen for _ in range(C)]
    chains = Chains(model.patroller.next_pose, model.model_noise, obs.observed_states, blocks, jump=jump)
    pis = [_soft_policy(mdps[n], phi, x) for n, pts in zip(seen, points, strict=True) for x in pts]
    ll = chains.log_likelihood(pis).reshape(len(seen), C)
    out = theta.copy()
    for i, n in enumerate(seen):
        score = ll[i] - 0.5 * l2 * (points[i] ** 2).sum(axis=1)
        j = int(np.argmax(score))
        if score[j] > score[0] + 1e-3 * max(1.0, abs(score[0])):
            out[n] = points[i][j]
    return out


def em_fit(
    model: WorldModel,
    obs: Observations,
    *,
    max_iter: int = 20,
    tol: float = 1e-2,
    l2: float = EM_L2,
    jump: float = 1e-4,
    m_iter: int = 10,
    candidates: Sequence[tuple[str, str]] | None = None,
    samples: int = EM_SCREEN_SAMPLES,
    seed: int = 0,
) -> EMFit:
    """Fit every patroller's weights by EM on the sightings (module docstring).

    Args:
        max_iter: EM iterations at most.
        tol: stop when an iteration gains less than this (nats, penalised log-likelihood).
        l2: ridge penalty on the weights, in EM's objective and in the MaxEnt fit it starts
            from (:data:`EM_L2`, a tenth of the ``maxent`` method's).
        jump: the probability of an unexplained step (:func:`smooth`).
        m_iter: L-BFGS iterations per M-step (a partial M-step still never lowers the
            likelihood: generalised EM).
        candidates: the candidate profiles (default :func:`~mirl_learn.learners.mirl.candidate_equilibria`).
        samples: directions screened for the start (:data:`EM_SCREEN_SAMPLES`; 0 starts
            from the MaxEnt fit itself). EM climbs the likelihood from wherever it starts,
            and from the MaxEnt fit of the seen pairs it often climbs to a lower peak than
            from the truth; the screen keeps the start that explains each patroller's
            sightings best.
        seed: the screen's quasi-random directions.

    L's noise model of the patrollers is ``model``'s, fixed; to re-estimate it within EM,
    :func:`mirl_learn.learners.dynamics.em_with_noise`.
    """
    if max_iter < 0 or m_iter < 1:
        raise ValueError(f"need max_iter >= 0 and m_iter >= 1, got {max_iter} and {m_iter}")
    if samples < 0:
        raise ValueError(f"samples must be >= 0, got {samples}")
    t_start = time.perf_counter()
    N, T = obs.n_patrollers, obs.n_steps
    pat = model.patroller
    K = model.phi.shape[2]
    phi = model.phi
    M = model.model_noise
    nxt = pat.next_pose
    mdps = [patroller_mdp(model, n) for n in range(N)]
    rule = model.interaction
    interacting = bool(rule.enabled and model.config.interaction.enabled and N >= 2)
    cands = list(candidates) if candidates is not None else (candidate_equilibria(obs) if interacting else [])
    notes: list[str] = []

    prior = np.zeros(K)
    if "moved" in model.feature_names:
        prior[model.feature_names.index("moved")] = 1.0
    theta = np.zeros((N, K))
    for n in range(N):
        pairs = obs.policy_pairs(n, without_interactions=interacting)
        theta[n] = maxent_irl(mdps[n], phi, pairs, l2=l2).weights if len(pairs) >= 2 else prior
        if obs.first_seen(n) is None:
            notes.append(f"{model.agents[n]} was never seen: EM learns only from where it was not")
    plain = [Block(obs.sightings[n]) for n in range(N)]
    if samples:
        theta = screen_starts(model, obs, mdps, theta, samples=samples, seed=seed, l2=l2, jump=jump)
    if interacting and cands:
        # hazards from each partner's pose marginal without interactions, fixed for the fit
        pis = [_soft_policy(mdps[n], phi, theta[n]) for n in range(N)]
        marg = [s.free[:T] for s in smooth(nxt, M, obs.observed_states, plain, pis, jump=jump)]  # (T, P) each
        partners = rule.partners.astype(np.float64)
        blocks: list[Block] = []
        owners: list[int] = []
        index: dict[tuple[int, tuple[tuple[int, ...], ...]], int] = {}
        chain_of = np.zeros((len(cands), N), dtype=np.int64)  # the block of (candidate, patroller)
        for e, profile in enumerate(cands):
            length = rule.length(profile)
            for n in range(N):
                macros, hazards = [], []
                for role in (0, 1):
                    mates = [m for m in range(N) if m != n and (m > n) == (role == 0)]
                    if not mates:
                        continue
                    strategy = rule.strategy_index(profile[role])
                    macros.append(tuple(int(a) for a in rule.macro_table[strategy, :length]))
                    hazards.append(sum(np.asarray((partners @ marg[m].T).T) for m in mates))
                key = (n, tuple(macros))
                if key not in index:  # candidates giving a patroller the same macros share its chain
                    h = np.array(hazards)  # (R, T, P)
                    h = h / np.maximum(h.sum(axis=0), 1.0)[None]
                    index[key] = len(blocks)
                    blocks.append(Block(obs.sightings[n], tuple(macros), h))
                    owners.append(n)
                chain_of[e, n] = index[key]
        E = len(cands)
    else:
        blocks, owners, E = plain, list(range(N)), 1
        chain_of = np.arange(N)[None, :]

    warm: list[dict[str, FloatArray]] = [{} for _ in range(N)]  # soft values, to start the next solve from

    chains = Chains(nxt, M, obs.observed_states, blocks, cooldown=rule.cooldown, jump=jump)

    def evaluate(th: FloatArray) -> _Point:
        """The E-step at weights ``th`` (N, K)."""
        pis = [_soft_policy(mdps[n], phi, th[n]) for n in range(N)]
        sm = chains.smooth([pis[n] for n in owners])
        chain_ll = np.array([s.log_likelihood for s in sm])
        ll = chain_ll[chain_of].sum(axis=1)  # (E,)
        total = float(logsumexp(ll) - np.log(E))
        w = np.exp(ll - logsumexp(ll)) if np.isfinite(total) else np.full(E, 1.0 / E)
        share = np.zeros(len(blocks))  # each chain's posterior weight
        np.add.at(share, chain_of, w[:, None])
        counts = [np.zeros(phi.shape[:2]) for _ in range(N)]
        moves = np.zeros((M.shape[0], M.shape[0]))
        for b, n in enumerate(owners):
            counts[n] += share[b] * sm[b].counts
            moves += share[b] * sm[b].moves
        return _Point(th, total, total - 0.5 * l2 * float((th**2).sum()), w, counts, moves)

    evaluations = 0

    def m_step(point: _Point) -> FloatArray:
        """GEM: a few L-BFGS iterations on each patroller's expected log-likelihood, from
        ``point``'s weights; a patroller keeps its weights unless they improve."""
        nonlocal evaluations
        out = point.theta.copy()
        for n in range(N):

            def objective(x: FloatArray, n: int = n) -> tuple[float, FloatArray]:
                value, grad, _, V = soft_policy_gradient(mdps[n], phi, x, point.counts[n], v0=warm[n].get("V"))
                warm[n]["V"] = V
                return -(value - 0.5 * l2 * float(x @ x)), -(grad - l2 * x)

            start = objective(out[n])[0]
            res = minimize(objective, out[n], jac=True, method="L-BFGS-B", options={"maxiter": m_iter})
            evaluations += int(res.nfev) + 1
            if float(res.fun) < start:
                out[n] = np.asarray(res.x)
        return out

    cur = evaluate(theta)
    trace = [cur.penalised]
    converged, iterations = False, 0
    while iterations < max_iter:
        nxt_point = evaluate(m_step(cur))
        iterations += 1
        trace.append(nxt_point.penalised)
        gain = nxt_point.penalised - cur.penalised
        cur = nxt_point
        if gain < tol:
            converged = True
            break
    theta, ll, w = cur.theta, cur.log_likelihood, cur.weights

    policies = np.array([greedy_policy(value_iteration(mdps[n].with_reward(phi @ theta[n]))[1]) for n in range(N)])
    norms = np.linalg.norm(theta, axis=1, keepdims=True)
    unit = np.where(norms > 1e-12, theta / np.maximum(norms, 1e-12), prior[None, :])
    if not converged:
        notes.append(f"EM stopped after {iterations} iterations without converging (tol {tol})")
    learned = Learned(
        policies=policies,
        interactions=interacting,
        equilibria=cands if interacting else [],
        equilibrium_weights=w if interacting and cands else np.zeros(0),
        weights=unit,
        objective=float(ll),
        evaluations=evaluations,
        seconds=time.perf_counter() - t_start,
        method="mirl-em",
        notes=notes,
    )
    return EMFit(learned, theta.copy(), trace, float(ll), iterations, converged, cur.moves, model)


def mirl_em(model: WorldModel, obs: Observations, **options: object) -> Learned:
    """The ``mirl-em`` method's model of the patroller: :func:`em_fit`'s ``learned``."""
    return em_fit(model, obs, **options).learned  # type: ignore[arg-type]
