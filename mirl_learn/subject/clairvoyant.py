"""The bound on any subject: an episode's realised future and the exact search for an undetected route in it.

What happens in an episode apart from L's choices does not depend on L.
:class:`~mirl_env.world.PatrolWorld` draws, at each step, one uniform per patroller not
running an interaction macro and then exactly one for the subject, whatever L does; the
patrollers follow their true policies and only meet each other, never L. So the
patrollers' trajectories and the uniform that turns each of L's intended actions into the
executed one are fixed by the episode's seed. :func:`realised_future` records them by
replaying the episode through the world's own stepper (L holding still), and
:func:`undetected_route` searches (L's pose, t) against them:

    R[t0] = {pose0},   R[t+1] = {next_pose[s, exec[t, a]] : s in R[t], a in A} minus W[t+1]

where ``exec[t, a] = subject_sampler(a, u[t])`` is what L's intended ``a`` executes as at
step t and ``W[t]`` the poses whose cell a patroller at its time-t pose detects
(``model.detects``). The first t at which ``R[t]`` holds a goal pose is the earliest
undetected arrival; detection is checked before the goal, as the world does, and no later
than ``max_steps``. The route is read backwards from the goal pose of lowest id, taking at
each step the predecessor of lowest action, then lowest pose (the tie rule). Like the
world, the search does not check detection at t = 0 (``PatrolWorld.reset`` does not).

The ``clairvoyant`` method (:class:`mirl_learn.subject.methods.Clairvoyant`) is handed the future
(:meth:`mirl_learn.subject.policy.SubjectPolicy.foresee`) and follows the route; every trial also
records whether its episode admits one at all (``TrialResult.bound``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mirl_env.constants import Action
from mirl_env.world import PatrolWorld, WorldModel

__all__ = ["EpisodeFuture", "Route", "realised_future", "route_after_waiting", "undetected_route", "watched_poses"]


@dataclass(frozen=True, eq=False)
class EpisodeFuture:
    """What an episode does whatever L does.

    Attributes:
        seed: the episode's seed (:func:`mirl_env.rollout.run_episode`'s).
        patrollers: ``poses[t, n]``, (T + 1, N) int64: patroller ``n``'s pose at time ``t``.
        subject_uniforms: ``u[t]``, (T,) float64: the uniform that turns L's intended
            action at step ``t`` (from time ``t`` to ``t + 1``) into the executed one.
    """

    seed: int
    patrollers: npt.NDArray[np.int64]
    subject_uniforms: npt.NDArray[np.float64]

    @property
    def max_steps(self) -> int:
        """T, the episode limit the future covers."""
        return len(self.subject_uniforms)

    def executed(self, model: WorldModel) -> npt.NDArray[np.int64]:
        """``exec[t, a]``, (T, A): the action L's intended ``a`` executes as at step ``t``."""
        A = model.subject.n_actions
        intended = np.broadcast_to(np.arange(A), (self.max_steps, A))
        u = np.broadcast_to(self.subject_uniforms[:, None], (self.max_steps, A))
        return model.subject_sampler.sample(intended, u)


@dataclass(frozen=True)
class Route:
    """An undetected route of L to a goal in a realised future.

    Attributes:
        t0: the time it starts.
        actions: L's intended action at ``t0 + k``, (K,).
        poses: L's pose at ``t0 + k``, (K + 1,); the last is on a goal cell.
    """

    t0: int
    actions: tuple[int, ...]
    poses: tuple[int, ...]

    @property
    def arrival(self) -> int:
        """The time L reaches the goal."""
        return self.t0 + len(self.actions)


def realised_future(model: WorldModel, episode_seed: int, max_steps: int | None = None) -> EpisodeFuture:
    """The future of the episode seeded by ``episode_seed``, over ``max_steps`` steps (default
    the config's), replayed through :class:`~mirl_env.world.PatrolWorld` with L holding still.

    Each step reports the uniform that decided L's executed action
    (``StepResult.subject_uniform``); those do not depend on what L intends, nor do the
    patrollers' moves, so one replay gives the whole future.
    """
    T = model.config.max_steps if max_steps is None else int(max_steps)
    world = PatrolWorld(model)
    world.reset(np.random.default_rng(int(episode_seed)))  # as mirl_env.rollout.run_episode seeds it
    poses = [list(world.patrollers)]
    subject_uniforms: list[float] = []
    for _ in range(T):
        result = world.step(None, int(Action.STOP))
        subject_uniforms.append(result.subject_uniform)
        poses.append(list(world.patrollers))
    patrollers = np.array(poses, dtype=np.int64).reshape(T + 1, world.n)
    uniforms = np.array(subject_uniforms, dtype=np.float64)
    for arr in (patrollers, uniforms):
        arr.setflags(write=False)
    return EpisodeFuture(seed=int(episode_seed), patrollers=patrollers, subject_uniforms=uniforms)


