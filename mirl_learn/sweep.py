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
the same episodes (paired comparisons) and any subset reruns identically anywhere. Results stream
into ``DIR/results.csv``, one row a trial, each row one write of a whole line from a
single writer, so a crash leaves no torn row (a torn tail, if the machine itself died, is
cut off on resume). Rerunning the same command runs only the trials not in the table;
a trial that fails is recorded with its error and the sweep goes on.
"""

from __future__ import annotations

import csv
import hashlib
import io
import itertools
import os
import time
import traceback
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from mirl_env.files import atomic_open

__all__ = ["COLUMNS", "SweepSpec", "Trial", "load_spec", "read_results", "run_sweep", "trials"]

COLUMNS = [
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
    "lba_patroller_0",
    "lba_patroller_1",
    "equilibrium",
    "prediction_1",
    "prediction_10",
    "learn_s",
    "plan_s",
    "total_s",
    "error",
]


class SpecError(ValueError):
    """A malformed sweep spec; the message names the file and the field."""


class Factors(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    config: list[str] = Field(min_length=1)
    method: list[str] = Field(min_length=1)
    observability: list[float | None] = Field(min_length=1)
    observe_steps: list[int] = Field(min_length=1)
    #: Episode limits (observation included); null keeps each config's ``max_steps``.
    max_steps: list[int | None] = Field(default=[None], min_length=1)

    @field_validator("observability")
    @classmethod
    def _obs(cls, v: list[float | None]) -> list[float | None]:
        for x in v:
            if x is not None and not 0.0 <= x <= 1.0:
                raise ValueError(f"observability values must be in [0, 1] or null, got {x}")
        return v

    @field_validator("observe_steps")
    @classmethod
    def _steps(cls, v: list[int]) -> list[int]:
        if any(x < 0 for x in v):
            raise ValueError(f"observe_steps must be >= 0, got {v}")
        return v

    @field_validator("max_steps")
    @classmethod
    def _limits(cls, v: list[int | None]) -> list[int | None]:
        if any(x is not None and x < 1 for x in v):
            raise ValueError(f"max_steps must be >= 1 or null, got {v}")
        return v


class SweepSpec(BaseModel):
    """A validated sweep spec."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str
    root_seed: int = Field(0, ge=0)
    runs_per_point: int = Field(ge=1)
    factors: Factors
    #: Extra options per method (e.g. ``rl: {model: runs/rl/ppo}``).
    method_options: dict[str, dict[str, Any]] = Field(default_factory=dict)

    @field_validator("factors")
    @classmethod
    def _methods(cls, v: Factors) -> Factors:
        from mirl_learn.methods import available_methods

        unknown = [m for m in v.method if m not in available_methods()]
        if unknown:
            raise ValueError(f"unknown methods {unknown}; available: {available_methods()}")
        return v


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a sweep spec. Raises SpecError naming the file and field."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SpecError(f"{path}: no such sweep spec") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f", line {mark.line + 1}" if mark else ""
        raise SpecError(f"{path}{where}: not valid YAML") from None
    if not isinstance(data, dict):
        raise SpecError(f"{path}: a sweep spec must be a mapping of fields")
    try:
        return SweepSpec.model_validate(data)
    except ValidationError as exc:
        lines = [f"{path}: {'.'.join(str(p) for p in e['loc']) or '(top level)'}: {e['msg']}" for e in exc.errors()]
        raise SpecError("\n".join(lines)) from None


@dataclass(frozen=True)
class Trial:
    """One trial of a sweep."""

    trial_id: str
    config: str
    method: str
    observability: float | None
    observe_steps: int
    run: int
    seed: int
    method_options: tuple[tuple[str, Any], ...] = ()
    max_steps: int | None = None


def _episode_seed(root: int, key: str) -> int:
    digest = hashlib.sha256(key.encode()).digest()
    words = [int.from_bytes(digest[i : i + 4], "little") for i in range(0, 16, 4)]
    return int(np.random.SeedSequence(entropy=root, spawn_key=words).generate_state(1)[0])


def trials(spec: SweepSpec) -> list[Trial]:
    """Every trial of the spec, in a fixed order. Seeds depend on the point and run, not
    the method nor the episode limit: all methods and limits face the same episodes."""
    f = spec.factors
    out = []
    for config, method, obs, steps, limit, run in itertools.product(
        f.config, f.method, f.observability, f.observe_steps, f.max_steps, range(spec.runs_per_point)
    ):
        episode = f"{config}|{obs}|{steps}|{run}"
        key = f"{episode}|{method}" if limit is None else f"{episode}|{method}|max_steps={limit}"
        tid = hashlib.sha1(key.encode()).hexdigest()[:16]
        options = tuple(sorted(spec.method_options.get(method, {}).items()))
        seed = _episode_seed(spec.root_seed, episode)
        out.append(Trial(tid, config, method, obs, steps, run, seed, options, limit))
    return out


