#!/usr/bin/env python
"""Train and compare the RL baselines (thin: the work is in mirl_learn.rl and mirl_learn.sweep).

    scripts/train_rl.py train --algo ppo --timesteps 200000 --observability 0.3 --out runs/rl/ppo
        the same as `mirl train-rl ...` (same options)
    scripts/train_rl.py compare --methods mirl-interaction known-policy random --seeds 100 \\
        --observability 0.3 --model runs/rl/ppo --out docs/results/rl-baselines-trials.csv
        each method (and `rl` with each --model) on episode seeds 0..N-1, through the sweep's
        trial runner (mirl_learn.rl.trial_outcomes); writes every trial's sweep row (plus its
        model) as CSV and a summary with 95% Wilson intervals as JSON beside it
    scripts/train_rl.py evaluate runs/rl/ppo --episodes 200 --seed 1
        evaluate_rl (evaluate_policy plus our outcome rates) as one JSON object
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

from mirl_learn.cli import main as mirl_main
from mirl_learn.rl import evaluate_rl, summarise, trial_outcomes


def compare(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="train_rl.py compare")
    p.add_argument("--config", default="hallway")
    p.add_argument("--observability", type=float, default=None)
    p.add_argument("--observe-steps", type=int, default=200)
    p.add_argument("--methods", nargs="*", default=["mirl-interaction", "known-policy", "random"])
    p.add_argument("--model", nargs="*", default=[], help="train-rl directories, each run as method `rl`")
    p.add_argument("--seeds", type=int, default=30, help="trials per method: seeds 0..N-1")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", required=True, help="CSV of every trial; the summary goes to the same name .json")
    args = p.parse_args(argv)
    runs = [(m, {}) for m in args.methods] + [("rl", {"model": d}) for d in args.model]
    rows, summary = [], []
    for method, options in runs:
        r = trial_outcomes(
            args.config,
            method,
            range(args.seeds),
            observability=args.observability,
            observe_steps=args.observe_steps,
            method_options=options,
            workers=args.workers,
        )
        s = {"method": method, "model": options.get("model"), **summarise(r)}
        print(json.dumps(s), flush=True)
        rows += r
        summary.append(s)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    meta = vars(args) | {"rows": str(out)}
    out.with_suffix(".json").write_text(json.dumps({"command": meta, "summary": summary}, indent=2) + "\n")
    print(f"wrote {out} and {out.with_suffix('.json')}")
    return 0


def evaluate(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="train_rl.py evaluate")
    p.add_argument("dir")
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--env-kwargs", type=json.loads, default={}, help="gym.make options over env.json's, as JSON")
    args = p.parse_args(argv)
    ev = evaluate_rl(args.dir, n_episodes=args.episodes, seed=args.seed, **args.env_kwargs)
    print(json.dumps(ev.as_dict()))
    return 0


def run(argv: list[str]) -> int:
    if argv and argv[0] == "compare":
        return compare(argv[1:])
    if argv and argv[0] == "evaluate":
        return evaluate(argv[1:])
    if argv and argv[0] == "train":
        argv = argv[1:]
    return mirl_main(["train-rl", *argv])


if __name__ == "__main__":
    sys.exit(run(sys.argv[1:]))
