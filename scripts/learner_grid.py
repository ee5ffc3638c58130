"""The learners side by side on paired observations: the grid of learners.

    .venv/bin/python scripts/learner_grid.py run [--config hallway-v1] [--observability 0.14 0.29 0.43 1.0]
        [--steps 50 200] [--seeds 100] [--first-seed 2000000] [--methods maxent mirl mirl-interaction mirl-em]
        [--dynamics given estimated] [--max-evaluations N] [--option METHOD:KEY=VALUE ...]
        [--particles 400] [--jobs 1] --out DIR
    .venv/bin/python scripts/learner_grid.py summary DIR [--markdown FILE]
    .venv/bin/python scripts/learner_grid.py compare BEFORE AFTER --methods M [M ...] [--metrics ...] [--markdown FILE]

``run``: for each observability, observation time and seed, L watches from S for that many
steps while it holds still (:func:`mirl_learn.learners.observations.watch_from_start`, the episode
seeded by the seed), and every method fits a model of the patrollers *from the same
observations* (paired), each once with the transition model the config tells L
(``given``) and once with L's estimate of it from the same sightings (``estimated``,
:func:`mirl_learn.learners.dynamics.estimated_model`, made once per observation window and shared
by the methods; its time is a column of its own and counted in ``total_s``). The methods
are fitted through the registry (``get_method(name).learn``), so a new learner enters the
grid by name. By default the seeds are the 100 from 2,000,000 on, held out: the learners
were tuned on other episodes (seeds from 0 in the tests and the diagnosis scripts,
``diagnose_objective.py`` and ``equilibrium_weights.py``; from 1,000,000 in
``react_threshold.py``; the sweeps' episodes come from hashed seeds through
:func:`mirl_learn.seeds.trial_seeds`). Every fit is scored against the world's true model
(whatever model L fitted with):

* ``agreement_<patroller>``, ``agreement_mean``: the share of all poses where the learned
  policy picks the true action (:func:`mirl_learn.learners.metrics.policy_agreement`);
  ``agreement_seen_*``: the same over the poses on the cells L sees (``Obs(S)``);
* ``lba_joint``: the learned behaviour accuracy, interaction states included
  (:func:`mirl_learn.learners.metrics.behaviour_accuracy`);
* ``eq_identified``, ``eq_entropy``: whether the most weighted candidate equilibrium is the
  true one and the entropy (nats) of the candidates' weights
  (:func:`mirl_learn.learners.metrics.equilibrium_identification`; empty for a method without
  candidates); ``interaction_seen``: whether L saw an interaction in its window;
* ``pred_<k>`` for k = 1, 5, 10, 20: prediction. At the end of the window L's belief is set
  up as the planner sets it up (a :class:`~mirl_learn.learners.projection.Tracker` of the learned
  model from each patroller's last sighting, conditioned on what L did not see until
  then), forecast 20 steps on; ``pred_k`` is the probability the forecast puts on the
  patrollers' true cells k steps after the window, averaged over the patrollers. The true
  future is the same seeded episode continued with L still holding still;
* ``fit_s`` (wall time of ``learn``), ``estimate_s`` (the noise estimate, ``estimated``
  only), ``total_s`` (their sum).

The table is ``DIR/grid.csv``, rewritten atomically (a temporary file in DIR, then
``os.replace``) after every finished observation window; ``DIR/grid.json`` records the
config, the columns, and every run's arguments and git commit. Rerun the same command to
resume: fits already in the table are not redone (a method added later is fitted on the
same observations and joins the pairs). A directory of another config is refused.
``--jobs N`` spreads the windows over N processes; the rows do not depend on N (every
fit's randomness comes from its own key), only the timings do, and on a shared machine
they are only comparable within one ``--jobs``.

``--option METHOD:KEY=VALUE`` passes a method's option to every fit of it (e.g.
``mirl-em:noise=em``, EM re-estimating the noise model; a learner that ends with its own
noise model forecasts with it). The options are recorded in ``grid.json``; the rows are
keyed by method, so a grid of other options needs its own ``--out`` (``compare`` pairs
the two).

``summary``: per cell (observability x steps), for each method and dynamics, the mean
agreement with its 95% t interval, the equilibrium identification rate (Wilson interval)
and mean entropy with and without a seen interaction, the mean prediction at +1 and +10,
and the median fit time; then paired tests (t-test and Wilcoxon signed-rank, scipy):
each fitted method against the MaxEnt fit it starts from, ``mirl-em`` against
``mirl-interaction``, and ``estimated`` against ``given`` for every method; and last the
grid's aims, each with its verdict.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import io
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
import warnings
import zlib
from collections import defaultdict
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

import numpy as np
import numpy.typing as npt

from mirl_env.constants import Action
from mirl_env.world import PatrolWorld, WorldModel, resolve_config, world_model
from mirl_learn.learners.dynamics import estimated_model, with_noise
from mirl_learn.learners.learned import Learned
from mirl_learn.learners.metrics import behaviour_accuracy, equilibrium_identification, policy_agreement, wilson
from mirl_learn.learners.observations import Observations, watch_from_start
from mirl_learn.learners.projection import Tracker
from mirl_learn.subject.methods import available_methods, get_method
from mirl_learn.subject.planning import PlanningPolicy

#: The grid's defaults (the grid its aims are judged on).
DEFAULT_CONFIG = "hallway-v1"
DEFAULT_OBSERVABILITY = (0.14, 0.29, 0.43, 1.0)
DEFAULT_STEPS = (50, 200)
DEFAULT_SEEDS = 100
FIRST_SEED = 2_000_000
DEFAULT_METHODS = ("maxent", "mirl", "mirl-interaction", "mirl-em")
DYNAMICS = ("given", "estimated")
#: Prediction horizons (steps after the end of the observation window).
HORIZONS = (1, 5, 10, 20)
#: The method every fitted method starts its search from (``maxent_fit``).
START = "maxent"
CSV_NAME = "grid.csv"
SIDECAR_NAME = "grid.json"

Row = dict[str, str]


class GridError(Exception):
    """A mistake the user can fix; shown as one line."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise GridError(message)


