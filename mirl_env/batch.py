"""The batch stepper: the patrollers of B worlds, stepped at once by the world's rules.

:class:`BatchPatrol` is the vectorised twin of :class:`mirl_env.world.PatrolWorld`'s
patroller step. It reads the same compiled tables (``next_pose``, the
:class:`~mirl_env.interaction.InteractionRule`, the :class:`~mirl_env.model.NoiseSampler`),
and given the same uniforms it produces the same trajectories, world by world (a parity
test holds it to that over thousands of steps with interactions). Projections (B rollouts
of what the patrollers may do), the native vector env and anything else that needs many
worlds at once step through it.

Each world may follow its own equilibrium profile (an index into ``profiles``), which is
how a learner mixes candidate equilibria. A patroller with pose -1 is *inactive*: it
neither moves nor interacts (a projection activates patrollers at their first sighting).

The step, as in the scalar world: pairs of free, active patrollers (in order (0, 1), (0, 2),
..., (1, 2), ...) that face each other within range and are out of cooldown start the
world's profile; running macros override the intended actions, everyone else's executed
action is drawn from its uniform; a macro ends after its profile's length and the pair
then sits out ``cooldown`` steps; all move through ``next_pose``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import cast

import numpy as np
import numpy.typing as npt

from mirl_env.model import NoiseSampler
from mirl_env.pairstate import PairMachine
from mirl_env.world import WorldModel

__all__ = ["BatchPatrol"]

IntArray = npt.NDArray[np.int64]


class BatchPatrol:
    """The patrollers of ``n_worlds`` worlds and their interaction state.

    Array axes: ``B`` worlds, ``N`` patrollers, ``E`` equilibrium profiles.

    Attributes:
        poses: ``poses[b, n]``, (B, N): patroller n's pose in world b, -1 while inactive.
        profile: ``profile[b]``, (B,): the index into ``profiles`` world b interacts by.
        macro_step: ``k[b, n]``, (B, N): the next step of a running macro, -1 when free.
        macro_strategy: ``s[b, n]``, (B, N): the strategy of the running macro.
        macro_length: ``len[b, n]``, (B, N): steps of the running interaction.
        partner: ``partner[b, n]``, (B, N): the other patroller of the interaction, -1.
        cooldown: ``cool[b, k]``, (B, pairs): steps the k-th pair (in :attr:`pairs`) still
            sits out.

    Args:
        model: the compiled world.
        n_worlds: B.
        profiles: candidate profiles (strategy names, first patroller first); default the
            config's true equilibrium.
        interactions: False turns interactions off (whatever the config says).
        n_patrollers: N (default: the config's patrollers).
        sampler: how uniforms become executed actions; default the world's execution noise
            (``model.execution_sampler``); L's projections pass ``model.model_sampler``.
    """

    #: The per-world state arrays (what a copy or a resampling carries over).
    _STATE = ("poses", "profile", "macro_step", "macro_strategy", "macro_length", "partner", "cooldown")

    def __init__(
        self,
        model: WorldModel,
        n_worlds: int,
        *,
        profiles: Sequence[Sequence[str]] | None = None,
        interactions: bool = True,
        n_patrollers: int | None = None,
        sampler: NoiseSampler | None = None,
    ):
        if n_worlds < 1:
            raise ValueError(f"n_worlds must be at least 1, got {n_worlds}")
        self.model = model
        rule = model.interaction
        self.rule = rule
        N = len(model.agents) if n_patrollers is None else n_patrollers
        B = n_worlds
        self.profiles = [tuple(p) for p in (profiles or [model.config.interaction.equilibrium])]
        self._profile_idx = rule.profile_indices(self.profiles)  # (E, 2)
        self._profile_len = rule.profile_lengths(self.profiles)  # (E,)
        self.interacts = interactions and rule.enabled and N >= 2
        self.pairs = [(i, j) for i in range(N) for j in range(i + 1, N)]
        self.poses: IntArray = np.full((B, N), -1, dtype=np.int64)
        self.profile: IntArray = np.zeros(B, dtype=np.int64)
        self.macro_step: IntArray = np.full((B, N), -1, dtype=np.int64)
        self.macro_strategy: IntArray = np.zeros((B, N), dtype=np.int64)
        self.macro_length: IntArray = np.zeros((B, N), dtype=np.int64)
        self.partner: IntArray = np.full((B, N), -1, dtype=np.int64)
        self.cooldown: IntArray = np.zeros((B, len(self.pairs)), dtype=np.int64)
        self._sampler = model.execution_sampler if sampler is None else sampler
        # flat views of the compiled tables, for one-gather lookups in the step
        self._n_actions = int(model.patroller.next_pose.shape[1])
        self._next_flat: IntArray = model.patroller.next_pose.reshape(-1)  # [p * A + e]
        self._macro_width = int(rule.macro_table.shape[1])
        self._macro_flat: IntArray = rule.macro_table.reshape(-1)  # [s * L + k]
        self._compiled: dict[str, object] = {}  # tables built on first use; a copy shares them

    @property
    def n_worlds(self) -> int:
        return int(self.poses.shape[0])

    @property
    def n_patrollers(self) -> int:
        return int(self.poses.shape[1])

    def reset(self, worlds: npt.ArrayLike | None = None) -> None:
        """Clear the interaction state of ``worlds`` (default all); poses are the caller's."""
        w = slice(None) if worlds is None else np.asarray(worlds)
        self.macro_step[w] = -1
        self.macro_strategy[w] = 0
        self.macro_length[w] = 0
        self.partner[w] = -1
        self.cooldown[w] = 0

    def _trigger(self, active: npt.NDArray[np.bool_]) -> None:
        k, s = self.macro_step, self.poses
        for c, (a, b) in enumerate(self.pairs):
            ok = active[:, a] & active[:, b] & (k[:, a] < 0) & (k[:, b] < 0) & (self.cooldown[:, c] == 0)
            if not ok.any():
                continue
            idx = np.flatnonzero(ok)
            hit = idx[self.rule.triggers(s[idx, a], s[idx, b])]
            if len(hit):
                prof = self.profile[hit]
                k[hit, a] = k[hit, b] = 0
                self.macro_strategy[hit, a] = self._profile_idx[prof, 0]
                self.macro_strategy[hit, b] = self._profile_idx[prof, 1]
                self.macro_length[hit, a] = self.macro_length[hit, b] = self._profile_len[prof]
                self.partner[hit, a], self.partner[hit, b] = b, a

    def _end_macros(self, in_macro: npt.NDArray[np.bool_]) -> None:
        """Count the running macros (``in_macro[b, n]``) one step on; those that reach their
        length end, and their pair starts its cooldown."""
        k = self.macro_step
        done = in_macro & (k + 1 >= self.macro_length)
        k += in_macro
        if done.any():
            for c, (a, b) in enumerate(self.pairs):
                ended = done[:, a] & (self.partner[:, a] == b)
                # +1: the count goes down at the end of this very step (as in PatrolWorld)
                self.cooldown[ended, c] = self.rule.cooldown + 1
            k[done] = -1
            self.partner[done] = -1

    def step(self, intended: npt.ArrayLike, uniforms: npt.ArrayLike) -> tuple[IntArray, npt.NDArray[np.bool_]]:
        """Advance every world one step.

        Args:
            intended: ``a[b, n]``, (B, N): each patroller's intended action (ignored while
                it runs a macro or is inactive).
            uniforms: ``u[b, n]``, (B, N) in [0, 1): the draw that turns an intended action
                into the executed one (unused while a macro runs).

        Returns:
            ``executed[b, n]`` (B, N), -1 for inactive patrollers, and ``interacting[b, n]``
            (B, N) bool: whether patroller n ran a macro on this step.
        """
        active = self.poses >= 0
        if self.interacts:
            self._trigger(active)
        executed = self._sampler.sample(np.where(active, intended, 0), uniforms)
        k = self.macro_step
        in_macro = k >= 0
        if in_macro.any():
            macro = self._macro_flat[self.macro_strategy * self._macro_width + np.maximum(k, 0)]
            np.copyto(executed, macro, where=in_macro)
            self._end_macros(in_macro)
        np.subtract(self.cooldown, 1, out=self.cooldown, where=self.cooldown > 0)
        moved = self._next_flat[np.maximum(self.poses, 0) * self._n_actions + executed]
        self.poses = np.where(active, moved, -1)
        return np.where(active, executed, -1), in_macro

    def advance(self, policies: npt.ArrayLike, uniforms: npt.ArrayLike) -> IntArray:
        """Step every world ``steps = len(uniforms)`` times by the stationary ``policies``, as
        that many :meth:`step` calls with ``intended[b, n] = policies[n, poses[b, n]]`` and
        ``uniforms[i]`` would (nobody is placed: an inactive patroller stays inactive).

        The same steps, cheaper: a free patroller's move is one lookup in the table
        ``moves[n, p, z] = next_pose[p, e]``, where ``e`` is the action the sampler executes
        for the intended ``policies[n, p]`` and a uniform in bin ``z`` of the sampler's
        thresholds (the bin decides the outcome for every intended action). With two
        patrollers the interaction state of each world is one state of a small machine
        (:class:`~mirl_env.pairstate.PairMachine`: free, step k of profile e's macro,
        cooling down); otherwise each step runs :meth:`step`'s triggers, macros and
        cooldowns.

        Args:
            policies: ``pi[n, p]``, (N, P) each patroller's intended action in each pose.
            uniforms: ``u[i, b, n]``, (steps, B, N) in [0, 1): step i's draws.

        Returns:
            ``traj[b, i, n]``, (B, steps + 1, N): the poses after i steps (index 0: now;
            -1 inactive), a view of a time-major ``[i, n, b]`` array. The worlds are left
            after the last step.
        """
        pi = np.asarray(policies, dtype=np.int64)
        u = np.asarray(uniforms, dtype=np.float64)
        B, N = self.poses.shape
        P = int(self.model.patroller.next_pose.shape[0])
        if pi.shape != (N, P):
            raise ValueError(f"policies have shape {pi.shape}; expected {(N, P)}")
        if u.ndim != 3 or u.shape[1:] != (B, N):
            raise ValueError(f"uniforms have shape {u.shape}; expected (steps, {B}, {N})")
        free, bins = self._free_moves(pi, u)  # free[n, p + 1, z]; bins[i, n, b]
        traj = np.empty((u.shape[0] + 1, N, B), dtype=np.int64)  # traj[i, n, b]
        traj[0] = self.poses.T
        state = self._pair_machine.states(self, interacts=self.interacts) if N == 2 else None
        if state is None:
            self._advance_each(free, bins, traj)
        else:
            machine = self._pair_machine
            table = self._compiled.get("pair_table")
            if self._compiled.get("pair_table_of") is not free or not isinstance(table, np.ndarray):
                table = machine.move_table(free)
                self._compiled["pair_table_of"], self._compiled["pair_table"] = free, table
            machine.run(self, state, free, bins, traj, interacts=self.interacts, table=table)
        return traj.transpose(2, 0, 1)

    @property
    def _pair_machine(self) -> PairMachine:
        """The compiled :class:`~mirl_env.pairstate.PairMachine`, built once and shared by copies."""
        machine = self._compiled.get("pair_machine")
        if not isinstance(machine, PairMachine):
            machine = PairMachine(self.rule, self._profile_idx, self._profile_len, self.model.patroller.next_pose)
            self._compiled["pair_machine"] = machine
        return machine

    def _advance_each(self, free: IntArray, bins: IntArray, traj: IntArray) -> None:
        """:meth:`advance`'s steps with :meth:`step`'s own interaction bookkeeping."""
        N, P1, Z = free.shape
        moves = free.reshape(-1)
        base = np.arange(N, dtype=np.int64) * P1 * Z + Z  # patroller n's rows, past the -1 row
        active = self.poses >= 0
        for i in range(bins.shape[0]):
            if self.interacts:
                self._trigger(active)
            index = self.poses * Z
            index += bins[i].T
            index += base
            moved = moves[index]
            k = self.macro_step
            in_macro = k >= 0
            if in_macro.any():
                macro = self._macro_flat[self.macro_strategy * self._macro_width + np.maximum(k, 0)]
                np.copyto(moved, self._next_flat[np.maximum(self.poses, 0) * self._n_actions + macro], where=in_macro)
                self._end_macros(in_macro)
            np.subtract(self.cooldown, 1, out=self.cooldown, where=self.cooldown > 0)
            self.poses = moved
            traj[i + 1] = moved.T

    def _free_moves(self, pi: IntArray, u: npt.NDArray[np.float64]) -> tuple[IntArray, IntArray]:
        """:meth:`advance`'s free moves ``moves[n, p + 1, z]``, (N, P + 1, Z) (row 0: the -1 of
        an inactive patroller) and the bins ``z[i, n, b]``, (steps, N, B) of the uniforms."""
        N, P = pi.shape
        sampler = self._sampler
        cuts = np.unique(sampler.thresholds[np.isfinite(sampler.thresholds)])  # (Z - 1,)
        key = pi.tobytes()
        if self._compiled.get("free_moves_of") != key:  # the last policies' table is kept
            Z = len(cuts) + 1
            # bin z holds the uniforms in [cuts[z - 1], cuts[z]); the sampler's outcome index is
            # the number of a row's thresholds at or below u, the same for the whole bin
            low = np.concatenate([[-np.inf], cuts])  # (Z,)
            outcome = (sampler.thresholds[:, None, :] <= low[None, :, None]).sum(axis=2)  # (A, Z)
            executed = sampler.order[pi[:, :, None], outcome[pi]]  # (N, P, Z)
            table = np.full((N, P + 1, Z), -1, dtype=np.int64)
            table[:, 1:] = self.model.patroller.next_pose[np.arange(P)[None, :, None], executed]
            self._compiled["free_moves_of"], self._compiled["free_moves"] = key, table
        moves = cast(IntArray, self._compiled["free_moves"])
        ut = u.transpose(0, 2, 1)
        bins = np.zeros(ut.shape, dtype=np.int64)
        for k, cut in enumerate(cuts):  # the bin: the number of cuts at or below u
            if k == 0:
                np.greater_equal(ut, cut, out=bins)
            else:
                bins += ut >= cut
        return moves, bins

    def copy(self) -> BatchPatrol:
        """An independent copy of every world (poses and interaction state), e.g. to forecast
        from a filter's particles without disturbing them."""
        other = object.__new__(BatchPatrol)
        other.__dict__.update(self.__dict__)
        for name in self._STATE:
            setattr(other, name, getattr(self, name).copy())
        return other

    def copy_worlds(self, dst: npt.ArrayLike, src: npt.ArrayLike) -> None:
        """Overwrite worlds ``dst`` with copies of worlds ``src`` (resampling)."""
        d, s = np.asarray(dst, dtype=np.int64), np.asarray(src, dtype=np.int64)
        for name in self._STATE:
            arr = getattr(self, name)
            arr[d] = arr[s]
