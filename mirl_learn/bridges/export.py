"""Episode logs as the imitation library's trajectories, and the log reading the exporters share.

**imitation** (``mirl export imitation LOG... --out DIR``). :func:`export_imitation` reads episode logs
(:mod:`mirl_env.logs`) and writes, for each patroller, ``DIR/<agent>.npz``: the arrays of imitation's
``Trajectory(obs, acts, infos, terminal)`` and ``TrajectoryWithRew(..., rews)``, every trajectory of
that patroller concatenated in imitation's own (older) npz layout, plus ``DIR/manifest.json``. Plain
arrays only, no pickle (``np.load(..., allow_pickle=False)`` reads them); every file is written to a
temporary name and renamed into place, the manifest last. ``scripts/imitation_load.py``, run by the
python of the imitation environment (imitation pins gymnasium 0.29, so it has a venv of its own),
turns an export into imitation's objects and runs imitation's tabular MCE IRL on a saved patroller MDP.

Keys of ``<agent>.npz`` (``n`` trajectories of ``k_i`` actions each, ``M = sum k_i``):

=================  ===============  ========================================================
``obs``            (M + n,) int64   the patroller's pose index, the state index of
                                    :func:`mirl_learn.learners.mdp.patroller_mdp` (``cell * 4 + heading``)
``obs_rc``         (M + n, 3)       the same poses as ``(row, col, heading)``
``acts``           (M,) int64       the executed action (0..4: FORWARD, STOP, TURN_LEFT,
                                    TURN_RIGHT, TURN_AROUND)
``rews``           (M,) float64     the patroller's reward ``R(s, a)`` in the export's config
                                    (the world's truth: for evaluation, not something L saw)
``infos``          (M,) records     ``t`` (the episode time of the action), ``interacting``
                                    (part of an interaction macro), ``intended`` (the action
                                    the patroller chose; -1 when L's view cannot tell)
``indices``        (n - 1,) int64   where ``acts`` splits into trajectories (imitation's
                                    layout: ``obs`` splits at ``indices + arange(n - 1) + 1``)
``terminal``       (n,) bool        always False: a patroller never reaches a terminal state,
                                    its trajectories end with L's episode or a cut
``traj_log``       (n,) int64       the index in the manifest's ``logs`` of each trajectory
``traj_start``     (n,) int64       the episode time of each trajectory's first ``obs``
``sightings``      (seen only)      each log's ``T + 1`` sightings in turn, -1 where L did
                                    not see the patroller (the gaps)
``sightings_indices``  (seen only)  where ``sightings`` splits into logs
=================  ===============  ========================================================

``source="truth"``: the true poses and executed actions; a log holds the poses at ``t = 0..T-1`` and its
end record the final ones, so an episode of ``T`` steps gives ``T + 1`` observations (``obs[i + 1] ==
next_pose[obs[i], acts[i]]``). ``source="seen"``: what L saw. imitation's ``Trajectory`` has no way to
say "unseen" (a state index -1 would silently count as the last state), so each run of consecutive
sightings becomes a trajectory of its own (``traj_start`` places it in its episode, ``sightings`` keeps
the gaps as -1); an action is the one that explains a move under the map's kinematics, and a move that
no single action explains (a FORWARD into a wall looks like a STOP) ends a run, as in
:mod:`mirl_learn.learners.observations`, which L's own learners read. ``interactions="drop"`` splits a trajectory
at the steps of interaction macros (actions the patroller's policy did not choose) and leaves them out;
``"flag"`` keeps them, ``infos["interacting"]`` marking them. In the truth the macros are the logged
ones; in L's view the interactions L saw (its learners' rule).

The Minari exporter is :mod:`mirl_learn.bridges.minari_export` (its names are importable from here too).
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from mirl_env.config import EnvConfig
from mirl_env.constants import Action
from mirl_env.files import atomic_open
from mirl_env.logs import EpisodeLog, LogError, iter_episode_logs, read_episode_log
from mirl_env.world import WorldModel, resolve_config, world_model

# the Minari exporter, importable from here as before it had a module of its own
from mirl_learn.bridges.minari_export import MINARI_POLICIES, export_minari, minari_policies
from mirl_learn.errors import UsageError

__all__ = [
    "EXPORT_FORMAT",
    "EXPORT_VERSION",
    "INTERACTIONS",
    "MINARI_POLICIES",
    "SOURCES",
    "Segment",
    "check_truth",
    "export_imitation",
    "export_minari",
    "log_segments",
    "minari_policies",
    "read_logs",
    "truth_poses",
]

#: The manifest's ``format`` and ``version`` (raised when a key changes meaning).
EXPORT_FORMAT = "mirl-imitation-export"
EXPORT_VERSION = 1
#: Where the poses and actions come from: the ground truth, or L's sightings.
SOURCES = ("truth", "seen")
#: What becomes of the steps of interaction macros.
INTERACTIONS = ("drop", "flag")
#: ``infos`` of the npz files: one record per action.
INFO_DTYPE = np.dtype([("t", np.int64), ("interacting", np.bool_), ("intended", np.int64)])

IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]


# --- imitation ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Segment:
    """One trajectory of one patroller: ``poses`` (k + 1,), ``acts``, ``interacting`` and ``intended``
    (k,), starting at episode time ``start`` of log ``log``."""

    log: int
    start: int
    poses: IntArray
    acts: IntArray
    interacting: BoolArray
    intended: IntArray

    def __len__(self) -> int:
        return len(self.acts)


def read_logs(paths: Sequence[str | Path]) -> list[EpisodeLog]:
    """The episode logs named by ``paths`` (a directory stands for its ``*.jsonl`` files, sorted)."""
    files: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            found = list(iter_episode_logs(p))
            if not found:
                raise UsageError(f"{p}: a directory without episode logs (*.jsonl)")
            files += found
        elif p.exists():
            files.append(p)
        else:
            raise UsageError(f"{p}: no such episode log")
    if not files:
        raise UsageError("no episode logs given")
    return [read_episode_log(f) for f in files]


def _world(logs: Sequence[EpisodeLog], config: str | Path | None) -> WorldModel:
    """The world of ``logs``: ``config``, else the first log's header config; every log must be of its
    map and patrollers (a LogError naming the log otherwise)."""
    if config is None:
        cfg = EnvConfig.from_dict(logs[0].header["config"], source=f"{logs[0].path} (header config)")
    else:
        cfg = resolve_config(config=config)
    model = world_model(cfg)
    for log in logs:
        if log.map_hash != model.grid_map.hash:
            raise LogError(
                log.path,
                1,
                f"the log is of map {log.map_name!r} (hash {log.map_hash}), not {model.grid_map.name!r} "
                f"(hash {model.grid_map.hash}) of {'the first log' if config is None else str(config)}",
            )
        if tuple(log.agents) != tuple(model.agents):
            raise LogError(log.path, 1, f"the log's patrollers {list(log.agents)} are not {list(model.agents)}")
    return model


def _pose(model: WorldModel, log: EpisodeLog, rc: Any, line: int, where: str) -> int:
    try:
        r, c, h = (int(v) for v in rc)
        return model.patroller.pose(r, c, h)
    except (TypeError, ValueError) as exc:
        raise LogError(log.path, line, f"{where}: {rc!r} is not a patroller pose of this map ({exc})") from None


def truth_poses(model: WorldModel, log: EpisodeLog, n: int) -> IntArray:
    """Patroller ``n``'s true poses in ``log`` (t = 0..T-1) as pose indices of ``model``'s map.
    A pose off the map, in a wall or on a cell no patroller may stand on is a LogError naming
    the log's line and field: such truth is not of this world."""
    if log.truth_poses is None:
        raise UsageError(f"{log.path}: the log holds no ground truth")
    agent = log.agents[n]
    return np.array(
        [
            _pose(model, log, rc.tolist(), t + 2, f"truth.poses.{agent} at t={t}")
            for t, rc in enumerate(log.truth_poses[n])
        ],
        dtype=np.int64,
    )