# --------------------------------------------------------------------------- the fits


@dataclass(frozen=True)
class Window:
    """One observation window: the grid's unit of work (and of resumption)."""

    observability: float
    steps: int
    seed: int
    fits: tuple[tuple[str, str], ...]  # (method, dynamics) still to fit


@dataclass(frozen=True)
class Settings:
    config: str  # as given (a name or a path)
    config_name: str  # the config's own name, the table's ``config`` column
    particles: int
    method_options: dict[str, dict[str, Any]]


def columns(agents: Sequence[str]) -> list[str]:
    """The table's columns for a world with patrollers ``agents``."""
    return [
        "config",
        "observability",
        "steps",
        "seed",
        "method",
        "dynamics",
        "est_success",
        "est_failure",
        "est_pairs",
        *(f"agreement_{a}" for a in agents),
        "agreement_mean",
        *(f"agreement_seen_{a}" for a in agents),
        "agreement_seen_mean",
        "lba_joint",
        "eq_identified",
        "eq_entropy",
        "interaction_seen",
        "interactions",
        "pairs",
        *(f"pred_{k}" for k in HORIZONS),
        "filter_consistent",
        "evaluations",
        "fit_s",
        "estimate_s",
        "total_s",
    ]


_MODELS: dict[str, WorldModel] = {}


def true_model(config: str) -> WorldModel:
    """The world's model of ``config`` (one per process)."""
    if config not in _MODELS:
        _MODELS[config] = world_model(resolve_config(config=config))
    return _MODELS[config]


def true_future(model: WorldModel, observability: float, steps: int, seed: int) -> npt.NDArray[np.int64]:
    """``poses[t, n]``, (steps + 1, N): the patrollers' true poses at t = 0..steps of the
    episode :func:`~mirl_learn.learners.observations.watch_from_start` watches (the same world, the
    same seed, L holding still), continued past its window."""
    world = PatrolWorld(model, observability=observability)
    world.reset(np.random.default_rng(seed))
    poses = np.empty((steps + 1, len(model.agents)), dtype=np.int64)
    for t in range(steps + 1):
        if t:
            world.step(None, int(Action.STOP))
        poses[t] = world.patrollers
    return poses


def fit_rng(w: Window, method: str, dynamics: str) -> np.random.Generator:
    """The projection's generator of one fit: from the fit's key alone (not from the order
    or the process the fits run in)."""
    key = [w.seed, w.steps, round(w.observability * 10_000), zlib.crc32(method.encode()), DYNAMICS.index(dynamics)]
    return np.random.default_rng(np.random.SeedSequence(key))


def fit(model: WorldModel, method: str, obs: Observations, options: dict[str, Any]) -> tuple[Learned, float]:
    """``method``'s fit of ``obs`` under ``model`` and its wall time."""
    learner = get_method(method, **options)
    assert isinstance(learner, PlanningPolicy)
    t0 = time.perf_counter()
    learned = learner.learn(model, obs)
    return learned, time.perf_counter() - t0


