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

Results go to a store, ``DIR/results.sqlite`` (:mod:`mirl_learn.store`), one row a trial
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
(:data:`OPTION_TYPES`).

:func:`run_one` is the one trial runner: sweeps use it, and so does any other batch of
trials (:func:`seeded_trials`, :func:`run_trials`; e.g. the RL comparison).
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import importlib.metadata
import importlib.util
import itertools
import json
import multiprocessing
import os
import signal
import subprocess
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import yaml
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StrictBool,
    StrictInt,
    StrictStr,
    TypeAdapter,
    ValidationError,
    field_validator,
    model_validator,
)

from mirl_env.config import ConfigError
from mirl_env.files import atomic_open
from mirl_env.maps import MapError, load_map
from mirl_env.world import resolve_config
from mirl_learn.errors import MissingDependencyError, SpecError, UsageError
from mirl_learn.methods import available_methods, get_method
from mirl_learn.results import (
    bound_values,
    import_results,
    parse_results_csv,
    read_results,
    result_columns,
    write_csv,
    write_parquet,
)
from mirl_learn.seeds import spec_seed
from mirl_learn.store import Owner, SweepStore, create_store, identity_differences, open_store, store_path
from mirl_learn.trial import run_trial

__all__ = [
    "MAX_TRIALS",
    "OPTION_TYPES",
    "SpecError",
    "SweepSpec",
    "Trial",
    "code_version",
    "export_results",
    "load_spec",
    "read_results",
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


#: The most trials one sweep may have: four times the paper's office sweep (24,000). A
#: spec's trials are listed in memory before any runs (about 0.5 kB each); split a larger
#: study into several specs.
MAX_TRIALS = 100_000
#: The largest sweep spec file read (a spec is a few hundred bytes).
MAX_SPEC_BYTES = 1_000_000

_Name = Annotated[StrictStr, Field(min_length=1, max_length=4096)]
_Count = Annotated[StrictInt, Field(ge=1, le=10**9)]
_Seed = Annotated[StrictInt, Field(ge=0, le=2**63 - 1)]
_Scalar = Annotated[
    StrictBool | StrictInt | Annotated[float, Field(allow_inf_nan=False, strict=True)] | _Name | None,
    Field(union_mode="left_to_right"),
]
#: The types of the shipped methods' options in a spec; another method's options are
#: checked by name against the method itself and must be scalars (a bool, number, string or null).
OPTION_TYPES: dict[str, dict[str, Any]] = {
    "mirl": {"max_evaluations": _Count},
    "mirl-interaction": {"max_evaluations": _Count, "rollouts_per_candidate": _Count, "seed": _Seed},
    "rl": {"model": _Name, "deterministic": StrictBool},
}


def _no_repeats(values: list[Any]) -> list[Any]:
    seen: set[Any] = set()
    for v in values:
        if v in seen:
            raise ValueError(f"lists {v!r} more than once (each value gives its own trials)")
        seen.add(v)
    return values


def _no_bools(values: list[Any]) -> list[Any]:
    if any(isinstance(v, bool) for v in values):
        raise ValueError(f"expected numbers, got {values}")
    return values


class Factors(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    config: list[_Name] = Field(min_length=1)
    method: list[_Name] = Field(min_length=1)
    observability: list[float | None] = Field(min_length=1)
    observe_steps: list[StrictInt] = Field(min_length=1)
    #: Episode limits (observation included); null keeps each config's ``max_steps``.
    max_steps: list[StrictInt | None] = Field(default=[None], min_length=1)

    @field_validator("observability", mode="before")
    @classmethod
    def _numbers(cls, v: Any) -> Any:
        return _no_bools(v) if isinstance(v, list) else v

    @field_validator("config", "method", "observability", "observe_steps", "max_steps")
    @classmethod
    def _distinct(cls, v: list[Any]) -> list[Any]:
        return _no_repeats(v)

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
        if any(x < 0 or x > 10**7 for x in v):
            raise ValueError(f"observe_steps must be in [0, 10000000], got {v}")
        return v

    @field_validator("max_steps")
    @classmethod
    def _limits(cls, v: list[int | None]) -> list[int | None]:
        if any(x is not None and not 1 <= x <= 10**7 for x in v):
            raise ValueError(f"max_steps must be in [1, 10000000] or null, got {v}")
        return v


class SweepSpec(BaseModel):
    """A validated sweep spec."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: Annotated[StrictStr, Field(min_length=1, max_length=200)]
    root_seed: _Seed = 0
    runs_per_point: Annotated[StrictInt, Field(ge=1)]
    factors: Factors
    #: Extra options per method (e.g. ``rl: {model: runs/rl/ppo}``), typed by :data:`OPTION_TYPES`.
    method_options: dict[str, dict[str, Any]] = Field(default_factory=dict)

    @field_validator("factors")
    @classmethod
    def _methods(cls, v: Factors) -> Factors:
        unknown = [m for m in v.method if m not in available_methods()]
        if unknown:
            raise ValueError(f"unknown methods {unknown}; available: {available_methods()}")
        return v

    @field_validator("runs_per_point", mode="before")
    @classmethod
    def _whole(cls, v: Any) -> Any:
        if isinstance(v, bool) or not isinstance(v, int):
            raise ValueError(
                f"runs_per_point must be a whole number such as 200, got {v!r} (YAML reads 1e9 as text); "
                f"a sweep has at most {MAX_TRIALS:,} trials"
            )
        return v

    @field_validator("method_options", mode="before")
    @classmethod
    def _options_shape(cls, v: Any) -> Any:
        if isinstance(v, dict) and len(v) > 64:
            raise ValueError(f"options for {len(v)} methods; a sweep has at most 64")
        return v

    @model_validator(mode="after")
    def _check(self) -> SweepSpec:
        f = self.factors
        n = len(f.config) * len(f.method) * len(f.observability) * len(f.observe_steps) * len(f.max_steps)
        if n * self.runs_per_point > MAX_TRIALS:
            raise ValueError(
                f"runs_per_point {self.runs_per_point} x {n} points = {n * self.runs_per_point} trials; a sweep has at "
                f"most {MAX_TRIALS:,} (split it into several specs)"
            )
        for method in self.method_options:
            if method not in f.method:
                raise ValueError(f"method_options.{method}: not a method of this sweep (factors.method: {f.method})")
        for method in f.method:
            _check_options(method, self.method_options.get(method, {}))
        return self


def _check_options(method: str, options: dict[str, Any]) -> None:
    """ValueError unless ``options`` are ones ``method`` takes, of their types (and enough for it)."""
    if len(options) > 64:
        raise ValueError(f"method_options.{method}: {len(options)} options; a method takes at most 64")
    types = OPTION_TYPES.get(method)
    for key, value in options.items():
        kind: Any = _Scalar if types is None else types.get(key)
        if kind is None:
            raise ValueError(f"method_options.{method}: {method} has no option {key!r}; it takes {sorted(types or {})}")
        try:
            TypeAdapter(kind).validate_python(value)
        except ValidationError as exc:
            msg = exc.errors()[0]["msg"]
            raise ValueError(f"method_options.{method}.{key}: {msg} (got {type(value).__name__})") from None
    try:
        get_method(method, **options)  # the method's own check of the names (and e.g. rl's required model)
    except UsageError as exc:
        raise ValueError(f"method_options.{method}: {exc}") from None


class _SpecLoader(yaml.SafeLoader):
    """PyYAML's safe loader without aliases (``*name``: a few lines of them expand to an
    enormous structure) and with duplicate keys refused."""

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.AliasEvent):
            mark = self.peek_event().start_mark
            raise _SpecYAMLError(
                mark.line + 1, "YAML aliases (*name) are not allowed in a sweep spec; write the values out"
            )
        return super().compose_node(parent, index)

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        self.flatten_mapping(node)  # merge keys (<<) first, as SafeLoader does
        seen: dict[Any, int] = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if not isinstance(key, str | int | float | bool | None):
                raise _SpecYAMLError(key_node.start_mark.line + 1, "mapping keys must be plain values")
            if key in seen:
                raise _SpecYAMLError(
                    key_node.start_mark.line + 1,
                    f"key {key!r} repeats the one on line {seen[key]} (the second would win)",
                )
            seen[key] = key_node.start_mark.line + 1
        return super().construct_mapping(node, deep=deep)


class _SpecYAMLError(Exception):
    def __init__(self, line: int, message: str):
        super().__init__(message)
        self.line = line


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a sweep spec. Raises SpecError naming the file (and line or field)."""
    path = Path(path)
    if not path.exists():
        raise SpecError(f"{path}: no such sweep spec")
    if path.is_dir():
        raise SpecError(f"{path}: a directory, not a sweep spec")
    if path.stat().st_size > MAX_SPEC_BYTES:
        raise SpecError(f"{path}: {path.stat().st_size} bytes; a sweep spec is at most {MAX_SPEC_BYTES:,}")
    try:
        data = yaml.load(path.read_text(encoding="utf-8"), Loader=_SpecLoader)  # a safe loader
    except UnicodeDecodeError as exc:
        raise SpecError(f"{path}: not UTF-8 text ({exc.reason})") from None
    except _SpecYAMLError as exc:
        raise SpecError(f"{path}, line {exc.line}: {exc}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f", line {mark.line + 1}" if mark else ""
        raise SpecError(f"{path}{where}: not valid YAML") from None
    if not isinstance(data, dict):
        raise SpecError(f"{path}: a sweep spec must be a mapping of fields")
    return _validate(data, str(path))


def _validate(data: dict[str, Any], where: str) -> SweepSpec:
    try:
        return SweepSpec.model_validate(data)
    except ValidationError as exc:
        lines = []
        for e in exc.errors():
            loc = ".".join(str(p) for p in e["loc"] if not str(p).startswith("function-after"))
            msg = e["msg"].removeprefix("Value error, ")
            lines.append(f"{where}: {loc}: {msg}" if loc else f"{where}: {msg}")
        raise SpecError("; ".join(lines)) from None


def with_runs_per_point(spec: SweepSpec, runs: int) -> SweepSpec:
    """``spec`` with another ``runs_per_point`` (the first ``runs`` runs of each point: the same
    trials, ids and seeds), validated again (UsageError naming ``--runs-per-point``)."""
    try:
        return _validate({**spec.model_dump(mode="json"), "runs_per_point": runs}, "--runs-per-point")
    except SpecError as exc:
        raise UsageError(str(exc)) from None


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
            **{f"agreement_{k}": v for k, v in (r.agreement or {}).items()},
            "equilibrium": "" if r.equilibrium is None else "/".join(r.equilibrium),
            "equilibrium_correct": "" if r.equilibrium_correct is None else int(r.equilibrium_correct),
            "equilibrium_entropy": "" if r.equilibrium_entropy is None else r.equilibrium_entropy,
            "prediction_1": pred[1] if len(pred) > 1 else "",
            "prediction_10": pred[10] if len(pred) > 10 else "",
            **bound_values(r),
            "learn_s": round(r.timings["learn_s"], 4),
            "plan_s": round(r.timings["plan_s"], 4),
            "total_s": round(r.timings["total_s"], 4),
            "error": "",
        }
    except Exception as exc:  # a failing trial is recorded, not fatal
        tb = traceback.format_exception_only(type(exc), exc)[-1].strip()
        row |= {"outcome": "error", "error": " | ".join(tb.splitlines())[:500]}  # one line
    return {c: row.get(c, "") for c in result_columns(agents)}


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
    elsewhere a thread that watches the parent pid."""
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
        # on an error or Ctrl-C: do not wait for the trials in flight (their rows would be lost anyway)
        self.pool.shutdown(wait=exc_type is None, cancel_futures=exc_type is not None)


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


def _check_backend(backend: str, workers: int) -> None:
    if backend not in ("local", "ray"):
        raise ValueError(f"backend must be 'local' or 'ray', got {backend!r}")
    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}")
    if backend == "ray" and importlib.util.find_spec("ray") is None:
        raise MissingDependencyError('the ray backend needs Ray: pip install "mirl[ray]"')


def _runner(backend: str, workers: int, address: str | None) -> _Runner:
    _check_backend(backend, workers)
    if backend == "ray":
        return _Ray(workers, address)
    return _Pool(workers) if workers > 1 else _Runner()


def run_trials(
    todo: Sequence[Trial], *, backend: str = "local", workers: int = 1, address: str | None = None
) -> Iterator[dict[str, Any]]:
    """The result row of every trial (:func:`run_one`), as each finishes, on a local process pool
    (``workers`` processes; 1: in this process) or a Ray cluster (``address``; default a local Ray)."""
    _check_backend(backend, workers)
    return _run_all(list(todo), backend, workers, address)


def _run_all(todo: list[Trial], backend: str, workers: int, address: str | None) -> Iterator[dict[str, Any]]:
    queue = iter(todo)
    with _runner(backend, workers, address) as runner:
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


# -- a sweep's identity ---------------------------------------------------------------------------------------


def _git_commit() -> str | None:
    """The commit of the checkout mirl runs from, if it runs from one (and git is there)."""
    root = Path(__file__).resolve().parents[1]
    if not (root / ".git").exists():
        return None
    try:
        proc = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10, check=False
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return proc.stdout.strip() or None if proc.returncode == 0 else None


def code_version() -> dict[str, str | None]:
    """mirl's version and, when it runs from a git checkout, the commit."""
    try:
        version = importlib.metadata.version("mirl")
    except importlib.metadata.PackageNotFoundError:
        version = "unknown"
    return {"mirl": version, "commit": _git_commit()}


def _config_identity(name: str) -> dict[str, str]:
    """A config's content hash (the validated config, its map reference left out) and its map's."""
    try:
        cfg = resolve_config(config=name)
    except (ConfigError, OSError) as exc:
        return {"error": str(exc)[:300]}
    dump = cfg.model_dump(mode="json", exclude={"map"})
    out = {"config_sha256": hashlib.sha256(json.dumps(dump, sort_keys=True).encode()).hexdigest()[:16]}
    try:
        out["map_hash"] = load_map(cfg.map).hash
    except (MapError, OSError) as exc:
        out["map_error"] = str(exc)[:300]
    return out


def sweep_identity(spec: SweepSpec) -> dict[str, Any]:
    """What a sweep's rows are made from: the spec (but ``runs_per_point``: more runs extend
    the same sweep), each config's and map's content hash, and the code version."""
    return {
        "spec": spec.model_dump(mode="json", exclude={"runs_per_point"}),
        "configs": {name: _config_identity(name) for name in spec.factors.config},
        "code": code_version(),
    }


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


def _open(directory: Path, columns: list[str], identity: dict[str, Any], force: bool) -> SweepStore:
    """The sweep's store in ``directory``: a new one, the one there, or one imported from a
    ``results.csv`` of before the store; refused (UsageError) if its identity differs, unless ``force``."""
    if directory.exists() and not directory.is_dir():
        raise NotADirectoryError(f"{directory}: --out must be a directory; this is a file")
    if store_path(directory).exists():
        store = open_store(directory)
    elif (directory / "results.csv").is_file():
        with contextlib.suppress(FileExistsError):  # another sweep imported it just now
            import_results(directory / "results.csv", directory)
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

    Raises UsageError before running anything if ``out`` holds another sweep's results
    (another identity, :func:`sweep_identity`) unless ``force_identity``.
    """
    _check_backend(backend, workers)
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
        spec_text = yaml.safe_dump(spec.model_dump(mode="json"), sort_keys=False)
        spec_file = directory / "spec.yaml"
        if not spec_file.is_file() or spec_file.read_text(encoding="utf-8") != spec_text:
            with atomic_open(spec_file) as fh:
                fh.write(spec_text.encode())
        settled = store.settled(retry=retry)
        todo = [t for t in everything if t.trial_id not in settled]
        claims = _Claims(store, todo, owner, retry=retry, since=started)
        from tqdm import tqdm

        bar = tqdm(total=len(everything), initial=len(everything) - len(todo), unit="trial", disable=not progress)
        bar.set_description(spec.name)
        try:
            with _runner(backend, workers, address) as runner:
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
    """Write a sweep's table (:func:`~mirl_learn.results.read_results`) as CSV (the columns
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
    n = write_csv(target, columns, rows) if format == "csv" else write_parquet(target, columns, rows)
    return {"rows": n, "path": str(target)}
