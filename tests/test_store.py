"""The results store (mirl_learn.experiments.store) and the results table around it (mirl_learn.experiments.results):
one row a trial, claims, identity, CSV import and export, and malformed tables."""

from __future__ import annotations

import csv
import io
import os
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mirl_learn.errors import UsageError
from mirl_learn.experiments.results import import_results, parse_results_csv, read_results, result_columns
from mirl_learn.experiments.store import Owner, create_store, identity_differences, open_store, store_path
from mirl_learn.experiments.sweep import export_results

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs" / "results"
COLUMNS = result_columns(["patroller_0", "patroller_1"])


def _row(tid: str, error: str = "", **cells: object) -> dict[str, object]:
    return (
        dict.fromkeys(COLUMNS, "") | {"trial_id": tid, "outcome": "error" if error else "goal", "error": error} | cells
    )


def _dead_owner() -> Owner:
    """An owner whose process has exited (a sweep that was killed)."""
    proc = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    return Owner(Owner.this_process().host, int(proc.stdout), "", "dead")


def test_a_store_is_sqlite_in_wal_mode_with_one_row_a_trial(tmp_path: Path) -> None:
    with create_store(tmp_path, COLUMNS, {"spec": 1}) as store:
        me = Owner.this_process()
        assert store.put(_row("a", success=1), me)
        assert store.put(_row("b", success=0), me)
        assert not store.put(_row("a", success=0), me)  # a successful row is never replaced
        assert store.count() == 2
        assert [r["success"] for r in store.rows()] == ["1", "0"]
        assert store.columns == COLUMNS
        assert store.identity == {"spec": 1}
    conn = sqlite3.connect(store_path(tmp_path))
    assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    with pytest.raises(sqlite3.IntegrityError):  # the primary key: no second row for a trial
        conn.execute("INSERT INTO results (trial_id) VALUES ('a')")
    conn.close()
    assert not list(tmp_path.glob(".*.tmp"))  # built under a temporary name, nothing left behind


def test_a_failed_row_is_replaced_by_the_next_attempt(tmp_path: Path) -> None:
    me = Owner.this_process()
    with create_store(tmp_path, COLUMNS, {}) as store:
        store.put(_row("a", error="ValueError: boom"), me)
        assert store.settled(retry=True) == set()
        assert store.settled(retry=False) == {"a"}
        # a run that started after the failure retries it; the run that wrote it (or ran alongside), not again
        assert store.claim("a", me, retry=True, since=0.0) == "done"
        assert store.claim("a", me, retry=False, since=time.time() + 1) == "done"
        assert store.claim("a", me, retry=True, since=time.time() + 1) == "claimed"
        assert store.put(_row("a", success=1), me)
        assert [(r["outcome"], r["error"]) for r in store.rows()] == [("goal", "")]
        assert store.claim("a", me, retry=True, since=time.time() + 1) == "done"


def test_claims_of_live_and_dead_processes(tmp_path: Path) -> None:
    me, other = Owner.this_process(), Owner.this_process()  # two owners of one live process: two sweeps
    with create_store(tmp_path, COLUMNS, {}) as store:
        assert store.claim("a", me, retry=True, since=0.0) == "claimed"
        assert store.claim("a", other, retry=True, since=0.0) == "busy"
        assert store.claim("a", me, retry=True, since=0.0) == "claimed"  # its own claim
        dead = _dead_owner()
        assert store.claim("b", dead, retry=True, since=0.0) == "claimed"
        assert store.claim("b", me, retry=True, since=0.0) == "claimed"  # taken over from the dead process
        assert {c["trial_id"]: c["owner"] for c in store.claims()} == {"a": me.id, "b": me.id}
        store.put(_row("a"), me)
        assert [c["trial_id"] for c in store.claims()] == ["b"]  # the row and the claim in one transaction
        store.release(me)
        assert store.claims() == []
        # a pid now used by another process (its start time differs) does not hold its old claim
        reused = Owner(me.host, os.getpid(), "1", "old")
        store.claim("c", reused, retry=True, since=0.0)
        assert store.claim("c", me, retry=True, since=0.0) == "claimed"


