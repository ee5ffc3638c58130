"""The hidden chains of mirl-em: each patroller's (phase, pose) chain under L's sightings,
and the exact forward-backward pass over many of them at once.

:class:`Chains` compiles the chains of a list of :class:`Block` (one patroller's sightings
with a candidate equilibrium's interactions, or none) into one sparse system;
:meth:`Chains.smooth` runs forward-backward for given policies (the E-step of
:func:`~mirl_learn.learners.em.em_fit`) and :meth:`Chains.log_likelihood` the forward pass
alone (the start's screen). :class:`SightingCheck` scores a deterministic policy by the
same forward pass, trembling, without interactions (mIRL*'s check that a searched end
explains the sightings better than its start). The model of a chain is described in
:mod:`mirl_learn.learners.em`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from mirl_env.world import WorldModel
from mirl_learn.learners.observations import Observations
from mirl_learn.learners.solvers import csr_matvec

__all__ = ["TREMBLE", "Block", "Chains", "SightingCheck", "Smoothed", "smooth"]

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
        self._push_mv, self._pull_mv = csr_matvec(self.push), csr_matvec(self.pull)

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