def run_one(trial: Trial) -> dict[str, Any]:
    """Run one trial and return its result row (errors are caught and recorded)."""
    row: dict[str, Any] = {
        "trial_id": trial.trial_id,
        "config": trial.config,
        "method": trial.method,
        "observability": "" if trial.observability is None else trial.observability,
        "observe_steps": trial.observe_steps,
        "max_steps": "" if trial.max_steps is None else trial.max_steps,
        "run": trial.run,
        "seed": trial.seed,
    }
    try:
        from mirl_learn.trial import run_trial

        r = run_trial(
            trial.config,
            trial.method,
            observability=trial.observability,
            observe_steps=trial.observe_steps,
            seed=trial.seed,
            max_steps=trial.max_steps,
            method_options=dict(trial.method_options),
        )
        lba = r.lba or {}
        pred = r.prediction or []
        row |= {
            "max_steps": r.max_steps,
            "outcome": r.outcome,
            "success": int(r.success),
            "detected": int(r.detected),
            "timed_out": int(r.timed_out),
            "steps": r.steps,
            "go_time": "" if r.go_time is None else r.go_time,
            "lba_joint": lba.get("joint", ""),
            "lba_patroller_0": lba.get("patroller_0", ""),
            "lba_patroller_1": lba.get("patroller_1", ""),
            "equilibrium": "" if r.equilibrium is None else "/".join(r.equilibrium),
            "prediction_1": pred[1] if len(pred) > 1 else "",
            "prediction_10": pred[10] if len(pred) > 10 else "",
            "learn_s": round(r.timings["learn_s"], 4),
            "plan_s": round(r.timings["plan_s"], 4),
            "total_s": round(r.timings["total_s"], 4),
            "error": "",
        }
    except Exception as exc:  # a failing trial is recorded, not fatal
        tb = traceback.format_exception_only(type(exc), exc)[-1].strip()
        row |= {"outcome": "error", "error": tb[:500]}
    return {c: row.get(c, "") for c in COLUMNS}


def _completed_ids(path: Path) -> set[str]:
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
    if reader.fieldnames is not None and list(reader.fieldnames) != COLUMNS:
        raise ValueError(
            f"{path} has other columns than this version of mirl writes "
            f"(missing {[c for c in COLUMNS if c not in reader.fieldnames]}, "
            f"unknown {[c for c in reader.fieldnames if c not in COLUMNS]}); "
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


class _Writer:
    """Appends whole rows: one write of one line each, flushed and synced."""

    def __init__(self, path: Path):
        self.path = path
        new = not path.exists() or path.stat().st_size == 0
        self.fh = open(path, "a", encoding="utf-8", newline="")  # noqa: SIM115 - closed in close()
        if new:
            self._line(COLUMNS)

    def _line(self, values: Iterable[Any]) -> None:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(list(values))
        self.fh.write(buf.getvalue())
        self.fh.flush()
        os.fsync(self.fh.fileno())

    def row(self, row: dict[str, Any]) -> None:
        self._line(row[c] for c in COLUMNS)

    def close(self) -> None:
        self.fh.close()


def _local(todo: list[Trial], workers: int) -> Iterator[dict[str, Any]]:
    if workers <= 1:
        for t in todo:
            yield run_one(t)
        return
    with ProcessPoolExecutor(max_workers=workers) as pool:
        pending: set[Future[dict[str, Any]]] = set()
        queue = iter(todo)
        for t in itertools.islice(queue, 2 * workers):
            pending.add(pool.submit(run_one, t))
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                yield fut.result()
                nxt = next(queue, None)
                if nxt is not None:
                    pending.add(pool.submit(run_one, nxt))


def _ray(todo: list[Trial], workers: int, address: str | None) -> Iterator[dict[str, Any]]:
    try:
        import ray
    except ImportError:
        raise RuntimeError('the ray backend needs Ray: pip install "mirl[ray]"') from None
    if not ray.is_initialized():
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    remote = ray.remote(num_cpus=1)(run_one)
    pending = [remote.remote(t) for t in todo]
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        for ref in done:
            yield ray.get(ref)


def run_sweep(
    spec: SweepSpec,
    out: str | Path,
    *,
    backend: str = "local",
    workers: int = 1,
    address: str | None = None,
    progress: bool = True,
    on_row: Callable[[dict[str, Any]], None] | None = None,
) -> dict[str, int]:
    """Run the trials of ``spec`` not yet in ``out/results.csv``. Returns counts."""
    if backend not in ("local", "ray"):
        raise ValueError(f"backend must be 'local' or 'ray', got {backend!r}")
    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}")
    directory = Path(out)
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / "results.csv"
    done = _completed_ids(path)
    with atomic_open(directory / "spec.yaml") as fh:
        fh.write(yaml.safe_dump(spec.model_dump(mode="json"), sort_keys=False).encode())
    everything = trials(spec)
    todo = [t for t in everything if t.trial_id not in done]
    writer = _Writer(path)
    failed = 0
    start = time.perf_counter()
    rows = _local(todo, workers) if backend == "local" else _ray(todo, workers, address)
    from tqdm import tqdm

    bar = tqdm(
        total=len(everything), initial=len(everything) - len(todo), unit="trial", disable=not progress, desc=spec.name
    )
    try:
        for row in rows:
            writer.row(row)
            failed += bool(row["error"])
            bar.update(1)
            if on_row is not None:
                on_row(row)
    finally:
        bar.close()
        writer.close()
    return {
        "total": len(everything),
        "already_done": len(everything) - len(todo),
        "ran": len(todo),
        "failed": failed,
        "seconds": int(time.perf_counter() - start),
    }
