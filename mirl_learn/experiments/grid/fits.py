"""One observation window of the learner grid: L's watch, every method's fit of it, and each
fit's scores against the world's true model (the columns: :mod:`mirl_learn.experiments.grid`)."""

from __future__ import annotations

import math
import time
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from mirl_env.constants import Action
from mirl_env.world import PatrolWorld, WorldModel, resolve_config, world_model
from mirl_learn.experiments.grid.defaults import DEFAULT_METHODS, DYNAMICS
from mirl_learn.learners.dynamics import estimated_model, with_noise
from mirl_learn.learners.learned import Learned
from mirl_learn.learners.metrics import behaviour_accuracy, equilibrium_identification, policy_agreement
from mirl_learn.learners.observations import Observations, watch_from_start
from mirl_learn.learners.projection import Tracker
from mirl_learn.subject.methods import get_method
from mirl_learn.subject.planning import PlanningPolicy

__all__ = [
    "DEFAULT_METHODS",
    "DYNAMICS",
    "HORIZONS",
    "START",
    "Row",
    "Settings",
    "Window",
    "columns",
    "fit",
    "fit_rng",
    "prediction",
    "run_window",
    "true_future",
    "true_model",
]

#: Prediction horizons (steps after the end of the observation window).
HORIZONS = (1, 5, 10, 20)
#: The method every fitted method starts its search from (``maxent_fit``).
START = "maxent"

Row = dict[str, str]


@dataclass(frozen=True)
class Window:
    """One observation window: the grid's unit of work (and of resumption)."""

    observability: float
    steps: int
    seed: int
    fits: tuple[tuple[str, str], ...]  # (method, dynamics) still to fit


@dataclass(frozen=True)
class Settings:
    """What every window of one run shares."""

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
    """A cell of the table: ``digits`` decimals, empty for a missing value."""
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
