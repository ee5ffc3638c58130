"""What L observed, turned into learning data.

From the sightings of each patroller (its pose, or nothing when occluded) at each step:

* observed (state, action) pairs: two consecutive sightings and the action that explains
  the move under the known kinematics (``next_pose``); a move that two actions explain
  (FORWARD into a wall and STOP) is left out, and so is one no action explains;
* the observed states ``Obs(S)``: the poses on cells L can see;
* the interactions L saw: both patrollers seen as they trigger one (facing each other in
  range, per the world's compiled :class:`~mirl_env.interaction.InteractionRule`) and on
  the next step, with the profile read off their first macro actions (the rule's
  ``identify``); the steps of the interaction are those of the profile L *saw* (its macro
  length), never the world's true one. Pairs inside a seen interaction are marked, so that a
  learner that models interactions can leave them out of the patrollers' own behaviour.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mirl_env.constants import Action
from mirl_env.logs import EpisodeLog, LogError
from mirl_env.world import PatrolWorld, WorldModel

__all__ = [
    "Observations",
    "ObservedInteraction",
    "from_log",
    "from_sightings",
    "identifiable_actions",
    "watch_from_start",
]


@dataclass(frozen=True)
class ObservedInteraction:
    """An interaction L saw start at time ``t`` between patrollers ``agents`` under ``profile``."""

    t: int
    agents: tuple[int, int]
    profile: tuple[str, str]


@dataclass(frozen=True)
class Observations:
    """Per-patroller learning data from ``n_steps`` steps of watching.

    Attributes:
        sightings: ``sightings[n, t]``, (N, T+1) pose of patroller n seen at time t, -1 if unseen.
        pairs: per patroller, (M_n, 2) (pose, action) of the observed moves.
        pair_times: per patroller, (M_n,) the time of each pair.
        in_interaction: per patroller, (M_n,) bool: the pair is a step of a seen interaction.
        observed_states: ``obs[p]``, (P,) bool: poses on cells L sees (``Obs(S)``).
        interactions: the interactions L saw.
    """

    sightings: npt.NDArray[np.int64]
    pairs: list[npt.NDArray[np.int64]]
    pair_times: list[npt.NDArray[np.int64]]
    in_interaction: list[npt.NDArray[np.bool_]]
    observed_states: npt.NDArray[np.bool_]
    interactions: list[ObservedInteraction]

    @property
    def n_patrollers(self) -> int:
        return int(self.sightings.shape[0])

    @property
    def n_steps(self) -> int:
        return int(self.sightings.shape[1]) - 1

    def first_seen(self, n: int) -> tuple[int, int] | None:
        """(pose, time) of the first sighting of patroller n, or None."""
        (ts,) = np.nonzero(self.sightings[n] >= 0)
        return None if not len(ts) else (int(self.sightings[n, ts[0]]), int(ts[0]))

    def last_seen(self, n: int) -> tuple[int, int] | None:
        """(pose, time) of the last sighting of patroller n, or None."""
        (ts,) = np.nonzero(self.sightings[n] >= 0)
        return None if not len(ts) else (int(self.sightings[n, ts[-1]]), int(ts[-1]))

    def policy_pairs(self, n: int, *, without_interactions: bool) -> npt.NDArray[np.int64]:
        """Patroller n's pairs, optionally without those inside seen interactions."""
        keep = ~self.in_interaction[n] if without_interactions else np.ones(len(self.pairs[n]), dtype=bool)
        return self.pairs[n][keep]

    def visit_counts(self, n: int) -> npt.NDArray[np.float64]:
        """``mu_hat[p]``, (P,): how often patroller n was seen in each pose."""
        seen = self.sightings[n]
        return np.bincount(seen[seen >= 0], minlength=len(self.observed_states)).astype(np.float64)


def identifiable_actions(next_pose: npt.NDArray[np.int64]) -> npt.NDArray[np.bool_]:
    """``ok[p, a]``, (P, A): executing action a at pose p leads where no other action does,
    so L can tell which action it was (FORWARD into a wall and STOP cannot be told apart).
    The observed pairs keep exactly these moves."""
    nxt = np.asarray(next_pose)
    return np.asarray((nxt[:, :, None] == nxt[:, None, :]).sum(axis=2) == 1)