def prediction(
    model_L: WorldModel,
    learned: Learned,
    obs: Observations,
    observability: float,
    truth: npt.NDArray[np.int64],
    *,
    particles: int,
    rng: np.random.Generator,
) -> tuple[list[float], bool]:
    """``pred[k]`` for k in :data:`HORIZONS`: the probability L's forecast from the end of
    the window (t = ``obs.n_steps``) puts on each patroller's true cell k steps later,
    averaged over the patrollers; and whether the filter stayed consistent. The belief is
    set up as the planner sets it up (:meth:`~mirl_learn.learners.projection.Tracker.from_sightings`)."""
    t = obs.n_steps
    tracker = Tracker.from_sightings(model_L, learned, obs, n_particles=particles, rng=rng, now=t)
    tracker.run(t - tracker.t, watched_cells=model_L.visible_patroller_cells(observability), condition_until=t)
    forecast = tracker.forecast(max(HORIZONS))  # (B, H + 1, N) from t
    cells = model_L.patroller.cell_of(forecast)
    true_cells = model_L.patroller.cell_of(truth[t:])  # (H + 1, N)
    out = [float((cells[:, k, :] == true_cells[k][None, :]).mean()) for k in HORIZONS]
    return out, tracker.consistent


def _fmt(x: float | None, digits: int = 4) -> str:
    if x is None or math.isnan(x):
        return ""
    text = f"{x:.{digits}f}"
    return text[1:] if text.startswith("-") and float(text) == 0.0 else text  # no "-0.0000"


def run_window(w: Window, settings: Settings) -> list[Row]:
    """Every fit of one observation window, one row each."""
    model = true_model(settings.config)
    obs = watch_from_start(model, w.observability, w.steps, w.seed)
    truth = true_future(model, w.observability, w.steps + max(HORIZONS), w.seed)
    seen = obs.sightings >= 0
    if not (obs.sightings[seen] == truth[: w.steps + 1].T[seen]).all():
        raise RuntimeError(
            f"the continued episode (seed {w.seed}) is not the one watch_from_start watched: "
            "mirl_learn.learners.observations.watch_from_start has changed how it builds its world"
        )
    agents = model.agents
    estimate: tuple[WorldModel, Any, float] | None = None
    rows: list[Row] = []
    for method, dynamics in w.fits:
        row: Row = dict.fromkeys(columns(agents), "")
        row |= {
            "config": settings.config_name,
            "observability": repr(w.observability),
            "steps": str(w.steps),
            "seed": str(w.seed),
            "method": method,
            "dynamics": dynamics,
        }
        model_L, est_s = model, 0.0
        if dynamics == "estimated":
            if estimate is None:
                t0 = time.perf_counter()
                m, est = estimated_model(model, obs)
                estimate = (m, est, time.perf_counter() - t0)
            model_L, est, est_s = estimate
            if est is not None:
                row |= {"est_success": f"{est.success:.2f}", "est_failure": est.failure, "est_pairs": str(est.pairs)}
            else:
                row |= {"est_failure": "told", "est_pairs": "0"}
        learned, fit_s = fit(model_L, method, obs, settings.method_options.get(method, {}))
        if learned.noise is not None:  # the learner re-estimated the noise: it forecasts with its own
            model_L = with_noise(model_L, *learned.noise)
        agree = [policy_agreement(learned.policies[n], model.true_policy[n]) for n in range(len(agents))]
        if obs.observed_states.any():
            agree_seen = [
                policy_agreement(learned.policies[n], model.true_policy[n], states=obs.observed_states)
                for n in range(len(agents))
            ]
        else:
            agree_seen = [math.nan] * len(agents)
        for a, v, s in zip(agents, agree, agree_seen, strict=True):
            row[f"agreement_{a}"] = _fmt(v)
            row[f"agreement_seen_{a}"] = _fmt(s)
        row["agreement_mean"] = _fmt(float(np.mean(agree)))
        row["agreement_seen_mean"] = _fmt(float(np.mean(agree_seen)))
        row["lba_joint"] = _fmt(behaviour_accuracy(model, learned)["joint"])
        identified = equilibrium_identification(model, learned)
        if identified is not None:
            row["eq_identified"] = str(bool(identified[0]))
            row["eq_entropy"] = _fmt(identified[1])
        row["interaction_seen"] = str(len(obs.interactions) > 0)
        row["interactions"] = str(len(obs.interactions))
        row["pairs"] = str(sum(len(p) for p in obs.pairs))
        pred, consistent = prediction(
            model_L,
            learned,
            obs,
            w.observability,
            truth,
            particles=settings.particles,
            rng=fit_rng(w, method, dynamics),
        )
        for k, p in zip(HORIZONS, pred, strict=True):
            row[f"pred_{k}"] = _fmt(p)
        row["filter_consistent"] = str(consistent)
        row["evaluations"] = str(learned.evaluations)
        row["fit_s"] = _fmt(fit_s)
        row["estimate_s"] = _fmt(est_s) if dynamics == "estimated" else ""
        row["total_s"] = _fmt(fit_s + est_s)
        rows.append(row)
    return rows


# --------------------------------------------------------------------------- the table


def _key(row: Row) -> tuple[float, int, int, str, str]:
    return float(row["observability"]), int(row["steps"]), int(row["seed"]), row["method"], row["dynamics"]


