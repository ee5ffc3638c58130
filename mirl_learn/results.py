"""A results table (``DIR/results.csv``): its columns, and reading and appending rows safely.

One row a trial. Each row is one write of a whole line from a single writer, flushed and
synced, so a crash leaves no torn row; a torn tail (the machine itself died) is cut off
before a table is appended to again. A table is only ever appended to with the columns it
has.
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from mirl_learn.errors import UsageError

__all__ = ["RowWriter", "completed_ids", "read_results", "result_columns"]

#: The columns of a results table before the per-agent accuracies...
_HEAD = [
    "trial_id",
    "config",
    "method",
    "observability",
    "observe_steps",
    "max_steps",
    "run",
    "seed",
    "outcome",
    "success",
    "detected",
    "timed_out",
    "steps",
    "go_time",
    "lba_joint",
]
#: ...and after them.
_TAIL = ["equilibrium", "prediction_1", "prediction_10", "learn_s", "plan_s", "total_s", "error"]


def result_columns(agents: Sequence[str]) -> list[str]:
    """The columns of a results table whose configs' patrollers are ``agents``: one
    ``lba_<agent>`` accuracy per agent (``lba_patroller_0``, ``lba_patroller_1`` for the
    shipped configs) between the fixed ones."""
    return [*_HEAD, *(f"lba_{a}" for a in agents), *_TAIL]


def completed_ids(path: Path, columns: list[str]) -> set[str]:
    """Trial ids already in the table; cuts a torn last line (no newline) off first."""
    if not path.exists():
        return set()
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        cut = data.rfind(b"\n") + 1
        with open(path, "r+b") as fh:
            fh.truncate(cut)
        data = data[:cut]
    reader = csv.DictReader(io.StringIO(data.decode("utf-8")))
    if reader.fieldnames is not None and list(reader.fieldnames) != columns:
        raise UsageError(
            f"{path} has other columns than this sweep writes "
            f"(missing {[c for c in columns if c not in reader.fieldnames]}, "
            f"unknown {[c for c in reader.fieldnames if c not in columns]}); "
            "rows would not line up: sweep into a new --out directory"
        )
    return {r["trial_id"] for r in reader if r.get("trial_id")}


def read_results(directory: str | Path) -> list[dict[str, str]]:
    """The rows of ``DIR/results.csv`` (complete lines only)."""
    path = Path(directory) / "results.csv"
    text = path.read_text(encoding="utf-8")
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    return list(csv.DictReader(io.StringIO(text)))


class RowWriter:
    """Appends whole rows: one write of one line each, flushed and synced."""

    def __init__(self, path: Path, columns: list[str]):
        self.path = path
        self.columns = columns
        new = not path.exists() or path.stat().st_size == 0
        self.fh = open(path, "a", encoding="utf-8", newline="")  # noqa: SIM115 - closed in close()
        if new:
            self._line(columns)

    def _line(self, values: Iterable[Any]) -> None:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(list(values))
        self.fh.write(buf.getvalue())
        self.fh.flush()
        os.fsync(self.fh.fileno())

    def row(self, row: dict[str, Any]) -> None:
        self._line(row.get(c, "") for c in self.columns)

    def close(self) -> None:
        self.fh.close()
