"""The learner grid's table on disk: ``DIR/grid.csv`` (rewritten atomically after every
finished observation window) and ``DIR/grid.json`` (the config, the columns, every run)."""

from __future__ import annotations

import csv
import io
import json
import os
import tempfile
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

from mirl_learn.errors import UsageError
from mirl_learn.experiments.grid.fits import DYNAMICS, Row

__all__ = ["CSV_NAME", "SIDECAR_NAME", "grid_rows", "read_table", "row_key", "row_order", "write_json", "write_table"]

CSV_NAME = "grid.csv"
SIDECAR_NAME = "grid.json"


def row_key(row: Row) -> tuple[float, int, int, str, str]:
    """A row's key: (observability, steps, seed, method, dynamics), one fit."""
    return float(row["observability"]), int(row["steps"]), int(row["seed"]), row["method"], row["dynamics"]


def read_table(path: Path) -> tuple[list[str], list[Row]]:
    """The header and rows of a grid CSV. UsageError if it cannot be read as one."""
    try:
        with path.open(newline="") as f:
            reader = csv.DictReader(f)
            header = list(reader.fieldnames or [])
            rows = [dict(r) for r in reader]
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise UsageError(f"cannot read {path}: {exc}") from None
    need = {"config", "observability", "steps", "seed", "method", "dynamics", "agreement_mean"}
    if not need <= set(header):
        raise UsageError(f"{path} is not a learner grid table (it lacks {sorted(need - set(header))})")
    bad = next((i for i, r in enumerate(rows, start=2) if not _is_row(r)), None)
    if bad is not None:
        raise UsageError(f"{path}, line {bad}: not a row of a learner grid")
    return header, rows


def _is_row(row: Row) -> bool:
    try:
        row_key(row)
    except (TypeError, ValueError):
        return False
    return True


def write_table(path: Path, header: list[str], rows: Iterable[Row], order: Callable[[Row], Any]) -> None:
    """Write the table atomically: a temporary file beside it, then ``os.replace``."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=header, lineterminator="\n")
    writer.writeheader()
    ordered: list[Row] = sorted(rows, key=order)
    writer.writerows(ordered)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", newline="") as f:
            f.write(buf.getvalue())
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_json(path: Path, data: dict[str, Any]) -> None:
    """Write ``data`` as JSON atomically (a temporary file beside it, then ``os.replace``)."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        json.dump(data, f, indent=2)
        f.write("\n")
    os.replace(tmp, path)


def row_order(methods: Sequence[str]) -> Callable[[Row], Any]:
    """The sort key of the table: by window, then ``methods``' order, then dynamics."""
    rank = {m: i for i, m in enumerate(methods)}

    def order(row: Row) -> Any:
        o, s, seed, m, d = row_key(row)
        return o, s, seed, rank.get(m, len(rank)), m, DYNAMICS.index(d) if d in DYNAMICS else 9, d

    return order


def grid_rows(table: str | Path) -> list[Row]:
    """The rows of a grid table: ``table`` is a grid's directory or its grid.csv."""
    path = Path(table)
    if path.is_dir():
        path = path / CSV_NAME
    if not path.is_file():
        raise UsageError(f"no grid table at {path}")
    return read_table(path)[1]
