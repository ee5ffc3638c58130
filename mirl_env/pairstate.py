"""The interaction state of two patrollers as one number per world: the batch stepper's
many-step path (:meth:`mirl_env.batch.BatchPatrol.advance`).

:class:`~mirl_env.batch.BatchPatrol` keeps each world's interaction state in per-patroller
arrays (the running macro's step, strategy, length and partner; the pair's cooldown) and
updates them at every step. With two patrollers all of it is one state of a small machine,
compiled once per rule and list of profiles:

* ``FREE``: the pair may trigger;
* ``NEVER``: it cannot (a patroller is inactive, or interactions are off);
* ``cool j`` (j = 1 .. cooldown): the pair sits out this step and ``j - 1`` more;
* ``macro (e, k)``: step k of profile e's macro; both patrollers execute its actions.

One step: a FREE world whose patrollers trigger enters ``macro (e, 0)`` (e its profile);
each patroller moves by one lookup in the move table (its class: free, or the macro action
it executes); every state goes to its successor (the last macro step to ``cool cooldown``,
``cool 1`` to FREE). That is the batch stepper's bookkeeping for one pair, step for step:
``tests/test_steppers.py`` holds the two to equal trajectories and equal final states.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
import numpy.typing as npt

from mirl_env.interaction import InteractionRule

__all__ = ["PairMachine", "PairWorlds"]

IntArray = npt.NDArray[np.int64]

#: A dense pair table beyond this many entries is not built (the rule's lookup is used).
DENSE_LIMIT = 1 << 24


class PairWorlds(Protocol):
    """The per-world state the machine reads and writes (a :class:`~mirl_env.batch.BatchPatrol`)."""

    poses: IntArray
    profile: IntArray
    macro_step: IntArray
    macro_strategy: IntArray
    macro_length: IntArray
    partner: IntArray
    cooldown: IntArray


class PairMachine:
    """The compiled machine of one rule and profile list (module doc).

    Array axes: ``S`` states, ``E`` profiles, ``P`` patroller poses, ``A`` actions, ``Z``
    bins of the uniforms.

    Attributes:
        next: ``next[s]``, (S,): the state after state s.
        move_class: ``cls[n, s]``, (2, S): patroller n's row block of the move table in
            state s: 0 (free: its policy and noise) or ``1 + a`` (macro action a).
        start: ``start[e]``, (E,): the state ``macro (e, 0)``.
        macro_k, cool: ``macro_k[s]`` the macro step of state s (-1 outside macros) and
            ``cool[s]`` the cooldown count it stands for.

    Args:
        rule: the world's interaction rule.
        profile_idx: ``idx[e, n]``, (E, 2): the strategy of patroller n under profile e.
        profile_len: ``len[e]``, (E,): the steps of profile e's interaction.
        next_pose: ``next_pose[p, a]``, (P, A): the patrollers' noiseless moves.
    """

    FREE, NEVER = 0, 1

    def __init__(self, rule: InteractionRule, profile_idx: IntArray, profile_len: IntArray, next_pose: IntArray):
        cd = int(rule.cooldown)
        self.rule = rule
        self.profile_idx = np.asarray(profile_idx, dtype=np.int64)
        self.profile_len = np.asarray(profile_len, dtype=np.int64)
        n_states = 2 + cd + int(self.profile_len.sum())
        self.next = np.zeros(n_states, dtype=np.int64)
        self.next[self.NEVER] = self.NEVER
        self.move_class = np.zeros((2, n_states), dtype=np.int64)
        self.macro_k = np.full(n_states, -1, dtype=np.int64)
        self.cool = np.zeros(n_states, dtype=np.int64)
        for j in range(1, cd + 1):
            self.next[1 + j] = j if j > 1 else self.FREE
            self.cool[1 + j] = j
        after = 1 + cd if cd > 0 else self.FREE
        self.start = np.zeros(len(self.profile_len), dtype=np.int64)
        state = 2 + cd
        for e, length in enumerate(self.profile_len):
            self.start[e] = state
            for k in range(int(length)):
                self.move_class[:, state] = 1 + rule.macro_table[self.profile_idx[e], k]
                self.macro_k[state] = k
                self.next[state] = state + 1 if k + 1 < length else after
                state += 1
        P, A = next_pose.shape
        macro_moves = np.full((A, 2, P + 1), -1, dtype=np.int64)  # [a, n, p + 1]: next_pose[p, a]
        macro_moves[:, :, 1:] = next_pose.T[:, None, :]
        self._macro_moves = macro_moves
        self._pairs = None
        if P * P <= DENSE_LIMIT:
            self._pairs = np.zeros(P * P, dtype=bool)
            partners = rule.partners.tocoo()
            self._pairs[np.asarray(partners.row, dtype=np.int64) * P + partners.col] = True
        self._n_poses = P
        # the move table by pair class: a class per distinct (class of patroller 0, class of
        # patroller 1); states S .. 2S - 1 are the same states in a world that triggered
        # during a run (whose macro strategy and length are then its profile's)
        self._classes, pair_class = np.unique(self.move_class.T, axis=0, return_inverse=True)  # (K, 2), (S,)
        self._pair_class = np.tile(np.asarray(pair_class, dtype=np.int64).reshape(-1), 2)  # (2S,)
        self._following = np.concatenate([self.next, self.next + n_states])
        self._eligible = np.zeros(2 * n_states, dtype=bool)
        self._eligible[[self.FREE, self.FREE + n_states]] = True

    def move_table(self, free_moves: IntArray) -> IntArray:
        """The flat move table of :meth:`run` for the free moves ``moves[n, p + 1, z]``, (2, P
        + 1, Z): a block ``[c, n, p + 1, z]`` per pair class c, of the free or macro moves."""
        Z = free_moves.shape[2]
        macro = np.broadcast_to(self._macro_moves[:, :, :, None], (*self._macro_moves.shape, Z))  # [a, n, p + 1, z]
        by_class = np.concatenate([free_moves[None], macro])  # [1 + a or 0, n, p + 1, z]
        return by_class[self._classes, np.arange(2)[None, :]].reshape(-1)

    def states(self, worlds: PairWorlds, *, interacts: bool) -> IntArray | None:
        """``state[b]``, (B,): each world's state, or None if some world is in no state of
        the machine (one the batch stepper would not reach)."""
        k, c = worlds.macro_step, worlds.cooldown[:, 0]
        if k.shape[1] != 2:
            return None
        running = k[:, 0] >= 0
        both = (worlds.poses >= 0).all(axis=1)
        cd = int(self.rule.cooldown)
        if (k[:, 1] != k[:, 0]).any() or (c < 0).any() or (c > cd).any() or (c[running | ~both] > 0).any():
            return None
        if (running & ~both).any():
            return None
        state = np.where(both & interacts, self.FREE, self.NEVER)
        state = np.where(c > 0, 1 + c, state)
        if running.any():
            idx = np.flatnonzero(running)
            strat, length, partner = worlds.macro_strategy[idx], worlds.macro_length[idx], worlds.partner[idx]
            if (partner[:, 0] != 1).any() or (partner[:, 1] != 0).any() or (length[:, 0] != length[:, 1]).any():
                return None
            match = (strat[:, None, :] == self.profile_idx[None]).all(axis=2) & (
                length[:, :1] == self.profile_len[None]
            )  # (W, E): the profiles each running macro is
            if not match.any(axis=1).all() or (k[idx, 0] >= length[:, 0]).any():
                return None
            state[idx] = self.start[np.argmax(match, axis=1)] + k[idx, 0]
        return np.asarray(state, dtype=np.int64)

    def run(
        self,
        worlds: PairWorlds,
        state: IntArray,
        free_moves: IntArray,
        bins: IntArray,
        traj: IntArray,
        *,
        interacts: bool,
        table: IntArray | None = None,
    ) -> None:
        """Step the worlds ``len(bins)`` steps and leave them after the last one.

        Args:
            state: ``state[b]``, (B,) from :meth:`states`.
            free_moves: ``moves[n, p + 1, z]``, (2, P + 1, Z): patroller n's pose after a
                free step from pose p with a uniform in bin z (row 0: the inactive -1).
            bins: ``z[i, n, b]``, (steps, 2, B): the bin of world b's draw at step i.
            traj: ``traj[i, n, b]``, (steps + 1, 2, B): filled from index 1 with the poses.
            table: :meth:`move_table` of ``free_moves``, if already built.
        """
        P, Z = self._n_poses, free_moves.shape[2]
        S = len(self.next)
        moves = self.move_table(free_moves) if table is None else table
        shift = self._pair_class * (2 * (P + 1) * Z)  # (2S,): the state's block of the table
        following, eligible = self._following, self._eligible
        start = self.start[worlds.profile] + S  # (B,) the state each world's trigger enters
        zbase = bins + ((np.arange(2) * (P + 1) + 1) * Z)[None, :, None]  # (steps, 2, B): index less pose Z and block
        state = state.copy()
        cur = traj[0]
        out = [cur]
        watch = interacts and bool((state != self.NEVER).any())
        pairs = self._pairs
        for i in range(bins.shape[0]):
            if watch:
                # every world is looked up; an inactive patroller's -1 reads some entry, but
                # its world is NEVER, never eligible
                hit = pairs[cur[0] * P + cur[1]] if pairs is not None else self.rule.triggers(cur[0], cur[1])
                hit &= eligible[state]
                np.copyto(state, start, where=hit)
            index = cur * Z
            index += zbase[i]
            index += shift[state]
            cur = moves[index]
            out.append(cur)
            state = following[state]
        traj[1:] = out[1:]
        worlds.poses = np.ascontiguousarray(cur.T)
        triggered = state >= S
        state = state % S
        running = self.macro_k[state] >= 0
        worlds.macro_step[:] = np.where(running, self.macro_k[state], -1)[:, None]
        worlds.partner[:] = np.where(running[:, None], np.array([1, 0]), -1)
        worlds.cooldown[:, 0] = self.cool[state]
        prof = worlds.profile[triggered]
        worlds.macro_strategy[triggered] = self.profile_idx[prof]
        worlds.macro_length[triggered] = self.profile_len[prof, None]