def read_table(path: Path) -> tuple[list[str], list[Row]]:
    """The header and rows of a grid CSV. GridError if it cannot be read as one."""
    try:
        with path.open(newline="") as f:
            reader = csv.DictReader(f)
            header = list(reader.fieldnames or [])
            rows = [dict(r) for r in reader]
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise GridError(f"cannot read {path}: {exc}") from None
    need = {"config", "observability", "steps", "seed", "method", "dynamics", "agreement_mean"}
    if not need <= set(header):
        raise GridError(f"{path} is not a learner grid table (it lacks {sorted(need - set(header))})")
    bad = next((i for i, r in enumerate(rows, start=2) if not _is_row(r)), None)
    if bad is not None:
        raise GridError(f"{path}, line {bad}: not a row of a learner grid")
    return header, rows


def _is_row(row: Row) -> bool:
    try:
        _key(row)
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


def _write_json(path: Path, data: dict[str, Any]) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        json.dump(data, f, indent=2)
        f.write("\n")
    os.replace(tmp, path)


def git_commit() -> str:
    """The checkout's commit (read-only ``git rev-parse HEAD``), or ``"unknown"``."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            check=True,
            timeout=10,
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return out.stdout.strip() or "unknown"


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
            raise GridError(f"unknown method(s) {', '.join(map(repr, unknown))}; available: {', '.join(known)}")
        chosen = list(dict.fromkeys(requested))
    for m in chosen:
        try:
            learner = get_method(m)
        except (ImportError, ValueError) as exc:
            raise GridError(f"method {m!r} cannot be made: {exc}") from None
        if not isinstance(learner, PlanningPolicy):
            raise GridError(f"method {m!r} learns no model of the patrollers; the grid compares learners")
    if not chosen:
        raise GridError("no method to fit")
    return chosen, notes


def parse_options(items: Sequence[str] | None, methods: Sequence[str]) -> dict[str, dict[str, Any]]:
    """``--option METHOD:KEY=VALUE`` items as options per method, VALUE read as JSON when it
    parses (``10``, ``0.5``, ``true``) and as a string otherwise (``em``)."""
    out: dict[str, dict[str, Any]] = {}
    for item in items or []:
        method, sep, rest = item.partition(":")
        key, eq, text = rest.partition("=")
        if not sep or not eq or not method or not key:
            raise GridError(f"--option {item!r}: expected METHOD:KEY=VALUE, e.g. mirl-em:noise=em")
        if method not in methods:
            raise GridError(f"--option {item!r}: method {method!r} is not one the grid fits ({', '.join(methods)})")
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
            raise GridError(f"method {m!r} with options {opts}: {exc}") from None
        out[m] = opts
    return out


def _order(methods: Sequence[str]) -> Callable[[Row], Any]:
    rank = {m: i for i, m in enumerate(methods)}

    def order(row: Row) -> Any:
        o, s, seed, m, d = _key(row)
        return o, s, seed, rank.get(m, len(rank)), m, DYNAMICS.index(d) if d in DYNAMICS else 9, d

    return order


def cmd_run(args: argparse.Namespace) -> int:
    for f in args.observability:
        if not (0.0 <= f <= 1.0) or math.isnan(f):
            raise GridError(f"observability must be in [0, 1], got {f}")
    for s in args.steps:
        if s <= 0:
            raise GridError(f"steps must be positive, got {s}")
    if args.seeds <= 0:
        raise GridError(f"--seeds must be positive, got {args.seeds}")
    if args.first_seed < 0:
        raise GridError(f"--first-seed must be non-negative, got {args.first_seed}")
    if args.jobs < 1:
        raise GridError(f"--jobs must be at least 1, got {args.jobs}")
    if args.particles < 1:
        raise GridError(f"--particles must be at least 1, got {args.particles}")
    if args.max_evaluations is not None and args.max_evaluations < 1:
        raise GridError(f"--max-evaluations must be at least 1, got {args.max_evaluations}")
    try:
        cfg = resolve_config(config=args.config)
    except (OSError, ValueError) as exc:
        raise GridError(f"config {args.config!r}: {exc}") from None
    methods, notes = choose_methods(args.methods)
    options = method_options(methods, args.max_evaluations, parse_options(args.option, methods))
    for n in notes:
        print(f"learner_grid: {n}", file=sys.stderr)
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
        raise GridError(f"cannot make {out}: {exc}") from None
    table, sidecar = out / CSV_NAME, out / SIDECAR_NAME
    meta: dict[str, Any] = {}
    if sidecar.exists():
        try:
            meta = json.loads(sidecar.read_text())
        except (OSError, ValueError) as exc:
            raise GridError(f"cannot read {sidecar}: {exc}") from None
        if meta.get("config") != args.config or meta.get("map_hash") != model.grid_map.hash:
            raise GridError(
                f"{out} holds a grid of config {meta.get('config')!r} (map hash {meta.get('map_hash')}), "
                f"not {args.config!r} (map hash {model.grid_map.hash}); use another --out"
            )
        if meta.get("config_sha256") != config_hash:
            raise GridError(
                f"{out} holds a grid of config {args.config!r} as it was (content hash {meta.get('config_sha256')}); "
                f"it has changed since (now {config_hash}); use another --out"
            )
    rows: list[Row] = []
    if table.exists():
        old_header, rows = read_table(table)
        if old_header != header:
            raise GridError(f"{table} has other columns than this version of the grid writes; use another --out")
        configs = {r["config"] for r in rows}
        if configs - {config}:
            raise GridError(f"{table} holds fits of config(s) {sorted(configs)}, not {config!r}; use another --out")
    done = {_key(r) for r in rows}

    commit = git_commit()
    runs = list(meta.get("runs", []))
    if runs and runs[-1].get("commit") != commit:
        print(
            f"learner_grid: resuming a grid begun at commit {runs[-1].get('commit')}, now at {commit}", file=sys.stderr
        )
    runs.append(
        {
            "commit": commit,
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "argv": sys.argv[1:],
            "args": {k: v for k, v in vars(args).items() if k != "func"},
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
    _write_json(sidecar, meta)

    windows: list[Window] = []
    for f in dict.fromkeys(args.observability):
        for s in dict.fromkeys(args.steps):
            for seed in range(args.first_seed, args.first_seed + args.seeds):
                todo = tuple((m, d) for m in methods for d in dynamics if (float(f), int(s), seed, m, d) not in done)
                if todo:
                    windows.append(Window(float(f), int(s), seed, todo))
    skipped = len(args.observability) * len(args.steps) * args.seeds - len(windows)
    if skipped:
        print(f"learner_grid: {skipped} observation windows already in {table}, skipped", file=sys.stderr)
    settings = Settings(
        config=args.config,
        config_name=config,
        particles=args.particles,
        method_options=options,
    )
    order = _order(methods)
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
    print(f"learner_grid: {len(rows)} fits in {table}", file=sys.stderr)
    return 0


# --------------------------------------------------------------------------- the summary


def _num(v: str | None) -> float:
    try:
        return float(v) if v not in (None, "") else math.nan
    except ValueError:
        return math.nan


def pred_mean(row: Row) -> float:
    """The mean of a row's predictions over the horizons (NaN if any is missing)."""
    return float(np.mean([_num(row.get(f"pred_{k}")) for k in HORIZONS]))


