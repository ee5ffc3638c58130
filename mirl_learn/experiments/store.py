"""The results store of a sweep: ``DIR/results.sqlite``, SQLite (the standard library's) in WAL mode.

Tables::

    meta(key PRIMARY KEY, value)         format, columns (JSON: the table's columns in export
                                         order), identity (JSON: what the rows were made from)
    results(trial_id PRIMARY KEY, ...)   one row a trial, one TEXT column per result column,
                                         each cell the text the CSV export writes
    claims(trial_id PRIMARY KEY, owner, host, pid, pid_start, claimed_at)
                                         the trials a live process is running now
    attempts(trial_id PRIMARY KEY, owner, written_at, attempts)
                                         who wrote each row last, when, and how many times

Every write is one transaction (``BEGIN IMMEDIATE`` ... ``COMMIT``): a row is there whole or
not at all, and the primary key keeps one row a trial. Processes cooperate through
``claims``: a process runs a trial only after claiming it in a transaction that checks that
no row and no live claim exists; it writes the row and drops the claim in one more. A claim
whose process is gone (same host: the pid is not alive, or now belongs to a process started
at another time; another host: older than :data:`FOREIGN_CLAIM_SECONDS`) is taken over, so
a killed sweep's trials run again, once. A successful row is never replaced; a failed one is
replaced by the next attempt (a rerun retries failures unless told not to).

SQLite's WAL mode needs the processes on one host (shared memory): keep the directory on a
local disk, not a network file system. A store is created whole (built under a temporary
name and linked into place), so a directory never holds half of one.
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import sqlite3
import time
import urllib.parse
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

from mirl_env.files import MAX_DEPTH, json_too_deep
from mirl_learn.errors import UsageError
from mirl_learn.experiments.claims import FOREIGN_CLAIM_SECONDS, Owner, claim_alive

__all__ = [
    "FOREIGN_CLAIM_SECONDS",
    "FORMAT",
    "STORE_NAME",
    "Owner",
    "SweepStore",
    "create_store",
    "identity_differences",
    "open_store",
    "store_path",
]

STORE_NAME = "results.sqlite"
FORMAT = "mirl-sweep-store/1"
#: How long a writer waits for another's transaction before giving up (they last milliseconds).
BUSY_SECONDS = 60.0

#: The SQLite errors that are about the file or the disk, not about our SQL.
_FILE_PROBLEMS = (
    "unable to open",
    "readonly",
    "read-only",
    "disk is full",
    "disk i/o",
    "not a database",
    "malformed",
    "locked",
    "no such table",
)


def store_path(directory: str | Path) -> Path:
    """``DIR/results.sqlite``."""
    return Path(directory) / STORE_NAME


def _q(name: str) -> str:
    """``name`` as a quoted SQL identifier (column names come from configs' agent names)."""
    return '"' + name.replace('"', '""') + '"'


def _cell(value: Any) -> str:
    """A value as the CSV export writes it (``csv.writer``'s ``str()``, None empty)."""
    return "" if value is None else str(value)


@contextlib.contextmanager
def _file_errors(path: Path) -> Iterator[None]:
    """SQLite errors about the file or the disk as UsageError naming ``path``; others (bugs) unchanged."""
    try:
        yield
    except sqlite3.DatabaseError as exc:
        text = str(exc)
        if not any(p in text.lower() for p in _FILE_PROBLEMS):
            raise
        raise UsageError(
            f"{path}: {text} (is it a results store written by `mirl sweep`, on a writable local disk?)"
        ) from None


def identity_differences(stored: Any, current: Any, prefix: str = "") -> list[str]:
    """The dotted fields where two identities differ, each as ``field: X in the store, Y now``."""

    def show(v: Any) -> str:
        return json.dumps(v, default=str)[:80]

    if isinstance(stored, dict) and isinstance(current, dict):
        out = []
        for key in sorted(set(stored) | set(current), key=str):
            name = f"{prefix}.{key}" if prefix else str(key)
            if key not in stored:
                out.append(f"{name}: not in the store, {show(current[key])} now")
            elif key not in current:
                out.append(f"{name}: {show(stored[key])} in the store, none now")
            else:
                out += identity_differences(stored[key], current[key], name)
        return out
    if stored == current:
        return []
    return [f"{prefix or '(identity)'}: {show(stored)} in the store, {show(current)} now"]


def _meta_json(path: Path, meta: dict[str, Any], key: str, default: str) -> Any:
    """The JSON value of ``key`` in the ``meta`` table (``default`` when absent), or UsageError
    naming the store and the key: not text, not JSON, or nested deeper than :data:`MAX_DEPTH`."""
    text = meta.get(key, default)
    if not isinstance(text, str):
        raise UsageError(f"{path}: meta {key!r} is not text but {type(text).__name__} (a damaged store?)")
    if json_too_deep(text):
        raise UsageError(f"{path}: meta {key!r} nests deeper than {MAX_DEPTH} levels (a damaged store?)")
    try:
        return json.loads(text)
    except ValueError as exc:
        raise UsageError(f"{path}: meta {key!r} is not valid JSON ({exc}; a damaged store?)") from None


def _read_meta(path: Path, conn: sqlite3.Connection) -> tuple[list[str], dict[str, Any]]:
    """The store's columns and identity from its ``meta`` table (UsageError naming the store and
    the key if that table is not what :func:`create_store` writes)."""
    with _file_errors(path):
        meta = dict(conn.execute("SELECT key, value FROM meta").fetchall())
    if meta.get("format") != FORMAT:
        raise UsageError(f"{path}: not a {FORMAT} store (format {meta.get('format')!r})")
    columns = _meta_json(path, meta, "columns", "[]")
    if not isinstance(columns, list) or not columns or not all(isinstance(c, str) for c in columns):
        raise UsageError(f"{path}: meta 'columns' is missing or not a list of column names (a damaged store?)")
    identity = _meta_json(path, meta, "identity", "{}")
    if not isinstance(identity, dict):
        raise UsageError(f"{path}: meta 'identity' is not a JSON object (a damaged store?)")
    return columns, identity


class SweepStore:
    """An open store (see the module's docstring). Use :func:`create_store` / :func:`open_store`."""

    def __init__(self, path: Path, conn: sqlite3.Connection, *, writable: bool):
        self.path = path
        self.conn = conn
        self.writable = writable
        try:
            self._columns, self._identity = _read_meta(path, conn)
        except BaseException:
            conn.close()
            raise

    # -- reading -----------------------------------------------------------------------------------------------

    @property
    def columns(self) -> list[str]:
        """The table's columns, in the order the export writes them."""
        return list(self._columns)

    @property
    def identity(self) -> dict[str, Any]:
        """What the rows were made from (the spec, the configs' and maps' hashes, the code version)."""
        return self._identity

    def rows(self) -> list[dict[str, str]]:
        """Every row, in the order they were first written, as ``{column: text}``."""
        cols = ", ".join(_q(c) for c in self._columns)
        with _file_errors(self.path):
            cur = self.conn.execute(f"SELECT {cols} FROM results ORDER BY rowid")
            return [dict(zip(self._columns, r, strict=True)) for r in cur]

    def count(self) -> int:
        with _file_errors(self.path):
            return int(self.conn.execute("SELECT COUNT(*) FROM results").fetchone()[0])

    def settled(self, *, retry: bool) -> set[str]:
        """The trial ids that need no run: those with a row, or (``retry``) with a successful row."""
        sql = "SELECT trial_id FROM results" + (" WHERE error = ''" if retry else "")
        with _file_errors(self.path):
            return {r[0] for r in self.conn.execute(sql)}

    def claims(self) -> list[dict[str, Any]]:
        """The claims now in the store (live or not)."""
        with _file_errors(self.path):
            cur = self.conn.execute("SELECT trial_id, owner, host, pid, pid_start, claimed_at FROM claims")
            keys = ("trial_id", "owner", "host", "pid", "pid_start", "claimed_at")
            return [dict(zip(keys, r, strict=True)) for r in cur]

    # -- writing -----------------------------------------------------------------------------------------------

    @contextlib.contextmanager
    def _tx(self) -> Iterator[sqlite3.Connection]:
        """One write transaction, taken before reading (``BEGIN IMMEDIATE``): all of it or nothing."""
        if not self.writable:
            raise UsageError(f"{self.path}: opened read-only")
        with _file_errors(self.path):
            self.conn.execute("BEGIN IMMEDIATE")
            try:
                yield self.conn
            except BaseException:
                self.conn.execute("ROLLBACK")
                raise
            self.conn.execute("COMMIT")

    def set_identity(self, identity: dict[str, Any]) -> None:
        with self._tx() as c:
            c.execute("INSERT OR REPLACE INTO meta VALUES ('identity', ?)", (json.dumps(identity, sort_keys=True),))
        self._identity = identity

    def add_columns(self, columns: Sequence[str]) -> None:
        """Make ``columns`` part of the table (new ones empty in older rows); the export order
        becomes ``columns`` followed by the table's others."""
        with self._tx() as c:
            have = json.loads(c.execute("SELECT value FROM meta WHERE key = 'columns'").fetchone()[0])
            new = [x for x in columns if x not in have]
            for x in new:
                c.execute(f"ALTER TABLE results ADD COLUMN {_q(x)} TEXT NOT NULL DEFAULT ''")
            merged = [*columns, *(x for x in have if x not in columns)]
            if merged != have:
                c.execute("UPDATE meta SET value = ? WHERE key = 'columns'", (json.dumps(merged),))
        self._columns = merged

    def claim(self, trial_id: str, owner: Owner, *, retry: bool, since: float) -> str:
        """Claim one trial for ``owner``: ``"claimed"``; ``"done"`` when it needs no run (a
        successful row; a failed one unless ``retry``, or written at or after ``since``, this
        run's start); ``"busy"`` while another live process holds it. A dead process's claim
        is taken over."""
        now = time.time()
        with self._tx() as c:
            row = c.execute(
                "SELECT r.error, a.written_at FROM results r LEFT JOIN attempts a USING (trial_id) WHERE r.trial_id = ?",
                (trial_id,),
            ).fetchone()
            if row is not None and (row[0] == "" or not retry or (row[1] is not None and row[1] >= since)):
                return "done"
            held = c.execute(
                "SELECT owner, host, pid, pid_start, claimed_at FROM claims WHERE trial_id = ?", (trial_id,)
            ).fetchone()
            if held is not None and held[0] != owner.id and claim_alive(held[1], held[2], held[3], held[4], now):
                return "busy"
            c.execute(
                "INSERT OR REPLACE INTO claims VALUES (?, ?, ?, ?, ?, ?)",
                (trial_id, owner.id, owner.host, owner.pid, owner.pid_start, now),
            )
        return "claimed"

    def put(self, row: dict[str, Any], owner: Owner) -> bool:
        """Write a trial's row and drop ``owner``'s claim on it, in one transaction. A failed
        row replaces a failed one, never a successful one. Returns whether the row was written."""
        values = [_cell(row.get(c)) for c in self._columns]
        cols = ", ".join(_q(c) for c in self._columns)
        marks = ", ".join("?" for _ in self._columns)
        update = ", ".join(f"{_q(c)} = excluded.{_q(c)}" for c in self._columns if c != "trial_id")
        now = time.time()
        with self._tx() as c:
            cur = c.execute(
                f"INSERT INTO results ({cols}) VALUES ({marks}) "
                f"ON CONFLICT (trial_id) DO UPDATE SET {update} WHERE results.error != ''",
                values,
            )
            written = cur.rowcount > 0
            if written:
                c.execute(
                    "INSERT INTO attempts VALUES (?, ?, ?, 1) ON CONFLICT (trial_id) DO UPDATE SET "
                    "owner = excluded.owner, written_at = excluded.written_at, attempts = attempts.attempts + 1",
                    (row["trial_id"], owner.id, now),
                )
            c.execute("DELETE FROM claims WHERE trial_id = ? AND owner = ?", (row["trial_id"], owner.id))
            # the claims this owner still holds are alive: say so (for claims seen from another host)
            c.execute("UPDATE claims SET claimed_at = ? WHERE owner = ?", (now, owner.id))
        return written

    def release(self, owner: Owner) -> None:
        """Drop every claim of ``owner`` (its unfinished trials become free to run)."""
        with self._tx() as c:
            c.execute("DELETE FROM claims WHERE owner = ?", (owner.id,))

    def close(self) -> None:
        self.conn.close()

    def __enter__(self) -> SweepStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _connect(path: Path, *, readonly: bool = False, immutable: bool = False) -> sqlite3.Connection:
    if readonly and os.access(path, os.W_OK) and os.access(path.parent, os.W_OK):
        # a reader that may write the WAL's files, and so remove them on closing as the last connection
        conn = sqlite3.connect(path, timeout=BUSY_SECONDS, isolation_level=None)
        conn.execute("PRAGMA query_only = ON")
    elif readonly:
        uri = f"file:{urllib.parse.quote(str(path.resolve()))}?mode=ro" + ("&immutable=1" if immutable else "")
        conn = sqlite3.connect(uri, uri=True, timeout=BUSY_SECONDS, isolation_level=None)
    else:
        conn = sqlite3.connect(path, timeout=BUSY_SECONDS, isolation_level=None)
        conn.execute("PRAGMA journal_mode = WAL")
        conn.execute("PRAGMA synchronous = NORMAL")  # in WAL mode: consistent after a crash, no torn transaction
    return conn


def _schema(conn: sqlite3.Connection, columns: Sequence[str], identity: dict[str, Any]) -> None:
    if not columns or columns[0] != "trial_id" or len(set(columns)) != len(columns):
        raise ValueError(f"a store's columns start with trial_id and repeat none, got {list(columns)}")
    body = ", ".join(f"{_q(c)} TEXT NOT NULL DEFAULT ''" for c in columns[1:])
    conn.execute("CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)")
    conn.execute(f"CREATE TABLE results (trial_id TEXT PRIMARY KEY, {body})")
    conn.execute(
        "CREATE TABLE claims (trial_id TEXT PRIMARY KEY, owner TEXT NOT NULL, host TEXT NOT NULL, "
        "pid INTEGER NOT NULL, pid_start TEXT NOT NULL, claimed_at REAL NOT NULL)"
    )
    conn.execute(
        "CREATE TABLE attempts (trial_id TEXT PRIMARY KEY, owner TEXT NOT NULL, written_at REAL NOT NULL, "
        "attempts INTEGER NOT NULL)"
    )
    conn.executemany(
        "INSERT INTO meta VALUES (?, ?)",
        [
            ("format", FORMAT),
            ("columns", json.dumps(list(columns))),
            ("identity", json.dumps(identity, sort_keys=True)),
            ("created", time.strftime("%Y-%m-%dT%H:%M:%S%z")),
        ],
    )


def create_store(
    directory: str | Path,
    columns: Sequence[str],
    identity: dict[str, Any],
    rows: Iterable[Sequence[str]] = (),
) -> SweepStore:
    """A new store in ``directory`` with ``columns`` and ``identity`` (and ``rows``, cells in
    column order, e.g. an imported table), opened for writing. Built under a temporary name
    and linked into place: if another process made one first, that one is opened instead
    (the caller then checks its identity). FileExistsError if ``directory`` is a file."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    path = store_path(directory)
    tmp = directory / f".{STORE_NAME}.{os.getpid()}.{secrets.token_hex(4)}.tmp"
    try:
        with _file_errors(path):  # the store the user asked for, not its temporary name
            conn = sqlite3.connect(tmp, isolation_level=None)
            try:
                conn.execute("PRAGMA journal_mode = WAL")
                conn.execute("BEGIN")
                _schema(conn, columns, identity)
                marks = ", ".join("?" for _ in columns)
                conn.executemany(f"INSERT INTO results VALUES ({marks})", rows)
                conn.execute("COMMIT")
            finally:
                conn.close()  # the last connection: checkpoints the WAL into the file and removes it
        try:
            os.link(tmp, path)  # atomic, and fails if a store is already there
        except FileExistsError:
            pass
        except OSError:  # a file system without hard links
            if not path.exists():
                os.replace(tmp, path)
    finally:
        for p in (tmp, tmp.with_name(tmp.name + "-wal"), tmp.with_name(tmp.name + "-shm")):
            p.unlink(missing_ok=True)
    return open_store(directory)


def open_store(directory: str | Path, *, readonly: bool = False) -> SweepStore:
    """The store in ``directory``; FileNotFoundError without one. ``readonly`` opens it
    without writing anything (also on a read-only disk)."""
    path = store_path(directory)
    if not path.is_file():
        if path.is_dir():
            raise IsADirectoryError(f"{path}: expected a results store (a file), found a directory")
        if path.exists():  # a FIFO or a device (SQLite would only say "disk I/O error")
            raise UsageError(f"{path}: not a regular file; expected a results store")
        raise FileNotFoundError(f"{path}: no such results store")
    if not readonly:
        with _file_errors(path):
            return SweepStore(path, _connect(path), writable=True)
    conn = None
    try:
        with _file_errors(path):
            conn = _connect(path, readonly=True)
            return SweepStore(path, conn, writable=False)
    except UsageError:
        if conn is not None:
            conn.close()
        if os.access(path.parent, os.W_OK):
            raise
    # a WAL database on a read-only disk opens only as immutable (nothing may write it meanwhile)
    with _file_errors(path):
        return SweepStore(path, _connect(path, readonly=True, immutable=True), writable=False)
