"""Episode logs: versioned, append-safe JSON Lines (the format is specified in ``docs/log-format.md``).

A log is one header line, one ``step`` line per time step and optionally one ``end`` line::

    {"type": "header", "format": "mirl-episode-log", "version": 1, "map": {...}, "agents": [...], ...}
    {"type": "step", "t": 0, "subject": [r, c, h], "seen": {...}, "truth": {...}}
    {"type": "end", "t": 49, "outcome": "goal", "info": {}}

``seen`` is what the subject L observed; ``truth`` (optional) is ground truth kept apart for evaluation.
:class:`EpisodeLogWriter` writes each record as one complete line and flushes it, so a crash leaves at most
one torn final line; :func:`read_episode_log` validates every line and raises :class:`LogError` naming the
file and the 1-based line number.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
import numpy.typing as npt

from mirl_env.constants import N_ACTIONS, N_HEADINGS

__all__ = [
    "LOG_FORMAT",
    "LOG_VERSION",
    "OUTCOMES",
    "EpisodeLog",
    "EpisodeLogWriter",
    "LogError",
    "iter_episode_logs",
    "read_episode_log",
    "write_episode_log",
]

LOG_FORMAT = "mirl-episode-log"
LOG_VERSION = 1
#: Allowed values of the end record's ``outcome``.
OUTCOMES = ("goal", "detected", "timeout", "stopped")

Pose = tuple[int, int, int]
IntArray = npt.NDArray[np.int64]


class LogError(ValueError):
    """An unreadable episode log; the message is ``"<file>, line <n>: <what is wrong>"``."""

    def __init__(self, path: str | Path, line: int, problem: str) -> None:
        self.path, self.line, self.problem = str(path), line, problem
        super().__init__(f"{path}, line {line}: {problem}")


# --- validation shared by writer (raises ValueError) and reader (wraps it in LogError) -------------------


def _int(value: Any, what: str, low: int | None = None, high: int | None = None) -> int:
    """``value`` as a Python int (numpy integers accepted, bools refused), optionally in ``[low, high)``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{what} must be an integer, got {value!r}")
    value = int(value)
    if (low is not None and value < low) or (high is not None and value >= high):
        bounds = f">= {low}" if high is None else f"in {low}..{high - 1}"
        raise ValueError(f"{what} must be {bounds}, got {value}")
    return value


def _pose(value: Any, what: str) -> Pose:
    """A ``[row, col, heading]`` triple of ints with row, col >= 0 and heading 0..3."""
    if isinstance(value, (str, bytes, Mapping)) or not hasattr(value, "__len__") or len(value) != 3:
        raise ValueError(f"{what} must be [row, col, heading], got {value!r}")
    row, col, heading = value
    return (_int(row, f"{what} row", 0), _int(col, f"{what} col", 0), _int(heading, f"{what} heading", 0, N_HEADINGS))


