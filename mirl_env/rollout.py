"""Run whole episodes of the world, writing episode logs and animation frames.

The patrollers follow their true policies; the subject follows a callable (by default it
waits at its vantage point, which is how it observes). Each step's log record holds the
poses at time ``t`` and the actions taken from them; the end record's ``info`` holds the
final poses.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from mirl_env.constants import Action
from mirl_env.logs import EpisodeLog, EpisodeLogWriter
from mirl_env.render import render_ansi, render_rgb
from mirl_env.world import PatrolWorld, WorldModel

__all__ = [
    "EpisodeSummary",
    "SubjectPolicy",
    "demonstrations",
    "log_differences",
    "run_episode",
    "sightings",
    "wait_at_start",
]

#: Chooses the subject's action from the world (read its public state: ``t``, ``subject``,
#: ``seen_now``, ``last_seen``; the patrollers' true poses are not the subject's to use).
SubjectPolicy = Callable[[PatrolWorld], int]


def wait_at_start(world: PatrolWorld) -> int:
    """The subject holds still (STOP never fails), observing."""
    return int(Action.STOP)


@dataclass
class EpisodeSummary:
    """The outcome of one episode and what was seen."""

    outcome: str  # "goal", "detected" or "timeout"
    steps: int
    seed: int | None
    interactions: int  # interaction macros started
    interactions_seen: int  # ...of which L saw both robots at the first step
    seen_fraction: list[float]  # per patroller: share of steps L saw it
    log_path: Path | None = None
    frames: list[npt.NDArray[np.uint8]] = field(default_factory=list, repr=False)
    ascii_frames: list[str] = field(default_factory=list, repr=False)

    def as_dict(self) -> dict[str, Any]:
        return {
            "outcome": self.outcome,
            "steps": self.steps,
            "seed": self.seed,
            "interactions": self.interactions,
            "interactions_seen": self.interactions_seen,
            "seen_fraction": [round(f, 4) for f in self.seen_fraction],
            "log": None if self.log_path is None else str(self.log_path),
        }


def run_episode(
    model: WorldModel,
    *,
    seed: int | None,
    subject_policy: SubjectPolicy = wait_at_start,
    observability: float | None = None,
    max_steps: int | None = None,
    log_path: str | Path | None = None,
    overwrite: bool = False,
    frames: bool = False,
    ascii: bool = False,
    overlay: Callable[[PatrolWorld], dict[str, Any]] | None = None,
    observer: Callable[[PatrolWorld], None] | None = None,
) -> EpisodeSummary:
    """Run one episode from ``numpy.random.default_rng(seed)``.

    Args:
        model: the compiled world.
        seed: seeds the whole episode.
        subject_policy: the subject's action at each step.
        observability: overrides the config's degree of observability.
        max_steps: stop after this many steps (default: the config's ``max_steps``).
        log_path: write an episode log there (JSON Lines, see docs/log-format.md).
        frames / ascii: keep an RGB / text frame per step (for GIFs and terminal replays).
        overlay: extra ``render_rgb`` keyword arguments per frame (e.g. ``plan=``, ``occupancy=``).
        observer: called with the world at the start and after every step (for evaluation:
            it may read the ground truth, which ``subject_policy`` must not).
    """
    world = PatrolWorld(model, observability=observability)
    world.reset(np.random.default_rng(seed))
    limit = model.config.max_steps if max_steps is None else max_steps
    names = list(model.agents)
    # the log records the vantage view (from S); with sensing.moving_view, L's sightings off S
    # come from its own cell's view and may lie outside it (docs/log-format.md)
    visible = np.argwhere(model.visible(world.observability))
    writer = None
    if log_path is not None:
        writer = EpisodeLogWriter(
            log_path,
            map_name=model.grid_map.name,
            map_hash=model.grid_map.hash,
            config=model.config.model_dump(mode="json"),
            seed=seed,
            agents=names,
            visible_cells=visible.tolist(),
            observability=world.observability,
            overwrite=overwrite,
        )
    summary = EpisodeSummary(
        outcome="timeout", steps=0, seed=seed, interactions=0, interactions_seen=0, seen_fraction=[]
    )
    seen_counts = np.zeros(world.n)
    try:
        t = 0
        while True:
            if observer is not None:
                observer(world)
            if frames:
                summary.frames.append(_frame(world, overlay))
            if ascii:
                summary.ascii_frames.append(_text(world))
            if world.detected or world.at_goal or t >= limit:
                break
            poses = [world.pose_rc(p) for p in world.patrollers]
            seen = list(world.seen_now)
            seen_counts += seen
            subject = world.pose_rc(world.subject, subject=True)
            result = world.step(None, subject_policy(world))
            interaction: dict[int, dict[str, Any]] = {}
            for inter in result.interactions:
                if inter.step == 0:
                    summary.interactions += 1
                    summary.interactions_seen += all(seen[i] for i in inter.agents)
                record = {
                    "agents": [names[i] for i in inter.agents],
                    "profile": list(inter.profile),
                    "step": inter.step,
                }
                for i in inter.agents:
                    interaction[i] = record
            if writer is not None:
                truth = {
                    "poses": dict(zip(names, poses, strict=True)),
                    "actions": dict(zip(names, result.intended, strict=True)),
                    "executed": dict(zip(names, result.executed, strict=True)),
                    "interaction": next(iter(interaction.values()), None),
                }
                writer.step(t, subject, {a: poses[i] if seen[i] else None for i, a in enumerate(names)}, truth)
            t += 1
        summary.steps = t
        summary.outcome = "detected" if world.detected else "goal" if world.at_goal else "timeout"
        summary.seen_fraction = (seen_counts / max(t, 1)).tolist()
        if writer is not None:
            final = [world.pose_rc(p) for p in world.patrollers]
            writer.end(
                t,
                summary.outcome,
                {
                    "subject": world.pose_rc(world.subject, subject=True),
                    "poses": dict(zip(names, final, strict=True)),
                    "seen": {a: final[i] if world.seen_now[i] else None for i, a in enumerate(names)},
                },
            )
            summary.log_path = writer.path
    finally:
        if writer is not None:
            writer.close()
    return summary


def log_differences(log: EpisodeLog, model: WorldModel, *, seed: int | None, max_steps: int | None = None) -> list[str]:
    """What differs between a complete ``log`` and the episode :func:`run_episode` would record
    with these arguments (L waiting at S, the config's observability): its map's content
    hash, its config (the map reference left out: the hash covers the map), its
    observability, its seed and its length (a timeout must have ``max_steps`` steps, an
    episode that ended sooner at most that many). Each entry reads ``"seed 7 (now 8)"``; an
    empty list means the log is the episode these arguments record."""
    limit = model.config.max_steps if max_steps is None else max_steps
    out = []
    if log.map_hash != model.grid_map.hash:
        out.append(
            f"map {log.map_name} of hash {log.map_hash} (now {model.grid_map.name} of hash {model.grid_map.hash})"
        )
    now = json.loads(json.dumps(model.config.model_dump(mode="json", exclude={"map"})))
    then = {k: v for k, v in log.header["config"].items() if k != "map"}
    fields = [f for f in _differing(then, now) if f != "sensing.observability"]
    if fields:
        more = f" and {len(fields) - 4} more" if len(fields) > 5 else ""
        out.append(f"config fields {', '.join(fields[:4] if more else fields)}{more}")
    observability = model.config.sensing.observability
    if log.header.get("observability") != observability:
        out.append(f"observability {log.header.get('observability')} (now {observability})")
    if log.seed != seed:
        out.append(f"seed {log.seed} (now {seed})")
    if (log.n_steps != limit) if log.outcome == "timeout" else (log.n_steps > limit):
        out.append(f"{log.n_steps} steps, {log.outcome} (now {limit} steps)")
    return out


def _differing(a: Any, b: Any, prefix: str = "") -> list[str]:
    """The dotted keys at which two JSON values differ (the top when they are not both objects)."""
    if not (isinstance(a, dict) and isinstance(b, dict)):
        return [] if a == b else [prefix or "(all)"]
    keys = list(dict.fromkeys([*a, *b]))
    return [d for k in keys for d in _differing(a.get(k), b.get(k), f"{prefix}.{k}" if prefix else str(k))]


def _frame(world: PatrolWorld, overlay: Callable[[PatrolWorld], dict[str, Any]] | None) -> npt.NDArray[np.uint8]:
    return render_rgb(
        world.model.grid_map,
        patrollers=[world.pose_rc(p) for p in world.patrollers],
        subject=world.pose_rc(world.subject, subject=True),
        visible=world.visible_now,
        detected=world.detected,
        **(overlay(world) if overlay else {}),
    )


def _text(world: PatrolWorld) -> str:
    return render_ansi(
        world.model.grid_map,
        patrollers=[world.pose_rc(p) for p in world.patrollers],
        subject=world.pose_rc(world.subject, subject=True),
        visible=world.visible_now,
        detected=world.detected,
    )


def sightings(
    model: WorldModel, steps: int, *, seed: int | None, observability: float | None = None
) -> npt.NDArray[np.int64]:
    """``seen[n, t]``, (N, steps + 1): patroller n's pose when L (waiting at S) sees it at
    time t, else -1. What L's record of an observation window looks like."""
    world = PatrolWorld(model, observability=observability)
    world.reset(np.random.default_rng(seed))
    seen = np.full((world.n, steps + 1), -1, dtype=np.int64)
    for t in range(steps + 1):
        for n, (pose, visible) in enumerate(zip(world.patrollers, world.seen_now, strict=True)):
            if visible:
                seen[n, t] = pose
        if t < steps:
            world.step(None, Action.STOP)
    return seen


def demonstrations(model: WorldModel, steps: int, *, seed: int | None, patroller: int = 0) -> npt.NDArray[np.int64]:
    """Fully observed (pose, executed action) rows of one patroller over ``steps`` steps,
    shape (M, 2), leaving out the steps of interaction macros (its policy did not choose them)."""
    world = PatrolWorld(model)
    world.reset(np.random.default_rng(seed))
    rows = []
    for _ in range(steps):
        pose = world.patrollers[patroller]
        result = world.step(None, Action.STOP)
        if not any(patroller in i.agents for i in result.interactions):
            rows.append((pose, result.executed[patroller]))
    return np.array(rows, dtype=np.int64).reshape(-1, 2)
