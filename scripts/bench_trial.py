"""Timing of whole penetration trials: the reacting subject beside the route planner, in one run, on one core.

    .venv/bin/python scripts/bench_trial.py [--repeats 5] [--configs hallway-v2 office-v2]
                                            [--settings 1.0:100 0.14:50] [--json]

For each config, method (known-policy, mirl-interaction), planner (``react``, the default
reacting subject, and ``routes``, the route planner it replaced as the default) and
setting ``observability:observe_steps``, it runs ``run_trial`` on seeds 0..repeats-1 and
reports the median of the whole trial's time (``timings["total_s"]``: observe, learn,
re-plan, go) with its learn / plan split, the outcomes, and react's time over routes'.
The two planners face the same episodes (the same seeds) in the same run.

Then, for each learner (``--learners``: maxent, mirl, mirl-interaction, mirl-em) and
setting, the median wall time of one fit: ``learn`` on what L sees from S in the first
``observe_steps`` steps of the same seeds (:func:`mirl_learn.learners.observations.watch_from_start`),
the fit a trial makes when it first decides (a trial that waits refits every
``relearn_every`` steps on its longer record, so its ``learn s`` may hold several fits).

Everything runs on one core: ``OMP_NUM_THREADS``, ``OPENBLAS_NUM_THREADS`` and
``MKL_NUM_THREADS`` are set to 1 before numpy is first imported.

Targets: a reacting trial in at most 2 s median on the hallway and 5 s on the office, for
known-policy and mirl-interaction; a mirl-em fit in at most 1 s on the hallway.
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
import time  # noqa: E402
from collections import Counter  # noqa: E402

from mirl_env.world import resolve_config, world_model  # noqa: E402
from mirl_learn.cli.types import observation_setting, positive_int  # noqa: E402
from mirl_learn.learners.observations import watch_from_start  # noqa: E402
from mirl_learn.subject.methods import get_method  # noqa: E402
from mirl_learn.subject.trial import run_trial  # noqa: E402

METHODS = ("known-policy", "mirl-interaction")
LEARNERS = ("maxent", "mirl", "mirl-interaction", "mirl-em")
#: The most one mirl-em fit may take on the hallway, median seconds.
FIT_TARGET = 1.0
PLANNERS = ("react", "routes")
#: The most a reacting trial may take, median seconds, by map.
TARGETS = {"hallway": 2.0, "office": 5.0}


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


def bench_fit(config: str, method: str, obs: float, steps: int, seeds: range) -> dict:
    """Median wall time of one ``learn`` of ``method`` on L's first ``steps`` steps at S."""
    model = world_model(resolve_config(config=config))
    learner = get_method(method)
    seconds = []
    for s in seeds:
        watched = watch_from_start(model, obs, steps, s)
        t0 = time.perf_counter()
        learner.learn(model, watched)  # type: ignore[attr-defined]
        seconds.append(time.perf_counter() - t0)
    return {
        "config": config,
        "method": method,
        "observability": obs,
        "observe_steps": steps,
        "fit_s": statistics.median(seconds),
        "max_fit_s": max(seconds),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=positive_int, default=5, help="seeds per point (0..repeats-1)")
    parser.add_argument("--configs", nargs="+", default=["hallway-v2", "office-v2"])
    parser.add_argument("--settings", nargs="+", type=observation_setting, default=[(1.0, 100), (0.14, 50)])
    parser.add_argument("--learners", nargs="*", default=list(LEARNERS), help="methods whose single fit is timed")
    parser.add_argument("--no-trials", action="store_true", help="time only the fits")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    if args.repeats < 1:
        parser.error("--repeats must be at least 1")
    rows = []
    if not args.json and not args.no_trials:
        print(
            f"{'config':11s} {'method':17s} {'obs':>5s} {'steps':>5s}  {'planner':7s} {'total s':>8s}"
            f" {'learn s':>8s} {'plan s':>7s} {'react/routes':>12s}  outcomes"
        )
    for config in args.configs if not args.no_trials else []:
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
    fits = []
    if not args.json and args.learners:
        print(f"\n{'config':11s} {'learner':17s} {'obs':>5s} {'steps':>5s}  {'fit s':>6s} {'max s':>6s}")
    for config in args.configs:
        for method in args.learners:
            for obs, steps in args.settings:
                f = bench_fit(config, method, obs, steps, range(args.repeats))
                fits.append(f)
                if not args.json:
                    print(
                        f"{config:11s} {method:17s} {obs:5.2f} {steps:5d}  {f['fit_s']:6.2f} {f['max_fit_s']:6.2f}",
                        flush=True,
                    )
    misses = []
    for f in fits:
        if f["method"] == "mirl-em" and f["config"].startswith("hallway") and f["fit_s"] > FIT_TARGET:
            misses.append(f"{f['config']} mirl-em fit {f['observability']}:{f['observe_steps']} {f['fit_s']:.2f} s")
    for r in rows:
        target = next((v for k, v in TARGETS.items() if r["config"].startswith(k)), None)
        if r["planner"] == "react" and target is not None and r["total_s"] > target:
            misses.append(f"{r['config']} {r['method']} {r['observability']}:{r['observe_steps']} {r['total_s']:.2f} s")
    if args.json:
        print(
            json.dumps({"args": vars(args), "rows": rows, "fits": fits, "targets": TARGETS, "fit_target": FIT_TARGET})
        )
    else:
        print(
            f"\n(medians over seeds 0..{args.repeats - 1}; one thread) targets for react: "
            + ", ".join(f"{k} <= {v:g} s" for k, v in TARGETS.items())
            + f"; a mirl-em fit on the hallway <= {FIT_TARGET:g} s"
        )
        print("over target: " + ("; ".join(misses) if misses else "none"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
