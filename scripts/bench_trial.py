"""Timing of whole penetration trials: the reacting subject beside the route planner, in one run, on one core.

    .venv/bin/python scripts/bench_trial.py [--repeats 5] [--configs hallway-v2 office-v2]
                                            [--settings 1.0:100 0.14:50] [--json]

For each config, method (known-policy, mirl-interaction), planner (``react``, the default
reacting subject, and ``routes``, the route planner it replaced as the default) and
setting ``observability:observe_steps``, it runs ``run_trial`` on seeds 0..repeats-1 and
reports the median of the whole trial's time (``timings["total_s"]``: observe, learn,
re-plan, go) with its learn / plan split, the outcomes, and react's time over routes'.
The two planners face the same episodes (the same seeds) in the same run.

Everything runs on one core: ``OMP_NUM_THREADS``, ``OPENBLAS_NUM_THREADS`` and
``MKL_NUM_THREADS`` are set to 1 before numpy is first imported.

Targets (issue 11): a reacting trial in at most 2 s median on the hallway and 5 s on the
office, for known-policy and mirl-interaction.
"""

from __future__ import annotations

import os

# One core: must happen before numpy (imported by mirl_env and mirl_learn) is loaded.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
from collections import Counter  # noqa: E402

from mirl_learn.trial import run_trial  # noqa: E402

METHODS = ("known-policy", "mirl-interaction")
PLANNERS = ("react", "routes")
#: The most a reacting trial may take, median seconds, by map.
TARGETS = {"hallway": 2.0, "office": 5.0}


def _setting(text: str) -> tuple[float, int]:
    try:
        obs, steps = text.split(":")
        return float(obs), int(steps)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected OBSERVABILITY:STEPS such as 1.0:100, got {text!r}") from None


def bench(config: str, method: str, planner: str, obs: float, steps: int, seeds: range) -> dict:
    trials = [
        run_trial(config, method, observability=obs, observe_steps=steps, seed=s, agent_options={"planner": planner})
        for s in seeds
    ]
    return {
        "config": config,
        "method": method,
        "planner": planner,
        "observability": obs,
        "observe_steps": steps,
        "total_s": statistics.median(t.timings["total_s"] for t in trials),
        "learn_s": statistics.median(t.timings["learn_s"] for t in trials),
        "plan_s": statistics.median(t.timings["plan_s"] for t in trials),
        "outcomes": dict(Counter(t.outcome for t in trials)),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5, help="seeds per point (0..repeats-1)")
    parser.add_argument("--configs", nargs="+", default=["hallway-v2", "office-v2"])
    parser.add_argument("--settings", nargs="+", type=_setting, default=[(1.0, 100), (0.14, 50)])
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    if args.repeats < 1:
        parser.error("--repeats must be at least 1")
    rows = []
    if not args.json:
        print(
            f"{'config':11s} {'method':17s} {'obs':>5s} {'steps':>5s}  {'planner':7s} {'total s':>8s}"
            f" {'learn s':>8s} {'plan s':>7s} {'react/routes':>12s}  outcomes"
        )
    for config in args.configs:
        for method in METHODS:
            for obs, steps in args.settings:
                pair = {p: bench(config, method, p, obs, steps, range(args.repeats)) for p in PLANNERS}
                ratio = pair["react"]["total_s"] / max(pair["routes"]["total_s"], 1e-9)
                for p in PLANNERS:
                    r = pair[p] | {"react_over_routes": ratio}
                    rows.append(r)
                    if not args.json:
                        outcomes = " ".join(f"{k}:{v}" for k, v in sorted(r["outcomes"].items()))
                        shown = f"{ratio:12.2f}" if p == "react" else " " * 12
                        print(
                            f"{config:11s} {method:17s} {obs:5.2f} {steps:5d}  {p:7s} {r['total_s']:8.2f}"
                            f" {r['learn_s']:8.2f} {r['plan_s']:7.2f} {shown}  {outcomes}",
                            flush=True,
                        )
    misses = []
    for r in rows:
        target = next((v for k, v in TARGETS.items() if r["config"].startswith(k)), None)
        if r["planner"] == "react" and target is not None and r["total_s"] > target:
            misses.append(f"{r['config']} {r['method']} {r['observability']}:{r['observe_steps']} {r['total_s']:.2f} s")
    if args.json:
        print(json.dumps({"args": vars(args), "rows": rows, "targets": TARGETS}))
    else:
        print(
            f"\n(medians over seeds 0..{args.repeats - 1}; one thread) targets for react: "
            + ", ".join(f"{k} <= {v:g} s" for k, v in TARGETS.items())
        )
        print("over target: " + ("; ".join(misses) if misses else "none"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
