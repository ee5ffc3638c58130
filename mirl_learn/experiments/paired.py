"""Success of every method beside the bound, with intervals and paired tests, from one or
more sweeps (``mirl compare``).

Each source is a sweep's results directory (a store or a results.csv), optionally with
``:LABEL``: its methods are then reported as ``method (LABEL)`` (e.g. the same methods with
another planner). Episodes are paired across methods and sweeps by (config, observability,
observe_steps, max_steps, seed): the same seed is the same episode.

For each point :func:`paired_report` gives every method's success with its 95% Wilson
interval and the bound (the share of its episodes that admit an undetected route), then
exact McNemar tests (:func:`mirl_learn.statistics.mcnemar`) for: each method against the
bound on its episodes, known-policy against each other method, each method against random,
the learners against each other, each labelled method against its unlabelled twin, and the
pairs asked for. For the methods that learn it adds their mean policy agreement with the
true policies and paired t-tests of it between every two of them. ``b`` counts episodes
only the first succeeds in, ``c`` only the second. :func:`format_report` prints it as
Markdown.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mirl_learn.errors import UsageError
from mirl_learn.experiments.results import read_results
from mirl_learn.statistics import mcnemar, paired_t, wilson

__all__ = ["Point", "comparisons", "format_report", "load_agreement", "load_successes", "paired_report"]

Point = tuple[str, str, str, str]  # config, observability, observe_steps, max_steps


def _sources(arguments: Sequence[str]) -> list[tuple[str, str]]:
    return [(directory, label) for directory, _, label in (arg.partition(":") for arg in arguments)]


def load_agreement(arguments: Sequence[str]) -> dict[Point, dict[str, dict[str, float]]]:
    """``agree[point][method][seed]``: the mean policy agreement over the patrollers, for
    the methods that learn."""
    agree: dict[Point, dict[str, dict[str, float]]] = defaultdict(lambda: defaultdict(dict))
    for directory, label in _sources(arguments):
        for r in read_results(Path(directory)):
            values = [float(v) for k, v in r.items() if k.startswith("agreement_") and v not in ("", None)]
            if r.get("error") or not values:
                continue
            point = (r["config"], r["observability"], r["observe_steps"], r.get("max_steps", ""))
            name = f"{r['method']} ({label})" if label else r["method"]
            agree[point][name][r["seed"]] = sum(values) / len(values)
    return agree


def load_successes(arguments: Sequence[str]) -> dict[Point, dict[str, dict[str, int]]]:
    """``table[point][method][seed] = success`` over every source, with the bound as the
    method ``bound``."""
    table: dict[Point, dict[str, dict[str, int]]] = defaultdict(lambda: defaultdict(dict))
    bound: dict[Point, dict[str, int]] = defaultdict(dict)
    for directory, label in _sources(arguments):
        for r in read_results(Path(directory)):
            if r.get("error") or r["outcome"] == "error":
                continue
            point = (r["config"], r["observability"], r["observe_steps"], r.get("max_steps", ""))
            name = f"{r['method']} ({label})" if label else r["method"]
            table[point][name][r["seed"]] = int(r["success"])
            if r.get("bound", "") != "":
                bound[point][r["seed"]] = int(r["bound"])
    for point, seeds in bound.items():
        table[point]["bound"] = seeds
    return table


def comparisons(methods: Sequence[str]) -> list[tuple[str, str]]:
    """The comparisons to test: every method against the bound, known-policy against the
    other unlabelled methods, every method against random, the learners against each other,
    and each labelled method against its unlabelled twin."""
    out: list[tuple[str, str]] = []
    runs = [m for m in methods if m not in ("bound", "clairvoyant")]
    plain = [m for m in runs if " (" not in m]
    if "bound" in methods:
        out += [("bound", m) for m in runs]
    if "known-policy" in plain:
        out += [("known-policy", m) for m in plain if m not in ("known-policy", "random")]
    if "random" in plain:
        out += [(m, "random") for m in runs if m != "random"]
    learners = [m for m in ("mirl-em", "mirl-interaction", "mirl", "maxent") if m in plain]
    out += [(a, b) for i, a in enumerate(learners) for b in learners[i + 1 :]]
    out += [(m.split(" (")[0], m) for m in runs if " (" in m and m.split(" (")[0] in methods]
    return list(dict.fromkeys(out))


def paired_report(sources: Sequence[str], extra_pairs: Sequence[tuple[str, str]] = ()) -> list[dict[str, Any]]:
    """The report of ``sources`` (``DIR`` or ``DIR:LABEL``; module doc), one entry per point
    in sorted order, each with ``point``, ``rates``, ``tests``, ``agreement`` and
    ``agreement_tests``; ``extra_pairs`` are tested too. UsageError when a pair names a
    method a point does not hold."""
    table = load_successes(sources)
    agreement = load_agreement(sources)
    report = []
    for point in sorted(table):
        methods = list(table[point])
        rates = {}
        for m in methods:
            wins, n = sum(table[point][m].values()), len(table[point][m])
            lo, hi = wilson(wins, n)
            rates[m] = {"n": n, "success": wins / n, "ci95": [lo, hi]}
        missing = sorted({m for pair in extra_pairs for m in pair} - set(methods))
        if missing:
            raise UsageError(f"--pair names {missing}, not among {methods} at {point}")
        wanted = list(dict.fromkeys([*comparisons(methods), *(tuple(pair) for pair in extra_pairs)]))
        tests = [{"first": a, "second": b, **mcnemar(table[point][a], table[point][b])} for a, b in wanted]
        learners = agreement.get(point, {})
        means = {m: float(sum(v.values()) / len(v)) for m, v in learners.items()}
        agree_tests = []
        names = list(learners)
        for i, a in enumerate(names):
            for b in names[i + 1 :]:
                common = sorted(set(learners[a]) & set(learners[b]))
                if len(common) > 1:
                    t, p = paired_t([learners[a][k] for k in common], [learners[b][k] for k in common])
                    agree_tests.append({"first": a, "second": b, "n": len(common), "t": t, "p": p})
        report.append(
            {"point": point, "rates": rates, "tests": tests, "agreement": means, "agreement_tests": agree_tests}
        )
    return report


def format_report(report: Sequence[dict[str, Any]]) -> str:
    """:func:`paired_report`'s entries as Markdown tables, one section per point."""
    lines: list[str] = []
    for entry in report:
        config, obs, steps, limit = entry["point"]
        lines.append(
            f"## {config}, observability {obs or 'line of sight'}, {steps} steps observed, limit {limit or '-'}\n"
        )
        lines.append("| method | episodes | success | 95% interval |\n| --- | --- | --- | --- |")
        for m, r in entry["rates"].items():
            lo, hi = r["ci95"]
            lines.append(f"| {m} | {r['n']} | {r['success']:.3f} | [{lo:.3f}, {hi:.3f}] |")
        lines.append(
            "\n| first | second | paired episodes | only first | only second | McNemar p |\n"
            "| --- | --- | --- | --- | --- | --- |"
        )
        for t in entry["tests"]:
            lines.append(f"| {t['first']} | {t['second']} | {t['n']} | {t['b']} | {t['c']} | {t['p']:.2g} |")
        if entry["agreement"]:
            lines.append("\nPolicy agreement over poses (mean over the patrollers), and paired t-tests:\n")
            lines.append("| method | mean agreement |\n| --- | --- |")
            for m, v in entry["agreement"].items():
                lines.append(f"| {m} | {v:.3f} |")
            lines.append("\n| first | second | paired fits | t | p |\n| --- | --- | --- | --- | --- |")
            for t in entry["agreement_tests"]:
                lines.append(f"| {t['first']} | {t['second']} | {t['n']} | {t['t']:.2f} | {t['p']:.2g} |")
        lines.append("")
    return "\n".join(lines)
