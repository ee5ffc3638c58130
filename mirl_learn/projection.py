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

import numpy as np
import numpy.typing as npt

from mirl_env.batch import BatchPatrol
from mirl_env.world import WorldModel

__all__ = ["Rollouts", "occupancy", "simulate", "visit_counts"]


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
    """Project the patrollers forward.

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
    pi = np.asarray(policies, dtype=np.int64)
    P = model.patroller.n_poses
    if pi.ndim != 2 or pi.shape[1] != P:
        raise ValueError(f"policies have shape {pi.shape}; expected (N, P) with P={P}")
    N = pi.shape[0]
    if steps < 0 or n_rollouts < 1:
        raise ValueError(f"need steps >= 0 and n_rollouts >= 1, got {steps} and {n_rollouts}")
    starts = list(starts) if starts is not None else [None] * N
    if len(starts) != N:
        raise ValueError(f"starts has {len(starts)} entries for {N} patrollers")
    start_times = [s[1] for s in starts if s is not None]
    t0 = (min(start_times) if start_times else 0) if t0 is None else t0
    B = n_rollouts
    profiles = list(equilibria) if equilibria is not None else [tuple(model.config.interaction.equilibrium)]
    if equilibrium_weights is None:
        ew = np.full(len(profiles), 1.0 / len(profiles))
    else:
        ew = np.asarray(equilibrium_weights, dtype=np.float64)
        if ew.shape != (len(profiles),) or (ew < 0).any() or ew.sum() <= 0:
            raise ValueError(f"equilibrium_weights must be {len(profiles)} non-negative numbers with a positive sum")
        ew = ew / ew.sum()
    if rollout_equilibria is None:
        eq = rng.choice(len(profiles), size=B, p=ew)  # (B,) each rollout's profile
    else:
        eq = np.asarray(rollout_equilibria, dtype=np.int64)
        if eq.shape != (B,) or eq.min() < 0 or eq.max() >= len(profiles):
            raise ValueError(f"rollout_equilibria must be {B} indices into the {len(profiles)} candidates")
    batch = BatchPatrol(
        model, B, profiles=profiles, interactions=interactions, n_patrollers=N, sampler=model.model_sampler
    )
    batch.profile[:] = eq

    poses = np.full((B, steps + 1, N), -1, dtype=np.int64)
    inter = np.zeros((B, steps, N), dtype=bool)
    exe = np.full((B, steps, N), -1, dtype=np.int64)
    begin = np.empty(N, dtype=np.int64)
    for n, s in enumerate(starts):
        begin[n] = t0 if s is None else s[1]
        if begin[n] < t0:
            raise ValueError(f"patroller {n} starts at time {begin[n]}, before t0={t0}")
    uniform = model.patrol_start_poses

    def activate(n: int) -> None:
        s = starts[n]
        batch.poses[:, n] = uniform[rng.integers(0, len(uniform), size=B)] if s is None else int(s[0])

    for n in range(N):
        if begin[n] == t0:
            activate(n)
    poses[:, 0] = batch.poses
    seen = None
    consistent = True
    cond_until = -1 if condition_until is None else int(condition_until)
    if watched_cells is not None and condition_until is not None:
        seen = np.asarray(watched_cells, dtype=bool)
        if seen.shape != (model.patroller.n_cells,):
            raise ValueError(f"watched_cells has shape {seen.shape}; expected ({model.patroller.n_cells},)")
    pose_cell = model.patroller.pose_cell
    pi_flat = pi.ravel()
    offsets = np.arange(N)[None, :] * P
    uniforms = rng.random((steps, B, N))
    for i in range(steps):
        t = t0 + i
        intended = pi_flat[np.maximum(batch.poses, 0) + offsets]  # (B, N)
        exe[:, i], inter[:, i] = batch.step(intended, uniforms[i])
        for n in range(N):
            if begin[n] == t + 1:
                activate(n)
        cur = batch.poses
        poses[:, i + 1] = cur
        if seen is not None and t + 1 <= cond_until:
            # L saw no patroller on its visible cells at t + 1: rollouts that put one there
            # are replaced by copies of consistent ones (resampling keeps B particles)
            started = (begin < t + 1)[None, :] & (cur >= 0)
            bad = (seen[pose_cell[np.maximum(cur, 0)]] & started).any(axis=1)
            if bad.any():
                good = np.flatnonzero(~bad)
                if len(good):
                    src = good[rng.integers(0, len(good), size=int(bad.sum()))]
                    dst = np.flatnonzero(bad)
                    for arr in (poses, inter, exe):
                        arr[dst] = arr[src]
                    batch.copy_worlds(dst, src)
                else:
                    consistent = False
    weights = np.full(B, 1.0 / B)
    return Rollouts(poses=poses, weights=weights, t0=t0, interacting=inter, executed=exe, consistent=consistent)


def occupancy(rollouts: Rollouts, n_poses: int) -> npt.NDArray[np.float64]:
    """``occ[i, n, p]``, (steps + 1, N, P): weighted probability that patroller n is in pose p
    at time ``t0 + i`` (rows of an inactive patroller sum to less than one)."""
    B, T1, N = rollouts.poses.shape
    flat = rollouts.poses.reshape(B, -1)
    valid = flat >= 0
    slot = np.broadcast_to(np.arange(T1 * N), flat.shape)
    index = slot[valid] * n_poses + flat[valid]
    w = np.broadcast_to(rollouts.weights[:, None], flat.shape)[valid]
    counts = np.bincount(index, weights=w, minlength=T1 * N * n_poses).astype(np.float64)
    return np.minimum(counts, 1.0).reshape(T1, N, n_poses)  # sums of weights may round past 1


def visit_counts(rollouts: Rollouts, n_poses: int, *, from_index: int = 0) -> npt.NDArray[np.float64]:
    """``mu[n, p]``, (N, P): expected number of visits of patroller n to pose p from index
    ``from_index`` to the end (the empirical state-visitation frequency of Eq. 10)."""
    return occupancy(rollouts, n_poses)[from_index:].sum(axis=0)
