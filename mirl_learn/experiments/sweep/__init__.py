"""Sweeps: many trials over factors, on a local process pool or a Ray cluster, resumable.

A sweep spec (YAML) names the factors and how many runs each point gets::

    name: paper-hallway
    root_seed: 2014
    runs_per_point: 200
    factors:
      config: [hallway]
      method: [known-policy, random, mirl, mirl-interaction]
      observability: [0.14, 0.3, 0.43, 0.73, 1.0]
      observe_steps: [100, 200, 300]
      max_steps: [400, 800]    # optional: the episode limit (default: each config's own)

Every trial has a key (its factors and run number) and a seed derived from the root seed
and the key *without the method* (nor the episode limit), so all methods and limits meet
the same episodes (paired comparisons) and any subset reruns identically anywhere.

Results go to a store, ``DIR/results.sqlite`` (:mod:`mirl_learn.experiments.store`), one row a trial
under its id, each written in one transaction. Rerunning the same command runs only the
trials not in it, and those that failed (``retry=False``, ``mirl sweep --no-retry``, keeps
failures as they are); a trial that fails is recorded with its error and the sweep goes on.
Processes running the same sweep into one directory share the work: each claims a trial in
the store before running it, and takes over the claims of processes that died; a killed
sweep resumes with every missing trial run once. The table has a learned-accuracy column
per patroller of the spec's configs (:func:`spec_columns`); ``mirl sweep export`` writes it
as CSV (the columns and format of the ``results.csv`` tables of before the store) or
Parquet.

A store records its sweep's identity (:func:`sweep_identity`: the spec but its
``runs_per_point``, each config's and map's content hash, the code version); a sweep of
another identity into the same directory is refused before it runs anything, naming what
differs, unless ``force_identity`` (``--force-identity``: keep the rows, record the new
identity). A spec is checked before anything runs: at most :data:`MAX_TRIALS` trials, no
repeated factor values, no YAML aliases or repeated keys, method options of their types
(:data:`OPTION_TYPES`), and every config, map and model it names loaded and fit for its
worlds (:func:`check_inputs`; paths are relative to the working directory).

Beside the store a sweep writes, atomically and before any trial runs, the spec it was given
(``DIR/spec.yaml``) and its resolved spec (``DIR/spec.resolved.yaml``,
:func:`~mirl_learn.experiments.sweep.provenance.resolve_spec`): the same spec with every
default written out (every factor, every subject setting, every option of every method)
and a ``provenance`` record (each config's and map's content hash, mirl's version and git
commit). A spec that leaves a setting out follows the defaults of the code that runs it;
the resolved spec does not: ``mirl sweep DIR/spec.resolved.yaml --out OTHER`` runs the same
trials with the same settings and, with the same configs and code, gives the same rows
(:func:`provenance_differences` names what has changed since).

:func:`run_one` is the one trial runner: sweeps use it, and so does any other batch of
trials (:func:`seeded_trials`, :func:`run_trials`; e.g. the RL comparison).
"""

from __future__ import annotations

import contextlib
import signal
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import yaml

from mirl_env.files import atomic_open
from mirl_learn.errors import SpecError, UsageError
from mirl_learn.experiments.results import (
    import_results,
    parse_results_csv,
    read_results,
    result_columns,
    write_csv,
    write_parquet,
)
from mirl_learn.experiments.store import Owner, SweepStore, create_store, identity_differences, open_store, store_path
from mirl_learn.experiments.sweep.pool import check_backend, make_runner, run_trials
from mirl_learn.experiments.sweep.provenance import (
    RESOLVED_SPEC,
    code_version,
    provenance_differences,
    resolve_spec,
    sweep_identity,
    write_resolved,
)
from mirl_learn.experiments.sweep.runs import Trial, run_one, seeded_trials, trials
from mirl_learn.experiments.sweep.spec import (
    MAX_TRIALS,
    OPTION_TYPES,
    SweepSpec,
    check_inputs,
    load_spec,
    spec_columns,
    with_runs_per_point,
)

__all__ = [
    "MAX_TRIALS",
    "OPTION_TYPES",
    "RESOLVED_SPEC",
    "SpecError",
    "SweepSpec",
    "Trial",
    "check_inputs",
    "code_version",
    "export_results",
    "load_spec",
    "provenance_differences",
    "read_results",
    "resolve_spec",
    "result_columns",
    "run_one",
    "run_sweep",
    "run_trials",
    "seeded_trials",
    "spec_columns",
    "sweep_identity",
    "trials",
    "with_runs_per_point",
]


