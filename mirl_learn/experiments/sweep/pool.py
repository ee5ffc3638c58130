"""Running trials on a local process pool (whose workers die with their parent) or on Ray."""

from __future__ import annotations

import ctypes
import importlib.metadata
import importlib.util
import itertools
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any

from mirl_learn.errors import MissingDependencyError
from mirl_learn.experiments.sweep.runs import Trial, run_one

_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def _watch_parent(parent: int) -> None:
    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, name="mirl-parent-watch", daemon=True).start()


def _exit_with_parent(parent: int) -> None:
    """Initializer of the pool's workers: a worker dies with the sweep that started it (no
    orphan goes on computing after a SIGKILL). Linux: ``prctl(PR_SET_PDEATHSIG, SIGKILL)``;
    elsewhere a thread that watches the parent pid. Ctrl-C (SIGINT, sent to the whole
    process group) is left to the sweep, which stops its workers; SIGTERM ends a worker
    (not the sweep's handler, inherited through fork)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):
            _watch_parent(parent)
    else:
        _watch_parent(parent)
    if multiprocessing.get_start_method(allow_none=True) != "forkserver" and os.getppid() != parent:
        os._exit(1)  # the parent died before the line above


class _Runner:
    """Runs trials: :meth:`submit` one, :meth:`wait` for at least one row back. ``capacity``
    trials may be in flight. Here: one at a time, in this process."""

    capacity = 1

    def __init__(self) -> None:
        self.queue: list[Trial] = []

    def submit(self, trial: Trial) -> None:
        self.queue.append(trial)

    def wait(self) -> list[dict[str, Any]]:
        return [run_one(self.queue.pop(0))]

    def __enter__(self) -> _Runner:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        pass


class _Pool(_Runner):
    """A local process pool of ``workers`` processes, two trials queued per worker."""

    def __init__(self, workers: int):
        super().__init__()
        self.capacity = 2 * workers
        self.pool = ProcessPoolExecutor(max_workers=workers, initializer=_exit_with_parent, initargs=(os.getpid(),))
        self.pending: set[Future[dict[str, Any]]] = set()

    def submit(self, trial: Trial) -> None:
        self.pending.add(self.pool.submit(run_one, trial))

    def wait(self) -> list[dict[str, Any]]:
        done, self.pending = wait(self.pending, return_when=FIRST_COMPLETED)
        return [f.result() for f in done]

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if exc_type is None:
            self.pool.shutdown(wait=True)
            return
        # on an error or Ctrl-C: stop the workers now, rather than wait for the trials in flight
        # and those queued for them (their rows would be lost anyway)
        workers = list((self.pool._processes or {}).values())
        self.pool.shutdown(wait=False, cancel_futures=True)
        for w in workers:
            w.kill()
        for w in workers:
            w.join()


class _Ray(_Runner):
    def __init__(self, workers: int, address: str | None):
        super().__init__()
        try:
            import ray
        except ImportError:
            raise MissingDependencyError('the ray backend needs Ray: pip install "mirl[ray]"') from None
        if not ray.is_initialized():
            if address:
                ray.init(address=address, log_to_driver=False)
            else:
                ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        self.ray = ray
        self.remote = ray.remote(num_cpus=1)(run_one)
        self.capacity = 2 * workers
        self.pending: list[Any] = []

    def submit(self, trial: Trial) -> None:
        self.pending.append(self.remote.remote(trial))

    def wait(self) -> list[dict[str, Any]]:
        done, self.pending = self.ray.wait(self.pending, num_returns=1)
        return [self.ray.get(ref) for ref in done]


def check_backend(backend: str, workers: int) -> None:
    if backend not in ("local", "ray"):
        raise ValueError(f"backend must be 'local' or 'ray', got {backend!r}")
    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}")
    if backend == "ray" and importlib.util.find_spec("ray") is None:
        raise MissingDependencyError('the ray backend needs Ray: pip install "mirl[ray]"')


def make_runner(backend: str, workers: int, address: str | None) -> _Runner:
    check_backend(backend, workers)
    if backend == "ray":
        return _Ray(workers, address)
    return _Pool(workers) if workers > 1 else _Runner()


def run_trials(
    todo: Sequence[Trial], *, backend: str = "local", workers: int = 1, address: str | None = None
) -> Iterator[dict[str, Any]]:
    """The result row of every trial (:func:`run_one`), as each finishes, on a local process pool
    (``workers`` processes; 1: in this process) or a Ray cluster (``address``; default a local Ray)."""
    check_backend(backend, workers)
    return _run_all(list(todo), backend, workers, address)


def _run_all(todo: list[Trial], backend: str, workers: int, address: str | None) -> Iterator[dict[str, Any]]:
    queue = iter(todo)
    with make_runner(backend, workers, address) as runner:
        in_flight = 0
        for t in itertools.islice(queue, runner.capacity):
            runner.submit(t)
            in_flight += 1
        while in_flight:
            for row in runner.wait():
                in_flight -= 1
                yield row
                nxt = next(queue, None)
                if nxt is not None:
                    runner.submit(nxt)
                    in_flight += 1
