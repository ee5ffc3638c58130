"""The subject's planner: a time-indexed MDP over (pose, t), solved by backward induction.

Paper Sec. 4 and Fig. 4: L's state is its pose (cell, heading) plus a time step ``t``; the
patrollers are part of a dynamic environment whose projected positions say, for every
time step and subject cell, how likely L is to be detected there (``watch[t, c]``, built by
:func:`watch_from_poses` from projected patroller occupancies).

The MDP. From pose ``s`` at time ``t`` (``0 <= t < T``) L intends action ``a``; it executes
as ``e`` with probability ``noise[a, e]`` and L lands in ``s' = next_pose[s, e]`` at time
``t + 1``. There it is caught with probability ``watch[t + 1, cell(s')]`` (reward
``caught_reward``, absorbing); if not caught and ``cell(s')`` is a goal it collects
``goal_reward`` (absorbing); otherwise it goes on. Every action, STOP included, also pays
``step_cost`` (``<= 0``). Time runs out at ``T``: ``V[T] = 0``. Rewards are paid on
landing, so ``watch[0]`` is not used (L is at S, undetected, now) and a pose on a goal
cell is, as a *starting* pose, treated like any other.

The go-time rule. STOP at S is an ordinary action (and L's STOP never fails), so waiting is
part of the plan: ``V[0, S]`` is the best over every start time, and L leaves S at the first
``t`` at which the policy's action there is not STOP. The paper: go only when the start
state's value is positive (:meth:`Plan.should_go`), else keep observing and replan.

Ties. Floating point cannot tell apart routes whose success probabilities differ by less
than ~1e-16 (with 60 steps to go, leaving now or one step later often does), so actions whose
``Q`` is within a tolerance (1e-12 of the reward scale) of the best are tied, and ties are
broken deterministically:

* when the best value is positive, the tied action that ends the episode soonest in
  expectation (goal or detection, under the plan) wins, so L leaves as soon as leaving is no
  worse than waiting and takes the shortest of equally good routes; remaining ties go to
  STOP, then to the lowest action index;
* when the best value is not positive (nothing to gain), STOP wins if it is tied, else the
  lowest action index.

``V`` is the optimal value (the max over actions); ``success`` and ``caught`` evaluate the
chosen policy in the same backward pass, so with ``step_cost = 0``
``V == goal_reward * success + caught_reward * caught`` up to the tie tolerance.
"""

from __future__ import annotations

from collections.abc import Set
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from mirl_env.constants import Action
from mirl_env.model import Motion
from mirl_learn.subject.paths import walk

# the route planner, importable from here as before it had a module of its own
from mirl_learn.subject.routes import RoutePlan, WatchModel, caught_on, dense_detects, plan_routes