def _mapping(value: Any, what: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise ValueError(f"{what} must be an object, got {type(value).__name__}")
    return value


def _per_agent(value: Any, agents: tuple[str, ...], what: str) -> Mapping[str, Any]:
    """A mapping whose keys are exactly the header's agents."""
    value = _mapping(value, what)
    if set(value) != set(agents):
        unknown, missing = sorted(set(value) - set(agents)), sorted(set(agents) - set(value))
        raise ValueError(f"{what} has unknown agents {unknown} and lacks {missing}; the header's agents are {agents}")
    return value


def _keys(record: Mapping[str, Any], required: Iterable[str], what: str) -> None:
    missing = [key for key in required if key not in record]
    if missing:
        raise ValueError(f"{what} lacks {', '.join(repr(k) for k in missing)}")


def _header(
    *,
    map_name: Any,
    map_hash: Any,
    config: Any,
    seed: Any,
    agents: Any,
    visible_cells: Any,
    observability: Any = None,
    created: Any = None,
) -> dict[str, Any]:
    """The validated header record (``created`` defaults to now, UTC)."""
    if not isinstance(map_name, str) or not isinstance(map_hash, str):
        raise ValueError(f"map name and hash must be strings, got {map_name!r} and {map_hash!r}")
    if isinstance(agents, str) or not isinstance(agents, Iterable):
        raise ValueError(f"agents must be a list of names, got {agents!r}")
    agents = list(agents)
    if not agents or not all(isinstance(a, str) and a for a in agents) or len(set(agents)) != len(agents):
        raise ValueError(f"agents must be distinct non-empty names, got {agents!r}")
    if isinstance(visible_cells, np.ndarray):
        visible_cells = visible_cells.tolist()
    if isinstance(visible_cells, (str, Mapping)) or not isinstance(visible_cells, Iterable):
        raise ValueError(f"visible_cells must be a list of [row, col], got {visible_cells!r}")
    cells = []
    for i, cell in enumerate(visible_cells):
        if isinstance(cell, (str, Mapping)) or not hasattr(cell, "__len__") or len(cell) != 2:
            raise ValueError(f"visible_cells[{i}] must be [row, col], got {cell!r}")
        cells.append([_int(cell[0], f"visible_cells[{i}] row", 0), _int(cell[1], f"visible_cells[{i}] col", 0)])
    if observability is not None:
        if isinstance(observability, bool) or not isinstance(observability, (int, float)):
            raise ValueError(f"observability must be a number or null, got {observability!r}")
        observability = float(observability)
    if created is None:
        created = datetime.now(timezone.utc).isoformat(timespec="seconds")
    try:
        stamp = datetime.fromisoformat(created.replace("Z", "+00:00")) if isinstance(created, str) else None
    except ValueError:
        stamp = None
    if stamp is None:
        raise ValueError(f"'created' must be an ISO-8601 time, got {created!r}")
    return {
        "type": "header",
        "format": LOG_FORMAT,
        "version": LOG_VERSION,
        "map": {"name": map_name, "hash": map_hash},
        "config": dict(_mapping(config, "config")),
        "seed": None if seed is None else _int(seed, "seed"),
        "agents": agents,
        "visible_cells": cells,
        "observability": observability,
        "created": created,
    }


def _truth(truth: Any, agents: tuple[str, ...]) -> dict[str, Any]:
    """The validated ``truth`` object of a step; a missing ``interaction`` is taken as null."""
    truth = _mapping(truth, "truth")
    _keys(truth, ("poses", "actions", "executed"), "truth")
    out: dict[str, Any] = {"poses": {}, "actions": {}, "executed": {}, "interaction": None}
    for key in ("poses", "actions", "executed"):
        given = _per_agent(truth[key], agents, f"truth.{key}")
        for a in agents:
            what = f"truth.{key}[{a!r}]"
            out[key][a] = list(_pose(given[a], what)) if key == "poses" else _int(given[a], what, 0, N_ACTIONS)
    inter = truth.get("interaction")
    if inter is not None:
        inter = _mapping(inter, "truth.interaction")
        _keys(inter, ("agents", "profile", "step"), "truth.interaction")
        names, profile = inter["agents"], inter["profile"]
        if not isinstance(names, list | tuple) or len(names) < 2 or len(set(names)) != len(names):
            raise ValueError(f"truth.interaction.agents must list two or more distinct agents, got {names!r}")
        if any(name not in agents for name in names):
            raise ValueError(f"truth.interaction.agents {list(names)} names an agent not among {agents}")
        if not isinstance(profile, list | tuple) or len(profile) != len(names):
            raise ValueError(f"truth.interaction.profile must hold one entry per agent, got {profile!r}")
        if not all(isinstance(p, str) for p in profile):
            raise ValueError(f"truth.interaction.profile must hold strings, got {profile!r}")
        step = _int(inter["step"], "truth.interaction.step", 0)
        out["interaction"] = {"agents": list(names), "profile": list(profile), "step": step}
    return out


def _step(t: Any, subject: Any, seen: Any, truth: Any, agents: tuple[str, ...]) -> dict[str, Any]:
    """The validated step record (``truth`` None leaves the key out: an observation-only step)."""
    seen = _per_agent(seen, agents, "seen")
    record: dict[str, Any] = {
        "type": "step",
        "t": _int(t, "t", 0),
        "subject": list(_pose(subject, "subject")),
        "seen": {a: None if seen[a] is None else list(_pose(seen[a], f"seen[{a!r}]")) for a in agents},
    }
    if truth is not None:
        record["truth"] = _truth(truth, agents)
    return record


def _end(t: Any, outcome: Any, info: Any) -> dict[str, Any]:
    if outcome not in OUTCOMES:
        raise ValueError(f"outcome must be one of {OUTCOMES}, got {outcome!r}")
    return {"type": "end", "t": _int(t, "t", 0), "outcome": outcome, "info": dict(_mapping(info, "info"))}


def _mixed_truth(first_has_truth: bool) -> str:
    return f"every step must carry 'truth' or none may, and step 0 {'does' if first_has_truth else 'does not'}"


def _check_end_t(t: int, n_steps: int) -> None:
    """The end's ``t`` is the last step's t, or one past it (the episode ended on the following transition)."""
    if not max(n_steps - 1, 0) <= t <= n_steps:
        raise ValueError(f"end 't' is {t}, expected {max(n_steps - 1, 0)} or {n_steps} after {n_steps} steps")


def _numpy_to_json(value: Any) -> Any:
    """Let numpy scalars and arrays in ``config`` and ``info`` serialise as plain JSON numbers and lists."""
    if isinstance(value, (np.generic, np.ndarray)):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON-serialisable")


# --- writing ---------------------------------------------------------------------------------------------


class EpisodeLogWriter:
    """Writes one episode log line by line; each record is one ``write`` of a full line, then a flush.

    Use as a context manager. The header is written on construction; call :meth:`step` for t = 0, 1, 2, ...
    and optionally :meth:`end` once. Closing without :meth:`end` leaves a log whose outcome reads as None.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        map_name: str,
        map_hash: str,
        config: Mapping[str, Any],
        seed: int | None,
        agents: Iterable[str],
        visible_cells: Any,
        observability: float | None = None,
        overwrite: bool = False,
    ) -> None:
        header = _header(
            map_name=map_name,
            map_hash=map_hash,
            config=config,
            seed=seed,
            agents=agents,
            visible_cells=visible_cells,
            observability=observability,
        )
        self.path = Path(path)
        self.agents: tuple[str, ...] = tuple(header["agents"])
        self.n_steps = 0
        self._has_truth: bool | None = None
        self._ended = False
        line = self._line(header)  # serialise before creating the file: a bad config leaves nothing behind
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if not overwrite and self.path.exists():
            raise FileExistsError(f"{self.path} exists; pass overwrite=True to replace it")
        self._file = open(self.path, "wb" if overwrite else "xb")  # noqa: SIM115 - closed by close()
        self._write(line)

    @staticmethod
    def _line(record: dict[str, Any]) -> bytes:
        try:
            text = json.dumps(record, ensure_ascii=False, allow_nan=False, default=_numpy_to_json)
        except (TypeError, ValueError) as err:
            raise ValueError(f"{record['type']} record is not JSON-serialisable: {err}") from err
        return (text + "\n").encode("utf-8")

    def _write(self, line: bytes) -> None:
        if self._file.closed:
            raise ValueError(f"{self.path}: the writer is closed")
        self._file.write(line)
        self._file.flush()

    def step(
        self,
        t: int,
        subject: Any,
        seen: Mapping[str, Any],
        truth: Mapping[str, Any] | None = None,
    ) -> None:
        """Record time step ``t`` (must be 0 for the first step, then +1 each call).

        ``subject`` and each ``seen`` value are ``[row, col, heading]`` (``seen`` value None: occluded);
        ``truth`` is ``{"poses", "actions", "executed", "interaction"}`` keyed by agent, or None for an
        observation-only log (then no step of this log may carry truth).
        """
        if self._ended:
            raise ValueError(f"{self.path}: step after the end record")
        record = _step(t, subject, seen, truth, self.agents)
        if record["t"] != self.n_steps:
            raise ValueError(f"step t is {record['t']}, expected {self.n_steps}")
        if self._has_truth is not None and self._has_truth != (truth is not None):
            raise ValueError(_mixed_truth(self._has_truth))
        self._write(self._line(record))
        self._has_truth = truth is not None
        self.n_steps += 1

    def end(self, t: int, outcome: str, info: Mapping[str, Any] | None = None) -> None:
        """Write the end record: ``outcome`` is one of :data:`OUTCOMES`; ``info`` any JSON object."""
        if self._ended:
            raise ValueError(f"{self.path}: the end record was already written")
        record = _end(t, outcome, {} if info is None else info)
        _check_end_t(record["t"], self.n_steps)
        self._write(self._line(record))
        self._ended = True

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> EpisodeLogWriter:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def write_episode_log(
    path: str | Path,
    *,
    steps: Iterable[Mapping[str, Any]],
    end: Mapping[str, Any] | None = None,
    overwrite: bool = False,
    **header: Any,
) -> Path:
    """Write a whole log: ``header`` as for :class:`EpisodeLogWriter`, ``steps`` as dicts with keys
    ``t, subject, seen`` and optionally ``truth``, ``end`` as ``{"t", "outcome", "info"}`` or None."""
    with EpisodeLogWriter(path, overwrite=overwrite, **header) as writer:
        for s in steps:
            writer.step(s["t"], s["subject"], s["seen"], s.get("truth"))
        if end is not None:
            writer.end(end["t"], end["outcome"], end.get("info"))
    return writer.path


# --- reading ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class EpisodeLog:
    """A validated episode log as read-only arrays. T is ``n_steps``, agents are indexed as in ``agents``.

    ``subject`` (T, 3) and ``seen`` (n_agents, T, 3) hold ``[row, col, heading]``; ``seen`` is -1 where the
    patroller was occluded. The truth arrays are None when ``has_truth`` is False (an observation-only log):
    ``truth_poses`` (n_agents, T, 3); ``truth_actions`` and ``truth_executed`` (n_agents, T);
    ``interacting`` (n_agents, T) bool; ``interaction_step`` (n_agents, T), -1 where not interacting;
    ``interaction_profiles`` a length-T list of None or the profile tuple (ordered as that step's agents).
    ``outcome`` is None when the log has no end record (the episode was cut short).
    """

    path: Path
    header: dict[str, Any]
    agents: tuple[str, ...]
    map_name: str
    map_hash: str
    seed: int | None
    visible_cells: IntArray
    outcome: str | None
    end_info: dict[str, Any] | None
    n_steps: int
    subject: IntArray
    seen: IntArray
    truth_poses: IntArray | None
    truth_actions: IntArray | None
    truth_executed: IntArray | None
    interacting: npt.NDArray[np.bool_] | None
    interaction_step: IntArray | None
    interaction_profiles: list[tuple[str, ...] | None] | None

    @property
    def has_truth(self) -> bool:
        """Whether the steps carry ground truth (False for observation-only logs and for empty ones)."""
        return self.truth_poses is not None

    def agent_index(self, agent: str) -> int:
        """The index of ``agent`` along the first axis of the per-agent arrays."""
        if agent not in self.agents:
            raise KeyError(f"unknown agent {agent!r}; the log's agents are {self.agents}")
        return self.agents.index(agent)

    def seen_mask(self, agent: str) -> npt.NDArray[np.bool_]:
        """(T,) bool: True at the steps where L saw ``agent``."""
        return np.asarray(self.seen[self.agent_index(agent), :, 0] >= 0)


def _frozen(values: Any, dtype: Any, shape: tuple[int, ...]) -> Any:
    array = np.array(values, dtype=dtype).reshape(shape)
    array.setflags(write=False)
    return array


def _reject_constant(name: str) -> None:
    raise ValueError(f"{name} is not valid JSON")


def _parse_lines(path: Path, allow_truncated: bool) -> list[dict[str, Any]]:
    """Every line of ``path`` as a JSON object with a string ``type`` (a torn final line is detected)."""
    data = path.read_bytes()
    if not data:
        raise LogError(path, 1, "empty file, expected a header line")
    lines = data.split(b"\n")
    torn = not data.endswith(b"\n")
    if not torn:
        lines.pop()
    records: list[dict[str, Any]] = []
    number = 0
    try:
        for number, raw in enumerate(lines, start=1):  # noqa: B007 - number names the line in the error
            records.append(json.loads(raw.decode("utf-8"), parse_constant=_reject_constant))
    except ValueError as err:  # UnicodeDecodeError and JSONDecodeError included
        raw = lines[number - 1]
        if torn and number == len(lines) and raw.strip():
            if allow_truncated and number > 1:
                return records
            raise LogError(path, number, "truncated record (no closing newline; was the writer interrupted?)") from None
        raise LogError(path, number, f"invalid JSON ({err})" if raw.strip() else "empty line") from None
    for number, record in enumerate(records, start=1):
        if not isinstance(record, dict) or not isinstance(record.get("type"), str):
            raise LogError(path, number, "a record must be a JSON object with a string 'type'")
    return records


def _parse_header(path: Path, head: dict[str, Any], expected_map_hash: str | None) -> dict[str, Any]:
    """The validated header (normalised as the writer writes it), or LogError for line 1."""
    if head["type"] != "header" or head.get("format") != LOG_FORMAT:
        found = f"format {head.get('format')!r}" if head["type"] == "header" else f"first record is {head['type']!r}"
        raise LogError(path, 1, f"not a mirl episode log ({found})")
    try:
        _keys(head, ("version", "map", "config", "seed", "agents", "visible_cells", "created"), "header")
        version = _int(head["version"], "version", 1)
        if version > LOG_VERSION:
            raise ValueError(f"log version {version} is newer than this mirl ({LOG_VERSION})")
        the_map = _mapping(head["map"], "map")
        _keys(the_map, ("name", "hash"), "map")
        fields = {k: head[k] for k in ("config", "seed", "agents", "visible_cells", "created")}
        header = _header(
            map_name=the_map["name"], map_hash=the_map["hash"], observability=head.get("observability"), **fields
        )
    except ValueError as err:
        raise LogError(path, 1, str(err)) from None
    header = {**head, **header, "version": version}  # keeps keys unknown to this version; accepts older ones
    if expected_map_hash is not None and header["map"]["hash"] != expected_map_hash:
        raise LogError(path, 1, f"map hash {header['map']['hash']!r} differs from the expected {expected_map_hash!r}")
    return header


def _parse_body(
    path: Path, records: list[dict[str, Any]], agents: tuple[str, ...]
) -> tuple[list[dict[str, Any]], dict[str, Any] | None]:
    """The validated steps and end record of ``records`` (which start at line 2)."""
    steps: list[dict[str, Any]] = []
    end: dict[str, Any] | None = None
    number = 1
    try:
        for number, record in enumerate(records, start=2):  # noqa: B007 - number names the line in the error
            if end is not None:
                raise ValueError(f"{record['type']!r} record after the end record")
            if record["type"] == "end":
                _keys(record, ("t", "outcome", "info"), "end")
                end = _end(record["t"], record["outcome"], record["info"])
                _check_end_t(end["t"], len(steps))
                continue
            if record["type"] != "step":
                raise ValueError(f"unknown record type {record['type']!r} (expected 'step' or 'end')")
            _keys(record, ("t", "subject", "seen"), "step")
            step = _step(record["t"], record["subject"], record["seen"], record.get("truth"), agents)
            if step["t"] != len(steps):
                raise ValueError(f"'t' is {step['t']}, expected {len(steps)}")
            if "truth" in step:
                _keys(record["truth"], ("interaction",), "truth")
            if steps and ("truth" in steps[0]) != ("truth" in step):
                raise ValueError(_mixed_truth("truth" in steps[0]))
            steps.append(step)
    except ValueError as err:
        raise LogError(path, number, str(err)) from None
    return steps, end


def read_episode_log(
    path: str | Path, *, expected_map_hash: str | None = None, allow_truncated: bool = False
) -> EpisodeLog:
    """Read and validate a log; raise :class:`LogError` naming the file and the first bad line.

    ``expected_map_hash``: refuse a log recorded on another map. ``allow_truncated``: drop a torn final
    line (left by a crash mid-write) instead of raising, so the episode reads as cut short.
    """
    path = Path(path)
    records = _parse_lines(path, allow_truncated)
    header = _parse_header(path, records[0], expected_map_hash)
    agents = tuple(header["agents"])
    steps, end = _parse_body(path, records[1:], agents)
    n, T = len(agents), len(steps)
    seen = [[s["seen"][a] or [-1, -1, -1] for s in steps] for a in agents]
    has_truth = T > 0 and "truth" in steps[0]
    return EpisodeLog(
        path=path,
        header=header,
        agents=agents,
        map_name=header["map"]["name"],
        map_hash=header["map"]["hash"],
        seed=header["seed"],
        visible_cells=_frozen(header["visible_cells"], np.int64, (-1, 2)),
        outcome=None if end is None else end["outcome"],
        end_info=None if end is None else end["info"],
        n_steps=T,
        subject=_frozen([s["subject"] for s in steps], np.int64, (T, 3)),
        seen=_frozen(seen, np.int64, (n, T, 3)),
        **_truth_arrays([s["truth"] for s in steps] if has_truth else None, agents),
    )


def _truth_arrays(truths: list[dict[str, Any]] | None, agents: tuple[str, ...]) -> dict[str, Any]:
    """The truth fields of :class:`EpisodeLog` from the steps' validated ``truth`` objects (None: all None)."""
    keys = ("truth_poses", "truth_actions", "truth_executed", "interacting", "interaction_step")
    if truths is None:
        return dict.fromkeys((*keys, "interaction_profiles"))
    n, T = len(agents), len(truths)
    inters = [tr["interaction"] for tr in truths]
    member = [[i is not None and a in i["agents"] for i in inters] for a in agents]
    return {
        "truth_poses": _frozen([[tr["poses"][a] for tr in truths] for a in agents], np.int64, (n, T, 3)),
        "truth_actions": _frozen([[tr["actions"][a] for tr in truths] for a in agents], np.int64, (n, T)),
        "truth_executed": _frozen([[tr["executed"][a] for tr in truths] for a in agents], np.int64, (n, T)),
        "interacting": _frozen(member, np.bool_, (n, T)),
        "interaction_step": _frozen(
            [[i["step"] if m else -1 for i, m in zip(inters, row, strict=True)] for row in member], np.int64, (n, T)
        ),
        "interaction_profiles": [None if i is None else tuple(i["profile"]) for i in inters],
    }


def iter_episode_logs(directory: str | Path) -> Iterator[Path]:
    """The ``*.jsonl`` files directly in ``directory``, sorted by name (FileNotFoundError if it is no directory)."""
    directory = Path(directory)
    if not directory.is_dir():
        raise FileNotFoundError(f"{directory} is not a directory")
    return iter(sorted(p for p in directory.glob("*.jsonl") if p.is_file()))
