"""Faults around a sweep's store: other specs on one --out, a read-only or full disk, signals
mid-sweep, and configs or maps edited between runs.

Each test checks the same promises: a clear error (one line, exit 2 from ``mirl sweep``) or
a clean stop, every row the store had kept (and the store intact: ``PRAGMA integrity_check``),
and a rerun without the fault that completes the sweep with each trial written once.

The tests run as root here, and root ignores file permission bits, so a fault is made at the
layer below: a read-only bind mount or the immutable attribute (``chattr +i``) for a
read-only directory, a per-process file size limit (``RLIMIT_FSIZE``) or a small tmpfs for a
full disk, and the atomic writer's ``open`` replaced for a disk that fills up under it. A test
whose mechanism is not available here (no mount rights, no ``chattr``) is skipped, saying so.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import shutil
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from procs import children, running

import mirl_env.files
import mirl_learn
from mirl_learn.cli import main
from mirl_learn.experiments.sweep import load_spec, run_sweep, trials

#: The checkout whose mirl this test imported (the sweeps run in subprocesses use it too).
ROOT = Path(mirl_learn.__file__).resolve().parents[1]

#: Four trials of a few milliseconds each (random's walk needs no planning).
SPEC = """\
name: faults
root_seed: 7
runs_per_point: 4
factors:
  config: [hallway-v0]
  method: [random]
  observability: [0.3]
  observe_steps: [10]
"""

#: Twelve trials of a fraction of a second each (a time limit too short to plan much): a
#: sweep still running when it is signalled.
SLOW = """\
name: faults-slow
root_seed: 7
runs_per_point: 12
factors:
  config: [hallway-v0]
  method: [known-policy]
  observability: [0.3]
  observe_steps: [10]
  max_steps: [30]
"""

linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="Linux file systems and /proc")


def _spec(directory: Path, text: str = SPEC, name: str = "spec.yaml") -> Path:
    path = directory / name
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return path


def _sweep(capsys: pytest.CaptureFixture[str], spec: Path, out: Path, *extra: str) -> tuple[int, str]:
    """``mirl sweep SPEC --out OUT --quiet ...`` in this process: its exit code and stderr."""
    code = main(["sweep", str(spec), "--out", str(out), "--quiet", *extra])
    return code, capsys.readouterr().err


def _one_line_error(code: int, err: str, *patterns: str) -> None:
    """Exit 2 and one line ``mirl sweep...: error: ...`` matching every pattern (no traceback),
    naming the user's file rather than a temporary one."""
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert re.match(r"mirl sweep( export)?: error: ", lines[0]), err
    assert not re.search(r"\.\d+\.[0-9a-f]{8}\.tmp\b", lines[0]), err  # the atomic writers' temporary names
    for p in patterns:
        assert re.search(p, lines[0], re.IGNORECASE), (p, err)


def _rows(out: Path) -> dict[str, dict[str, Any]]:
    """The store's rows by trial id, read without writing anything."""
    uri = f"file:{out.resolve() / 'results.sqlite'}?mode=ro"
    with contextlib.closing(sqlite3.connect(uri, uri=True)) as conn:
        conn.row_factory = sqlite3.Row
        return {r["trial_id"]: dict(r) for r in conn.execute("SELECT * FROM results")}


def _check_store(out: Path) -> dict[str, int]:
    """The store is intact; returns each trial's number of writes (the attempts table)."""
    uri = f"file:{out.resolve() / 'results.sqlite'}?mode=ro"
    with contextlib.closing(sqlite3.connect(uri, uri=True)) as conn:
        assert conn.execute("PRAGMA integrity_check").fetchall() == [("ok",)]
        return dict(conn.execute("SELECT trial_id, attempts FROM attempts").fetchall())


def _claims(out: Path) -> int:
    uri = f"file:{out.resolve() / 'results.sqlite'}?mode=ro"
    with contextlib.closing(sqlite3.connect(uri, uri=True)) as conn:
        return int(conn.execute("SELECT COUNT(*) FROM claims").fetchone()[0])


def _kept(before: dict[str, dict[str, Any]], out: Path) -> None:
    """Every row of ``before`` is in the store, unchanged."""
    now = _rows(out)
    lost = [tid for tid in before if now.get(tid) != before[tid]]
    if lost:
        raise AssertionError(f"lost: rows {lost} of {out}")