def _end_pose(model: WorldModel, log: EpisodeLog, n: int) -> int | None:
    """Patroller ``n``'s pose in the end record of a mirl log (the pose after the last step), if there."""
    final = (log.end_info or {}).get("poses")
    agent = log.agents[n]
    if not (log.n_steps and isinstance(final, dict) and final.get(agent) is not None):
        return None
    return _pose(model, log, final[agent], log.n_steps + 2, f"info.poses.{agent} of the end record")


def check_truth(model: WorldModel, log: EpisodeLog) -> None:
    """LogError naming the line and field unless every true pose in ``log`` (its steps' and its
    end record's) is a patroller pose of ``model``'s map; nothing to check without truth."""
    if log.has_truth:
        for n in range(len(log.agents)):
            truth_poses(model, log, n)
            _end_pose(model, log, n)


def _runs(keep: BoolArray) -> list[tuple[int, int]]:
    """The maximal runs ``[a, b)`` of True in ``keep``."""
    edges = np.diff(np.concatenate([[0], keep.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist(), strict=True))


def _truth_segments(model: WorldModel, log: EpisodeLog, n: int, log_index: int, drop: bool) -> list[Segment]:
    if not log.has_truth:
        raise UsageError(f"{log.path}: the log holds no ground truth (a real robot's?); use --source seen")
    assert log.truth_poses is not None
    assert log.truth_executed is not None
    assert log.truth_actions is not None
    assert log.interacting is not None
    T = log.n_steps
    poses = truth_poses(model, log, n)
    acts = np.asarray(log.truth_executed[n], dtype=np.int64)
    # the end record of a mirl log holds the poses after the last step: observation T
    last = _end_pose(model, log, n)
    if last is not None and last != model.patroller.next_pose[poses[-1], acts[-1]]:
        last = None  # not the pose after the last step (a log of another writer): leave it out
    if last is not None:
        poses = np.append(poses, last)
    else:
        acts = acts[: max(T - 1, 0)]
    k = len(acts)
    inter = np.asarray(log.interacting[n][:k], dtype=bool)
    intended = np.asarray(log.truth_actions[n][:k], dtype=np.int64)
    spans = _runs(~inter) if drop else ([(0, k)] if k else [])
    return [Segment(log_index, a, poses[a : b + 1], acts[a:b], inter[a:b], intended[a:b]) for a, b in spans]


def _seen_segments(
    model: WorldModel, log: EpisodeLog, n: int, log_index: int, drop: bool
) -> tuple[list[Segment], IntArray]:
    from mirl_learn.learners.observations import from_log

    obs = from_log(model, log)
    seen = obs.sightings[n]
    explained = np.full(obs.n_steps, -1, dtype=np.int64)
    inside = np.zeros(obs.n_steps, dtype=bool)
    explained[obs.pair_times[n]] = obs.pairs[n][:, 1]
    inside[obs.pair_times[n]] = obs.in_interaction[n]
    keep = (explained >= 0) & ~(inside & drop)
    segments = [
        Segment(log_index, a, seen[a : b + 1], explained[a:b], inside[a:b], np.full(b - a, -1, dtype=np.int64))
        for a, b in _runs(keep)
    ]
    return segments, seen


def log_segments(
    model: WorldModel, log: EpisodeLog, agent: int, *, source: str = "truth", interactions: str = "drop", index: int = 0
) -> list[Segment]:
    """Patroller ``agent``'s trajectories in ``log`` (see the module docstring); ``index`` is the log's
    number in the export. Trajectories without an action are left out (imitation refuses them)."""
    if source not in SOURCES:
        raise UsageError(f"source must be one of {list(SOURCES)}, got {source!r}")
    if interactions not in INTERACTIONS:
        raise UsageError(f"interactions must be one of {list(INTERACTIONS)}, got {interactions!r}")
    drop = interactions == "drop"
    if source == "truth":
        return _truth_segments(model, log, agent, index, drop)
    return _seen_segments(model, log, agent, index, drop)[0]


def _agent_arrays(model: WorldModel, n: int, segments: list[Segment]) -> dict[str, Any]:
    lengths = np.array([len(s) for s in segments], dtype=np.int64)
    cat = np.concatenate
    poses = cat([s.poses for s in segments]) if segments else np.zeros(0, np.int64)
    acts = cat([s.acts for s in segments]) if segments else np.zeros(0, np.int64)
    infos = np.zeros(len(acts), dtype=INFO_DTYPE)
    if segments:
        infos["t"] = cat([s.start + np.arange(len(s)) for s in segments])
        infos["interacting"] = cat([s.interacting for s in segments])
        infos["intended"] = cat([s.intended for s in segments])
    obs_of_act = np.delete(np.arange(len(poses)), np.cumsum(lengths + 1) - 1) if segments else acts
    return {
        "obs": poses,
        "obs_rc": model.patroller.pose_rc[poses].astype(np.int64).reshape(-1, 3),
        "acts": acts,
        "rews": model.reward(n)[poses[obs_of_act], acts].astype(np.float64),
        "infos": infos,
        "indices": np.cumsum(lengths[:-1]).astype(np.int64),
        "terminal": np.zeros(len(segments), dtype=bool),
        "traj_log": np.array([s.log for s in segments], dtype=np.int64),
        "traj_start": np.array([s.start for s in segments], dtype=np.int64),
    }


_SAFE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,99}")


