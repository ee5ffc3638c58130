"""Batch Monte Carlo projection of the patrollers: conditioning and occupancy over the batch stepper.

Thousands of joint rollouts step at once through :class:`mirl_env.batch.BatchPatrol`, the
world's own rules (``next_pose``, the interaction rule) vectorised over rollouts, with L's
*model* of the patrollers' noise (the world's own by default) and the policies L learned.
Each rollout may follow a different equilibrium profile, drawn from given weights (how
mIRL*+Interaction mixes its candidate equilibria).

Each patroller starts from a known pose at a known time (its last, or first, sighting) or,
if it was never seen, uniformly over the hallway poses; before its start time it does not
move or interact. Rollouts can be *conditioned* on what L did not see: after the last
sightings L saw no patroller on its visible cells, so a rollout that puts one there is
replaced, at that step, by a copy of a consistent rollout (a particle filter's resampling,
which keeps all B rollouts useful).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from mirl_env.batch import BatchPatrol
from mirl_env.world import WorldModel

if TYPE_CHECKING:
    from mirl_learn.learners.learned import Learned
    from mirl_learn.learners.observations import Observations

__all__ = ["Rollouts", "Tracker", "occupancy", "simulate", "visit_counts"]


@dataclass(frozen=True)
class Rollouts:
    """Simulated joint trajectories.

    Attributes:
        poses: ``poses[b, i, n]``, (B, steps + 1, N): pose of patroller n at time ``t0 + i``
            in rollout b; -1 before the patroller's start time.
        weights: ``w[b]``, (B,), summing to one (uniform: conditioning resamples).
        t0: time of index 0.
        interacting: ``interacting[b, i, n]``, (B, steps, N) bool: whether patroller n ran an
            interaction macro on the step from ``t0 + i`` to ``t0 + i + 1``.
        executed: ``executed[b, i, n]``, (B, steps, N): the action patroller n executed on
            that step (-1 while inactive).
        consistent: False when, at some step, conditioning found no consistent rollout
            (they were then kept as they were).
    """

    poses: npt.NDArray[np.int64]
    weights: npt.NDArray[np.float64]
    t0: int
    interacting: npt.NDArray[np.bool_]
    executed: npt.NDArray[np.int64]
    consistent: bool = True


class Tracker:
    """L's belief about the patrollers now: ``B`` particles, each a world of a
    :class:`~mirl_env.batch.BatchPatrol` (poses and interaction state), stepped by L's model
    (the learned policies, the model noise, the candidate equilibria) and conditioned on
    what L sees. :func:`simulate` runs one from the last sightings; the reacting subject
    keeps one alive and advances it one step per time step (:meth:`step`, :meth:`observe`),
    forecasting from it at every decision (:meth:`forecast`).

    Array axes: ``B`` particles, ``N`` patrollers, ``P`` patroller poses, ``C`` patroller cells.

    Args:
        policies: ``pi[n, p]``, (N, P) intended action of each patroller in each pose.
        n_particles: B.
        rng: the only source of randomness.
        starts: per patroller ``(pose, time)`` or None (uniform over hallway poses at ``t0``);
            a patroller is inactive (pose -1) before its start time.
        t0: the time of the initial state (default: the earliest start time, or 0).
        equilibria, equilibrium_weights, interactions, rollout_equilibria: as in :func:`simulate`.
    """

    def __init__(
        self,
        model: WorldModel,
        policies: npt.ArrayLike,
        *,
        n_particles: int,
        rng: np.random.Generator,
        starts: Sequence[tuple[int, int] | None] | None = None,
        t0: int | None = None,
        equilibria: Sequence[tuple[str, str]] | None = None,
        equilibrium_weights: npt.ArrayLike | None = None,
        interactions: bool = True,
        rollout_equilibria: npt.ArrayLike | None = None,
    ):
        pi = np.asarray(policies, dtype=np.int64)
        P = model.patroller.n_poses
        if pi.ndim != 2 or pi.shape[1] != P:
            raise ValueError(f"policies have shape {pi.shape}; expected (N, P) with P={P}")
        N = pi.shape[0]
        if n_particles < 1:
            raise ValueError(f"need n_rollouts >= 1, got {n_particles}")
        starts = list(starts) if starts is not None else [None] * N
        if len(starts) != N:
            raise ValueError(f"starts has {len(starts)} entries for {N} patrollers")
        start_times = [s[1] for s in starts if s is not None]
        t0 = (min(start_times) if start_times else 0) if t0 is None else t0
        B = n_particles
        profiles = list(equilibria) if equilibria is not None else [tuple(model.config.interaction.equilibrium)]
        if equilibrium_weights is None:
            ew = np.full(len(profiles), 1.0 / len(profiles))
        else:
            ew = np.asarray(equilibrium_weights, dtype=np.float64)
            if ew.shape != (len(profiles),) or (ew < 0).any() or ew.sum() <= 0:
                raise ValueError(
                    f"equilibrium_weights must be {len(profiles)} non-negative numbers with a positive sum"
                )
            ew = ew / ew.sum()
        if rollout_equilibria is None:
            eq = rng.choice(len(profiles), size=B, p=ew)  # (B,) each particle's profile
        else:
            eq = np.asarray(rollout_equilibria, dtype=np.int64)
            if eq.shape != (B,) or eq.min() < 0 or eq.max() >= len(profiles):
                raise ValueError(f"rollout_equilibria must be {B} indices into the {len(profiles)} candidates")
        self.model = model
        self.rng = rng
        self.batch = BatchPatrol(
            model, B, profiles=profiles, interactions=interactions, n_patrollers=N, sampler=model.model_sampler
        )
        self.batch.profile[:] = eq
        self._starts = starts
        self.begin = np.empty(N, dtype=np.int64)  # (N,) each patroller's start time
        for n, s in enumerate(starts):
            self.begin[n] = t0 if s is None else s[1]
            if self.begin[n] < t0:
                raise ValueError(f"patroller {n} starts at time {self.begin[n]}, before t0={t0}")
        self.t = int(t0)
        self.consistent = True
        self.set_policies(pi)
        for n in range(N):
            if self.begin[n] == t0:
                self._activate(n)

    @property
    def poses(self) -> npt.NDArray[np.int64]:
        """``poses[b, n]``, (B, N): each particle's patroller poses at :attr:`t` (-1 inactive)."""
        return self.batch.poses

    @property
    def n_particles(self) -> int:
        return self.batch.n_worlds

    def set_policies(self, policies: npt.ArrayLike) -> None:
        """Step on with new policies ``pi[n, p]``, (N, P) (e.g. after a refit)."""
        pi = np.asarray(policies, dtype=np.int64)
        if pi.shape != (self.batch.n_patrollers, self.model.patroller.n_poses):
            raise ValueError(
                f"policies have shape {pi.shape}; expected {(self.batch.n_patrollers, self.model.patroller.n_poses)}"
            )
        self._pi_flat = pi.ravel()
        self._offsets = np.arange(pi.shape[0])[None, :] * pi.shape[1]

    @classmethod
    def from_sightings(
        cls,
        model: WorldModel,
        learned: Learned,
        obs: Observations,
        *,
        n_particles: int,
        rng: np.random.Generator,
        now: int,
    ) -> Tracker:
        """L's filter of the patrollers under a learned model, as the planner sets it up:
        each patroller from its last sighting in ``obs`` (uniform if never seen), the learned
        equilibria overlaid, starting at the earliest last sighting (``now`` if none); run it
        with ``condition_until=now`` to condition it on what L did not see until now."""
        starts = [obs.last_seen(n) for n in range(obs.n_patrollers)]
        begin = min([st[1] for st in starts if st is not None], default=now)
        return cls(
            model,
            learned.policies,
            n_particles=n_particles,
            rng=rng,
            starts=starts,
            t0=begin,
            equilibria=learned.equilibria or None,
            equilibrium_weights=learned.equilibrium_weights if len(learned.equilibria) else None,
            interactions=learned.interactions,
        )

    def _activate(self, n: int) -> None:
        s = self._starts[n]
        uniform = self.model.patrol_start_poses
        B = self.n_particles
        self.batch.poses[:, n] = uniform[self.rng.integers(0, len(uniform), size=B)] if s is None else int(s[0])

    def _intended(self, batch: BatchPatrol) -> npt.NDArray[np.int64]:
        return self._pi_flat[np.maximum(batch.poses, 0) + self._offsets]  # (B, N)

    def step(self, uniforms: npt.ArrayLike | None = None) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.bool_]]:
        """Advance every particle from :attr:`t` to ``t + 1`` (``uniforms``: (B, N), else drawn);
        patrollers whose start time is then reached are placed. Returns ``executed[b, n]``
        and ``interacting[b, n]`` (B, N) of :meth:`BatchPatrol.step`."""
        B, N = self.batch.poses.shape
        u = self.rng.random((B, N)) if uniforms is None else uniforms
        out = self.batch.step(self._intended(self.batch), u)
        self.t += 1
        for n in range(N):
            if self.begin[n] == self.t:
                self._activate(n)
        return out

    def observe(
        self, watched_cells: npt.ArrayLike, seen: npt.ArrayLike | None = None
    ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]] | None:
        """Condition the particles on what L saw at :attr:`t`.

        Patroller ``n`` seen in pose ``seen[n] >= 0`` is placed there in every particle; a
        particle that puts any other started patroller on ``watched_cells`` ((C,) bool, the
        cells L watched) contradicts L seeing nobody there and is replaced by a copy of a
        consistent one (resampling keeps B particles). A patroller does not count on the step
        it starts (it starts where it was seen).

        Returns ``(dst, src)``, the particles overwritten and their sources (for a caller
        that keeps per-particle records), or None if none was; when no particle is
        consistent they are all kept and :attr:`consistent` turns False.
        """
        watched = np.asarray(watched_cells, dtype=bool)
        if watched.shape != (self.model.patroller.n_cells,):
            raise ValueError(f"watched_cells has shape {watched.shape}; expected ({self.model.patroller.n_cells},)")
        cur = self.batch.poses
        started = (self.begin < self.t)[None, :] & (cur >= 0)
        if seen is not None:
            where = np.asarray(seen, dtype=np.int64)
            if where.shape != (cur.shape[1],):
                raise ValueError(f"seen has shape {where.shape}; expected ({cur.shape[1]},)")
            for n in np.flatnonzero(where >= 0):
                cur[:, n] = where[n]
            started &= (where < 0)[None, :]
        bad = (watched[self.model.patroller.pose_cell[np.maximum(cur, 0)]] & started).any(axis=1)
        if not bad.any():
            return None
        good = np.flatnonzero(~bad)
        if not len(good):
            self.consistent = False
            return None
        src = good[self.rng.integers(0, len(good), size=int(bad.sum()))]
        dst = np.flatnonzero(bad)
        self.batch.copy_worlds(dst, src)
        return dst, src

    def run(
        self, steps: int, *, watched_cells: npt.ArrayLike | None = None, condition_until: int | None = None
    ) -> Rollouts:
        """Step ``steps`` steps from :attr:`t`, recording every particle's trajectory; with
        ``watched_cells`` ((C,) bool) and ``condition_until``, condition on L having seen no
        patroller there at each time up to ``condition_until`` (:meth:`observe`). The
        tracker is left at ``t + steps``, to go on filtering from there."""
        if steps < 0:
            raise ValueError(f"need steps >= 0, got {steps}")
        B, N = self.poses.shape
        first = self.t
        poses = np.full((B, steps + 1, N), -1, dtype=np.int64)
        inter = np.zeros((B, steps, N), dtype=bool)
        exe = np.full((B, steps, N), -1, dtype=np.int64)
        poses[:, 0] = self.poses
        watched = None
        until = -1 if condition_until is None else int(condition_until)
        if watched_cells is not None and condition_until is not None:
            watched = np.asarray(watched_cells, dtype=bool)
            if watched.shape != (self.model.patroller.n_cells,):
                raise ValueError(f"watched_cells has shape {watched.shape}; expected ({self.model.patroller.n_cells},)")
        uniforms = self.rng.random((steps, B, N))
        for i in range(steps):
            exe[:, i], inter[:, i] = self.step(uniforms[i])
            poses[:, i + 1] = self.poses
            if watched is not None and self.t <= until:
                moved = self.observe(watched)
                if moved is not None:
                    dst, src = moved
                    for arr in (poses, inter, exe):
                        arr[dst] = arr[src]
        weights = np.full(B, 1.0 / B)
        return Rollouts(
            poses=poses, weights=weights, t0=first, interacting=inter, executed=exe, consistent=self.consistent
        )

    def forecast(self, steps: int) -> npt.NDArray[np.int64]:
        """``poses[b, i, n]``, (B, steps + 1, N): the particles stepped ``steps`` steps on from
        :attr:`t` by L's model, with no further conditioning (index 0 is now). The
        tracker itself does not move."""
        batch = self.batch.copy()
        B, N = batch.poses.shape
        return batch.advance(self._pi_flat.reshape(N, -1), self.rng.random((steps, B, N)))