__all__ = [
    "Plan",
    "RoutePlan",
    "SubjectModel",
    "WatchModel",
    "caught_on",
    "dense_detects",
    "plan",
    "plan_routes",
    "watch_from_poses",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

_STOP = int(Action.STOP)
#: Relative tolerance under which two action values count as equal.
_TIE_RTOL = 1e-12
#: Absolute tolerance under which two expected episode lengths (in steps) count as equal.
_STEPS_ATOL = 1e-9


class SubjectModel(Protocol):
    """What :func:`plan` reads from a model: a :class:`mirl_env.world.WorldModel`, or any
    object with these attributes (e.g. a ``types.SimpleNamespace`` in tests)."""

    @property
    def subject(self) -> Motion:
        """The subject's motion table (``next_pose[pose, action]``, ``cells[c]``)."""
        ...

    @property
    def goal_cells(self) -> Set[int]:
        """Subject cell ids of the goals."""
        ...

    @property
    def subject_noise(self) -> npt.ArrayLike:
        """``M[a, e]``, (A, A): probability that intended ``a`` executes as ``e``."""
        ...

    @property
    def subject_start(self) -> int:
        """The subject's start pose."""
        ...


@dataclass(frozen=True, eq=False)
class Plan:
    """The solved time-indexed MDP of the subject.

    Axes: ``t`` time index (0 = now, ``T`` the horizon), ``s`` subject pose (``Ps`` poses).

    Attributes:
        V: ``V[t, s]``, (T+1, Ps): optimal value of pose ``s`` at time ``t`` (``V[T] = 0``).
        policy: ``policy[t, s]``, (T, Ps) int: the chosen action (ties: see the module doc).
        success: ``success[t, s]``, (T+1, Ps): probability of reaching a goal undetected by
            ``T`` under ``policy``.
        caught: ``caught[t, s]``, (T+1, Ps): probability of being detected by ``T`` under
            ``policy``.
        start_pose: the pose L plans from (S).
        go_time: the first ``t`` with ``policy[t, start_pose] != STOP`` (when L leaves S),
            or None if it waits through the whole horizon. Meaningful when :meth:`should_go`.
        value: ``V[0, start_pose]``.
        motion: the subject's motion table (for :meth:`path`).
        goal_cells: subject cell ids of the goals (for :meth:`path`).
    """

    V: FloatArray
    policy: IntArray
    success: FloatArray
    caught: FloatArray
    start_pose: int
    go_time: int | None
    value: float
    motion: Motion = field(repr=False)
    goal_cells: frozenset[int] = field(repr=False)

    @property
    def horizon(self) -> int:
        """``T``, the number of decision steps."""
        return int(self.policy.shape[0])

    @property
    def p_success(self) -> float:
        """``success[0, start_pose]``: probability that L reaches a goal undetected."""
        return float(self.success[0, self.start_pose])

    @property
    def p_caught(self) -> float:
        """``caught[0, start_pose]``: probability that L is detected."""
        return float(self.caught[0, self.start_pose])

    def should_go(self) -> bool:
        """The paper's rule: go only when the start state's value is positive."""
        return self.value > 0.0

    def path(self, t0: int | None = None) -> list[tuple[int, int, int]]:
        """The noiseless route, as ``(t, row, col)`` per time step, for drawing.

        Starts at ``start_pose`` at time ``t0`` (default :attr:`go_time`, or 0 if L never
        goes) and follows ``policy`` assuming every intended action happens, until a goal
        cell is reached or time runs out. Turns and waits repeat the cell with the next ``t``.
        """
        T = self.horizon
        if t0 is None:
            t0 = 0 if self.go_time is None else self.go_time
        if not 0 <= t0 <= T:
            raise ValueError(f"t0 must be in [0, T] = [0, {T}] for policy of shape {self.policy.shape}, got {t0}")
        rc = self.motion.pose_rc  # (Ps, 3): row, col, heading
        poses = walk(self.motion, self.policy, self.start_pose, self.goal_cells, t0=t0)
        return [(t0 + k, int(rc[s, 0]), int(rc[s, 1])) for k, s in enumerate(poses)]


def _validate_watch(watch: npt.ArrayLike, n_cells: int) -> FloatArray:
    w = np.asarray(watch, dtype=np.float64)
    if w.ndim != 2 or w.shape[0] < 2 or w.shape[1] != n_cells:
        raise ValueError(f"watch must have shape (T+1, C_subject) = (T+1, {n_cells}) with T >= 1, got shape {w.shape}")
    if not np.isfinite(w).all():
        raise ValueError(f"watch of shape {w.shape} has non-finite entries (NaN or inf)")
    if (w < 0.0).any() or (w > 1.0).any():
        raise ValueError(
            f"watch of shape {w.shape} must hold probabilities in [0, 1], got range [{w.min()}, {w.max()}]"
        )
    return w


def _validate_noise(noise: npt.ArrayLike, n_actions: int) -> FloatArray:
    M = np.asarray(noise, dtype=np.float64)
    if M.shape != (n_actions, n_actions):
        raise ValueError(f"noise must have shape (A, A) = ({n_actions}, {n_actions}), got {M.shape}")
    if not np.isfinite(M).all() or (M < 0.0).any() or not np.allclose(M.sum(axis=1), 1.0, rtol=0.0, atol=1e-9):
        raise ValueError(f"noise of shape {M.shape} must hold finite, non-negative rows summing to 1")
    return M


def _choose(Q: FloatArray, steps_q: FloatArray, tol: float) -> IntArray:
    """``pi[s]``: the chosen action per row of ``Q[s, a]``, (Ps,), by the module's tie rule.

    ``steps_q[s, a]`` is the expected number of steps until the episode ends after ``a``.
    """
    A = Q.shape[1]
    order = np.array([_STOP, *[a for a in range(A) if a != _STOP]])  # STOP first, then by index
    best = Q.max(axis=1)
    tied = (best - tol)[:, None] <= Q
    # nothing to gain: STOP if tied, else the lowest tied index
    idle = order[np.argmax(tied[:, order], axis=1)]
    # something to gain: the tied action that ends soonest, then STOP, then the lowest index
    soonest = np.where(tied, steps_q, np.inf).min(axis=1)
    quick = tied & (steps_q <= (soonest + _STEPS_ATOL)[:, None])
    active = order[np.argmax(quick[:, order], axis=1)]
    return np.where(best > tol, active, idle).astype(np.int64)


def plan(
    model: SubjectModel,
    watch: npt.ArrayLike,
    *,
    goal_reward: float = 1.0,
    caught_reward: float = -1.0,
    noise: npt.ArrayLike | None = None,
    start_pose: int | None = None,
    step_cost: float = 0.0,
) -> Plan:
    """Solve the subject's time-indexed MDP by backward induction over ``t = T-1 .. 0``.

    Args:
        model: a :class:`~mirl_env.world.WorldModel` or any :class:`SubjectModel`.
        watch: ``watch[t, c]``, (T+1, C_subject), T >= 1: probability that a patroller
            detects L in subject cell ``c`` at time ``t`` (``t = 0`` is now).
        goal_reward: reward on reaching a goal undetected (absorbing).
        caught_reward: reward on being detected (absorbing).
        noise: ``M[a, e]``, (A, A); default ``model.subject_noise``.
        start_pose: the pose L plans from; default ``model.subject_start``.
        step_cost: reward of every step, waiting included; must be ``<= 0``.

    Returns:
        The :class:`Plan`. Each step is vectorised over poses and actions:
        ``Q[s, a] = step_cost + sum_e M[a, e] * land[next_pose[s, e]]`` with
        ``land[s'] = w * caught_reward + (1 - w) * (goal_reward if goal(s') else V[t+1, s'])``
        and ``w = watch[t+1, cell(s')]``.

    Raises:
        ValueError: on a watch, noise or start pose of the wrong shape or range, or
            non-finite rewards.
    """
    motion = model.subject
    nxt = np.asarray(motion.next_pose, dtype=np.int64)
    Ps, A = nxt.shape
    n_cells = motion.n_cells
    w = _validate_watch(watch, n_cells)
    T = w.shape[0] - 1
    M = _validate_noise(model.subject_noise if noise is None else noise, A)
    for name, x in (("goal_reward", goal_reward), ("caught_reward", caught_reward), ("step_cost", step_cost)):
        if not np.isfinite(x):
            raise ValueError(f"{name} must be finite, got {x}")
    if step_cost > 0.0:
        raise ValueError(f"step_cost must be <= 0 (a cost per step), got {step_cost}")
    s0 = int(model.subject_start if start_pose is None else start_pose)
    if not 0 <= s0 < Ps:
        raise ValueError(f"start_pose must be a subject pose in [0, {Ps}) (next_pose has shape {nxt.shape}), got {s0}")
    goals = frozenset(int(c) for c in model.goal_cells)
    if any(not 0 <= c < n_cells for c in goals):
        raise ValueError(f"goal_cells must be subject cell ids in [0, {n_cells}), got {sorted(goals)}")

    pose_cell = motion.pose_cell  # cell of each pose
    is_goal = np.zeros(n_cells, dtype=bool)
    is_goal[list(goals)] = True
    goal_pose = is_goal[pose_cell]  # (Ps,)
    tol = _TIE_RTOL * max(1.0, abs(goal_reward), abs(caught_reward), abs(step_cost) * T)

    V = np.zeros((T + 1, Ps))
    success = np.zeros((T + 1, Ps))
    caught = np.zeros((T + 1, Ps))
    steps = np.zeros(Ps)  # expected steps until the episode ends, under the policy, at t + 1
    policy = np.empty((T, Ps), dtype=np.int64)
    rows = np.arange(Ps)
    Mt = M.T
    for t in range(T - 1, -1, -1):
        wp = w[t + 1, pose_cell]  # (Ps,): P(caught on landing in pose s' at t + 1)
        go_on = (1.0 - wp) * ~goal_pose  # P(the episode continues after landing in s')
        land_v = wp * caught_reward + (1.0 - wp) * np.where(goal_pose, goal_reward, V[t + 1])
        land_s = (1.0 - wp) * np.where(goal_pose, 1.0, success[t + 1])
        land_c = wp + go_on * caught[t + 1]
        land_k = go_on * steps
        Q = step_cost + land_v[nxt] @ Mt  # Q[s, a] = step_cost + sum_e land_v[nxt[s, e]] M[a, e]
        Qk = 1.0 + land_k[nxt] @ Mt
        pi = _choose(Q, Qk, tol)
        policy[t] = pi
        V[t] = Q.max(axis=1)
        success[t] = (land_s[nxt] @ Mt)[rows, pi]
        caught[t] = (land_c[nxt] @ Mt)[rows, pi]
        steps = Qk[rows, pi]

    moves = np.flatnonzero(policy[:, s0] != _STOP)
    go_time = int(moves[0]) if moves.size else None
    for arr in (V, policy, success, caught):
        arr.setflags(write=False)
    return Plan(
        V=V,
        policy=policy,
        success=success,
        caught=caught,
        start_pose=s0,
        go_time=go_time,
        value=float(V[0, s0]),
        motion=motion,
        goal_cells=goals,
    )


def watch_from_poses(model: WatchModel, poses_prob: npt.ArrayLike) -> FloatArray:
    """``watch[t, c]``, (T+1, Cs): probability that any patroller detects L in subject cell ``c``.

    Args:
        model: anything with ``detects[p, c]``, (P, Cs), sparse or dense (a WorldModel).
        poses_prob: ``occ[t, n, p]``, (T+1, N, P): probability that patroller ``n`` is in
            pose ``p`` at time ``t`` (e.g. a projection's occupancy).

    Returns:
        ``watch[t, c] = 1 - prod_n (1 - sum_p occ[t, n, p] * detects[p, c])``: each
        patroller's detection probability from its marginal, combined as if the patrollers
        were independent (two give ``1 - (1 - p0)(1 - p1)``).
    """
    raw = model.detects
    D: sp.csr_matrix | FloatArray
    D = sp.csr_matrix(raw, dtype=np.float64) if sp.issparse(raw) else np.asarray(raw, dtype=np.float64)
    P, Cs = D.shape
    occ = np.asarray(poses_prob, dtype=np.float64)
    if occ.ndim != 3 or occ.shape[2] != P:
        raise ValueError(f"poses_prob must have shape (T+1, N, P) = (T+1, N, {P}), got shape {occ.shape}")
    if not np.isfinite(occ).all() or (occ < 0.0).any() or (occ > 1.0).any():
        raise ValueError(f"poses_prob of shape {occ.shape} must hold finite probabilities in [0, 1]")
    Tp1, N, _ = occ.shape
    flat = occ.reshape(Tp1 * N, P)
    per = np.asarray(D.T @ flat.T).T  # per[(t, n), c] = sum_p occ[t, n, p] * detects[p, c]
    per = np.clip(per, 0.0, 1.0).reshape(Tp1, N, Cs)
    return 1.0 - np.prod(1.0 - per, axis=1)
