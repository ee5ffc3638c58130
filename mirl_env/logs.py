"""Episode logs: versioned, append-safe JSON Lines (the format is specified in ``docs/log-format.md``).

A log is one header line, one ``step`` line per time step and optionally one ``end`` line::

    {"type": "header", "format": "mirl-episode-log", "version": 1, "map": {...}, "agents": [...], ...}
    {"type": "step", "t": 0, "subject": [r, c, h], "seen": {...}, "truth": {...}}
    {"type": "end", "t": 49, "outcome": "goal", "info": {}}

``seen`` is what the subject L observed; ``truth`` (optional) is ground truth kept apart for evaluation.
Each record is a pydantic model below (:class:`HeaderRecord`, :class:`StepRecord`, :class:`EndRecord`), used
by both sides: :class:`EpisodeLogWriter` validates and writes each record as one complete line and flushes it,
so a crash leaves at most one torn final line; :func:`read_episode_log` validates every line and raises
:class:`LogError` naming the file, the 1-based line number and the field.
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
import numpy.typing as npt

from mirl_env.errors import IncompleteLogWarning
from mirl_env.files import MAX_DEPTH, InputLimitError, json_too_deep, read_regular_file
from mirl_env.log_records import (
    LOG_FORMAT,
    LOG_VERSION,
    OUTCOMES,
    EndRecord,
    HeaderRecord,
    LogError,
    RecordSequence,
    StepRecord,
    Truth,
    json_record,
    validate_record,
)

__all__ = [
    "LOG_FORMAT",
    "LOG_VERSION",
    "MAX_LOG_BYTES",
    "OUTCOMES",
    "EpisodeLog",
    "EpisodeLogWriter",
    "IncompleteLogWarning",
    "LogError",
    "iter_episode_logs",
    "read_episode_log",
    "write_episode_log",
]

IntArray = npt.NDArray[np.int64]

#: The largest episode log read: about half a million steps of two patrollers with truth
#: (a step line is a few hundred bytes; the paper's episodes have hundreds of steps).
MAX_LOG_BYTES = 256 * 1024 * 1024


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
        fields = {
            "version": LOG_VERSION,
            "map": {"name": map_name, "hash": map_hash},
            "config": config,
            "seed": seed,
            "agents": agents,
            "visible_cells": visible_cells,
            "observability": observability,
            "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        }
        header = validate_record(HeaderRecord, json_record(fields), "header")
        self.path = Path(path)
        self.agents: tuple[str, ...] = tuple(header.agents)
        self._records = RecordSequence(self.agents)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if not overwrite and self.path.exists():
            raise FileExistsError(f"{self.path} exists; pass overwrite=True to replace it")
        self._file = open(self.path, "wb" if overwrite else "xb")  # noqa: SIM115 - closed by close()
        self._write("header", {"format": LOG_FORMAT, **header.model_dump()})

    def _write(self, kind: str, fields: dict[str, Any]) -> None:
        """One validated record as one line (its config or info was made plain JSON: it always serialises)."""
        if self._file.closed:
            raise ValueError(f"{self.path}: the writer is closed")
        self._file.write((json.dumps({"type": kind, **fields}, ensure_ascii=False) + "\n").encode("utf-8"))
        self._file.flush()

    def step(self, t: int, subject: Any, seen: Mapping[str, Any], truth: Mapping[str, Any] | None = None) -> None:
        """Record time step ``t`` (must be 0 for the first step, then +1 each call).

        ``subject`` and each ``seen`` value are ``[row, col, heading]`` (``seen`` value None: occluded);
        ``truth`` is ``{"poses", "actions", "executed", "interaction"}`` keyed by agent, or None for an
        observation-only log (then no step of this log may carry truth).
        """
        if isinstance(truth, Mapping):
            truth = {"interaction": None, **truth}
        step = self._records.step(json_record({"t": t, "subject": subject, "seen": seen, "truth": truth}))
        self._write("step", step.model_dump(exclude={"truth"} if step.truth is None else None))

    def end(self, t: int, outcome: str, info: Mapping[str, Any] | None = None) -> None:
        """Write the end record: ``outcome`` is one of :data:`OUTCOMES`; ``info`` any JSON object."""
        end = self._records.end(json_record({"t": t, "outcome": outcome, "info": {} if info is None else info}))
        self._write("end", end.model_dump())

    @property
    def n_steps(self) -> int:
        """The number of steps written so far."""
        return self._records.n_steps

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


class _Overflow(ValueError):
    pass


def _finite_float(text: str) -> float:
    """A JSON number with a fraction or exponent as a float; one beyond a float's range (``1e400``,
    which Python would read as infinity) is refused, anywhere in the record."""
    value = float(text)
    if not math.isfinite(value):
        raise _Overflow(f"number {text} is beyond a float's range (JSON has no infinity)")
    return value


class _TooDeep(ValueError):
    pass


_TOO_DEEP = f"arrays and objects nested deeper than {MAX_DEPTH} levels (mirl_env.files.MAX_DEPTH)"


def _parse_lines(path: Path, allow_truncated: bool) -> list[dict[str, Any]]:
    """Every line of ``path`` as a JSON object with a string ``type`` (a torn final line is detected)."""
    try:
        data = read_regular_file(path, MAX_LOG_BYTES, limit=f"an episode log is at most {MAX_LOG_BYTES:,} bytes")
    except InputLimitError as exc:
        raise LogError(path, None, exc.problem) from None
    if not data:
        raise LogError(path, 1, "empty file, expected a header line")
    lines = data.split(b"\n")
    torn = lines.pop() or None  # the text after the last newline: a line the writer did not finish
    records: list[dict[str, Any]] = []
    for number, raw in enumerate([*lines, torn] if torn else lines, start=1):
        try:
            if json_too_deep(raw):  # json.loads would exhaust the stack
                raise _TooDeep(_TOO_DEEP)
            record = json.loads(raw.decode("utf-8"), parse_constant=_reject_constant, parse_float=_finite_float)
        except RecursionError:  # not expected after the check above; one clear line all the same
            raise LogError(path, number, _TOO_DEEP) from None
        except ValueError as err:  # UnicodeDecodeError and JSONDecodeError included
            if torn is not None and number > len(lines) and raw.strip():
                if allow_truncated and number > 1:
                    break
                raise LogError(
                    path, number, "truncated record (no closing newline; was the writer interrupted?)"
                ) from None
            if isinstance(err, _Overflow | _TooDeep):
                raise LogError(path, number, str(err)) from None
            raise LogError(path, number, f"invalid JSON ({err})" if raw.strip() else "empty line") from None
        if not isinstance(record, dict) or not isinstance(record.get("type"), str):
            raise LogError(path, number, "a record must be a JSON object with a string 'type'")
        records.append(record)
    return records


def read_episode_log(
    path: str | Path, *, expected_map_hash: str | None = None, allow_truncated: bool = False
) -> EpisodeLog:
    """Read and validate a log; raise :class:`LogError` naming the file and the first bad line.

    ``expected_map_hash``: refuse a log recorded on another map. ``allow_truncated``: drop a torn final
    line (left by a crash mid-write) instead of raising, so the episode reads as cut short. A log
    without an end record is read with an :class:`IncompleteLogWarning` naming the file. The file must
    be a regular one of at most :data:`MAX_LOG_BYTES` bytes, each record nested at most
    :data:`mirl_env.files.MAX_DEPTH` levels deep (a LogError otherwise).
    """
    path = Path(path)
    records = _parse_lines(path, allow_truncated)
    head, number = records[0], 1
    if head["type"] != "header" or head.get("format") != LOG_FORMAT:
        found = f"format {head.get('format')!r}" if head["type"] == "header" else f"first record is {head['type']!r}"
        raise LogError(path, 1, f"not a mirl episode log ({found})")
    steps: list[StepRecord] = []
    end: EndRecord | None = None
    try:
        if isinstance(version := head.get("version"), int) and version > LOG_VERSION:  # a newer layout may differ
            raise ValueError(f"log version {version} is newer than this mirl ({LOG_VERSION})")
        header = validate_record(HeaderRecord, head, "header")
        if expected_map_hash is not None and header.map.hash != expected_map_hash:
            raise ValueError(f"map hash {header.map.hash!r} differs from the expected {expected_map_hash!r}")
        agents = tuple(header.agents)
        sequence = RecordSequence(agents)
        for number, record in enumerate(records[1:], start=2):  # noqa: B007 - number names the line in the error
            if record["type"] == "step":
                steps.append(sequence.step(record))
            elif record["type"] == "end":
                end = sequence.end(record)
            else:
                raise ValueError(f"unknown record type {record['type']!r} (expected 'step' or 'end')")
    except ValueError as err:
        raise LogError(path, number, str(err)) from None
    n, T = len(agents), len(steps)
    if end is None:
        warnings.warn(
            IncompleteLogWarning(
                f"{path}: no end record after line {len(records)} (the episode was cut short, or is still "
                f"being recorded): read as {T} steps with outcome None"
            ),
            stacklevel=2,
        )
    unseen = [-1, -1, -1]
    seen = [[unseen if (p := s.seen[a]) is None else p.as_list() for s in steps] for a in agents]
    truths = [s.truth for s in steps if s.truth is not None]
    return EpisodeLog(
        path=path,
        header={**head, **header.model_dump()},  # keeps keys unknown to this version
        agents=agents,
        map_name=header.map.name,
        map_hash=header.map.hash,
        seed=header.seed,
        visible_cells=_frozen([c.as_list() for c in header.visible_cells], np.int64, (-1, 2)),
        outcome=None if end is None else end.outcome,
        end_info=None if end is None else end.info,
        n_steps=T,
        subject=_frozen([s.subject.as_list() for s in steps], np.int64, (T, 3)),
        seen=_frozen(seen, np.int64, (n, T, 3)),
        **_truth_arrays(truths or None, agents),  # every step carries truth, or none does
    )


def _truth_arrays(truths: list[Truth] | None, agents: tuple[str, ...]) -> dict[str, Any]:
    """The truth fields of :class:`EpisodeLog` from the steps' validated ``truth`` objects (None: all None)."""
    keys = ("truth_poses", "truth_actions", "truth_executed", "interacting", "interaction_step")
    if truths is None:
        return dict.fromkeys((*keys, "interaction_profiles"))
    n, T = len(agents), len(truths)
    inters = [tr.interaction for tr in truths]
    steps = [[-1 if i is None or a not in i.agents else i.step for i in inters] for a in agents]
    return {
        "truth_poses": _frozen([[tr.poses[a].as_list() for tr in truths] for a in agents], np.int64, (n, T, 3)),
        "truth_actions": _frozen([[tr.actions[a] for tr in truths] for a in agents], np.int64, (n, T)),
        "truth_executed": _frozen([[tr.executed[a] for tr in truths] for a in agents], np.int64, (n, T)),
        "interacting": _frozen(np.array(steps) >= 0, np.bool_, (n, T)),
        "interaction_step": _frozen(steps, np.int64, (n, T)),
        "interaction_profiles": [None if i is None else tuple(i.profile) for i in inters],
    }


def iter_episode_logs(directory: str | Path) -> Iterator[Path]:
    """The ``*.jsonl`` files directly in ``directory``, sorted by name (FileNotFoundError if it is no directory)."""
    directory = Path(directory)
    if not directory.is_dir():
        raise FileNotFoundError(f"{directory} is not a directory")
    return iter(sorted(p for p in directory.glob("*.jsonl") if p.is_file()))