def simulate(
    model: WorldModel,
    policies: npt.ArrayLike,
    *,
    steps: int,
    n_rollouts: int,
    rng: np.random.Generator,
    starts: Sequence[tuple[int, int] | None] | None = None,
    t0: int | None = None,
    equilibria: Sequence[tuple[str, str]] | None = None,
    equilibrium_weights: npt.ArrayLike | None = None,
    interactions: bool = True,
    watched_cells: npt.ArrayLike | None = None,
    condition_until: int | None = None,
    rollout_equilibria: npt.ArrayLike | None = None,
) -> Rollouts:
    """Project the patrollers forward: a :class:`Tracker` from ``starts``, run ``steps`` steps
    (:meth:`Tracker.run`).

    Args:
        policies: ``pi[n, p]``, (N, P) intended action of each patroller in each pose.
        steps: number of steps to simulate from ``t0``.
        n_rollouts: B.
        rng: the only source of randomness.
        starts: per patroller ``(pose, time)`` or None (uniform over hallway poses at ``t0``).
        t0: first time index (default: the earliest start time, or 0).
        equilibria: candidate profiles (strategy names, first patroller first); default the
            config's true equilibrium.
        equilibrium_weights: probability of each candidate; each rollout draws one.
        interactions: whether facing patrollers interact at all.
        rollout_equilibria: ``eq[b]``, (B,): the candidate each rollout follows, instead
            of drawing them from ``equilibrium_weights`` (e.g. equal blocks per candidate).
        watched_cells: ``seen[c]``, (C,) bool over patroller cells: the cells L watches.
            With ``condition_until``, rollouts are conditioned on L having seen no patroller
            there after each patroller's start time, up to ``condition_until``.
    """
    if steps < 0 or n_rollouts < 1:
        raise ValueError(f"need steps >= 0 and n_rollouts >= 1, got {steps} and {n_rollouts}")
    tracker = Tracker(
        model,
        policies,
        n_particles=n_rollouts,
        rng=rng,
        starts=starts,
        t0=t0,
        equilibria=equilibria,
        equilibrium_weights=equilibrium_weights,
        interactions=interactions,
        rollout_equilibria=rollout_equilibria,
    )
    return tracker.run(steps, watched_cells=watched_cells, condition_until=condition_until)