def test_identity_differences_name_the_fields() -> None:
    old = {"spec": {"root_seed": 7, "name": "s"}, "configs": {"hallway": {"map_hash": "aa"}}}
    new = {"spec": {"root_seed": 8, "name": "s"}, "configs": {"hallway": {"map_hash": "bb"}}, "code": {"mirl": "1"}}
    assert identity_differences(old, new) == [
        'code: not in the store, {"mirl": "1"} now',
        'configs.hallway.map_hash: "aa" in the store, "bb" now',
        "spec.root_seed: 7 in the store, 8 now",
    ]
    assert identity_differences(old, old) == []


def test_a_docs_table_imports_and_exports_byte_for_byte(tmp_path: Path) -> None:
    source = DOCS / "time-limit-hallway-40" / "results.csv"
    out = import_results(source, tmp_path / "store")
    assert out == {"rows": 720, "torn": None, "store": str(store_path(tmp_path / "store"))}
    rows = read_results(tmp_path / "store")
    assert len(rows) == 720
    with open(source, newline="", encoding="utf-8") as fh:
        original = list(csv.DictReader(fh))
    assert rows == original
    first = rows[0]
    assert (first["trial_id"], first["method"], first["observability"], first["max_steps"]) == (
        "00424eb6a5bb28a2",
        "known-policy",
        "0.43",
        "400",
    )
    assert {r["max_steps"] for r in rows} == {"400", "800"}
    assert sum(int(r["success"]) for r in rows if r["method"] == "random") == sum(
        int(r["success"]) for r in original if r["method"] == "random"
    )
    with open_store(tmp_path / "store", readonly=True) as store:
        assert store.identity["imported_from"] == str(source.resolve())
    export_results(tmp_path / "store", tmp_path / "again.csv")
    assert (tmp_path / "again.csv").read_bytes() == source.read_bytes()
    with pytest.raises(FileExistsError, match="import into a new --out"):
        import_results(source, tmp_path / "store")


@pytest.mark.parametrize("name", ["paper-hallway-100", "paper-office-45"])
def test_the_other_docs_tables_import(tmp_path: Path, name: str) -> None:
    source = DOCS / name / "results.csv"
    n = source.read_text(encoding="utf-8").count("\n") - 1
    assert import_results(source, tmp_path)["rows"] == n
    export_results(tmp_path, tmp_path / "x.csv")
    assert (tmp_path / "x.csv").read_bytes() == source.read_bytes()


def _table(tmp_path: Path, lines: list[str]) -> Path:
    header = ",".join(COLUMNS)
    path = tmp_path / "results.csv"
    path.write_text("\n".join([header, *lines]) + "\n", encoding="utf-8")
    return path


def _line(tid: str, **cells: object) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow([_row(tid, **cells).get(c, "") for c in COLUMNS])
    return buf.getvalue().removesuffix("\n")


def _good(tid: str) -> str:
    return _line(tid, config="hallway", method="random", observability=0.3, observe_steps=10, run=0, seed=1, success=1)


@pytest.mark.parametrize(
    ("bad", "message"),
    [
        ('x,"hallway,random', "line 3: not valid CSV"),  # an unterminated quote swallows the rest
        ("y,hallway", "line 3: 2 fields, the header has"),
        (None, "line 3: trial t1 is also on line 2"),
        ("SUCCESS", "line 3: success 'yes' is not 0 or 1"),
    ],
)
def test_a_malformed_row_is_named_by_its_line(tmp_path: Path, bad: str | None, message: str) -> None:
    if bad == "SUCCESS":
        bad = _line("t9", config="hallway", observe_steps=10, run=0, seed=1, success="yes")
    path = _table(tmp_path, [_good("t1"), _good("t1") if bad is None else bad, _good("t2"), _good("t3")])
    with pytest.raises(UsageError) as err:
        parse_results_csv(path)
    assert str(path) in str(err.value)
    assert message in str(err.value)
    with pytest.raises(UsageError, match=message):
        import_results(path, tmp_path / "store")
    assert not store_path(tmp_path / "store").exists()  # nothing half imported


