"""mIRL* and mIRL*+Interaction (Bogert & Doshi 2014, Sec. 3).

Both learn each patroller's reward weights from what L saw, by minimising the norm of the
gradient of the maximum-entropy Lagrangian (Sec. 2.1-2.2) with Nelder-Mead:

    f_n(theta) = sqrt( z_5(theta)^2 + |z_8(theta)|^2 )

    z_5 = sum_{(s, e) observed} [ (Q(s, e) - V(s)) - E_{e' ~ pi(s)}(Q(s, e') - V(s)) ] / sd   (Eq. 5)
    z_8 = (E_theta[features on Obs(S)] - phi_hat) / sqrt(phi_hat + 1)                          (Eq. 8)

``Q_theta, V_theta`` are the optimal values of the reward ``phi @ theta`` (policy
iteration); the policy is its greedy policy. Weights are compared on the unit sphere (a reward's
scale does not change its policy). The expected features count, as the observed ones do,
the moves L could see and tell apart, as the observed ones do: a step from an observed
state to an observed state, with an executed action no other action would explain (a STOP
and a FORWARD into a wall look alike and count on neither side); the noise model turns the
policy's intended action into it.

Two departures from the printed objective, both about noise (docs/design-notes.md):

* L sees *executed* actions, and a third of them are not the intended one. The printed
  Eq. 5 then pulls the weights toward rewards under which every action is nearly as good
  as every other (small gaps make the noise cheap). ``z_5`` subtracts the gap the
  candidate policy itself expects under the known noise, over the actions L can tell apart,
  and divides by that sum's standard deviation: zero in expectation under the true
  weights, negative where the policy disagrees with what L saw.
* The two terms are put on one scale: each feature count's residual is divided by its
  Poisson scale. Without this the largest count (``moved``) and its sampling noise
  dominate the objective.

* mIRL* (Sec. 3.1) fits each patroller alone; its expected features come from the exact
  visitation of its policy from its first sighting to the end of the observation window.
* mIRL*+Interaction (Sec. 3.2-3.3) fits the patrollers jointly. Its expected features
  come from joint projections (the batch simulator) of both candidate policies overlaid
  with each candidate equilibrium: the one L saw, or else all pure equilibria of the
  corridor game. Each candidate is weighted by ``exp(-d_e)``, ``d_e`` the L1 distance on
  Obs(S) between its projected and the observed visitation (per observation step),
  weights normalised and recomputed at every evaluation (the paper prints ``1 / e^{-d}``,
  a sign error); the constraint is their convex combination (Eq. 11). Moves inside
  interactions L saw are explained by the equilibrium, not by the patrollers' policies.

Both start from a maximum causal entropy fit (L-BFGS) on the observed pairs (the
``maxent`` method). The default search (``"global"``, :func:`search_weights`) screens 128
quasi-random directions before Nelder-Mead, because the objective's low basins are usually
far from that start and a local search stalls in spurious minima between the two; and it
keeps a patroller's end only if its policy explains the sightings, occluded stretches
included, better than the start's (:class:`~mirl_learn.learners.em.SightingCheck`). The paper's
single run (``"paper"``) and the local kept-best search (``"best"``) stay selectable.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
from scipy.special import logsumexp

from mirl_env.world import WorldModel
from mirl_learn.learners.chains import SightingCheck
from mirl_learn.learners.evidence import equilibrium_evidence, evidence_weights
from mirl_learn.learners.games import candidate_equilibria
from mirl_learn.learners.learned import Learned
from mirl_learn.learners.objective import StarObjective, explains_better, initial_weights, unit, unit_or
from mirl_learn.learners.observations import Observations
from mirl_learn.learners.projection import simulate
from mirl_learn.learners.search import SCREEN_SAMPLES, SEARCHES, screen, search_weights
from mirl_learn.learners.sphere import sphere_points

__all__ = [
    "SCREEN_SAMPLES",
    "SEARCHES",
    "StarObjective",
    "candidate_equilibria",
    "maxent_fit",
    "mirl_interaction",
    "mirl_star",
    "screen",
    "search_weights",
    "sphere_points",
]

FloatArray = npt.NDArray[np.float64]


def maxent_fit(model: WorldModel, obs: Observations) -> Learned:
    """MaxEnt alone: each patroller's maximum causal entropy fit (L-BFGS, exact gradient) on
    the pairs L saw, the start both mIRL* methods search from (the ``maxent`` method, so
    that what each later step adds is visible). A patroller never seen, or seen making
    fewer than two moves, keeps the prior weights (``moved`` only)."""
    return mirl_star(model, obs, search=None)


#: How mIRL*+Interaction weighs its final candidate equilibria (:func:`mirl_interaction`).
EQUILIBRIUM_WEIGHTS = ("distance", "evidence")


def mirl_star(
    model: WorldModel,
    obs: Observations,
    *,
    max_evaluations: int = 150,
    init: str = "maxent",
    search: str | None = "global",
    samples: int = SCREEN_SAMPLES,
    seed: int = 0,
) -> Learned:
    """mIRL*: each patroller on its own, with exact visitation and no interaction model
    (``search``, ``samples``, ``seed``: :func:`search_weights`; None keeps the start:
    :func:`maxent_fit`).

    With the ``"global"`` search the fit keeps a patroller's search end only if its policy
    explains that patroller's sightings better than the start's does
    (:class:`~mirl_learn.learners.em.SightingCheck`): the objective, fed by the counts of what L saw,
    can rank a policy first that the timing of the sightings rules out."""
    t0 = time.perf_counter()
    weights, policies, total, evals, notes = [], [], 0.0, 0, []
    check = SightingCheck(model, obs) if search == "global" else None
    for n in range(obs.n_patrollers):
        f = StarObjective(model, obs, n)
        p = f.patroller
        x0 = initial_weights(model, p, init == "maxent")
        if p.first is None:
            notes.append(f"{model.agents[n]} was never seen: it keeps the prior weights")
            w = x0
        elif search is None:
            w = x0
        else:
            x, fx, used = search_weights(
                f, x0, max_evaluations=max_evaluations, search=search, samples=samples, seed=seed + n
            )
            w = unit_or(x, x0)
            evals += used
            if check is not None and not explains_better(check, n, p, w, x0):
                w, fx = x0, f(x0)
                evals += 1
            total += fx
        weights.append(w)
        policies.append(p.solve(w)[0])
    return Learned(
        policies=np.array(policies),
        interactions=False,
        weights=np.array(weights),
        equilibria=[],
        equilibrium_weights=np.zeros(0),
        objective=None if search is None else total,
        evaluations=evals,
        seconds=time.perf_counter() - t0,
        method="mirl" if search is not None else "maxent",
        notes=notes,
    )


def mirl_interaction(
    model: WorldModel,
    obs: Observations,
    *,
    rollouts_per_candidate: int = 32,
    max_evaluations: int = 150,
    seed: int = 0,
    init: str = "maxent",
    candidates: Sequence[tuple[str, str]] | None = None,
    search: str = "global",
    weights: str = "distance",
    samples: int = SCREEN_SAMPLES,
) -> Learned:
    """mIRL*+Interaction: all patrollers jointly, projections overlaid with candidate equilibria.

    ``seed`` fixes the projections' random numbers, so that the objective Nelder-Mead sees
    is deterministic (common random numbers across evaluations). ``weights`` says how the
    final candidates are weighted: ``"distance"``, the paper's Eq. 11 weights of the search
    itself, or ``"evidence"``, the posterior from each candidate's particle-filter
    likelihood of the sightings for the final policies
    (:func:`mirl_learn.learners.evidence.equilibrium_evidence`; it needs policies close to the truth,
    see docs/design-notes.md).

    ``search``: :func:`search_weights` on the joint weights. With ``"global"`` each
    patroller's block is first screened alone (``samples`` directions, by its mIRL*
    objective without the interactions L saw: exact and cheap), the joint search starts
    from the screened blocks, and a patroller keeps its block of the search's end only if
    its policy explains its sightings better than the start's (as in :func:`mirl_star`;
    the check's chain has no interactions, so a seen interaction's moves cost the start
    and the end alike).
    """
    if weights not in EQUILIBRIUM_WEIGHTS:
        raise ValueError(f"weights must be one of {list(EQUILIBRIUM_WEIGHTS)}, got {weights!r}")
    t_start = time.perf_counter()
    N = obs.n_patrollers
    K = model.phi.shape[2]
    alone = [StarObjective(model, obs, n, without_interactions=True) for n in range(N)]
    pats = [o.patroller for o in alone]
    cands = list(candidates) if candidates is not None else candidate_equilibria(obs)
    E = len(cands)
    B = rollouts_per_candidate * E
    blocks = np.repeat(np.arange(E), rollouts_per_candidate)
    starts = [p.first for p in pats]
    begin = min((s[1] for s in starts if s is not None), default=0)
    steps = max(obs.n_steps - begin, 0)
    phi = model.phi
    norm = max(obs.n_steps, 1)

    def projected(pis: npt.NDArray[np.int64]) -> tuple[tuple[FloatArray, FloatArray], npt.NDArray[np.bool_]]:
        """Per candidate and patroller: expected seen features (E, N, K) and visitation (E, N, P)."""
        roll = simulate(
            model,
            pis,
            steps=steps,
            n_rollouts=B,
            rng=np.random.default_rng(seed),
            starts=starts,
            t0=begin,
            equilibria=cands,
            rollout_equilibria=blocks,
        )
        P = model.patroller.n_poses
        feats = np.zeros((E, N, K))
        visits = np.zeros((E, N, P))
        poses, exe = roll.poses, roll.executed
        for n in range(N):
            cur, a = poses[:, :-1, n], exe[:, :, n]
            ok = (cur >= 0) & ~roll.interacting[:, :, n]
            ok &= pats[n].seen_move[np.maximum(cur, 0), np.maximum(a, 0)]  # the moves L counts
            contrib = np.where(ok[..., None], phi[np.maximum(cur, 0), np.maximum(a, 0)], 0.0)  # (B, T, K)
            feats[:, n] = contrib.sum(axis=1).reshape(E, rollouts_per_candidate, K).mean(axis=1)
            here = poses[:, :-1, n]
            for e in range(E):
                sel = here[blocks == e]
                sel = sel[sel >= 0]
                visits[e, n] = np.bincount(sel, minlength=P) / rollouts_per_candidate
        visited = np.zeros((N, P), dtype=bool)
        for n in range(N):
            p_n = poses[:, :, n]
            visited[n, p_n[p_n >= 0]] = True
        return (feats, visits), visited

    # With common random numbers, rollouts only ever read the policies at the poses they
    # visit: two policy pairs that agree there give the very same projection.
    cache: list[tuple[npt.NDArray[np.bool_], npt.NDArray[np.int64], tuple[FloatArray, FloatArray]]] = []

    def lookup(pis: npt.NDArray[np.int64]) -> tuple[FloatArray, FloatArray]:
        for visited, old, result in reversed(cache[-32:]):
            if np.array_equal(pis[visited], old[visited]):
                return result
        result, visited = projected(pis)
        cache.append((visited, pis, result))
        return result

    def evaluate(x: FloatArray) -> tuple[float, FloatArray, npt.NDArray[np.int64]]:
        thetas = [unit(x[n * K : (n + 1) * K]) for n in range(N)]
        if any(t is None for t in thetas):
            return 1e12, np.full(E, 1.0 / E), np.zeros((N, model.patroller.n_poses), dtype=np.int64)
        solved = [p.solve(th) for p, th in zip(pats, thetas, strict=True)]  # type: ignore[arg-type]
        pis = np.array([s[0] for s in solved])
        feats, visits = lookup(pis)
        d = np.array(
            [
                sum(float(np.abs(visits[e, n] - pats[n].mu_hat)[pats[n].obs_mask].sum()) for n in range(N)) / norm
                for e in range(E)
            ]
        )
        omega = np.exp(-d - logsumexp(-d))
        total = 0.0
        for n, p in enumerate(pats):
            if p.first is None:
                continue
            diff = p.feature_residual(omega @ feats[:, n])
            total += float(np.sqrt(solved[n][1][0] ** 2 + diff @ diff))
        return total, omega, pis

    starts_x = [initial_weights(model, p, init == "maxent") for p in pats]
    x0 = np.concatenate(starts_x)
    if search == "global":
        if samples < 0:
            raise ValueError(f"samples must be >= 0, got {samples}")
        blocks_x = [
            screen(o, xn, sphere_points(K, samples, seed + n))[0] if p.first is not None and samples else xn
            for n, (o, p, xn) in enumerate(zip(alone, pats, starts_x, strict=True))
        ]
        screened = sum(samples + 1 for p in pats if p.first is not None) if samples else 0
        x, _, used = search_weights(
            lambda x: evaluate(x)[0], np.concatenate(blocks_x), max_evaluations=max_evaluations, search="best"
        )
        used += screened
        check = SightingCheck(model, obs)
        kept = []
        for n, p in enumerate(pats):
            xn = x[n * K : (n + 1) * K]
            if p.first is not None and not explains_better(check, n, p, unit_or(xn, starts_x[n]), starts_x[n]):
                xn = starts_x[n]
            kept.append(xn)
        x = np.concatenate(kept)
    else:
        x, _, used = search_weights(lambda x: evaluate(x)[0], x0, max_evaluations=max_evaluations, search=search)
    value, omega, pis = evaluate(x)
    if weights == "evidence" and E > 1:
        omega = evidence_weights(equilibrium_evidence(model, obs, pis, cands, seed=seed))
    theta = np.array([unit(x[n * K : (n + 1) * K]) for n in range(N)])
    notes = [
        f"{model.agents[n]} was never seen: it keeps the prior weights" for n, p in enumerate(pats) if p.first is None
    ]
    return Learned(
        policies=pis,
        interactions=True,
        weights=theta,
        equilibria=cands,
        equilibrium_weights=omega,
        objective=value,
        evaluations=used + 1,
        seconds=time.perf_counter() - t_start,
        method="mirl-interaction",
        notes=notes,
    )
