"""The trials of a spec, their seeds, and :func:`run_one`, the one trial runner (sweeps and any
other batch of trials, e.g. the RL comparison)."""

from __future__ import annotations

import hashlib
import itertools
import traceback
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from mirl_env.names import explicit_name, trial_key
from mirl_learn.experiments.results import (
    bound_values,
    result_columns,
)
from mirl_learn.experiments.sweep.spec import SweepSpec
from mirl_learn.seeds import spec_seed
from mirl_learn.subject.trial import run_trial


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
    #: The subject's settings (:class:`~mirl_learn.subject.policy.SubjectSettings` fields), the spec's ``subject``.
    subject_options: tuple[tuple[str, Any], ...] = ()


def trials(spec: SweepSpec) -> list[Trial]:
    """Every trial of the spec, in a fixed order. Seeds depend on the point and run, not
    the method nor the episode limit: all methods and limits face the same episodes. A
    trial's key names its config by :func:`~mirl_env.names.trial_key` (the v0 configs by
    the names their tables were made under)."""
    f = spec.factors
    subject = tuple(sorted(spec.subject.items()))
    out = []
    for config, method, obs, steps, limit, run in itertools.product(
        f.config, f.method, f.observability, f.observe_steps, f.max_steps, range(spec.runs_per_point)
    ):
        episode = f"{trial_key(config)}|{obs}|{steps}|{run}"
        key = f"{episode}|{method}" if limit is None else f"{episode}|{method}|max_steps={limit}"
        tid = hashlib.sha1(key.encode()).hexdigest()[:16]
        options = tuple(sorted(spec.method_options.get(method, {}).items()))
        seed = spec_seed(spec.root_seed, episode)
        out.append(Trial(tid, config, method, obs, steps, run, seed, options, limit, subject))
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
    RL comparison's seeds 0..N-1: the same seed, the same episode, for every method). A bare
    config name is recorded as its explicit name, as in :func:`trials`."""
    config = explicit_name(config)
    options = tuple(sorted((method_options or {}).items()))
    out = []
    name = trial_key(config)
    for run, seed in enumerate(seeds):
        key = f"{name}|{observability}|{observe_steps}|seed={seed}|{method}|{options}|max_steps={max_steps}"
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
            agent_options=dict(trial.subject_options),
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