def test_a_multi_line_cell_is_one_row_and_a_torn_tail_is_left_out_only_if_asked(tmp_path: Path) -> None:
    lines = [_good("t1"), _line("t2", error="ValueError: a\nsecond line", observe_steps=10, run=0, seed=1), _good("t3")]
    path = _table(tmp_path, lines)
    path.write_text(path.read_text() + _good("t4")[:30])  # a write cut short
    with pytest.raises(UsageError, match="line 6: the last line is cut short"):
        parse_results_csv(path)
    header, rows, torn = parse_results_csv(path, skip_torn_last_line=True)
    assert [r[0] for r in rows] == ["t1", "t2", "t3"]
    assert torn == 6
    assert rows[1][header.index("error")] == "ValueError: a\nsecond line"
    assert import_results(path, tmp_path / "s", skip_torn_last_line=True)["torn"] == 6


def test_a_foreign_table_says_what_it_lacks(tmp_path: Path) -> None:
    (tmp_path / "results.csv").write_text("name,score\nalice,3\n")
    with pytest.raises(UsageError, match=r"not a results table.*unknown columns \['name', 'score'\].*missing"):
        read_results(tmp_path)


def test_reading_opens_the_store_read_only(tmp_path: Path) -> None:
    with create_store(tmp_path, COLUMNS, {}) as store:
        store.put(_row("a"), Owner.this_process())
    with open_store(tmp_path, readonly=True) as store:
        assert store.count() == 1
        with pytest.raises(UsageError, match="read-only"):
            store.put(_row("b"), Owner.this_process())
    assert not (tmp_path / "results.sqlite-wal").exists()


def test_a_file_that_is_not_a_store(tmp_path: Path) -> None:
    store_path(tmp_path).write_text("not a database" * 100)
    with pytest.raises(UsageError, match=r"results\.sqlite: file is not a database"):
        read_results(tmp_path)
    with pytest.raises(FileNotFoundError, match="no such results directory"):
        read_results(tmp_path / "missing")


def test_new_columns_join_an_existing_store(tmp_path: Path) -> None:
    old = [c for c in COLUMNS if c not in ("bound", "bound_steps", "max_steps")]
    me = Owner.this_process()
    with create_store(tmp_path, old, {}) as store:
        store.put(dict.fromkeys(old, "") | {"trial_id": "a", "error": ""}, me)
    with open_store(tmp_path) as store:
        store.add_columns(COLUMNS)
        assert store.columns == COLUMNS
        store.put(_row("b", max_steps=400), me)
        rows = store.rows()
    assert [r["max_steps"] for r in rows] == ["", "400"]


def test_a_store_on_a_read_only_disk_is_read(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    with create_store(tmp_path, COLUMNS, {}) as store:
        store.put(_row("a"), Owner.this_process())
    monkeypatch.setattr(os, "access", lambda *args, **kwargs: False)  # as if nothing here were writable
    assert [r["trial_id"] for r in read_results(tmp_path)] == ["a"]


class _FullDisk:
    """A connection whose disk fills up on the next row written."""

    def __init__(self, conn: sqlite3.Connection):
        self.conn = conn

    def execute(self, sql: str, *args: object) -> sqlite3.Cursor:
        if sql.startswith("INSERT INTO results"):
            raise sqlite3.OperationalError("database or disk is full")
        return self.conn.execute(sql, *args)

    def __getattr__(self, name: str) -> object:
        return getattr(self.conn, name)


def test_a_full_disk_is_a_clear_error_and_writes_nothing(tmp_path: Path) -> None:
    me = Owner.this_process()
    with create_store(tmp_path, COLUMNS, {}) as store:
        assert store.claim("a", me, retry=True, since=0.0) == "claimed"
        real = store.conn
        store.conn = _FullDisk(real)  # type: ignore[assignment]
        with pytest.raises(UsageError, match=r"results\.sqlite: database or disk is full"):
            store.put(_row("a"), me)
        store.conn = real
        assert store.count() == 0  # the transaction rolled back
        assert [c["trial_id"] for c in store.claims()] == ["a"]  # still claimed: released when the sweep ends
        with pytest.raises(sqlite3.OperationalError, match="syntax error"):  # a bug in SQL is not a user error
            store.conn.execute("SELEC 1")
