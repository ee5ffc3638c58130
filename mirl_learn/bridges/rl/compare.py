"""The RL baselines beside the other methods, on the same episodes.

:func:`compare_methods` runs each method (and ``rl`` with each model) on episode seeds
0..N-1 through the sweep's trial runner (:func:`~mirl_learn.bridges.rl.evaluate.trial_outcomes`)
and writes every trial's sweep row (plus its model) as CSV and a summary with 95% Wilson
intervals as JSON beside it (``mirl rl compare``). :func:`paired_evaluation` evaluates every
model (:func:`~mirl_learn.bridges.rl.evaluate.evaluate_rl` with ``seeds=``) and baseline
(:func:`~mirl_learn.bridges.rl.evaluate.evaluate_baseline`) on the same episodes, one per
seed, with the exact McNemar test of each model against each baseline (``mirl rl paired``).
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from mirl_env.files import atomic_open
from mirl_learn.bridges.rl.artifacts import read_env_json
from mirl_learn.bridges.rl.evaluate import RLEvaluation, evaluate_baseline, evaluate_rl, mcnemar, trial_outcomes
from mirl_learn.errors import UsageError
from mirl_learn.statistics import summarise

__all__ = ["compare_methods", "paired_evaluation"]


def _say(line: str) -> None:
    print(line, flush=True)


def compare_methods(
    config: str,
    methods: Sequence[str],
    models: Sequence[str],
    seeds: int,
    out: Path,
    *,
    observability: float | None,
    observe_steps: int,
    workers: int = 1,
    command: dict[str, Any] | None = None,
    report: Callable[[str], None] = _say,
) -> list[dict[str, Any]]:
    """Trials of every method and model on seeds 0..``seeds`` - 1; writes ``out`` (CSV) and
    ``out`` with suffix ``.json`` (``command`` and the summaries); the summaries, each also
    handed to ``report`` as a JSON line when it is made."""
    runs: list[tuple[str, dict[str, Any]]] = [(m, {}) for m in methods] + [("rl", {"model": d}) for d in models]
    if not runs:
        raise UsageError("nothing to compare: give --methods or --model")
    rows: list[dict[str, Any]] = []
    summary: list[dict[str, Any]] = []
    for method, options in runs:
        r = trial_outcomes(
            config,
            method,
            range(seeds),
            observability=observability,
            observe_steps=observe_steps,
            method_options=options,
            workers=workers,
        )
        s = {"method": method, "model": options.get("model"), **summarise(r)}
        report(json.dumps(s))
        rows += r
        summary.append(s)
    text = io.StringIO()
    w = csv.DictWriter(text, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
    with atomic_open(out) as fh:
        fh.write(text.getvalue().encode("utf-8"))
    meta = (command or {}) | {"rows": str(out)}
    with atomic_open(out.with_suffix(".json")) as fh:
        fh.write((json.dumps({"command": meta, "summary": summary}, indent=2) + "\n").encode("utf-8"))
    return summary


def _agent(name: str, ev: RLEvaluation) -> dict[str, Any]:
    lo, hi = ev.success_ci
    return {
        "agent": name,
        "success": ev.success_rate,
        "ci": [lo, hi],
        "detected": ev.detection_rate,
        "timeout": ev.timeout_rate,
        "mean_length": ev.mean_length,
    }


def paired_evaluation(
    models: Sequence[str],
    seeds: Sequence[int],
    baselines: Sequence[str],
    *,
    observe_steps: int,
    between_models: bool = False,
    report: Callable[[str], None] = _say,
) -> dict[str, Any]:
    """Every model in ``models`` (train-rl directories, all of one env and observability) and
    every baseline on the episodes of ``seeds``; McNemar of each model against each baseline,
    and with ``between_models`` of every two models. Each line of the printout goes to
    ``report``; returns the result as one JSON-able dict."""
    seeds = list(seeds)
    meta = read_env_json(models[0])
    evaluated = {d: evaluate_rl(d, seeds=seeds) for d in models}
    base = {
        b: evaluate_baseline(
            b,
            meta["env_id"],
            seeds,
            observability=meta["observability"],
            observe_steps=observe_steps,
            **{k: v for k, v in meta.get("env_kwargs", {}).items() if k != "observability"},
        )
        for b in baselines
    }
    agents = []
    for name, ev in [*evaluated.items(), *base.items()]:
        row = _agent(name, ev)
        agents.append(row)
        lo, hi = row["ci"]
        report(
            f"{name:48s} success {ev.success_rate:.3f} [{lo:.3f}, {hi:.3f}]  detected {ev.detection_rate:.3f}  "
            f"timeout {ev.timeout_rate:.3f}  mean length {ev.mean_length:.1f}"
        )
    tests = []
    for d, ev in evaluated.items():
        for b, bev in base.items():
            t = mcnemar(ev, bev)
            tests.append({"model": d, "baseline": b, **t})
            report(f"{d} vs {b}: only model {t['only_a']}, only {b} {t['only_b']}, McNemar p = {t['p']:.3g}")
    if between_models:
        names = list(evaluated)
        for i, a in enumerate(names):
            for b in names[i + 1 :]:
                t = mcnemar(evaluated[a], evaluated[b])
                tests.append({"model": a, "baseline": b, **t})
                report(
                    f"{a} vs {b}: only the first {t['only_a']}, only the second {t['only_b']}, McNemar p = {t['p']:.3g}"
                )
    return {
        "seeds": [seeds[0], seeds[-1]],
        "env_id": meta["env_id"],
        "observability": meta["observability"],
        "observe_steps": observe_steps,
        "agents": agents,
        "tests": tests,
    }
