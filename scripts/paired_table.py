"""Success of every method beside the bound, with intervals and paired tests, from one or more sweeps.

    .venv/bin/python scripts/paired_table.py runs/v2-hallway runs/v2-hallway-routes:routes [--json]

Each argument is a sweep's results directory (a store or a results.csv), optionally with
``:LABEL``: its methods are then reported as ``method (LABEL)`` (e.g. the same methods
with another planner). Episodes are paired across methods and sweeps by (config,
observability, observe_steps, max_steps, seed): the same seed is the same episode.

For each point it prints every method's success with its 95% Wilson interval and the
bound (the share of its episodes that admit an undetected route), then exact McNemar
tests (two-sided binomial test on the discordant pairs; scipy) for: each method against
the bound on its episodes, known-policy against each other method, each method against
random, the learners against each other, and each labelled method against its unlabelled
twin, and the pairs named by ``--pair``. For the methods that learn it adds their mean policy agreement with the true policies
and paired t-tests of it between every two of them. ``b`` counts episodes only
the first succeeds in, ``c`` only the second.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path

from scipy import stats

from mirl_learn.experiments.results import read_results
from mirl_learn.learners.metrics import wilson

Point = tuple[str, str, str, str]  # config, observability, observe_steps, max_steps


def load_agreement(arguments: list[str]) -> dict[Point, dict[str, dict[str, float]]]:
    """``agree[point][method][seed]``: the mean policy agreement over the patrollers, for
    the methods that learn."""
    agree: dict[Point, dict[str, dict[str, float]]] = defaultdict(lambda: defaultdict(dict))
    for arg in arguments:
        directory, _, label = arg.partition(":")
        for r in read_results(Path(directory)):
            values = [float(v) for k, v in r.items() if k.startswith("agreement_") and v not in ("", None)]
            if r.get("error") or not values:
                continue
            point = (r["config"], r["observability"], r["observe_steps"], r.get("max_steps", ""))
            name = f"{r['method']} ({label})" if label else r["method"]
            agree[point][name][r["seed"]] = sum(values) / len(values)
    return agree


def load(arguments: list[str]) -> dict[Point, dict[str, dict[str, int]]]:
    """``table[point][method][seed] = success`` over every directory."""
    table: dict[Point, dict[str, dict[str, int]]] = defaultdict(lambda: defaultdict(dict))
    bound: dict[Point, dict[str, int]] = defaultdict(dict)
    for arg in arguments:
        directory, _, label = arg.partition(":")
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


def mcnemar(a: dict[str, int], b: dict[str, int]) -> dict[str, float | int]:
    """Exact McNemar test of two methods' successes on their common episodes."""
    common = sorted(set(a) & set(b))
    only_a = sum(1 for s in common if a[s] and not b[s])
    only_b = sum(1 for s in common if b[s] and not a[s])
    n = only_a + only_b
    p = 1.0 if n == 0 else float(stats.binomtest(only_a, n, 0.5).pvalue)
    return {"n": len(common), "b": only_a, "c": only_b, "p": p}


def pairs(methods: list[str]) -> list[tuple[str, str]]:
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


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("sweeps", nargs="+", help="results directories, each optionally DIR:LABEL")
    parser.add_argument(
        "--pair",
        nargs=2,
        action="append",
        default=[],
        metavar=("FIRST", "SECOND"),
        help='also test these two methods as the tables name them (e.g. --pair "rl (hybrid)" mirl-em); repeatable',
    )
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    try:
        table = load(args.sweeps)
        agreement = load_agreement(args.sweeps)
    except (FileNotFoundError, NotADirectoryError, ValueError) as exc:
        print(f"paired_table: {exc}", file=sys.stderr)
        return 2
    report = []
    for point in sorted(table):
        methods = list(table[point])
        rates = {}
        for m in methods:
            wins, n = sum(table[point][m].values()), len(table[point][m])
            lo, hi = wilson(wins, n)
            rates[m] = {"n": n, "success": wins / n, "ci95": [lo, hi]}
        missing = sorted({m for pair in args.pair for m in pair} - set(methods))
        if missing:
            print(f"paired_table: --pair names {missing}, not among {methods} at {point}", file=sys.stderr)
            return 2
        wanted = list(dict.fromkeys([*pairs(methods), *(tuple(pair) for pair in args.pair)]))
        tests = [{"first": a, "second": b, **mcnemar(table[point][a], table[point][b])} for a, b in wanted]
        learners = agreement.get(point, {})
        means = {m: float(sum(v.values()) / len(v)) for m, v in learners.items()}
        agree_tests = []
        names = list(learners)
        for i, a in enumerate(names):
            for b in names[i + 1 :]:
                common = sorted(set(learners[a]) & set(learners[b]))
                if len(common) > 1:
                    t = stats.ttest_rel([learners[a][k] for k in common], [learners[b][k] for k in common])
                    agree_tests.append(
                        {"first": a, "second": b, "n": len(common), "t": float(t.statistic), "p": float(t.pvalue)}
                    )
        report.append(
            {"point": point, "rates": rates, "tests": tests, "agreement": means, "agreement_tests": agree_tests}
        )
    if args.json:
        print(json.dumps(report))
        return 0
    for entry in report:
        config, obs, steps, limit = entry["point"]
        print(f"## {config}, observability {obs or 'line of sight'}, {steps} steps observed, limit {limit or '-'}\n")
        print("| method | episodes | success | 95% interval |\n| --- | --- | --- | --- |")
        for m, r in entry["rates"].items():
            lo, hi = r["ci95"]
            print(f"| {m} | {r['n']} | {r['success']:.3f} | [{lo:.3f}, {hi:.3f}] |")
        print(
            "\n| first | second | paired episodes | only first | only second | McNemar p |\n| --- | --- | --- | --- | --- | --- |"
        )
        for t in entry["tests"]:
            print(f"| {t['first']} | {t['second']} | {t['n']} | {t['b']} | {t['c']} | {t['p']:.2g} |")
        if entry["agreement"]:
            print("\nPolicy agreement over poses (mean over the patrollers), and paired t-tests:\n")
            print("| method | mean agreement |\n| --- | --- |")
            for m, v in entry["agreement"].items():
                print(f"| {m} | {v:.3f} |")
            print("\n| first | second | paired fits | t | p |\n| --- | --- | --- | --- | --- |")
            for t in entry["agreement_tests"]:
                print(f"| {t['first']} | {t['second']} | {t['n']} | {t['t']:.2f} | {t['p']:.2g} |")
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