def from_sightings(model: WorldModel, sightings: npt.ArrayLike, visible: npt.ArrayLike) -> Observations:
    """Learning data from ``sightings[n, t]`` (N, T+1) patroller poses (-1 unseen) and the
    (H, W) visible-cell mask L watched through."""
    seen = np.asarray(sightings, dtype=np.int64)
    pat = model.patroller
    if seen.ndim != 2 or seen.shape[0] != len(model.agents):
        raise ValueError(f"sightings have shape {seen.shape}; expected ({len(model.agents)}, T+1)")
    if (seen >= pat.n_poses).any() or (seen < -1).any():
        raise ValueError(f"sightings must be patroller poses 0..{pat.n_poses - 1} or -1")
    vis = np.asarray(visible, dtype=bool)
    if vis.shape != model.grid_map.chars.shape:
        raise ValueError(f"visible has shape {vis.shape}; expected {model.grid_map.chars.shape}")
    obs_states = np.repeat(vis[pat.cells[:, 0], pat.cells[:, 1]], 4)
    nxt = pat.next_pose
    telling = identifiable_actions(nxt)
    N, T1 = seen.shape
    # which action explains each consecutive pair of sightings
    explain: list[npt.NDArray[np.int64]] = []
    for n in range(N):
        a, b = np.maximum(seen[n, :-1], 0), seen[n, 1:]
        match = nxt[a] == b[:, None]  # (T, A)
        first = match.argmax(axis=1)
        unique = (seen[n, :-1] >= 0) & (b >= 0) & match.any(axis=1) & telling[a, first]
        explain.append(np.where(unique, first, -1))
    interactions: list[ObservedInteraction] = []
    inside = np.zeros((N, max(T1 - 1, 0)), dtype=bool)
    rule = model.interaction
    partners = rule.partners
    busy_until = np.full(N, -1)
    for i in range(N):
        for j in range(i + 1, N):
            for t in range(T1 - 1):
                if t <= busy_until[i] or t <= busy_until[j]:
                    continue
                pi_, pj = seen[i, t], seen[j, t]
                if pi_ < 0 or pj < 0 or not partners[pi_, pj]:
                    continue
                profile = rule.identify((int(explain[i][t]), int(explain[j][t])))
                if profile is None:
                    continue
                interactions.append(ObservedInteraction(t, (i, j), profile))
                length = rule.length(profile)
                inside[[i, j], t : t + length] = True
                busy_until[[i, j]] = t + length - 1 + rule.cooldown
    pairs, times, in_inter = [], [], []
    for n in range(N):
        (ts,) = np.nonzero(explain[n] >= 0)
        pairs.append(np.column_stack([seen[n, ts], explain[n][ts]]).astype(np.int64))
        times.append(ts.astype(np.int64))
        in_inter.append(inside[n, ts])
    return Observations(seen, pairs, times, in_inter, obs_states, interactions)