def _complete(spec: Path, out: Path) -> None:
    """The store holds the spec's trials, each written exactly once, and nothing else."""
    ids = {t.trial_id for t in trials(load_spec(spec))}
    rows = _rows(out)
    assert set(rows) == ids
    assert [r["error"] for r in rows.values()] == [""] * len(ids)
    assert _check_store(out) == dict.fromkeys(ids, 1)
    assert _claims(out) == 0


def _leftovers(directory: Path) -> list[str]:
    """Temporary files of the atomic writer or the store's creation left behind."""
    return sorted(p.name for p in directory.glob(".*.tmp*"))


# -- other specs on one --out ---------------------------------------------------------------------------------


def test_sweeps_of_other_specs_on_one_out_are_refused_and_mix_nothing(tmp_path, capsys):
    """A, then B and C (other specs) on A's --out: each refused naming what differs, no row
    of B or C written, A's rows as they were; a spec that differs in runs_per_point alone
    extends A (one sweep, shared)."""
    a = _spec(tmp_path, SPEC.replace("runs_per_point: 4", "runs_per_point: 2"), "a.yaml")
    b = _spec(tmp_path, SPEC.replace("root_seed: 7", "root_seed: 8"), "b.yaml")
    c = _spec(tmp_path, SPEC.replace("observe_steps: [10]", "observe_steps: [10, 12]"), "c.yaml")
    out = tmp_path / "out"
    assert _sweep(capsys, a, out)[0] == 0
    before = _rows(out)
    assert len(before) == 2
    _one_line_error(*_sweep(capsys, b, out), r"another sweep", r"spec\.root_seed: 7 in the store, 8 now")
    _one_line_error(*_sweep(capsys, c, out), r"another sweep", r"spec\.factors\.observe_steps")
    _one_line_error(*_sweep(capsys, b, out), r"another sweep")  # B again: still refused
    assert _rows(out) == before
    assert _check_store(out) == dict.fromkeys(before, 1)
    assert _claims(out) == 0
    more = _spec(tmp_path, SPEC, "more.yaml")  # A's spec with 4 runs a point
    assert _sweep(capsys, more, out)[0] == 0
    _kept(before, out)
    _complete(more, out)


def test_sweeps_of_two_specs_started_together_on_one_out(tmp_path):
    """Two processes, two specs, one empty --out, started at once: one creates the store and
    runs; the other is refused (exit 2, one line), whichever made the store first; the store
    holds the winner's trials alone."""
    specs = [_spec(tmp_path, SPEC.replace("root_seed: 7", f"root_seed: {seed}"), f"s{seed}.yaml") for seed in (7, 8)]
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "mirl_learn.cli", "sweep", str(s), "--out", str(out), "--quiet"],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for s in specs
    ]
    results = [(p.communicate(timeout=300)[1], p.returncode) for p in procs]
    codes = [code for _, code in results]
    assert sorted(codes) == [0, 2], results
    for err, code in results:
        if code == 2:
            _one_line_error(code, err, r"another sweep", r"spec\.root_seed")
    _complete(specs[codes.index(0)], out)
    assert _leftovers(out) == []


# -- a read-only directory ------------------------------------------------------------------------------------


def _mount(*args: str) -> subprocess.CompletedProcess[str]:
    if shutil.which("mount") is None:
        pytest.skip("no mount command")
    return subprocess.run(["mount", *args], capture_output=True, text=True, check=False)


@contextlib.contextmanager
def _read_only_bind(directory: Path, view: Path) -> Iterator[Path]:
    """``view``: ``directory`` bind-mounted read-only (writes fail with EROFS, for root too)."""
    view.mkdir()
    made = _mount("--bind", str(directory), str(view))
    if made.returncode != 0:
        pytest.skip(f"no read-only bind mount here (needs mount rights): {made.stderr.strip()}")
    try:
        ro = _mount("-o", "remount,bind,ro", str(view))
        if ro.returncode != 0:
            pytest.skip(f"no read-only remount here: {ro.stderr.strip()}")
        yield view
    finally:
        subprocess.run(["umount", str(view)], check=True)


@contextlib.contextmanager
def _immutable(directory: Path) -> Iterator[Path]:
    """``directory`` and its files immutable (``chattr +i``, CAP_LINUX_IMMUTABLE: EPERM for root too)."""
    if shutil.which("chattr") is None:
        pytest.skip("no chattr command")
    paths = [directory, *directory.iterdir()]
    made = subprocess.run(["chattr", "+i", *map(str, paths)], capture_output=True, text=True, check=False)
    try:
        if made.returncode != 0:
            pytest.skip(f"no immutable attribute here (needs CAP_LINUX_IMMUTABLE and ext4 or alike): {made.stderr}")
        yield directory
    finally:
        subprocess.run(["chattr", "-i", *map(str, paths)], capture_output=True, check=False)


