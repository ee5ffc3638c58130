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
into ``DIR/results.csv`` (:mod:`mirl_learn.results`), one row a trial, each row one write of
a whole line from a single writer, so a crash leaves no torn row (a torn tail, if the machine
itself died, is cut off on resume). Rerunning the same command runs only the trials not in the table;
a trial that fails is recorded with its error and the sweep goes on. The table has a
learned-accuracy column per patroller of the spec's configs (:func:`spec_columns`).

:func:`run_one` is the one trial runner: sweeps use it, and so does any other batch of
trials (:func:`seeded_trials`, :func:`run_trials`; e.g. the RL comparison).
"""

from __future__ import annotations

import hashlib
import itertools
import time
import traceback
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from mirl_env.config import ConfigError
from mirl_env.files import atomic_open
from mirl_env.world import resolve_config
from mirl_learn.errors import MissingDependencyError, SpecError
from mirl_learn.methods import available_methods
from mirl_learn.results import RowWriter, completed_ids, read_results, result_columns
from mirl_learn.seeds import spec_seed
from mirl_learn.trial import run_trial

__all__ = [
    "SpecError",
    "SweepSpec",
    "Trial",
    "load_spec",
    "read_results",
    "result_columns",
    "run_one",
    "run_sweep",
    "run_trials",
    "seeded_trials",
    "spec_columns",
    "trials",
]


def spec_columns(spec: SweepSpec) -> list[str]:
    """:func:`result_columns` of every agent of the spec's configs, in order of appearance (a
    config that does not load adds none: its trials are recorded as errors)."""
    agents: dict[str, None] = {}
    for name in spec.factors.config:
        agents |= dict.fromkeys(_agents_of(name))
    return result_columns(list(agents))


def _agents_of(config: str) -> tuple[str, ...]:
    try:
        return resolve_config(config=config).agent_names
    except (ConfigError, OSError):
        return ()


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
        seed = spec_seed(spec.root_seed, episode)
        out.append(Trial(tid, config, method, obs, steps, run, seed, options, limit))
    return out


def seeded_trials(
    config: str,
    method: str,
    seeds: Iterable[int],
    *,
    observability: float | None,
    observe_steps: int,
    method_options: dict[str, Any] | None = None,
    max_steps: int | None = None,
) -> list[Trial]:
    """Trials of one method on given episode seeds rather than a spec's derived ones (e.g. the
    RL comparison's seeds 0..N-1: the same seed, the same episode, for every method)."""
    options = tuple(sorted((method_options or {}).items()))
    out = []
    for run, seed in enumerate(seeds):
        key = f"{config}|{observability}|{observe_steps}|seed={seed}|{method}|{options}|max_steps={max_steps}"
        tid = hashlib.sha1(key.encode()).hexdigest()[:16]
        out.append(Trial(tid, config, method, observability, observe_steps, run, int(seed), options, max_steps))
    return out


def run_one(trial: Trial) -> dict[str, Any]:
    """Run one trial and return its result row (errors are caught and recorded), with the
    columns of :func:`result_columns` for the trial's agents."""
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
    agents: tuple[str, ...] = ()
    try:
        r = run_trial(
            trial.config,
            trial.method,
            observability=trial.observability,
            observe_steps=trial.observe_steps,
            seed=trial.seed,
            max_steps=trial.max_steps,
            method_options=dict(trial.method_options),
        )
        agents = r.agents
        pred = r.prediction or []
        row |= {
            "max_steps": r.max_steps,
            "outcome": r.outcome,
            "success": int(r.success),
            "detected": int(r.detected),
            "timed_out": int(r.timed_out),
            "steps": r.steps,
            "go_time": "" if r.go_time is None else r.go_time,
            **{f"lba_{k}": v for k, v in (r.lba or {}).items()},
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
    return {c: row.get(c, "") for c in result_columns(agents)}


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
        raise MissingDependencyError('the ray backend needs Ray: pip install "mirl[ray]"') from None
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


def _check_backend(backend: str, workers: int) -> None:
    if backend not in ("local", "ray"):
        raise ValueError(f"backend must be 'local' or 'ray', got {backend!r}")
    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}")


def run_trials(
    todo: Sequence[Trial], *, backend: str = "local", workers: int = 1, address: str | None = None
) -> Iterator[dict[str, Any]]:
    """The result row of every trial (:func:`run_one`), as each finishes, on a local process pool
    (``workers`` processes; 1: in this process) or a Ray cluster (``address``; default a local Ray)."""
    _check_backend(backend, workers)
    return _local(list(todo), workers) if backend == "local" else _ray(list(todo), workers, address)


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
    _check_backend(backend, workers)
    directory = Path(out)
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / "results.csv"
    columns = spec_columns(spec)
    done = completed_ids(path, columns)
    with atomic_open(directory / "spec.yaml") as fh:
        fh.write(yaml.safe_dump(spec.model_dump(mode="json"), sort_keys=False).encode())
    everything = trials(spec)
    todo = [t for t in everything if t.trial_id not in done]
    writer = RowWriter(path, columns)
    failed = 0
    start = time.perf_counter()
    rows = run_trials(todo, backend=backend, workers=workers, address=address)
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
