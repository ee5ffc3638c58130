"""mirl-em: maximum-entropy IRL with the occluded stretches as hidden data, by EM.

The paper's learners (:mod:`mirl_learn.mirl`) use only what L saw: the pairs of consecutive
sightings, and visitation compared on the watched states. The authors' follow-up (Bogert,
Lin, Doshi and Kulic, AAMAS 2016, "Expectation-Maximization for Inverse Reinforcement
Learning with Hidden Data") treats what L did not see as missing data. This module does
that on mirl's exact tables.

**The model of one patroller.** A hidden chain over (phase, pose). In phase 0 the patroller
is *free*: it draws an intended action ``a ~ pi_theta(. | s)`` (the soft-optimal policy of
the reward ``phi @ theta``, :func:`~mirl_learn.solvers.soft_value_iteration`), L's model
noise executes it as ``e ~ M[a, .]``, and it moves to ``next_pose[s, e]``. An interaction
may start instead: with probability ``h_t(s)`` (the *hazard*: the probability that a partner
stands, free, on a pose facing it in range) it runs its strategy's macro for the profile's
length, noise-free, then ``cooldown`` steps acting by its policy with no new interaction
(the world's rule, :mod:`mirl_env.interaction`). With a small probability ``jump`` any step
is unexplained and lands on a uniformly random pose, so that no record is impossible under
a model that is not the truth. At t = 0 the pose is uniform. L sees the pose when it stands
on a watched cell and nothing otherwise: the emission is 1 on the sighting (or on every
unwatched pose, for a step L saw nothing) and 0 elsewhere.

**The equilibrium is latent.** Each candidate profile (:func:`~mirl_learn.mirl.candidate_equilibria`:
the profiles L saw, else Table 1's pure equilibria) gives every patroller its macro. The
patrollers are coupled only through the hazards, which are fixed for the whole fit from a
first smoothing pass without interactions (each partner's posterior pose marginal): given a
profile, the patrollers' chains are independent, and the sightings' likelihood is

    p(y | theta) = (1 / E) sum_e prod_n p(y_n | theta_n, e).

**E-step** (:func:`smooth`): forward-backward on every (patroller, candidate) chain, all of
them batched in one sparse system, exact. It returns each chain's log-likelihood, the
posterior over candidates, and the expected counts ``n[s, a]`` of intended actions at the
steps where the policy acted (free or cooling down, not jumping), seen or not.

**M-step:** MaxEnt with the exact gradient (:func:`~mirl_learn.maxent.soft_policy_gradient`,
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
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp
from scipy.optimize import minimize
from scipy.special import logsumexp

from mirl_env.world import WorldModel
from mirl_learn.games import candidate_equilibria
from mirl_learn.learned import Learned
from mirl_learn.maxent import maxent_irl, soft_policy_gradient
from mirl_learn.mdp import TabularMDP, patroller_mdp
from mirl_learn.observations import Observations
from mirl_learn.solvers import _csr_matvec, greedy_policy, soft_value_iteration, value_iteration
from mirl_learn.sphere import sphere_points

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
class Block:
    """One chain of the E-step: one patroller's sightings under one candidate profile.

    Attributes:
        sightings: ``y[t]``, (T+1,): the pose L saw at time t, -1 when it saw nothing.
        macros: per role the patroller may play, the actions of its macro when an
            interaction starts in that role (its strategy's macro, STOP-padded to the
            profile's length); empty without interactions.
        hazards: ``h[r, t, p]``, (R, T, P): the probability that an interaction in role
            ``r`` starts at time t for the patroller free in pose p (R = ``len(macros)``;
            at most 1 summed over roles).
    """

    sightings: IntArray
    macros: tuple[tuple[int, ...], ...] = ()
    hazards: FloatArray = field(default_factory=lambda: np.zeros((0, 0, 0)))


@dataclass(frozen=True)
class Smoothed:
    """What the E-step finds for one block.

    Attributes:
        log_likelihood: ``log p(y)`` of the block's sightings.
        counts: ``n[s, a]``, (P, A): expected intended actions at the steps the policy acted.
        moves: ``m[a, e]``, (A, A): expected (intended, executed) actions at those steps, what
            a noise model is fitted to.
        pose: ``P(s_t = p | y)``, (T+1, P).
        free: ``P(s_t = p, free | y)``, (T+1, P): the pose marginal in phase 0 (where a new
            interaction may start).
    """

    log_likelihood: float
    counts: FloatArray
    pose: FloatArray
    free: FloatArray
    moves: FloatArray


def _layout(blocks: Sequence[Block], cooldown: int) -> tuple[int, list[list[tuple[int, int, int, int]]]]:
    """The phases and edges of each block: ``(n_phases, edges[b])``, an edge being
    ``(src phase, dst phase, move, gate)`` with move -1 for the policy, else an action,
    and gate -1 (none), 0 (free: no interaction starts) or ``1 + r`` (role r starts)."""
    layouts = []
    n_phases = 1
    for blk in blocks:
        edges: list[tuple[int, int, int, int]] = [(0, 0, -1, 0)]
        nxt_phase = 1
        macro_phases = []
        for macro in blk.macros:
            macro_phases.append(list(range(nxt_phase, nxt_phase + len(macro) - 1)))
            nxt_phase += len(macro) - 1
        cool = list(range(nxt_phase, nxt_phase + (cooldown if blk.macros else 0)))
        after = cool[0] if cool else 0
        for r, (macro, phases) in enumerate(zip(blk.macros, macro_phases, strict=True)):
            chain = [0, *phases, after]
            for j, action in enumerate(macro):
                edges.append((chain[j], chain[j + 1], int(action), 1 + r if j == 0 else -1))
        for c, phase in enumerate(cool):
            edges.append((phase, cool[c + 1] if c + 1 < len(cool) else 0, -1, -1))
        layouts.append(edges)
        n_phases = max(n_phases, nxt_phase + len(cool))
    return n_phases, layouts


class Chains:
    """The E-step's chains, compiled once: the phases, the sparse push operator of a step
    and its transpose, the gates and the emissions. Only the policy's entries of the
    operator change from one E-step to the next (:meth:`smooth`).

    Args:
        next_pose: ``next[p, e]``, (P, A): the pose after executing ``e`` in pose ``p``.
        noise: ``M[a, e]``, (A, A): intended ``a`` executes as ``e``.
        watched: (P,) bool: the poses L sees.
        blocks: the chains, all with the same number of steps T.
        cooldown: steps after a macro with no new interaction.
        jump: probability of an unexplained step to a uniform pose, in [0, 1).
    """

    def __init__(
        self,
        next_pose: npt.ArrayLike,
        noise: npt.ArrayLike,
        watched: npt.ArrayLike,
        blocks: Sequence[Block],
        *,
        cooldown: int = 0,
        jump: float = 1e-4,
    ):
        nxt = np.asarray(next_pose, dtype=np.int64)
        seen_mask = np.asarray(watched, dtype=bool)
        P, A = nxt.shape
        if not 0.0 <= jump < 1.0:
            raise ValueError(f"jump must be in [0, 1), got {jump}")
        if not blocks:
            raise ValueError("no blocks to smooth")
        T = len(blocks[0].sightings) - 1
        if any(len(b.sightings) != T + 1 for b in blocks):
            raise ValueError("every block needs the same number of steps")
        if seen_mask.shape != (P,):
            raise ValueError(f"watched has shape {seen_mask.shape}; expected ({P},)")
        B = len(blocks)
        Phi, layouts = _layout(blocks, cooldown)
        R = max(len(b.macros) for b in blocks)
        Z, Z0 = B * Phi * P, B * P
        self.noise = np.asarray(noise, dtype=np.float64)
        self.next_pose, self.jump, self.layouts = nxt, float(jump), layouts
        self.shape = (T, B, Phi, P, R)

        def g(b: int, phase: int) -> int:  # global index of (block, phase, pose 0)
            return (b * Phi + phase) * P

        # One push operator for a step, on the stacked input [free phase-0 mass (B*P), mass
        # starting role r (B*P each), the rest (Z)]: columns of the input, rows of the output.
        rows, cols, fixed, policy_of = [], [], [], []
        for b, edges in enumerate(layouts):
            for src, dst, move, gate in edges:
                if move < 0:  # the policy's move: P*A entries, valued P(executed e | s) of block b
                    r, c = g(b, dst) + nxt.reshape(-1), np.repeat(np.arange(P), A)
                    fixed.append(np.full(P * A, np.nan))
                    policy_of.append(np.full(P * A, b))
                else:  # a macro's noise-free action
                    r, c = g(b, dst) + nxt[:, move], np.arange(P)
                    fixed.append(np.ones(P))
                    policy_of.append(np.full(P, -1))
                offset = gate * Z0 + b * P if gate >= 0 else (1 + R) * Z0 + g(b, src)
                rows.append(r)
                cols.append(offset + c)
        self._rows, self._cols = np.concatenate(rows), np.concatenate(cols)
        self._fixed = np.concatenate(fixed)
        owner = np.concatenate(policy_of)
        self._policy_entries = np.nonzero(owner >= 0)[0]  # entry k holds executed[owner[k]][s, e]
        self._policy_owner = owner[self._policy_entries]
        self._policy_se = np.tile(np.arange(P * A), len(self._policy_entries) // (P * A))
        self.width = (1 + R) * Z0 + Z
        # CSR by rows (push) and by columns (pull), duplicates kept: entry order maps let the
        # policy's values be refreshed in place
        self._push_order = np.argsort(self._rows, kind="stable")
        self._pull_order = np.argsort(self._cols, kind="stable")
        self.push = _csr(self._rows, self._cols, self._push_order, (Z, self.width))
        self.pull = _csr(self._cols, self._rows, self._pull_order, (self.width, Z))
        self._push_mv, self._pull_mv = _csr_matvec(self.push), _csr_matvec(self.pull)

        # gates (1 + R, T, B*P): the free patroller starts nothing (0) or role r (1 + r)
        haz = np.zeros((R, T, B, P))
        for b, blk in enumerate(blocks):
            if blk.macros:
                h = np.asarray(blk.hazards, dtype=np.float64)
                if h.shape != (len(blk.macros), T, P):
                    raise ValueError(f"block {b}: hazards have shape {h.shape}; expected ({len(blk.macros)}, {T}, {P})")
                haz[: len(blk.macros), :, b] = h
        total = haz.sum(axis=0)
        if (total > 1.0 + 1e-9).any() or (haz < 0).any():
            raise ValueError("hazards must be probabilities that sum to at most 1 over roles")
        self.gates = np.ascontiguousarray(np.concatenate([(1.0 - total)[None], haz]).reshape(1 + R, T, Z0))

        # emissions (T+1, B, P): 1 on the sighting, or on every pose L does not watch
        emit = np.empty((T + 1, B, P))
        unwatched = np.where(seen_mask, 0.0, 1.0)
        for b, blk in enumerate(blocks):
            y = np.asarray(blk.sightings, dtype=np.int64)
            if (y >= P).any() or (y < -1).any():
                raise ValueError(f"block {b}: sightings must be poses 0..{P - 1} or -1")
            emit[:, b] = unwatched
            (ts,) = np.nonzero(y >= 0)
            emit[ts, b] = 0.0
            emit[ts, b, y[ts]] = 1.0
        self.emit = emit

    def _set_policies(self, policies: Sequence[npt.ArrayLike]) -> list[FloatArray]:
        """Write the policies' executed-move probabilities into the operators."""
        B = self.shape[1]
        if len(policies) != B:
            raise ValueError(f"need one policy per block ({B}), got {len(policies)}")
        pis = [np.asarray(p, dtype=np.float64) for p in policies]
        executed = np.array([pi @ self.noise for pi in pis]).reshape(B, -1)  # (B, P*A)
        values = self._fixed.copy()
        values[self._policy_entries] = executed[self._policy_owner, self._policy_se]
        self.push.data[:] = values[self._push_order]
        self.pull.data[:] = values[self._pull_order]
        return pis

    def _forward(self) -> tuple[FloatArray, FloatArray]:
        """The scaled forward pass under the policies set: ``alpha[t, b, phase, p]``,
        (T+1, B, Phi, P), each (t, b) slice summing to 1, and ``scale[t, b]``, (T+1, B),
        whose logs sum over t to the blocks' log-likelihoods."""
        T, B, Phi, P, R = self.shape
        Z0, jump, emit, gates = B * P, self.jump, self.emit, self.gates
        alpha = np.zeros((T + 1, B, Phi, P))
        scale = np.zeros((T + 1, B))
        stacked = np.empty(self.width)
        gated = stacked[: (1 + R) * Z0].reshape(1 + R, Z0)
        rest = stacked[(1 + R) * Z0 :]
        buf = np.empty(B * Phi * P)
        a = alpha[0]
        a[:, 0, :] = emit[0] / P
        with np.errstate(divide="ignore", invalid="ignore"):
            scale[0] = a.sum(axis=(1, 2))
            a /= scale[0][:, None, None]
            for t in range(T):
                np.multiply(gates[:, t], a[:, 0, :].reshape(-1), out=gated)
                rest[:] = a.reshape(-1)
                self._push_mv(stacked, buf)
                new = alpha[t + 1]
                np.multiply(buf.reshape(B, Phi, P), 1.0 - jump, out=new)
                new[:, 0, :] += jump / P
                new *= emit[t + 1][:, None, :]
                scale[t + 1] = new.sum(axis=(1, 2))
                new /= scale[t + 1][:, None, None]
                a = new
        return alpha, scale

    def log_likelihood(self, policies: Sequence[npt.ArrayLike]) -> FloatArray:
        """``log p(y_b)`` of every block under ``policies`` (as :meth:`smooth`'s), (B,):
        the forward pass only, about half a smoothing's cost."""
        self._set_policies(policies)
        with np.errstate(divide="ignore", invalid="ignore"):
            _, scale = self._forward()
            return np.asarray(np.log(scale).sum(axis=0), dtype=np.float64)

    def smooth(self, policies: Sequence[npt.ArrayLike]) -> list[Smoothed]:
        """Forward-backward under ``policies`` (per block, ``pi[p, a]``, (P, A), the
        stochastic policy of the free steps). A record the model cannot produce (possible
        only with ``jump = 0``) has log-likelihood ``-inf`` and undefined posteriors."""
        T, B, Phi, P, R = self.shape
        Z0, jump, emit, gates = B * P, self.jump, self.emit, self.gates
        pis = self._set_policies(policies)
        with np.errstate(divide="ignore", invalid="ignore"):
            alpha, scale = self._forward()
            beta = np.ones((T + 1, B, Phi, P))
            bprime = np.zeros((T, B, Phi, P))  # emission-weighted, scaled beta of t + 1
            parts = np.empty(self.width)
            for t in range(T - 1, -1, -1):
                bp = bprime[t]
                np.multiply(beta[t + 1], emit[t + 1][:, None, :], out=bp)
                bp /= scale[t + 1][:, None, None]
                self._pull_mv(bp.reshape(-1), parts)
                nb = beta[t]
                nb[...] = parts[(1 + R) * Z0 :].reshape(B, Phi, P)
                nb[:, 0, :] += np.einsum("gz,gz->z", gates[:, t], parts[: (1 + R) * Z0].reshape(1 + R, Z0)).reshape(
                    B, P
                )
                nb *= 1.0 - jump
                nb += jump * bp[:, 0, :].sum(axis=1)[:, None, None] / P

        post = alpha * beta  # (T+1, B, Phi, P)
        loglik = np.log(scale).sum(axis=0)  # (B,)
        nxt, M = self.next_pose, self.noise
        out = []
        for b, edges in enumerate(self.layouts):
            H = np.zeros(nxt.shape)  # sum_t x_t(s) bprime_t(next(s, e)) over the policy's edges
            for src, dst, move, gate in edges:
                if move >= 0:
                    continue
                x = alpha[:-1, b, src, :]  # (T, P)
                if gate == 0:
                    x = x * gates[0, :, b * P : (b + 1) * P]
                Y = x.T @ bprime[:, b, dst, :]  # (P, P): sum_t x_t(s) bprime_t(s')
                H += np.take_along_axis(Y, nxt, axis=1)
            counts = (1.0 - jump) * pis[b] * (H @ M.T)
            moves = (1.0 - jump) * np.einsum("sa,ae,se->ae", pis[b], M, H)
            out.append(
                Smoothed(
                    log_likelihood=float(loglik[b]),
                    counts=counts,
                    pose=post[:, b].sum(axis=1),
                    free=post[:, b, 0, :],
                    moves=moves,
                )
            )
        return out


def _csr(rows: IntArray, cols: IntArray, order: IntArray, shape: tuple[int, int]) -> sp.csr_matrix:
    """A CSR matrix with an entry per (row, col) pair in ``order`` (sorted by row), values
    zero for now, duplicates kept (they add up in a product)."""
    indptr = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=shape[0]))]).astype(np.int64)
    return sp.csr_matrix((np.zeros(len(rows)), cols[order].astype(np.int64), indptr), shape=shape)