@linux_only
@pytest.mark.parametrize("mechanism", ["read-only bind mount", "chattr +i"])
def test_a_read_only_out_is_a_clear_error_and_the_store_resumes(tmp_path, capsys, mechanism):
    """A sweep, its export and a new --out inside a read-only directory: each a one-line
    error naming the path, the store as it was. Read-only here is a read-only bind mount of
    the directory (EROFS) or the immutable attribute on it and its files (EPERM), as root
    ignores permission bits. The store is as a reader leaves it, with its -wal and -shm
    files, so the sweep gets past opening it to its first write. Then, writable again, the
    rerun completes the sweep."""
    spec = _spec(tmp_path)
    out = tmp_path / "out"
    assert _sweep(capsys, spec, out, "--runs-per-point", "2")[0] == 0
    before = _rows(out)  # a read-only reader: leaves the -wal and -shm files
    assert (out / "results.sqlite-wal").exists()
    listing = sorted(p.name for p in out.iterdir())
    fault = _read_only_bind(out, tmp_path / "view") if mechanism.startswith("read-only") else _immutable(out)
    with fault as ro:
        _one_line_error(*_sweep(capsys, spec, ro), re.escape(str(ro)) + r"/(spec\.yaml|results\.sqlite):")
        _one_line_error(*_sweep(capsys, spec, ro / "new" / "out"), re.escape(str(ro / "new")))
        code = main(["sweep", "export", str(ro)])
        _one_line_error(code, capsys.readouterr().err, re.escape(str(ro)))
        assert sorted(p.name for p in ro.iterdir()) == listing
    _kept(before, out)
    assert _check_store(out) == dict.fromkeys(before, 1)
    assert _sweep(capsys, spec, out)[0] == 0
    _kept(before, out)
    _complete(spec, out)


# -- a full disk ----------------------------------------------------------------------------------------------


def _limited_sweep(spec: Path, out: Path, limit: int) -> subprocess.CompletedProcess[str]:
    """``mirl sweep`` in a process that may write no file past ``limit`` bytes (RLIMIT_FSIZE;
    SIGXFSZ ignored, so a write past it fails with EFBIG as on a full disk)."""
    import resource

    def limit_files() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, resource.RLIM_INFINITY))

    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONDONTWRITEBYTECODE="1")
    return subprocess.run(
        [sys.executable, "-m", "mirl_learn.cli", "sweep", str(spec), "--out", str(out), "--quiet"],
        env=env,
        preexec_fn=limit_files,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )


@linux_only
def test_a_file_size_limit_mid_sweep_is_a_clear_error_and_the_store_resumes(tmp_path, capsys):
    """A full disk as a file size limit (RLIMIT_FSIZE, set in the sweep's process): the store's
    write-ahead log cannot grow past a page more than the store, so the sweep stops at its
    first trials' writes: a one-line error (exit 2), every row kept, the store intact; the
    rerun without the limit completes it."""
    spec = _spec(tmp_path)
    out = tmp_path / "out"
    assert _sweep(capsys, spec, out, "--runs-per-point", "2")[0] == 0
    before = _rows(out)
    proc = _limited_sweep(spec, out, (out / "results.sqlite").stat().st_size + 4096)
    _one_line_error(proc.returncode, proc.stderr, re.escape(str(out / "results.sqlite")), r"disk")
    _kept(before, out)
    assert set(_check_store(out).values()) == {1}
    assert _leftovers(out) == []
    assert _sweep(capsys, spec, out)[0] == 0
    _kept(before, out)
    _complete(spec, out)


@pytest.fixture
def small_disk(tmp_path: Path) -> Iterator[Path]:
    """A 1 MiB tmpfs mounted at ``tmp_path / "disk"`` (skipped without mount rights)."""
    disk = tmp_path / "disk"
    disk.mkdir()
    made = _mount("-t", "tmpfs", "-o", "size=1m", "tmpfs", str(disk))
    if made.returncode != 0:
        pytest.skip(f"no tmpfs mount here (needs mount rights): {made.stderr.strip()}")
    try:
        yield disk
    finally:
        subprocess.run(["umount", str(disk)], check=True)