def watched_poses(model: WorldModel, future: EpisodeFuture) -> npt.NDArray[np.bool_]:
    """``W[t, s]``, (T + 1, Ps): whether a patroller at its time-``t`` pose detects L at pose ``s``."""
    T1, N = future.patrollers.shape
    rows = model.detects[future.patrollers.reshape(-1)]  # (T+1) N rows of detects[p, cs]
    cells = rows.toarray().astype(bool).reshape(T1, N, -1).any(axis=1)  # (T+1, Cs)
    return cells[:, model.subject.pose_cell]


def undetected_route(model: WorldModel, future: EpisodeFuture, *, pose: int | None = None, t0: int = 0) -> Route | None:
    """The earliest-arriving undetected route from ``pose`` (default L's start) at time ``t0``
    to a goal within the future's limit, or None if there is none (the module's search and
    tie rule). Cost: O(T x Ps x A) over numpy arrays."""
    start = model.subject_start if pose is None else int(pose)
    T = future.max_steps
    if not 0 <= t0 <= T:
        raise ValueError(f"t0 must lie in [0, {T}], the future's limit; got {t0}")
    nxt = model.subject.next_pose  # (Ps, A)
    Ps = nxt.shape[0]
    executed = future.executed(model)  # (T, A)
    safe = ~watched_poses(model, future)  # (T+1, Ps)
    goal = np.zeros(Ps, dtype=bool)
    goal[np.isin(model.subject.pose_cell, list(model.goal_cells))] = True
    reach = np.zeros((T + 1, Ps), dtype=bool)  # R[t, s]
    reach[t0, start] = True
    for t in range(t0, T):
        here = np.flatnonzero(reach[t])
        if here.size == 0:
            return None
        reach[t + 1, nxt[here][:, executed[t]].reshape(-1)] = True
        reach[t + 1] &= safe[t + 1]
        hits = np.flatnonzero(reach[t + 1] & goal)
        if hits.size:
            return _backtrack(nxt, executed, reach, t0, t + 1, int(hits[0]))
    return None


def route_after_waiting(model: WorldModel, future: EpisodeFuture, wait: int) -> Route | None:
    """The earliest-arriving undetected route of an L that first holds still at its start for
    ``wait`` steps, as every observing method does (STOP never fails, so it is still at its
    start pose at t = ``wait``): None if a patroller detects that pose at some t in
    1..``wait`` (L would not survive the wait) or if no route from there reaches a goal
    within the future's limit. ``wait`` 0 is :func:`undetected_route` from t = 0. Its
    ``arrival`` is on the episode's clock, the wait included, as L's arrival is."""
    if wait < 0:
        raise ValueError(f"wait must be at least 0, got {wait}")
    if wait > future.max_steps:
        return None
    if wait and watched_poses(model, future)[1 : wait + 1, model.subject_start].any():
        return None
    return undetected_route(model, future, t0=wait)


def _backtrack(
    nxt: npt.NDArray[np.int64],
    executed: npt.NDArray[np.int64],
    reach: npt.NDArray[np.bool_],
    t0: int,
    arrival: int,
    goal_pose: int,
) -> Route:
    """The route to ``goal_pose`` at ``arrival``: at each step back, the predecessor in
    ``R[t]`` of lowest action, then lowest pose."""
    poses = [goal_pose]
    actions: list[int] = []
    for t in range(arrival - 1, t0 - 1, -1):
        here = np.flatnonzero(reach[t])
        a, k = np.nonzero((nxt[here][:, executed[t]] == poses[-1]).T)  # (A, m): action-major
        actions.append(int(a[0]))
        poses.append(int(here[k[0]]))
    return Route(t0=t0, actions=tuple(reversed(actions)), poses=tuple(reversed(poses)))