# -- a sweep's store ------------------------------------------------------------------------------------------


def _refusal(store: SweepStore, identity: dict[str, Any]) -> str:
    old = store.identity
    fix = "sweep into a new --out directory, or pass --force-identity to keep its rows and record this sweep's identity"
    if "imported_from" in old:
        return (
            f"{store.path} holds a table imported from {old['imported_from']}, made by an unknown spec, configs "
            f"and code; {fix}"
        )
    diffs = identity_differences(old, identity)
    more = f" (and {len(diffs) - 3} more)" if len(diffs) > 3 else ""
    return f"{store.path} holds the results of another sweep: {'; '.join(diffs[:3])}{more}; {fix}"


@contextlib.contextmanager
def _writing(path: Path) -> Iterator[None]:
    """An OSError of making or writing ``path`` (a read-only or full disk, a file in the way) as
    UsageError naming it."""
    try:
        yield
    except OSError as exc:
        raise UsageError(
            f"{path}: cannot write it ({exc.strerror or exc}); is it on a writable disk with room?"
        ) from None


def _open(directory: Path, columns: list[str], identity: dict[str, Any], force: bool) -> SweepStore:
    """The sweep's store in ``directory``: a new one, the one there, or one imported from a
    ``results.csv`` of before the store; refused (UsageError) if its identity differs, unless ``force``."""
    if directory.exists() and not directory.is_dir():
        raise NotADirectoryError(f"{directory}: --out must be a directory; this is a file")
    with _writing(directory):
        directory.mkdir(parents=True, exist_ok=True)
    if store_path(directory).exists():
        store = open_store(directory)
    elif (directory / "results.csv").is_file():
        with contextlib.suppress(FileExistsError):  # another sweep imported it just now
            # a torn last line is a trial the old sweep did not finish writing: it runs again here
            import_results(directory / "results.csv", directory, skip_torn_last_line=True)
        store = open_store(directory)
    else:
        store = create_store(directory, columns, identity)
    try:
        if store.identity != identity:
            if not force:
                raise UsageError(_refusal(store, identity))
            store.set_identity(identity)
        store.add_columns(columns)
    except BaseException:
        store.close()
        raise
    return store


# -- running a sweep ----------------------------------------------------------------------------------------------


class _Claims:
    """The trials this process may run next, each claimed in the store before it runs.

    Walks ``todo`` once, in order; a trial another live process holds is looked at again at
    the end, until it is done or its claim has been dropped (then it is ours)."""

    def __init__(self, store: SweepStore, todo: list[Trial], owner: Owner, *, retry: bool, since: float):
        self.store = store
        self.queue = iter(todo)
        self.waiting: list[Trial] = []
        self.owner = owner
        self.retry = retry
        self.since = since
        self.by_others = 0
        self.exhausted = False
        self.checked = 0.0

    def _claim(self, t: Trial) -> str:
        state = self.store.claim(t.trial_id, self.owner, retry=self.retry, since=self.since)
        if state == "done":
            self.by_others += 1
        return state

    def next(self) -> Trial | None:
        """The next trial claimed for this process; None when none can be claimed now."""
        for t in self.queue:
            state = self._claim(t)
            if state == "claimed":
                return t
            if state == "busy":
                self.waiting.append(t)
        self.exhausted = True
        if not self.waiting or time.monotonic() - self.checked < _POLL_SECONDS:
            return None
        self.checked = time.monotonic()
        still = []
        found = None
        for t in self.waiting:
            state = "busy" if found is not None else self._claim(t)
            if state == "claimed":
                found = t
            elif state == "busy":
                still.append(t)
        self.waiting = still
        return found

    @property
    def finished(self) -> bool:
        return self.exhausted and not self.waiting


#: How often a sweep that has run out of trials looks again at those another process holds.
_POLL_SECONDS = 0.5