def _fill(disk: Path, keep: int) -> Path:
    """A file that leaves ``keep`` bytes free on ``disk`` (or none)."""
    st = os.statvfs(disk)
    filler = disk / "filler"
    with open(filler, "wb") as fh:
        try:
            fh.write(b"\0" * max(0, st.f_bavail * st.f_frsize - keep))
            fh.flush()
        except OSError as exc:
            if exc.errno != errno.ENOSPC:
                raise
    return filler


@linux_only
def test_a_full_tmpfs_mid_sweep_is_a_clear_error_and_the_store_resumes(small_disk, capsys):
    """A full disk as a small tmpfs (1 MiB, mounted for the test; ENOSPC), filled until 40 kB
    are free: room for the store's shared-memory file (32 kB) and a page or two, so the sweep
    stops at its first writes: a one-line error (exit 2), every row kept, the store intact;
    once there is room again, the rerun completes the sweep. A new --out on the disk filled
    up entirely is refused the same way, leaving no temporary file."""
    spec = _spec(small_disk.parent)
    out = small_disk / "out"
    assert _sweep(capsys, spec, out, "--runs-per-point", "2")[0] == 0
    before = _rows(out)
    filler = _fill(small_disk, 40 * 1024)
    _one_line_error(*_sweep(capsys, spec, out), re.escape(str(out / "results.sqlite")), r"disk")
    _kept(before, out)
    assert set(_check_store(out).values()) == {1}
    filler.write_bytes(b"")
    filler = _fill(small_disk, 0)
    _one_line_error(*_sweep(capsys, spec, small_disk / "new"), re.escape(str(small_disk / "new")), r"disk|space")
    assert _leftovers(small_disk / "new") == []
    assert _leftovers(out) == []
    filler.unlink()
    assert _sweep(capsys, spec, out)[0] == 0
    _kept(before, out)
    _complete(spec, out)


class _FullFile:
    """A file opened for writing on a disk that is full: writing fails with ENOSPC."""

    def __init__(self, fh: Any):
        self.fh = fh

    def write(self, data: bytes) -> int:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    def __getattr__(self, name: str) -> Any:
        return getattr(self.fh, name)

    def __enter__(self) -> _FullFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.fh.close()


def test_a_full_disk_under_the_atomic_writer_is_a_clear_error(tmp_path, capsys, monkeypatch):
    """A full disk for the files a sweep writes besides its store (``spec.yaml``; the export's
    CSV), injected as ENOSPC from the atomic writer's files (mirl_env.files' ``open``): a
    one-line error naming the file, its old content kept, no temporary file left, the store
    as it was; without the fault, the rerun completes the sweep."""
    spec = _spec(tmp_path)
    out = tmp_path / "out"
    assert _sweep(capsys, spec, out, "--runs-per-point", "2")[0] == 0  # spec.yaml says 2 runs a point
    before, spec_text = _rows(out), (out / "spec.yaml").read_text()
    assert main(["sweep", "export", str(out)]) == 0
    csv_text = (out / "results.csv").read_text()
    capsys.readouterr()

    def full_open(file: Any, mode: str = "r", *args: Any, **kwargs: Any) -> Any:
        fh = open(file, mode, *args, **kwargs)  # noqa: SIM115 (closed by _FullFile)
        return _FullFile(fh) if "x" in mode else fh

    monkeypatch.setattr(mirl_env.files, "open", full_open, raising=False)
    _one_line_error(*_sweep(capsys, spec, out), re.escape(str(out / "spec.yaml")), "no space left")
    code = main(["sweep", "export", str(out)])
    _one_line_error(code, capsys.readouterr().err, re.escape(str(out / "results.csv")), "no space left")
    monkeypatch.undo()
    assert (out / "spec.yaml").read_text() == spec_text
    assert (out / "results.csv").read_text() == csv_text
    assert _leftovers(out) == []
    assert _rows(out) == before
    assert _claims(out) == 0
    assert _sweep(capsys, spec, out)[0] == 0
    _kept(before, out)
    _complete(spec, out)


# -- signals mid-sweep ----------------------------------------------------------------------------------------


def _rows_so_far(out: Path) -> dict[str, dict[str, Any]]:
    try:
        return _rows(out)
    except sqlite3.Error:  # not made yet
        return {}


