"""A sweep's results table: its columns, reading it (from the store, or from a CSV table
of before the store, checked line by line), importing such a CSV into a store, and
exporting a store as CSV or Parquet.

One row a trial. The table lives in ``DIR/results.sqlite`` (:mod:`mirl_learn.experiments.store`); its
CSV export has the columns of :func:`result_columns` in that order, one line a row.
"""

from __future__ import annotations

import csv
import hashlib
import io
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mirl_env.files import InputLimitError, atomic_open, read_regular_file
from mirl_learn.errors import MissingDependencyError, UsageError
from mirl_learn.experiments.store import STORE_NAME, create_store, open_store, store_path

if TYPE_CHECKING:
    from mirl_learn.subject.trial import TrialResult

__all__ = [
    "BOUND_COLUMNS",
    "EQUILIBRIUM_COLUMNS",
    "REQUIRED_COLUMNS",
    "bound_values",
    "check_columns",
    "import_results",
    "parse_results_csv",
    "read_results",
    "result_columns",
    "write_csv",
    "write_parquet",
]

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
#: The bound's columns: whether the episode admits an undetected route (1/0) and its
#: earliest arrival (``TrialResult.bound``, ``bound_steps``; values by :func:`bound_values`).
BOUND_COLUMNS = ["bound", "bound_steps"]
#: Whether the most weighted candidate equilibrium is the true one (1/0) and the entropy of
#: the candidates' weights (``TrialResult.equilibrium_correct``, ``equilibrium_entropy``).
EQUILIBRIUM_COLUMNS = ["equilibrium_correct", "equilibrium_entropy"]
#: ...and after them.
_TAIL = [
    "equilibrium",
    *EQUILIBRIUM_COLUMNS,
    "prediction_1",
    "prediction_10",
    *BOUND_COLUMNS,
    "learn_s",
    "plan_s",
    "total_s",
    "error",
]


def result_columns(agents: Sequence[str]) -> list[str]:
    """The columns of a results table whose configs' patrollers are ``agents``: one
    ``lba_<agent>`` accuracy per agent (``lba_patroller_0``, ``lba_patroller_1`` for the
    shipped configs), then one ``agreement_<agent>`` policy agreement per agent, between
    the fixed ones."""
    return [*_HEAD, *(f"lba_{a}" for a in agents), *(f"agreement_{a}" for a in agents), *_TAIL]


def bound_values(result: TrialResult) -> dict[str, Any]:
    """The :data:`BOUND_COLUMNS` cells of ``result``'s row (``bound_steps`` empty without a route)."""
    return {"bound": int(result.bound), "bound_steps": "" if result.bound_steps is None else result.bound_steps}


#: The columns a table needs to be read at all (the figures and the summary read them).
REQUIRED_COLUMNS = (
    "trial_id",
    "config",
    "method",
    "observability",
    "observe_steps",
    "run",
    "outcome",
    "success",
    "detected",
    "timed_out",
    "lba_joint",
    "error",
)
_INTS = ("observe_steps", "run", "seed")
_INTS_OR_EMPTY = ("max_steps", "steps", "go_time", "bound_steps")
#: 1, 0, or empty (not measured, or a failed trial's row).
_FLAGS_OR_EMPTY = ("success", "detected", "timed_out", "bound", "equilibrium_correct")
_FLOATS_OR_EMPTY = (
    "observability",
    "equilibrium_entropy",
    "prediction_1",
    "prediction_10",
    "learn_s",
    "plan_s",
    "total_s",
)
#: Imported tables larger than this are refused (the largest in docs/results is 2 MB).
MAX_CSV_BYTES = 512 * 1024 * 1024


def _known(column: str) -> bool:
    return column in _HEAD or column in _TAIL or column.startswith(("lba_", "agreement_"))


def check_columns(header: Sequence[str], where: str) -> None:
    """UsageError unless ``header`` is a results table's: known columns (those of
    :func:`result_columns`), each once, with every one of :data:`REQUIRED_COLUMNS`."""
    unknown = [c for c in header if not _known(c)]
    missing = [c for c in REQUIRED_COLUMNS if c not in header]
    repeated = sorted({c for c in header if list(header).count(c) > 1})
    if unknown or missing or repeated:
        parts = [f"unknown columns {unknown}" if unknown else "", f"missing {missing}" if missing else ""]
        parts.append(f"repeated {repeated}" if repeated else "")
        raise UsageError(f"{where}: not a results table of `mirl sweep` ({'; '.join(p for p in parts if p)})")


