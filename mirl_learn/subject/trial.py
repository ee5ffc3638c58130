"""One penetration trial: L's policy acts in an episode of the world; then the trial is judged.

The subject is a :class:`~mirl_learn.subject.policy.SubjectPolicy` (a method, by name or as an
instance), driven by :class:`~mirl_learn.subject.policy.SubjectDriver`: it sees only what L sees
(its own pose, the time, the patrollers it sees, the visible cells, the gym env's
observation). The trial's evaluation reads the ground truth separately: the outcome, the
go time (the first step at which L did not STOP), the learned behaviour accuracy of the
model the policy reports (none for a method that learned nothing) and how well its
projection predicted the patrollers' true cells. Before the episode the trial replays its
realised future (:func:`~mirl_learn.subject.clairvoyant.realised_future`), hands it to the method
(``foresee``: only the ``clairvoyant`` bound reads it) and records whether the episode
admits an undetected route at all (``bound``, ``bound_steps``) and, on the same clock as
L's arrival, for an L that first waits out the observation
(``bound_steps_after_observation``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mirl_env.config import EnvConfig
from mirl_env.render_gif import write_episode_gif
from mirl_env.rollout import run_episode
from mirl_env.world import PatrolWorld, WorldModel, resolve_config, world_model
from mirl_learn.learners.metrics import (
    accuracy_states,
    behaviour_accuracy,
    equilibrium_identification,
    policy_agreement,
)
from mirl_learn.seeds import trial_seeds
from mirl_learn.subject.clairvoyant import realised_future, route_after_waiting, undetected_route
from mirl_learn.subject.methods import get_method
from mirl_learn.subject.policy import Report, SubjectDriver, SubjectPolicy, SubjectSettings

__all__ = ["TrialResult", "run_trial"]


@dataclass
class TrialResult:
    """What one trial did and how well. ``lba`` is None for methods that learn nothing.
    What was learned, measured apart: ``agreement`` (per patroller, the share of its poses
    where the learned policy picks the true action), ``equilibrium_correct`` (the most
    weighted candidate is the true profile) and ``equilibrium_entropy`` (nats, of the
    candidates' weights) and ``equilibrium_candidates`` (how many); None where the method
    learned no such thing. ``true_equilibrium``: the world's profile (None without
    interactions). ``weights`` / ``true_weights``: the learned / true reward weights per
    patroller and feature, each patroller's vector scaled to unit Euclidean norm (IRL
    identifies a reward only up to a positive scale); ``weights`` None for a method that
    learned none. ``accuracy_states``: what ``lba`` counts per patroller
    (:func:`~mirl_learn.learners.metrics.accuracy_states`). ``bound``: whether the episode
    admits an undetected route from L's start at t = 0 (what the ``clairvoyant`` method
    achieves); ``bound_steps``: its earliest arrival time, else None;
    ``bound_steps_after_observation``: the earliest arrival of an undetected route that
    leaves S no earlier than t = ``observe_steps``, L having waited there until then
    (:func:`~mirl_learn.subject.clairvoyant.route_after_waiting`), else None. Every time is
    on the episode's clock (t = 0 at its start, the observation included), as ``steps`` and
    ``go_time`` are."""

    config: str
    agents: tuple[str, ...]
    method: str
    seed: int
    observability: float | None
    observe_steps: int
    max_steps: int
    outcome: str
    steps: int
    go_time: int | None
    rounds: int
    lba: dict[str, float] | None
    agreement: dict[str, float] | None
    equilibrium: tuple[str, str] | None
    equilibrium_correct: bool | None
    equilibrium_entropy: float | None
    prediction: list[float] | None
    timings: dict[str, float]
    plan_value: float | None
    bound: bool
    bound_steps: int | None
    notes: list[str] = field(default_factory=list)
    bound_steps_after_observation: int | None = None
    true_equilibrium: tuple[str, str] | None = None
    equilibrium_candidates: int | None = None
    weights: dict[str, dict[str, float]] | None = None
    true_weights: dict[str, dict[str, float]] = field(default_factory=dict)
    accuracy_states: dict[str, int] | None = None
    log: str | None = None
    gif: str | None = None
    ascii_frames: list[str] = field(default_factory=list, repr=False)

    @property
    def success(self) -> bool:
        return self.outcome == "goal"

    @property
    def detected(self) -> bool:
        return self.outcome == "detected"

    @property
    def timed_out(self) -> bool:
        return self.outcome == "timeout"

    def as_dict(self) -> dict[str, Any]:
        return {
            "config": self.config,
            "agents": list(self.agents),
            "method": self.method,
            "seed": self.seed,
            "observability": self.observability,
            "observe_steps": self.observe_steps,
            "max_steps": self.max_steps,
            "success": self.success,
            "detected": self.detected,
            "timed_out": self.timed_out,
            "outcome": self.outcome,
            "steps": self.steps,
            "go_time": self.go_time,
            "rounds": self.rounds,
            "lba": self.lba,
            "agreement": self.agreement,
            "equilibrium": None if self.equilibrium is None else list(self.equilibrium),
            "equilibrium_correct": self.equilibrium_correct,
            "equilibrium_entropy": self.equilibrium_entropy,
            "prediction": self.prediction,
            "plan_value": self.plan_value,
            "bound": self.bound,
            "bound_steps": self.bound_steps,
            "bound_steps_after_observation": self.bound_steps_after_observation,
            "true_equilibrium": None if self.true_equilibrium is None else list(self.true_equilibrium),
            "equilibrium_candidates": self.equilibrium_candidates,
            "weights": self.weights,
            "true_weights": self.true_weights,
            "accuracy_states": self.accuracy_states,
            "timings": {k: round(v, 4) for k, v in self.timings.items()},
            "notes": self.notes,
            "log": self.log,
            "gif": self.gif,
        }


def run_trial(
    config: EnvConfig | str | Path,
    method: str | SubjectPolicy = "mirl-interaction",
    *,
    observability: float | None = None,
    observe_steps: int = 200,
    seed: int = 0,
    max_steps: int | None = None,
    log_path: str | Path | None = None,
    gif_path: str | Path | None = None,
    fps: float = 6.0,
    ascii: bool = False,
    agent_options: dict[str, Any] | None = None,
    method_options: dict[str, Any] | None = None,
) -> TrialResult:
    """Run one episode with L following ``method``, observing ``observe_steps`` steps first; judge it.

    The episode (patrollers and every robot's noise) is seeded by ``seed``, L's own choices
    by a generator derived from it (:func:`mirl_learn.seeds.trial_seeds`). ``method_options``
    go to the method (by name); ``agent_options`` are the other fields of
    :class:`~mirl_learn.subject.policy.SubjectSettings` (``planner``, ``window``, ...).
    ``log_path`` / ``gif_path`` write the episode log and an animation (visible cells,
    predicted watch, L's plan, the outcome); ``ascii`` keeps a text frame per step in
    ``TrialResult.ascii_frames``. ``max_steps`` overrides the config's episode limit, which
    counts the observation steps too.
    """
    overrides = {k: v for k, v in (("observability", observability), ("max_steps", max_steps)) if v is not None}
    cfg = resolve_config(None, config, **overrides)
    model = world_model(cfg)
    policy = get_method(method, **(method_options or {})) if isinstance(method, str) else method
    settings = SubjectSettings.from_options(observe_steps, agent_options)
    episode_seed, rng = trial_seeds(seed)
    t_bound = time.perf_counter()
    future = realised_future(model, episode_seed)
    bound = undetected_route(model, future)
    after_observation = route_after_waiting(model, future, observe_steps)
    bound_s = time.perf_counter() - t_bound
    policy.foresee(future)
    driver = SubjectDriver(model, policy, rng=rng, settings=settings)
    truth: list[list[int]] = []
    subject_poses: list[int] = []  # L's pose at each frame

    def observer(world: PatrolWorld) -> None:
        while len(truth) <= world.t:
            truth.append(list(world.patrollers))
        subject_poses.append(world.subject)

    t0 = time.perf_counter()
    summary = run_episode(
        model,
        seed=episode_seed,
        subject_policy=driver,
        log_path=log_path,
        overwrite=True,
        frames=gif_path is not None,
        ascii=ascii,
        overlay=driver.overlay,
        observer=observer,
    )
    total = time.perf_counter() - t0
    gif = None
    if gif_path is not None:
        go = driver.go_time
        phases = [
            "going" if go is not None and t >= go else "observing" if t < observe_steps else "waiting"
            for t in range(len(summary.frames))
        ]
        caption = _caption(cfg, policy.name, seed, summary.outcome, summary.steps, observe_steps, go)
        gif = write_episode_gif(
            summary.frames,
            gif_path,
            subject_poses=subject_poses,
            phases=phases,
            outcome=summary.outcome,
            agents=model.agents,
            caption=caption,
            fps=fps,
        ).path
    report = policy.report()
    learned = report.learned
    identified = None if learned is None else equilibrium_identification(model, learned)
    interactions = len(model.agents) >= 2 and cfg.interaction.enabled
    return TrialResult(
        config=cfg.name,
        agents=model.agents,
        method=policy.name,
        seed=seed,
        observability=cfg.sensing.observability,
        observe_steps=observe_steps,
        max_steps=cfg.max_steps,
        outcome=summary.outcome,
        steps=summary.steps,
        go_time=driver.go_time,
        rounds=report.rounds,
        lba=None if learned is None else behaviour_accuracy(model, learned),
        agreement=None
        if learned is None
        else {a: policy_agreement(learned.policies[n], model.true_policy[n]) for n, a in enumerate(model.agents)},
        equilibrium=None if learned is None else learned.equilibrium,
        equilibrium_correct=None if identified is None else identified[0],
        equilibrium_entropy=None if identified is None else round(identified[1], 4),
        prediction=_prediction(model, report, truth),
        timings={"learn_s": report.learn_seconds, "plan_s": report.plan_seconds, "total_s": total, "bound_s": bound_s},
        plan_value=report.plan_value,
        bound=bound is not None,
        bound_steps=None if bound is None else bound.arrival,
        notes=list(report.notes),
        bound_steps_after_observation=None if after_observation is None else after_observation.arrival,
        true_equilibrium=cfg.interaction.equilibrium if interactions else None,
        equilibrium_candidates=None if identified is None or learned is None else len(learned.equilibria),
        weights=None if learned is None or learned.weights is None else _unit_weights(model, learned.weights),
        true_weights=_unit_weights(model, model.true_weights),
        accuracy_states=None if learned is None else accuracy_states(model),
        log=None if summary.log_path is None else str(summary.log_path),
        gif=None if gif is None else str(gif),
        ascii_frames=summary.ascii_frames,
    )


def _prediction(model: WorldModel, report: Report, truth: list[list[int]]) -> list[float] | None:
    """``pred[k]``: the projected probability of the patrollers' true cells ``k`` steps after
    the projection L went with, averaged over the patrollers; None without a projection."""
    if report.projection is None or report.projection_t0 is None:
        return None
    true_cells = model.patroller.cell_of(np.array(truth[report.projection_t0 :]))  # (k, N)
    K = min(len(true_cells), report.projection.shape[0])
    probs = report.projection[np.arange(K)[:, None], np.arange(true_cells.shape[1])[None, :], true_cells[:K]]
    return [round(float(v), 4) for v in probs.mean(axis=1)]


def _unit_weights(model: WorldModel, weights: np.ndarray) -> dict[str, dict[str, float]]:
    """``{patroller: {feature: weight}}`` of ``weights[n, k]``, each row scaled to unit
    Euclidean norm (a zero row stays zero), rounded to 4 places."""
    W = np.asarray(weights, dtype=np.float64)
    norms = np.linalg.norm(W, axis=1, keepdims=True)
    W = np.divide(W, norms, out=np.zeros_like(W), where=norms > 0)
    return {
        a: {k: round(float(v), 4) for k, v in zip(model.feature_names, W[n], strict=True)}
        for n, a in enumerate(model.agents)
    }


def _caption(
    cfg: EnvConfig, method: str, seed: int, outcome: str, steps: int, observe_steps: int, go_time: int | None
) -> str:
    """The GIF's caption: the config, the method and what happened."""
    obs = cfg.sensing.observability
    seen = "line of sight" if obs is None else f"observability {obs:.0%}"
    went = "never left S" if go_time is None else f"left S at t={go_time}"
    return (
        f"{cfg.name} ({seen}), method {method}, seed {seed}.\n"
        f"Outcome: {outcome.upper()} at t={steps}; L observed {observe_steps} steps and {went}."
    )