@linux_only
@pytest.mark.parametrize(
    ("sig", "to_group", "workers"),
    [
        pytest.param(signal.SIGINT, True, 2, id="SIGINT-to-the-group-2-workers"),
        pytest.param(signal.SIGTERM, False, 2, id="SIGTERM-to-the-sweep-2-workers"),
        pytest.param(signal.SIGTERM, True, 1, id="SIGTERM-to-the-group-in-process"),
    ],
)
def test_a_signal_mid_sweep_stops_it_cleanly_and_it_resumes(tmp_path, sig, to_group, workers):
    """SIGINT (Ctrl-C: the whole process group) or SIGTERM (``kill``, a scheduler) once the
    store has a row: the sweep stops as on Ctrl-C (exit 130, "interrupted", its claims
    released), keeps every row written, leaves no worker running; the rerun runs the rest,
    each trial once."""
    spec = _spec(tmp_path, SLOW)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "mirl_learn.cli", "sweep", str(spec), "--out", str(out), "--quiet"]
    proc = subprocess.Popen(
        [*cmd, "--workers", str(workers)],
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 120
        while not (seen := _rows_so_far(out)) and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        assert seen, f"no row in {out} (the sweep ended with {proc.poll()})"
        pool = children(proc.pid)
        assert len(pool) >= (workers if workers > 1 else 0)
        if to_group:
            os.killpg(proc.pid, sig)
        else:
            proc.send_signal(sig)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, err
    assert err.strip() == "mirl sweep: interrupted"
    end = time.monotonic() + 10
    while [w for w in pool if running(w)] and time.monotonic() < end:
        time.sleep(0.05)
    assert not [w for w in pool if running(w)], "workers still run after the sweep stopped"
    _kept(seen, out)
    stopped = _rows(out)
    assert 0 < len(stopped) < 12  # stopped in the middle
    assert _claims(out) == 0  # a clean stop releases its claims
    assert set(_check_store(out).values()) == {1}
    counts = run_sweep(load_spec(spec), out, progress=False)
    assert (counts["already_done"], counts["ran"]) == (len(stopped), 12 - len(stopped))
    _kept(stopped, out)
    _complete(spec, out)


# -- configs and maps edited between runs ---------------------------------------------------------------------


def _own_config(directory: Path) -> Path:
    """A copy of the hallway config with its own map file beside it, and a config that extends it."""
    text = (ROOT / "configs" / "hallway-v0.yaml").read_text(encoding="utf-8")
    (directory / "hallway.txt").write_text((ROOT / "configs" / "maps" / "hallway.txt").read_text(), encoding="utf-8")
    (directory / "base.yaml").write_text(text.replace("map: hallway\n", "map: hallway.txt\n"), encoding="utf-8")
    mine = directory / "mine.yaml"
    mine.write_text("extends: base.yaml\nname: mine\n", encoding="utf-8")
    return mine


#: An edit of a file the sweep's config is made from, and the identity field it changes.
EDITS = {
    "the config": ("mine.yaml", "name: mine\n", "name: mine\nmax_steps: 401\n", r"config_sha256"),
    "the config it extends": ("base.yaml", "max_steps: 400", "max_steps: 399", r"config_sha256"),
    "the map": ("hallway.txt", "#.#rrrrr#\n#.#rrrrr#\n#.rr", "#.#rrrrr#\n#.##rrrr#\n#.rr", r"map_hash"),
}


@pytest.mark.parametrize("first_run", ["partial", "complete"])
@pytest.mark.parametrize("edit", list(EDITS))
def test_a_config_or_map_edited_between_runs_is_refused_unless_forced(tmp_path, capsys, edit, first_run):
    """A sweep (part of it, or all), then a file its config is made from edited (the config,
    the config it extends, its map), then the same sweep: refused naming the config and the
    field that changed, the rows as they were; with --force-identity it goes on (keeping
    every row) and the new identity is the store's from then on."""
    mine = _own_config(tmp_path)
    spec = _spec(tmp_path, SPEC.replace("config: [hallway-v0]", f"config: [{mine}]"))
    out = tmp_path / "out"
    partial = ["--runs-per-point", "2"] if first_run == "partial" else []
    assert _sweep(capsys, spec, out, *partial)[0] == 0
    before = _rows(out)
    name, old, new, field = EDITS[edit]
    text = (tmp_path / name).read_text(encoding="utf-8")
    assert old in text
    (tmp_path / name).write_text(text.replace(old, new, 1), encoding="utf-8")
    _one_line_error(
        *_sweep(capsys, spec, out), r"another sweep", re.escape(str(mine)) + r"\." + field, "--force-identity"
    )
    assert _rows(out) == before
    assert _claims(out) == 0
    assert _sweep(capsys, spec, out, "--force-identity")[0] == 0
    _kept(before, out)
    _complete(spec, out)
    assert _sweep(capsys, spec, out)[0] == 0  # the edited config's identity is the store's now
    assert len(_rows(out)) == 4
