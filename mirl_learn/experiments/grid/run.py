"""Running the learner grid: :func:`run_grid` fits every (observability, steps, seed, method,
dynamics) of a :class:`GridRequest` that its directory does not hold yet.

The table is ``DIR/grid.csv``, rewritten atomically after every finished observation
window; ``DIR/grid.json`` records the config, the columns, and every run's arguments and git
commit. Run the same request again to resume: fits already in the table are not redone (a
method added later is fitted on the same observations and joins the pairs). A directory of
another config is refused. ``jobs`` spreads the windows over processes; the rows do not
depend on it (every fit's randomness comes from its own key), only the timings do, and on a
shared machine they are only comparable within one ``jobs``.

``options`` (``METHOD:KEY=VALUE``) pass a method's option to every fit of it (e.g.
``mirl-em:noise=em``, EM re-estimating the noise model; a learner that ends with its own
noise model forecasts with it). They are recorded in ``grid.json``; the rows are keyed by
method, so a grid of other options needs its own directory
(:func:`~mirl_learn.experiments.grid.compare.compare_grids` pairs the two).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import platform
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mirl_env.world import resolve_config
from mirl_learn.errors import UsageError
from mirl_learn.experiments.grid.defaults import (
    DEFAULT_CONFIG,
    DEFAULT_OBSERVABILITY,
    DEFAULT_SEEDS,
    DEFAULT_STEPS,
    FIRST_SEED,
)
from mirl_learn.experiments.grid.fits import (
    DEFAULT_METHODS,
    DYNAMICS,
    Row,
    Settings,
    Window,
    columns,
    run_window,
    true_model,
)
from mirl_learn.experiments.grid.table import (
    CSV_NAME,
    SIDECAR_NAME,
    read_table,
    row_key,
    row_order,
    write_json,
    write_table,
)
from mirl_learn.experiments.provenance import git_commit
from mirl_learn.subject.methods import available_methods, get_method
from mirl_learn.subject.planning import PlanningPolicy

__all__ = [
    "DEFAULT_CONFIG",
    "DEFAULT_OBSERVABILITY",
    "DEFAULT_SEEDS",
    "DEFAULT_STEPS",
    "FIRST_SEED",
    "GridRequest",
    "choose_methods",
    "method_options",
    "parse_options",
    "run_grid",
]


@dataclass(frozen=True)
class GridRequest:
    """One run of the grid (``mirl grid run``'s options)."""

    out: str  # the grid's directory
    config: str = DEFAULT_CONFIG  # a shipped config name or a YAML path
    observability: Sequence[float] = DEFAULT_OBSERVABILITY
    steps: Sequence[int] = DEFAULT_STEPS  # observed steps
    seeds: int = DEFAULT_SEEDS  # windows per cell
    first_seed: int = FIRST_SEED
    methods: Sequence[str] | None = None  # None: DEFAULT_METHODS, those registered
    dynamics: Sequence[str] = DYNAMICS
    max_evaluations: int | None = None  # for the methods that take it
    option: Sequence[str] | None = None  # METHOD:KEY=VALUE items
    particles: int = 400  # of the prediction's filter (the planner's default)
    jobs: int = 1  # processes
    quiet: bool = False  # no progress bar
    argv: Sequence[str] = field(default_factory=list)  # the command line, as recorded in grid.json


def _note(message: str) -> None:
    print(f"mirl grid: {message}", file=sys.stderr)


def choose_methods(requested: list[str] | None) -> tuple[list[str], list[str]]:
    """The methods to fit and notes about dropped ones. The default set drops (with a
    note) any method the registry lacks; a method asked for by name must exist and learn."""
    known = available_methods()
    notes: list[str] = []
    if requested is None:
        chosen = [m for m in DEFAULT_METHODS if m in known]
        notes += [
            f"method {m!r} is not registered (yet); the grid runs without it" for m in DEFAULT_METHODS if m not in known
        ]
    else:
        unknown = [m for m in requested if m not in known]
        if unknown:
            raise UsageError(f"unknown method(s) {', '.join(map(repr, unknown))}; available: {', '.join(known)}")
        chosen = list(dict.fromkeys(requested))
    for m in chosen:
        try:
            learner = get_method(m)
        except (ImportError, ValueError) as exc:
            raise UsageError(f"method {m!r} cannot be made: {exc}") from None
        if not isinstance(learner, PlanningPolicy):
            raise UsageError(f"method {m!r} learns no model of the patrollers; the grid compares learners")
    if not chosen:
        raise UsageError("no method to fit")
    return chosen, notes


def parse_options(items: Sequence[str] | None, methods: Sequence[str]) -> dict[str, dict[str, Any]]:
    """``--option METHOD:KEY=VALUE`` items as options per method, VALUE read as JSON when it
    parses (``10``, ``0.5``, ``true``) and as a string otherwise (``em``)."""
    out: dict[str, dict[str, Any]] = {}
    for item in items or []:
        method, sep, rest = item.partition(":")
        key, eq, text = rest.partition("=")
        if not sep or not eq or not method or not key:
            raise UsageError(f"--option {item!r}: expected METHOD:KEY=VALUE, e.g. mirl-em:noise=em")
        if method not in methods:
            raise UsageError(f"--option {item!r}: method {method!r} is not one the grid fits ({', '.join(methods)})")
        try:
            value: Any = json.loads(text)
        except json.JSONDecodeError:
            value = text
        out.setdefault(method, {})[key] = value
    return out


def method_options(
    methods: list[str], max_evaluations: int | None, extra: dict[str, dict[str, Any]] | None = None
) -> dict[str, dict[str, Any]]:
    """Each method's options: ``max_evaluations`` for those that take it, then ``extra``
    (:func:`parse_options`), each checked by making the method with them."""
    out: dict[str, dict[str, Any]] = {}
    for m in methods:
        opts: dict[str, Any] = {}
        cls = type(get_method(m))
        if max_evaluations is not None and "max_evaluations" in cls.option_names():
            opts["max_evaluations"] = max_evaluations
        opts |= (extra or {}).get(m, {})
        try:
            get_method(m, **opts)
        except ValueError as exc:
            raise UsageError(f"method {m!r} with options {opts}: {exc}") from None
        out[m] = opts
    return out


def run_grid(args: GridRequest) -> Path:
    """Fit what ``args`` asks for and its directory lacks (module doc); the table's path.
    UsageError for a bad request or a directory of another grid."""
    for f in args.observability:
        if not (0.0 <= f <= 1.0) or math.isnan(f):
            raise UsageError(f"observability must be in [0, 1], got {f}")
    for s in args.steps:
        if s <= 0:
            raise UsageError(f"steps must be positive, got {s}")
    if args.seeds <= 0:
        raise UsageError(f"--seeds must be positive, got {args.seeds}")
    if args.first_seed < 0:
        raise UsageError(f"--first-seed must be non-negative, got {args.first_seed}")
    if args.jobs < 1:
        raise UsageError(f"--jobs must be at least 1, got {args.jobs}")
    if args.particles < 1:
        raise UsageError(f"--particles must be at least 1, got {args.particles}")
    if args.max_evaluations is not None and args.max_evaluations < 1:
        raise UsageError(f"--max-evaluations must be at least 1, got {args.max_evaluations}")
    try:
        cfg = resolve_config(config=args.config)
    except (OSError, ValueError) as exc:
        raise UsageError(f"config {args.config!r}: {exc}") from None
    methods, notes = choose_methods(None if args.methods is None else list(args.methods))
    options = method_options(methods, args.max_evaluations, parse_options(args.option, methods))
    for n in notes:
        _note(n)
    dynamics = list(dict.fromkeys(args.dynamics))
    config = cfg.name
    dump = cfg.model_dump(mode="json", exclude={"map"})  # the sweeps' config identity (mirl_learn.experiments.sweep)
    config_hash = hashlib.sha256(json.dumps(dump, sort_keys=True).encode()).hexdigest()[:16]
    model = true_model(args.config)
    header = columns(model.agents)

    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"cannot make {out}: {exc}") from None
    table, sidecar = out / CSV_NAME, out / SIDECAR_NAME
    meta: dict[str, Any] = {}
    if sidecar.exists():
        try:
            meta = json.loads(sidecar.read_text())
        except (OSError, ValueError) as exc:
            raise UsageError(f"cannot read {sidecar}: {exc}") from None
        if meta.get("config") != args.config or meta.get("map_hash") != model.grid_map.hash:
            raise UsageError(
                f"{out} holds a grid of config {meta.get('config')!r} (map hash {meta.get('map_hash')}), "
                f"not {args.config!r} (map hash {model.grid_map.hash}); use another --out"
            )
        if meta.get("config_sha256") != config_hash:
            raise UsageError(
                f"{out} holds a grid of config {args.config!r} as it was (content hash {meta.get('config_sha256')}); "
                f"it has changed since (now {config_hash}); use another --out"
            )
    rows: list[Row] = []
    if table.exists():
        old_header, rows = read_table(table)
        if old_header != header:
            raise UsageError(f"{table} has other columns than this version of the grid writes; use another --out")
        configs = {r["config"] for r in rows}
        if configs - {config}:
            raise UsageError(f"{table} holds fits of config(s) {sorted(configs)}, not {config!r}; use another --out")
    done = {row_key(r) for r in rows}

    commit = git_commit() or "unknown"
    runs = list(meta.get("runs", []))
    if runs and runs[-1].get("commit") != commit:
        _note(f"resuming a grid begun at commit {runs[-1].get('commit')}, now at {commit}")
    runs.append(
        {
            "commit": commit,
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "argv": list(args.argv),
            "args": {k: v for k, v in dataclasses.asdict(args).items() if k != "argv"},
            "methods": methods,
            "python": platform.python_version(),
            "host_cpus": os.cpu_count(),
        }
    )
    meta = {
        "config": args.config,
        "config_name": config,
        "config_sha256": config_hash,
        "map_hash": model.grid_map.hash,
        "columns": header,
        "runs": runs,
    }
    write_json(sidecar, meta)

    windows: list[Window] = []
    for f in dict.fromkeys(args.observability):
        for s in dict.fromkeys(args.steps):
            for seed in range(args.first_seed, args.first_seed + args.seeds):
                todo = tuple((m, d) for m in methods for d in dynamics if (float(f), int(s), seed, m, d) not in done)
                if todo:
                    windows.append(Window(float(f), int(s), seed, todo))
    skipped = len(args.observability) * len(args.steps) * args.seeds - len(windows)
    if skipped:
        _note(f"{skipped} observation windows already in {table}, skipped")
    settings = Settings(
        config=args.config,
        config_name=config,
        particles=args.particles,
        method_options=options,
    )
    order = row_order(methods)
    from tqdm import tqdm

    bar = tqdm(total=len(windows), unit="window", desc="learner grid", disable=args.quiet)

    def finished(new: list[Row]) -> None:
        rows.extend(new)
        write_table(table, header, rows, order)
        bar.update(1)

    try:
        if args.jobs == 1 or len(windows) <= 1:
            for w in windows:
                finished(run_window(w, settings))
        else:
            with ProcessPoolExecutor(max_workers=args.jobs) as pool:
                futures = [pool.submit(run_window, w, settings) for w in windows]
                for fut in as_completed(futures):
                    finished(fut.result())
    finally:
        bar.close()
    _note(f"{len(rows)} fits in {table}")
    return table