def _prepare_out(out: Path, force: bool) -> None:
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} is a file, not a directory")
    if out.is_dir() and any(out.iterdir()) and not force:
        raise UsageError(f"--out {out} exists and is not empty; pass --force to write over it")
    out.mkdir(parents=True, exist_ok=True)


def export_imitation(
    logs: Sequence[str | Path],
    out: str | Path,
    *,
    source: str = "truth",
    interactions: str = "drop",
    config: str | Path | None = None,
    force: bool = False,
) -> dict[str, Any]:
    """Write the trajectories of ``logs`` for imitation into directory ``out`` (see the module
    docstring); return the manifest. ``config``: the world (default: the first log's header config);
    every log must be of its map. ``force``: write into a non-empty ``out`` (files of the same names are
    replaced; the manifest names the export's own)."""
    if source not in SOURCES:
        raise UsageError(f"source must be one of {list(SOURCES)}, got {source!r}")
    if interactions not in INTERACTIONS:
        raise UsageError(f"interactions must be one of {list(INTERACTIONS)}, got {interactions!r}")
    out = Path(out)
    episode_logs = read_logs(logs)
    model = _world(episode_logs, config)
    _prepare_out(out, force)
    drop = interactions == "drop"
    agents: dict[str, Any] = {}
    files = []
    for n, agent in enumerate(model.agents):
        segments: list[Segment] = []
        sightings: list[IntArray] = []
        for i, log in enumerate(episode_logs):
            if source == "truth":
                segments += _truth_segments(model, log, n, i, drop)
            else:
                segs, seen = _seen_segments(model, log, n, i, drop)
                segments += segs
                sightings.append(seen)
        arrays = _agent_arrays(model, n, segments)
        if source == "seen":
            arrays["sightings"] = np.concatenate(sightings).astype(np.int64)
            arrays["sightings_indices"] = np.cumsum([len(s) for s in sightings[:-1]]).astype(np.int64)
        name = f"{agent}.npz" if _SAFE_NAME.fullmatch(agent) else f"agent-{n}.npz"
        with atomic_open(out / name) as fh:
            np.savez(fh, **arrays)
        lengths = [len(s) for s in segments]
        agents[agent] = {
            "file": name,
            "trajectories": len(segments),
            "transitions": int(sum(lengths)),
            "interacting": int(arrays["infos"]["interacting"].sum()),
            "lengths": lengths,
        }
        files.append(name)
    first = episode_logs[0]
    manifest = {
        "format": EXPORT_FORMAT,
        "version": EXPORT_VERSION,
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "source": source,
        "interactions": interactions,
        "map": {"name": first.map_name, "hash": first.map_hash},
        "config": model.config.model_dump(mode="json"),
        "n_states": int(model.patroller.n_poses),
        "n_actions": int(model.patroller.n_actions),
        "obs": "the patroller's pose index, the state of mirl_learn.learners.mdp.patroller_mdp (cell * 4 + heading); "
        "obs_rc: (row, col, heading)",
        "acts": [a.name for a in Action],
        "rews": "R(s, a) of the patroller in this config (state-action; imitation's MCE IRL learns a "
        "state-only reward r(s))",
        "logs": [
            {"path": str(log.path), "seed": log.seed, "steps": log.n_steps, "outcome": log.outcome}
            for log in episode_logs
        ],
        "agents": agents,
        "files": [*files, "manifest.json"],
    }
    with atomic_open(out / "manifest.json") as fh:
        fh.write((json.dumps(manifest, indent=1) + "\n").encode("utf-8"))
    return manifest
