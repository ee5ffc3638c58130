"""How the reacting subject's go threshold trades detections against timeouts: the measurement
behind ``SubjectSettings.threshold``'s default.

    .venv/bin/python research/react_threshold.py [--config hallway-v2] [--method known-policy]
        [--thresholds 0.5 0.7 0.8 0.9 0.95] [--settings 1.0:100 0.14:50] [--seeds 60]
        [--first-seed 1000000] [--workers 2] [--json]

For every threshold and setting ``observability:observe_steps`` it runs ``--seeds`` trials
(episode seeds ``first-seed .. first-seed + seeds - 1``: well away from the seeds a sweep
spec derives, so the default is not tuned on the episodes the benchmark reports) with
the ``react`` planner and prints the success rate with its 95% Wilson interval, and how
the failures split into detections and timeouts. Every threshold faces the same episodes.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from concurrent.futures import ProcessPoolExecutor

from mirl_learn.cli.types import nonneg_int, observation_setting, positive_int, probability, workers
from mirl_learn.statistics import wilson
from mirl_learn.subject.trial import run_trial


def _one(job: tuple[str, str, float, float, int, int]) -> tuple[float, float, int, str]:
    config, method, threshold, obs, steps, seed = job
    r = run_trial(
        config, method, observability=obs, observe_steps=steps, seed=seed, agent_options={"threshold": threshold}
    )
    return threshold, obs, steps, r.outcome


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", default="hallway-v2")
    parser.add_argument("--method", default="known-policy")
    parser.add_argument("--thresholds", nargs="+", type=probability, default=[0.5, 0.7, 0.8, 0.9, 0.95])
    parser.add_argument("--settings", nargs="+", type=observation_setting, default=[(1.0, 100), (0.14, 50)])
    parser.add_argument("--seeds", type=positive_int, default=60)
    parser.add_argument("--first-seed", type=nonneg_int, default=1_000_000)
    parser.add_argument("--workers", type=workers, default=2)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    jobs = [
        (args.config, args.method, th, obs, steps, args.first_seed + s)
        for th in args.thresholds
        for obs, steps in args.settings
        for s in range(args.seeds)
    ]
    counts: dict[tuple[float, float, int], Counter[str]] = {}
    with ProcessPoolExecutor(args.workers) as pool:
        for th, obs, steps, outcome in pool.map(_one, jobs, chunksize=4):
            counts.setdefault((th, obs, steps), Counter())[outcome] += 1
    rows = []
    for (th, obs, steps), c in sorted(counts.items()):
        n = sum(c.values())
        lo, hi = wilson(c["goal"], n)
        rows.append(
            {
                "threshold": th,
                "observability": obs,
                "observe_steps": steps,
                "n": n,
                "success": c["goal"] / n,
                "ci95": [lo, hi],
                "detected": c["detected"],
                "timeout": c["timeout"],
            }
        )
    if args.json:
        print(json.dumps({"args": vars(args), "rows": rows}))
        return 0
    print(f"{args.config}, {args.method}, react planner, {args.seeds} episodes per row (seeds from {args.first_seed})")
    print(
        f"{'threshold':>9s} {'obs':>5s} {'steps':>5s} {'success':>8s} {'95% interval':>15s} {'detected':>8s} {'timeout':>7s}"
    )
    for r in rows:
        lo, hi = r["ci95"]
        print(
            f"{r['threshold']:9.2f} {r['observability']:5.2f} {r['observe_steps']:5d} {r['success']:8.3f}"
            f"   [{lo:.3f}, {hi:.3f}] {r['detected']:8d} {r['timeout']:7d}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