def smooth(
    next_pose: npt.ArrayLike,
    noise: npt.ArrayLike,
    watched: npt.ArrayLike,
    blocks: Sequence[Block],
    policies: Sequence[npt.ArrayLike],
    *,
    cooldown: int = 0,
    jump: float = 1e-4,
) -> list[Smoothed]:
    """The E-step: exact forward-backward on each block's (phase, pose) chain
    (:class:`Chains` compiled and run once; its arguments, and ``policies`` per block,
    ``pi[p, a]``, (P, A))."""
    return Chains(next_pose, noise, watched, blocks, cooldown=cooldown, jump=jump).smooth(policies)


#: The tremble of a deterministic policy whose sightings :class:`SightingCheck` scores.
TREMBLE = 0.01


class SightingCheck:
    """How well a deterministic policy explains one patroller's sightings, to choose between
    fits: ``log p(y_n | pi)`` by the E-step's forward pass (:class:`Chains`, one chain per
    patroller, compiled once, no interactions), the policy *trembling*: with probability
    ``tremble`` the patroller intends a uniformly random action, so that a policy that
    disagrees with a move L saw is penalised (about ``log tremble`` a move) rather than
    ruled out. The occluded stretches count: a policy that keeps the patroller away for as
    long as L missed it explains the sightings better than one that would have brought it
    back into view.

    Args:
        model: the world model L fits with (its noise and geometry).
        obs: L's sightings.
        tremble: in (0, 1].
        jump: the chains' unexplained-step probability (:class:`Chains`).
    """

    def __init__(self, model: WorldModel, obs: Observations, *, tremble: float = TREMBLE, jump: float = 1e-4):
        if not 0.0 < tremble <= 1.0:
            raise ValueError(f"tremble must be in (0, 1], got {tremble}")
        self.tremble = float(tremble)
        nxt = model.patroller.next_pose
        self._chains = [
            Chains(nxt, model.model_noise, obs.observed_states, [Block(obs.sightings[n])], jump=jump)
            for n in range(obs.n_patrollers)
        ]
        self._n_actions = nxt.shape[1]

    def log_likelihood(self, n: int, policy: npt.ArrayLike) -> float:
        """``log p(y_n | policy)`` for patroller ``n`` and a deterministic policy (P,)."""
        pi = np.asarray(policy, dtype=np.int64)
        A = self._n_actions
        soft = np.full((len(pi), A), self.tremble / A)
        soft[np.arange(len(pi)), pi] += 1.0 - self.tremble
        with np.errstate(divide="ignore", invalid="ignore"):
            return self._chains[n].smooth([soft])[0].log_likelihood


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
            actions, seen or not (what :func:`~mirl_learn.dynamics.noise_step` fits a noise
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
    (:func:`~mirl_learn.sphere.sphere_points` of ``seed``) at :data:`SCREEN_RADIUS` times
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
        candidates: the candidate profiles (default :func:`~mirl_learn.mirl.candidate_equilibria`).
        samples: directions screened for the start (:data:`EM_SCREEN_SAMPLES`; 0 starts
            from the MaxEnt fit itself). EM climbs the likelihood from wherever it starts,
            and from the MaxEnt fit of the seen pairs it often climbs to a lower peak than
            from the truth; the screen keeps the start that explains each patroller's
            sightings best.
        seed: the screen's quasi-random directions.

    L's noise model of the patrollers is ``model``'s, fixed; to re-estimate it within EM,
    :func:`mirl_learn.dynamics.em_with_noise`.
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