def metric(row: Row, name: str) -> float:
    return pred_mean(row) if name == "pred_mean" else _num(row.get(name))


def t_interval(x: npt.ArrayLike) -> tuple[float, float, float]:
    """Mean and 95% t interval (NaN bounds for fewer than two values)."""
    from scipy import stats

    a = np.asarray(x, dtype=np.float64)
    a = a[~np.isnan(a)]
    if not len(a):
        return math.nan, math.nan, math.nan
    m = float(a.mean())
    if len(a) < 2:
        return m, math.nan, math.nan
    half = float(stats.t.ppf(0.975, len(a) - 1) * a.std(ddof=1) / math.sqrt(len(a)))
    return m, m - half, m + half


@dataclass(frozen=True)
class Paired:
    n: int
    mean_diff: float
    t: float
    p_t: float
    p_wilcoxon: float
    worse: int
    ties: int
    better: int


def paired(a: dict[int, float], b: dict[int, float]) -> Paired:
    """Paired comparison of ``a`` against ``b`` (per seed): mean of a - b, paired t-test,
    Wilcoxon signed-rank test, and how often a is worse / tied / better."""
    from scipy import stats

    common = sorted(s for s in set(a) & set(b) if not (math.isnan(a[s]) or math.isnan(b[s])))
    x = np.array([a[s] for s in common])
    y = np.array([b[s] for s in common])
    d = x - y
    n = len(d)
    worse, better = int((d < -1e-12).sum()), int((d > 1e-12).sum())
    ties = n - worse - better
    t = p_t = p_w = math.nan
    if n >= 2:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if d.std() > 0:
                res = stats.ttest_rel(x, y)
                t, p_t = float(res.statistic), float(res.pvalue)
            elif (d == 0).all():
                t, p_t = 0.0, 1.0
            if (np.abs(d) > 1e-12).any():
                try:
                    p_w = float(stats.wilcoxon(x, y).pvalue)
                except ValueError:
                    p_w = math.nan
            else:
                p_w = 1.0
    return Paired(n, float(d.mean()) if n else math.nan, t, p_t, p_w, worse, ties, better)