def occupancy(rollouts: Rollouts | npt.NDArray[np.int64], n_poses: int) -> npt.NDArray[np.float64]:
    """``occ[i, n, p]``, (steps + 1, N, P): weighted probability that patroller n is in pose p
    at time ``t0 + i`` (rows of an inactive patroller sum to less than one). ``rollouts`` may
    also be a bare ``poses[b, i, n]`` array (e.g. a :meth:`Tracker.forecast`), weighted alike."""
    poses = rollouts.poses if isinstance(rollouts, Rollouts) else np.asarray(rollouts, dtype=np.int64)
    B, T1, N = poses.shape
    weights = rollouts.weights if isinstance(rollouts, Rollouts) else np.full(B, 1.0 / B)
    flat = poses.reshape(B, -1)
    valid = flat >= 0
    slot = np.broadcast_to(np.arange(T1 * N), flat.shape)
    index = slot[valid] * n_poses + flat[valid]
    w = np.broadcast_to(weights[:, None], flat.shape)[valid]
    counts = np.bincount(index, weights=w, minlength=T1 * N * n_poses).astype(np.float64)
    return np.minimum(counts, 1.0).reshape(T1, N, n_poses)  # sums of weights may round past 1


def visit_counts(rollouts: Rollouts, n_poses: int, *, from_index: int = 0) -> npt.NDArray[np.float64]:
    """``mu[n, p]``, (N, P): expected number of visits of patroller n to pose p from index
    ``from_index`` to the end (the empirical state-visitation frequency of Eq. 10)."""
    return occupancy(rollouts, n_poses)[from_index:].sum(axis=0)
