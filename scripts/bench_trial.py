"""Timing of one mIRL*+Interaction fit and of one whole penetration trial, on one core, in one run.

    .venv/bin/python scripts/bench_trial.py [--repeats 5] [--observe-steps 200] [--observability 0.3] [--json]

For the hallway and office configs, over ``--repeats`` seeds (0, 1, ...), it reports medians of:

* one mIRL*+Interaction fit (``mirl_interaction``, its ``seconds``) on an observation window
  of ``--observe-steps`` steps at ``--observability``: a ``PatrolWorld`` runs with L waiting
  (STOP) and L's sightings (a patroller's pose when seen, else -1) at t = 0..observe_steps
  go through ``from_sightings``. One untimed warm-up fit comes first;
* one whole trial (``run_trial(cfg, "mirl-interaction", ...)``, ``timings["total_s"]``: observe,
  learn, re-plan while waiting, go), with its learn / plan split (``learn_s``, ``plan_s``);
* for reference, the same trial with the "known-policy" method (nothing to learn: its time
  is projection and planning only).

The trials' outcomes (goal / detected / timeout) are counted per config and method.

Everything runs on one core: ``OMP_NUM_THREADS``, ``OPENBLAS_NUM_THREADS`` and
``MKL_NUM_THREADS`` are set to 1 in ``os.environ`` at the top of this script, before numpy
is first imported (the BLAS thread pools read them once, when they load).

Targets: a fit in at most 2 s on the hallway (the original code took about 600 s), a whole
trial in at most 5 s on the hallway and 20 s on the office.
"""

from __future__ import annotations

import os

# One core: must happen before numpy (imported by mirl_env and mirl_learn) is loaded.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
from collections import Counter  # noqa: E402

import numpy as np  # noqa: E402

import mirl_env  # noqa: E402
from mirl_env.constants import Action  # noqa: E402
from mirl_env.world import PatrolWorld, WorldModel, world_model  # noqa: E402
from mirl_learn.mirl import mirl_interaction  # noqa: E402
from mirl_learn.observations import Observations, from_sightings  # noqa: E402
from mirl_learn.trial import run_trial  # noqa: E402

CONFIGS = ("hallway", "office")
METHODS = ("mirl-interaction", "known-policy")
TARGETS = {"fit_s": {"hallway": 2.0}, "trial_s": {"hallway": 5.0, "office": 20.0}}


def observation_window(model: WorldModel, observability: float, steps: int, seed: int) -> Observations:
    """What L sees in ``steps`` steps of waiting at ``observability``, from seed ``seed``."""
    world = PatrolWorld(model, observability=observability)
    world.reset(np.random.default_rng(seed))
    sightings = np.full((len(model.agents), steps + 1), -1, dtype=np.int64)
    for t in range(steps + 1):
        if t:
            world.step(None, Action.STOP)
        for n in range(world.n):
            sightings[n, t] = world.patrollers[n] if world.seen_now[n] else -1
    return from_sightings(model, sightings, model.visible(observability))


def bench_config(name: str, args: argparse.Namespace) -> dict:
    cfg = mirl_env.load_config(name)
    model = world_model(cfg)
    f, steps, seeds = args.observability, args.observe_steps, list(range(args.repeats))
    mirl_interaction(model, observation_window(model, f, steps, seed=args.repeats))  # warm-up
    fits = [mirl_interaction(model, observation_window(model, f, steps, seed=s)) for s in seeds]
    row: dict = {
        "config": cfg.name,
        "states": int(model.patroller.n_poses),
        "fit_s": statistics.median(r.seconds for r in fits),
        "fit_evaluations": statistics.median(r.evaluations for r in fits),
    }
    for method in METHODS:
        trials = [run_trial(cfg, method, observability=f, observe_steps=steps, seed=s) for s in seeds]
        key = "trial" if method == "mirl-interaction" else "known_trial"
        row[f"{key}_s"] = statistics.median(t.timings["total_s"] for t in trials)
        row[f"{key}_learn_s"] = statistics.median(t.timings["learn_s"] for t in trials)
        row[f"{key}_plan_s"] = statistics.median(t.timings["plan_s"] for t in trials)
        row[f"{key}_outcomes"] = dict(Counter(t.outcome for t in trials))
    return row


def outcomes(counts: dict[str, int]) -> str:
    return " ".join(f"{k}:{v}" for k, v in sorted(counts.items()))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5, help="seeds per config (0..repeats-1)")
    parser.add_argument("--observe-steps", type=int, default=200)
    parser.add_argument("--observability", type=float, default=0.3)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    rows = []
    for name in CONFIGS:
        rows.append(bench_config(name, args))
        if args.json:
            continue
        r = rows[-1]
        if len(rows) == 1:
            print(
                f"{'config':10s} {'states':>7s} {'fit s':>7s} {'trial s':>8s} {'learn s':>8s} {'plan s':>7s}"
                f" {'known s':>8s}  {'outcomes mirl-interaction':26s} outcomes known-policy"
            )
        print(
            f"{r['config']:10s} {r['states']:7d} {r['fit_s']:7.2f} {r['trial_s']:8.2f} {r['trial_learn_s']:8.2f}"
            f" {r['trial_plan_s']:7.2f} {r['known_trial_s']:8.2f}  {outcomes(r['trial_outcomes']):26s}"
            f" {outcomes(r['known_trial_outcomes'])}",
            flush=True,
        )
    if args.json:
        print(json.dumps({"args": vars(args), "rows": rows, "targets": TARGETS}))
        return
    print(
        f"\n(medians over {args.repeats} seeds; {args.observe_steps} observed steps at observability {args.observability};"
        " one thread)"
    )
    print("targets: fit <= 2 s on hallway (original code ~600 s); trial <= 5 s on hallway, <= 20 s on office")


if __name__ == "__main__":
    main()