def _g(x: float, fmt: str = ".3f") -> str:
    return "-" if math.isnan(x) else format(x, fmt)


def _p(x: float) -> str:
    return "-" if math.isnan(x) else f"{x:.2g}"


def _obs_label(f: float) -> str:
    return f"{f:g}"


Cell = tuple[float, int]
Series = dict[tuple[str, str], list[Row]]  # (method, dynamics) -> rows


def by_seed(rows: list[Row], name: str) -> dict[int, float]:
    return {int(r["seed"]): metric(r, name) for r in rows}


def summarise_grid(rows: list[Row]) -> str:
    """The Markdown report of a grid table (module doc)."""
    cells: dict[Cell, Series] = defaultdict(lambda: defaultdict(list))
    methods: list[str] = []
    for r in rows:
        cells[(float(r["observability"]), int(r["steps"]))][(r["method"], r["dynamics"])].append(r)
        if r["method"] not in methods:
            methods.append(r["method"])
    rank = {m: i for i, m in enumerate([*DEFAULT_METHODS, *sorted(set(methods) - set(DEFAULT_METHODS))])}
    configs = sorted({r["config"] for r in rows})
    lines = [f"# Learner grid: {', '.join(configs) or '(no rows)'}", ""]
    lines.append(
        f"{len(rows)} fits. Agreement: share of all poses where the learned policy picks the true action "
        "(mean over the patrollers; 95% t interval). Equilibrium identified: the most weighted candidate is the "
        "true profile (95% Wilson interval), with and without an interaction seen in the window; entropy in nats. "
        "Prediction: probability on the patrollers' true cells k steps after the window. Fit time: median of "
        "`total_s` (the noise estimate included for `estimated`)."
    )
    lines.append("")
    aims: dict[str, list[str]] = {"start agreement_mean": [], "start pred_mean": [], "em": [], "time": []}
    em_present = "mirl-em" in methods
    for cell in sorted(cells):
        f, steps = cell
        series = cells[cell]
        keys = sorted(series, key=lambda k: (rank.get(k[0], 99), DYNAMICS.index(k[1]) if k[1] in DYNAMICS else 9))
        seeds = {int(r["seed"]) for rs in series.values() for r in rs}
        lines += [f"## observability {_obs_label(f)}, {steps} steps observed ({len(seeds)} windows)", ""]
        lines.append(
            "| method | dynamics | fits | agreement [95%] | agreement on Obs(S) | eq. identified, seen "
            "| entropy, seen | eq. identified, unseen | entropy, unseen | pred +1 | pred +10 | median fit s |"
        )
        lines.append("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
        for key in keys:
            rs = series[key]
            m, lo, hi = t_interval([metric(r, "agreement_mean") for r in rs])
            seen_m = t_interval([metric(r, "agreement_seen_mean") for r in rs])[0]
            eq_cols = []
            for flag in ("True", "False"):
                sub = [r for r in rs if r["interaction_seen"] == flag and r["eq_identified"] != ""]
                if not sub:
                    eq_cols += ["-", "-"]
                    continue
                k = sum(r["eq_identified"] == "True" for r in sub)
                wl, wh = wilson(k, len(sub))
                eq_cols.append(f"{k}/{len(sub)} = {k / len(sub):.2f} [{wl:.2f}, {wh:.2f}]")
                eq_cols.append(_g(float(np.nanmean([metric(r, "eq_entropy") for r in sub])), ".2f"))
            p1 = t_interval([metric(r, "pred_1") for r in rs])[0]
            p10 = t_interval([metric(r, "pred_10") for r in rs])[0]
            times = [metric(r, "total_s") for r in rs]
            med = float(np.nanmedian(times)) if times else math.nan
            lines.append(
                f"| {key[0]} | {key[1]} | {len(rs)} | {_g(m)} [{_g(lo)}, {_g(hi)}] | {_g(seen_m)} | "
                f"{eq_cols[0]} | {eq_cols[1]} | {eq_cols[2]} | {eq_cols[3]} | {_g(p1)} | {_g(p10)} | {_g(med, '.2f')} |"
            )
        lines.append("")
        tests: list[tuple[str, str, str, Paired]] = []  # (comparison, metric, dynamics, result)
        dyns = [d for d in DYNAMICS if any(k[1] == d for k in keys)]
        for d in dyns:
            if (START, d) not in series:
                continue
            for method in [k[0] for k in keys if k[1] == d and k[0] != START]:
                for name in ("agreement_mean", "pred_mean"):
                    res = paired(by_seed(series[(method, d)], name), by_seed(series[(START, d)], name))
                    tests.append((f"{method} vs its start {START}", name, d, res))
                    if method != "known-policy" and res.mean_diff < 0:
                        aims[f"start {name}"].append(
                            f"{method} ({d}) at observability {_obs_label(f)}, {steps} steps: "
                            f"{res.mean_diff:+.4f} against {START} (paired t p = {_p(res.p_t)}, n = {res.n})"
                        )
        for d in dyns:
            if ("mirl-em", d) in series and ("mirl-interaction", d) in series:
                for name in ("agreement_mean", "pred_1", "pred_10", "pred_mean"):
                    res = paired(by_seed(series[("mirl-em", d)], name), by_seed(series[("mirl-interaction", d)], name))
                    tests.append(("mirl-em vs mirl-interaction", name, d, res))
                    if f <= 0.29 + 1e-9 and name in ("agreement_mean", "pred_mean"):
                        ok = res.mean_diff > 0 and res.p_t < 0.01
                        aims["em"].append(
                            f"{'met' if ok else 'NOT met'}: observability {_obs_label(f)}, {steps} steps, {d}, "
                            f"{name}: {res.mean_diff:+.4f} (paired t p = {_p(res.p_t)}, Wilcoxon p = {_p(res.p_wilcoxon)}, n = {res.n})"
                        )
        for method in [k[0] for k in keys if k[1] == "given"]:
            if (method, "estimated") in series:
                for name in ("agreement_mean", "pred_10"):
                    res = paired(by_seed(series[(method, "estimated")], name), by_seed(series[(method, "given")], name))
                    tests.append((f"{method}: estimated vs given", name, "", res))
        for d in dyns:
            if ("mirl-em", d) in series:
                fits = np.array([metric(r, "fit_s") for r in series[("mirl-em", d)]])
                aims["time"].append(
                    f"observability {_obs_label(f)}, {steps} steps, {d}: median {np.nanmedian(fits):.3f} s, "
                    f"95th percentile {np.nanpercentile(fits, 95):.3f} s, max {np.nanmax(fits):.3f} s, "
                    f"{int((fits <= 1.0).sum())}/{len(fits)} fits in at most 1 s"
                )
        if tests:
            lines.append(
                "Paired tests (first minus second, per seed; t: paired t-test; W: Wilcoxon signed-rank; "
                "worse/ties/better: sign counts of the first against the second):"
            )
            lines.append("")
            lines.append(
                "| comparison | metric | dynamics | pairs | mean diff | t | p (t) | p (W) | worse/ties/better |"
            )
            lines.append("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
            for comp, name, d, res in tests:
                lines.append(
                    f"| {comp} | {name} | {d or '-'} | {res.n} | {_g(res.mean_diff, '+.4f')} | {_g(res.t, '.2f')} | "
                    f"{_p(res.p_t)} | {_p(res.p_wilcoxon)} | {res.worse}/{res.ties}/{res.better} |"
                )
            lines.append("")
    lines += ["## Aims", ""]
    start_fitted = any(m != START for m in methods) and START in methods
    for name, label in (("agreement_mean", "agreement"), ("pred_mean", "prediction (pred_mean)")):
        failures = aims[f"start {name}"]
        head = f"* No fitted method below its own start ({START}) on average, in {label}:"
        if not start_fitted:
            lines.append(f"{head} not measured ({START} or a fitted method is missing).")
        elif failures:
            lines.append(f"{head} NOT met in {len(failures)} cell(s):")
            lines += [f"  * {a}" for a in failures]
        else:
            lines.append(f"{head} met in every cell.")
    if not em_present:
        lines.append(
            "* mirl-em above mirl-interaction at observability <= 0.29 (paired, p < 0.01): mirl-em is not in the table."
        )
        lines.append("* A mirl-em fit in at most 1 s: mirl-em is not in the table.")
    else:
        lines.append(
            "* mirl-em above mirl-interaction at observability <= 0.29 (paired t, p < 0.01) in agreement and in "
            "prediction (pred_mean: the mean over +1, +5, +10, +20):"
        )
        lines += [f"  * {a}" for a in aims["em"]] or ["  * no cell at observability <= 0.29 with both methods"]
        lines.append("* A mirl-em fit in at most 1 s (`fit_s`, the noise estimate apart):")
        lines += [f"  * {a}" for a in aims["time"]]
    lines.append("")
    return "\n".join(lines)


def _grid_rows(table: str) -> list[Row]:
    path = Path(table)
    if path.is_dir():
        path = path / CSV_NAME
    if not path.is_file():
        raise GridError(f"no grid table at {path}")
    return read_table(path)[1]


def _emit(report: str, markdown: str | None) -> int:
    """Print ``report``, and write it to ``markdown`` too when given."""
    print(report)
    if markdown:
        try:
            Path(markdown).write_text(report + "\n")
        except OSError as exc:
            raise GridError(f"cannot write {markdown}: {exc}") from None
    return 0


def cmd_summary(args: argparse.Namespace) -> int:
    return _emit(summarise_grid(_grid_rows(args.table)), args.markdown)


def compare_grids(before: list[Row], after: list[Row], methods: Sequence[str], metrics: Sequence[str]) -> str:
    """Markdown: per cell, dynamics and method, each metric's mean in ``before`` and in
    ``after`` with the paired t-test over the windows both grids fitted (the same seeds:
    the same observations), e.g. a method's fits at two commits."""
    index: dict[tuple[float, int, str, str], dict[int, Row]] = defaultdict(dict)
    for r in before:
        index[(float(r["observability"]), int(r["steps"]), r["dynamics"], r["method"])][int(r["seed"])] = r
    later: dict[tuple[float, int, str, str], dict[int, Row]] = defaultdict(dict)
    for r in after:
        later[(float(r["observability"]), int(r["steps"]), r["dynamics"], r["method"])][int(r["seed"])] = r
    head = "| observability | steps | dynamics | method | pairs | " + " | ".join(
        f"{m}: before -> after (p)" for m in metrics
    )
    lines = [head + " |", "| --- " * (5 + len(metrics)) + "|"]
    found = False
    for key in sorted(k for k in later if k[3] in methods and k in index):
        a_rows, b_rows = index[key], later[key]
        cells = []
        n = 0
        for m in metrics:
            x = {s: metric(r, m) for s, r in a_rows.items()}
            y = {s: metric(r, m) for s, r in b_rows.items()}
            common = [s for s in x if s in y]
            res = paired(y, x)
            n = res.n
            mx = float(np.nanmean([x[s] for s in common])) if common else math.nan
            my = float(np.nanmean([y[s] for s in common])) if common else math.nan
            cells.append(f"{_g(mx)} -> {_g(my)} ({_p(res.p_t)})")
        found = True
        f, steps, dyn, meth = key
        lines.append(f"| {_obs_label(f)} | {steps} | {dyn} | {meth} | {n} | " + " | ".join(cells) + " |")
    if not found:
        raise GridError(f"the two grids share no cell of the methods {list(methods)}")
    return "\n".join(lines)


def cmd_compare(args: argparse.Namespace) -> int:
    report = compare_grids(_grid_rows(args.before), _grid_rows(args.after), args.methods, args.metrics)
    return _emit(report, args.markdown)


# --------------------------------------------------------------------------- the CLI


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="learner_grid", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="fit the grid (resumes)")
    run.add_argument(
        "--config", default=DEFAULT_CONFIG, help=f"a shipped config name or a YAML path (default {DEFAULT_CONFIG})"
    )
    run.add_argument("--observability", type=float, nargs="+", default=list(DEFAULT_OBSERVABILITY))
    run.add_argument("--steps", type=int, nargs="+", default=list(DEFAULT_STEPS), help="observed steps")
    run.add_argument("--seeds", type=int, default=DEFAULT_SEEDS, help="how many seeds (windows per cell)")
    run.add_argument("--first-seed", type=int, default=FIRST_SEED, help="the first seed (default: held out)")
    run.add_argument(
        "--methods",
        nargs="+",
        default=None,
        help=f"methods to fit (default: {' '.join(DEFAULT_METHODS)}, those registered)",
    )
    run.add_argument("--dynamics", nargs="+", choices=DYNAMICS, default=list(DYNAMICS))
    run.add_argument("--max-evaluations", type=int, default=None, help="for the methods that take it (default: theirs)")
    run.add_argument(
        "--option",
        action="append",
        metavar="METHOD:KEY=VALUE",
        help="a method's option, e.g. mirl-em:noise=em (repeatable; rows already in the table are not "
        "refitted, so give a grid of other options its own --out)",
    )
    run.add_argument(
        "--particles", type=int, default=400, help="particles of the prediction's filter (the planner's default)"
    )
    run.add_argument("--jobs", type=int, default=1, help="processes (default 1)")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument("--out", required=True, help="the grid's directory")
    run.set_defaults(func=cmd_run)
    summ = sub.add_parser("summary", help="tables and paired tests of a grid")
    summ.add_argument("table", help="the grid's directory or its grid.csv")
    summ.add_argument("--markdown", default=None, help="also write the report to this file")
    summ.set_defaults(func=cmd_summary)
    comp = sub.add_parser("compare", help="the same methods in two grids of the same windows, paired")
    comp.add_argument("before", help="a grid's directory or its grid.csv")
    comp.add_argument("after", help="another grid of the same windows (e.g. a later commit)")
    comp.add_argument("--methods", nargs="+", required=True, help="the methods to compare")
    comp.add_argument("--metrics", nargs="+", default=["agreement_mean", "pred_mean"], help="columns, or pred_mean")
    comp.add_argument("--markdown", default=None, help="also write the table to this file")
    comp.set_defaults(func=cmd_compare)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        return int(args.func(args))
    except GridError as exc:
        print(f"learner_grid: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