def _number(value: str, kind: type) -> bool:
    """Whether ``value`` reads as a ``kind`` (int or float); a float must be finite (``nan``,
    ``inf`` and ``1e400``, which reads as infinity, are not numbers a trial gives)."""
    try:
        v = kind(value)
    except ValueError:
        return False
    return kind is not float or math.isfinite(v)


def _bad_cell(column: str, value: str) -> str | None:
    """Why ``value`` cannot be in ``column`` (None if it can)."""
    if column == "trial_id":
        return None if value and not any(ch.isspace() for ch in value) else "an empty or blank trial id"
    if column in _INTS and not _number(value, int):
        return f"{column} {value[:40]!r} is not a whole number"
    if column in _INTS_OR_EMPTY and value and not _number(value, int):
        return f"{column} {value[:40]!r} is not a whole number"
    if column in _FLAGS_OR_EMPTY and value not in ("", "0", "1"):
        return f"{column} {value[:40]!r} is not 0 or 1"
    if (
        (column in _FLOATS_OR_EMPTY or column.startswith(("lba_", "agreement_")))
        and value
        and not _number(value, float)
    ):
        return f"{column} {value[:40]!r} is not a finite number"
    return None


def parse_results_csv(
    path: str | Path, *, skip_torn_last_line: bool = False
) -> tuple[list[str], list[list[str]], int | None]:
    """The header and rows of a results CSV, each row checked: ``(header, rows, torn)``.

    The file must be a regular one of at most :data:`MAX_CSV_BYTES` bytes. A last line without
    its newline (as many tools write a file's end) is a row like any
    other when it is complete. One that is cut short, with fewer fields than the header or
    a quote that is never closed (a write that was interrupted), is refused, naming its
    line; with ``skip_torn_last_line`` it is left out and its line number returned as
    ``torn`` (else ``torn`` is None). Only that one physical line is ever left out: a quote
    opened on an earlier line swallows rows, and is an error whatever the flag.

    Anything else that is wrong, a row with another number of fields (e.g. after an
    unterminated quote), a repeated trial id, a cell that is not of its column's kind (a
    number column holding ``nan``, ``inf`` or ``1e400`` included), raises UsageError naming
    the file, the line where that row starts and the column: one bad row never hides the
    others.
    """
    path = Path(path)
    try:
        data = read_regular_file(path, MAX_CSV_BYTES, limit=f"results tables are limited to {MAX_CSV_BYTES:,} bytes")
    except InputLimitError as exc:
        raise UsageError(str(exc)) from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise UsageError(f"{path}, line {line}: not UTF-8 text ({exc.reason})") from None
    # the line a torn write would have left: the last one, when the file does not end with a newline
    unterminated = text.count("\n") + 1 if text and not text.endswith("\n") else None
    reader = csv.reader(io.StringIO(text, newline=""), strict=True)
    header: list[str] | None = None
    rows: list[list[str]] = []
    first_line: dict[str, int] = {}
    torn = None

    def cut_short(line: int, what: str) -> None:
        """Leave out the torn last line ``line`` if allowed, else refuse it."""
        nonlocal torn
        if not skip_torn_last_line:
            raise UsageError(
                f"{path}, line {line}: the last line is cut short ({what}, and no newline at the end: "
                "was the write interrupted?); complete or delete it, or import the rows before it "
                "with `mirl sweep import --skip-torn-last-line`"
            )
        torn = line

    while True:
        line = reader.line_num + 1
        try:
            record = next(reader)
        except StopIteration:
            break
        except csv.Error as exc:
            if header is not None and line == unterminated and str(exc) == "unexpected end of data":
                cut_short(line, "a quote opened on it is never closed")
                break
            raise UsageError(
                f"{path}, line {line}: not valid CSV ({exc}: a quote opened here is never closed?)"
            ) from None
        if not record:
            continue  # a blank line
        if header is None:
            header = record
            check_columns(header, str(path))
            continue
        if len(record) < len(header) and line == unterminated:
            cut_short(line, f"{len(record)} fields, the header has {len(header)}")
            break
        if len(record) != len(header):
            hint = " (an unterminated quote swallows the lines after it)" if reader.line_num > line else ""
            raise UsageError(f"{path}, line {line}: {len(record)} fields, the header has {len(header)}{hint}")
        for column, value in zip(header, record, strict=True):
            why = _bad_cell(column, value)  # names the column
            if why is not None:
                raise UsageError(f"{path}, line {line}: {why}")
        tid = record[0] if header[0] == "trial_id" else record[header.index("trial_id")]
        if tid in first_line:
            raise UsageError(f"{path}, line {line}: trial {tid} is also on line {first_line[tid]}")
        first_line[tid] = line
        rows.append(record)
    if header is None:
        raise UsageError(f"{path}: empty (no header line)")
    return header, rows, torn