def from_log(model: WorldModel, log: EpisodeLog, *, steps: int | None = None) -> Observations:
    """Learning data from an episode log of this world (the map hash must match)."""
    if log.map_hash != model.grid_map.hash:
        raise LogError(
            log.path,
            1,
            f"the log is of map {log.map_name!r} (hash {log.map_hash}), not {model.grid_map.name!r} (hash {model.grid_map.hash})",
        )
    if tuple(log.agents) != tuple(model.agents):
        raise LogError(
            log.path, 1, f"the log's patrollers {list(log.agents)} are not the config's {list(model.agents)}"
        )
    seen_rc = log.seen  # (N, T, 3), -1 where unseen
    T = seen_rc.shape[1] if steps is None else min(steps, seen_rc.shape[1])
    seen = np.full((len(model.agents), T + 1), -1, dtype=np.int64)
    for n in range(len(model.agents)):
        for t in range(T):
            r, c, h = seen_rc[n, t]
            if r >= 0:
                seen[n, t] = _pose_or_error(model, log, (int(r), int(c), int(h)), t)
    end = (log.end_info or {}).get("seen") if steps is None or steps >= seen_rc.shape[1] else None
    if isinstance(end, dict):
        for n, agent in enumerate(model.agents):
            if end.get(agent) is not None:
                seen[n, T] = _pose_or_error(model, log, tuple(end[agent]), T)
    elif seen_rc.shape[1] > T:
        for n in range(len(model.agents)):
            r, c, h = log.seen[n, T] if log.seen.shape[1] > T else (-1, -1, -1)
            if r >= 0:
                seen[n, T] = _pose_or_error(model, log, (int(r), int(c), int(h)), T)
    visible = np.zeros(model.grid_map.chars.shape, dtype=bool)
    cells = np.asarray(log.visible_cells, dtype=np.int64).reshape(-1, 2)
    visible[cells[:, 0], cells[:, 1]] = True
    return from_sightings(model, seen, visible)


def _pose_or_error(model: WorldModel, log: EpisodeLog, rc: Sequence[int], t: int) -> int:
    try:
        return model.patroller.pose(int(rc[0]), int(rc[1]), int(rc[2]))
    except ValueError as exc:
        raise LogError(log.path, t + 2, f"a sighting at t={t} is not a patroller pose of this map: {exc}") from None


def concatenate(observations: Sequence[Observations]) -> Observations:
    """Several observation windows (e.g. several logs) as one: their sightings end to end
    with an unseen step between them, so that no observed move crosses from one to the next.
    (A learner then treats them as one long window: an approximation at the seams.)"""
    if not observations:
        raise ValueError("no observations to concatenate")
    if len(observations) == 1:
        return observations[0]
    first = observations[0]
    if any(
        o.n_patrollers != first.n_patrollers or o.observed_states.shape != first.observed_states.shape
        for o in observations
    ):
        raise ValueError("observations of different worlds cannot be concatenated")
    gap = np.full((first.n_patrollers, 1), -1, dtype=np.int64)
    parts, offset = [], 0
    pairs: list[list[np.ndarray]] = [[] for _ in range(first.n_patrollers)]
    times: list[list[np.ndarray]] = [[] for _ in range(first.n_patrollers)]
    inside: list[list[np.ndarray]] = [[] for _ in range(first.n_patrollers)]
    interactions = []
    for o in observations:
        parts += [o.sightings, gap]
        for n in range(first.n_patrollers):
            pairs[n].append(o.pairs[n])
            times[n].append(o.pair_times[n] + offset)
            inside[n].append(o.in_interaction[n])
        interactions += [ObservedInteraction(i.t + offset, i.agents, i.profile) for i in o.interactions]
        offset += o.sightings.shape[1] + 1
    return Observations(
        sightings=np.concatenate(parts[:-1], axis=1),
        pairs=[np.concatenate(p) for p in pairs],
        pair_times=[np.concatenate(t) for t in times],
        in_interaction=[np.concatenate(i) for i in inside],
        observed_states=np.logical_or.reduce([o.observed_states for o in observations]),
        interactions=interactions,
    )


def watch_from_start(model: WorldModel, observability: float | None, steps: int, seed: int) -> Observations:
    """What L learns from watching at S for ``steps`` steps while it holds still, in the
    episode seeded by ``seed``: a :class:`~mirl_env.world.PatrolWorld` with L's STOP at every
    step, its sightings at t = 0..steps through :func:`from_sightings` (for diagnosis and
    benchmark scripts, and tests)."""
    world = PatrolWorld(model, observability=observability)
    world.reset(np.random.default_rng(seed))
    seen = np.full((len(model.agents), steps + 1), -1, dtype=np.int64)
    for t in range(steps + 1):
        if t:
            world.step(None, int(Action.STOP))
        seen[:, t] = [p if s else -1 for p, s in zip(world.patrollers, world.seen_now, strict=True)]
    return from_sightings(model, seen, model.visible(world.observability))