@contextlib.contextmanager
def _sigterm_interrupts() -> Iterator[None]:
    """SIGTERM (``kill``, a scheduler's stop) stops the sweep as Ctrl-C does: KeyboardInterrupt,
    so the trials in flight are dropped, the finished ones are in the store and the claims are
    released (``mirl sweep`` exits 130, "interrupted"). Only in the main thread, and only where
    SIGTERM has no handler already."""
    if threading.current_thread() is not threading.main_thread() or signal.getsignal(signal.SIGTERM) != signal.SIG_DFL:
        yield
        return

    def interrupt(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@_sigterm_interrupts()
def run_sweep(
    spec: SweepSpec,
    out: str | Path,
    *,
    backend: str = "local",
    workers: int = 1,
    address: str | None = None,
    progress: bool = True,
    on_row: Callable[[dict[str, Any]], None] | None = None,
    retry: bool = True,
    force_identity: bool = False,
) -> dict[str, int]:
    """Run the trials of ``spec`` that ``out``'s store does not hold yet (and, with ``retry``,
    those that failed), each claimed first, so that any number of processes can run the same
    sweep into ``out`` together; see the module's docstring. Returns counts: ``total``,
    ``already_done`` (at the start), ``ran`` (here), ``by_others`` (done meanwhile by other
    processes), ``failed`` (of those run here), ``seconds``.

    Raises before running anything: SpecError if the spec names a config, map or model
    that cannot be used (:func:`check_inputs`; :func:`load_spec` has checked its own), and
    UsageError if ``out`` holds another sweep's results (another identity,
    :func:`sweep_identity`) unless ``force_identity``. Raises UsageError naming the file if
    one cannot be written (a read-only or full disk), every row written until then kept.
    SIGTERM stops it as Ctrl-C does (KeyboardInterrupt), claims released.
    """
    check_backend(backend, workers)
    check_inputs(spec, f"sweep {spec.name!r}")
    directory = Path(out)
    columns = spec_columns(spec)
    identity = sweep_identity(spec)
    everything = trials(spec)
    store = _open(directory, columns, identity, force_identity)
    owner = Owner.this_process()
    started = time.time()
    ran = failed = 0
    t0 = time.perf_counter()
    try:
        left_out = set() if spec.provenance is not None else {"provenance"}
        spec_text = yaml.safe_dump(spec.model_dump(mode="json", exclude=left_out), sort_keys=False)
        spec_file = directory / "spec.yaml"
        if not spec_file.is_file() or spec_file.read_text(encoding="utf-8") != spec_text:
            with _writing(spec_file), atomic_open(spec_file) as fh:
                fh.write(spec_text.encode())
        with _writing(directory / RESOLVED_SPEC):
            write_resolved(resolve_spec(spec, identity), directory)
        settled = store.settled(retry=retry)
        todo = [t for t in everything if t.trial_id not in settled]
        claims = _Claims(store, todo, owner, retry=retry, since=started)
        from tqdm import tqdm

        bar = tqdm(total=len(everything), initial=len(everything) - len(todo), unit="trial", disable=not progress)
        bar.set_description(spec.name)
        try:
            with make_runner(backend, workers, address) as runner:
                in_flight = 0
                while True:
                    while in_flight < runner.capacity and (t := claims.next()) is not None:
                        runner.submit(t)
                        in_flight += 1
                    bar.n = len(everything) - len(todo) + ran + claims.by_others
                    bar.refresh()
                    if in_flight == 0:
                        if claims.finished:
                            break
                        time.sleep(_POLL_SECONDS)  # another process holds the last trials: wait for them
                        continue
                    for row in runner.wait():
                        in_flight -= 1
                        store.put(row, owner)
                        ran += 1
                        failed += bool(row["error"])
                        bar.update(1)
                        if on_row is not None:
                            on_row(row)
        finally:
            bar.close()
            store.release(owner)
    finally:
        store.close()
    return {
        "total": len(everything),
        "already_done": len(everything) - len(todo),
        "ran": ran,
        "by_others": claims.by_others,
        "failed": failed,
        "seconds": int(time.perf_counter() - t0),
    }


def export_results(directory: str | Path, path: str | Path | None = None, *, format: str = "csv") -> dict[str, Any]:
    """Write a sweep's table (:func:`~mirl_learn.experiments.results.read_results`) as CSV (the columns
    and format ``mirl sweep`` always wrote) or Parquet (needs pyarrow), by default to
    ``DIR/results.csv`` / ``DIR/results.parquet``. Returns ``{"rows", "path"}``."""
    if format not in ("csv", "parquet"):
        raise UsageError(f"--format must be csv or parquet, got {format!r}")
    directory = Path(directory)
    target = Path(path) if path is not None else directory / f"results.{format}"
    if store_path(directory).exists():
        with open_store(directory, readonly=True) as store:
            columns, rows = store.columns, store.rows()
    else:
        rows = read_results(directory)
        columns = list(rows[0]) if rows else parse_results_csv(directory / "results.csv")[0]
    if target.is_dir():
        raise IsADirectoryError(f"{target}: a directory; give the file to write")
    with _writing(target):
        n = write_csv(target, columns, rows) if format == "csv" else write_parquet(target, columns, rows)
    return {"rows": n, "path": str(target)}