def write_csv(path: str | Path, columns: Sequence[str], rows: Iterable[dict[str, str]]) -> int:
    """Write ``rows`` as a CSV table with ``columns`` (the format ``mirl sweep`` always wrote:
    a header line, ``\\n`` line ends, minimal quoting), atomically. Returns the row count."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    n = 0
    for row in rows:
        writer.writerow([row.get(c, "") for c in columns])
        n += 1
    with atomic_open(path) as fh:
        fh.write(buf.getvalue().encode("utf-8"))
    return n


def write_parquet(path: str | Path, columns: Sequence[str], rows: Sequence[dict[str, str]]) -> int:
    """Write ``rows`` as a Parquet table of string columns (needs pyarrow), atomically."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise MissingDependencyError(
            "--format parquet needs pyarrow, which is not installed (pip install pyarrow); --format csv needs nothing"
        ) from None
    table = pa.table({c: pa.array([r.get(c, "") for r in rows], type=pa.string()) for c in columns})
    with atomic_open(path) as fh:
        pq.write_table(table, fh)
    return len(rows)


def read_results(directory: str | Path) -> list[dict[str, str]]:
    """The rows of a sweep's results: its store (``DIR/results.sqlite``, opened read-only),
    else a ``DIR/results.csv`` from before the store, checked line by line
    (:func:`parse_results_csv`; a torn last line is refused)."""
    directory = Path(directory)
    if directory.exists() and not directory.is_dir():
        raise NotADirectoryError(f"{directory}: a file; give a sweep's results directory")
    if store_path(directory).exists():
        with open_store(directory, readonly=True) as store:
            return store.rows()
    path = directory / "results.csv"
    if path.is_file():
        header, rows, _ = parse_results_csv(path)
        return [dict(zip(header, r, strict=True)) for r in rows]
    if not directory.exists():
        raise FileNotFoundError(f"{directory}: no such results directory")
    raise FileNotFoundError(f"{directory}: no results store ({STORE_NAME}) and no results.csv in it")


def import_results(csv_path: str | Path, directory: str | Path, *, skip_torn_last_line: bool = False) -> dict[str, Any]:
    """A new store in ``directory`` holding the rows of the results CSV ``csv_path`` (checked
    by :func:`parse_results_csv`; ``skip_torn_last_line`` as there), with its own columns, so
    that exporting it gives the same file back (with a newline after its last row). Its
    identity records where the rows came from (what made them is unknown, so a sweep into
    it needs ``--force-identity``). Returns ``{"rows", "torn", "store"}``: ``torn`` is the
    line number of a torn last line left out, else None. FileExistsError if ``directory``
    already holds a store."""
    csv_path = Path(csv_path)
    if not csv_path.is_file():
        if csv_path.is_dir():
            raise IsADirectoryError(f"{csv_path}: a directory; give the results CSV file")
        raise FileNotFoundError(f"{csv_path}: no such results table")
    if store_path(directory).exists():
        raise FileExistsError(f"{store_path(directory)} exists; import into a new --out directory")
    header, rows, torn = parse_results_csv(csv_path, skip_torn_last_line=skip_torn_last_line)
    if header[0] != "trial_id":  # the store's key comes first
        order = ["trial_id", *(c for c in header if c != "trial_id")]
        rows = [[r[header.index(c)] for c in order] for r in rows]
        header = order
    identity = {
        "imported_from": str(csv_path.resolve()),
        "sha256": hashlib.sha256(csv_path.read_bytes()).hexdigest(),
    }
    with create_store(directory, header, identity, rows) as store:
        if store.identity != identity or store.count() != len(rows):
            raise FileExistsError(f"{store.path}: another process created a store here at the same time")
        return {"rows": len(rows), "torn": torn, "store": str(store.path)}
