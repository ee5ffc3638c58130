#!/usr/bin/env python
"""Train and compare the RL baselines (thin: the work is in mirl_learn.bridges.rl and mirl_learn.experiments.sweep).

    scripts/train_rl.py train --algo ppo --timesteps 200000 --observability 0.3 --out runs/rl/ppo
        the same as `mirl train-rl ...` (same options)
    scripts/train_rl.py compare --methods mirl-interaction known-policy random --seeds 100 \\
        --observability 0.3 --model runs/rl/ppo --out docs/results/rl-baselines-trials.csv
        each method (and `rl` with each --model) on episode seeds 0..N-1, through the sweep's
        trial runner (mirl_learn.bridges.rl.trial_outcomes); writes every trial's sweep row (plus its
        model) as CSV and a summary with 95% Wilson intervals as JSON beside it
    scripts/train_rl.py evaluate runs/rl/ppo --episodes 200 --seed 1
        evaluate_rl (evaluate_policy plus our outcome rates) as one JSON object
    scripts/train_rl.py paired runs/rl-a runs/rl-b --first-seed 100000 --episodes 200 \
        --baselines shortest-path random random-actions --observe-steps 100 --out runs/rl-paired.json
        every model (evaluate_rl with seeds=) and baseline (evaluate_baseline) on the same
        episodes, one per seed (first-seed .. first-seed + episodes - 1, held out: training
        seeds its envs 0 .. n_envs - 1 plus the seed); success with 95% Wilson intervals and
        the exact McNemar test of each model against each baseline
    scripts/train_rl.py demos --config hallway-v2 --method known-policy --observability 1.0 \
        --episodes 200 --stack 8 --stack-stride 4 --out runs/rl-demos/known-policy-1.0.npz
        a demonstration file (mirl_learn.bridges.rl.demos) for `train-rl --demonstrations`: trials
        0..N-1 of the method from t = 0, its successes kept; with --watch LEARNER (and
        --watch-pool, --watch-pool-seed, the --watch-* options of train-rl) the inputs hold
        the hybrid agent's projected watch, from a pool of the learner's fits
    scripts/train_rl.py curve runs/rl-a runs/rl-b --out runs/rl-curves.png [runs/rl-curves.svg] [--line bound=1.0]
        the learning curves of training.csv: success of all training episodes, of those
        played from S (the benchmark's start), and the curriculum's farthest start
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import sys
from pathlib import Path

from mirl_env.files import atomic_open
from mirl_learn.bridges.rl import (
    BASELINES,
    evaluate_baseline,
    evaluate_rl,
    mcnemar,
    read_env_json,
    summarise,
    trial_outcomes,
)
from mirl_learn.cli import main as mirl_main
from mirl_learn.errors import UsageError


def compare(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="train_rl.py compare")
    p.add_argument("--config", default="hallway-v2")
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
    text = io.StringIO()
    w = csv.DictWriter(text, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
    with atomic_open(out) as fh:
        fh.write(text.getvalue().encode("utf-8"))
    meta = vars(args) | {"rows": str(out)}
    with atomic_open(out.with_suffix(".json")) as fh:
        fh.write((json.dumps({"command": meta, "summary": summary}, indent=2) + "\n").encode("utf-8"))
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


def paired(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="train_rl.py paired")
    p.add_argument("models", nargs="+", help="train-rl directories (all of one env and observability)")
    p.add_argument("--first-seed", type=int, default=100_000)
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--baselines", nargs="*", default=["shortest-path", "random", "random-actions"], choices=BASELINES)
    p.add_argument(
        "--observe-steps",
        type=int,
        default=100,
        help="the random baseline's observation (benchmark: 100 at 1.0, 50 at 0.14)",
    )
    p.add_argument("--between-models", action="store_true", help="also test every model against every other (McNemar)")
    p.add_argument("--out", default=None, help="write the JSON here too")
    args = p.parse_args(argv)
    seeds = list(range(args.first_seed, args.first_seed + args.episodes))
    meta = read_env_json(args.models[0])
    models = {d: evaluate_rl(d, seeds=seeds) for d in args.models}
    baselines = {
        b: evaluate_baseline(
            b,
            meta["env_id"],
            seeds,
            observability=meta["observability"],
            observe_steps=args.observe_steps,
            **{k: v for k, v in meta.get("env_kwargs", {}).items() if k != "observability"},
        )
        for b in args.baselines
    }
    rows = []
    for name, ev in [*models.items(), *baselines.items()]:
        lo, hi = ev.success_ci
        rows.append(
            {
                "agent": name,
                "success": ev.success_rate,
                "ci": [lo, hi],
                "detected": ev.detection_rate,
                "timeout": ev.timeout_rate,
                "mean_length": ev.mean_length,
            }
        )
        print(
            f"{name:48s} success {ev.success_rate:.3f} [{lo:.3f}, {hi:.3f}]  detected {ev.detection_rate:.3f}  "
            f"timeout {ev.timeout_rate:.3f}  mean length {ev.mean_length:.1f}"
        )
    tests = []
    for d, ev in models.items():
        for b, bev in baselines.items():
            t = mcnemar(ev, bev)
            tests.append({"model": d, "baseline": b, **t})
            print(f"{d} vs {b}: only model {t['only_a']}, only {b} {t['only_b']}, McNemar p = {t['p']:.3g}")
    if args.between_models:
        names = list(models)
        for i, a in enumerate(names):
            for b in names[i + 1 :]:
                t = mcnemar(models[a], models[b])
                tests.append({"model": a, "baseline": b, **t})
                print(
                    f"{a} vs {b}: only the first {t['only_a']}, only the second {t['only_b']}, McNemar p = {t['p']:.3g}"
                )
    result = {
        "seeds": [seeds[0], seeds[-1]],
        "env_id": meta["env_id"],
        "observability": meta["observability"],
        "observe_steps": args.observe_steps,
        "agents": rows,
        "tests": tests,
    }
    if args.out:
        with atomic_open(Path(args.out)) as fh:
            fh.write((json.dumps(result, indent=2) + "\n").encode("utf-8"))
    return 0


def curve(argv: list[str]) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = argparse.ArgumentParser(prog="train_rl.py curve")
    p.add_argument("dirs", nargs="+", help="train-rl directories with a training.csv, or training CSV files")
    p.add_argument("--out", required=True, nargs="+", help="image files (.png, .svg, ...)")
    p.add_argument(
        "--line",
        action="append",
        default=[],
        metavar="LABEL=VALUE",
        help="a horizontal reference line (e.g. 'bound=1.0', 'mIRL-EM=0.905'); repeatable",
    )
    p.add_argument("--all-starts", action="store_true", help="also draw the success of every training episode")
    args = p.parse_args(argv)
    lines = []
    for item in args.line:
        label, sep, value = item.rpartition("=")
        try:
            lines.append((label, float(value)))
        except ValueError:
            p.error(f"--line takes LABEL=VALUE, got {item!r}")
        if not sep or not label:
            p.error(f"--line takes LABEL=VALUE, got {item!r}")
    fig, (ax, ax_d) = plt.subplots(2, 1, figsize=(8, 6), sharex=True, height_ratios=[3, 1])
    for d in args.dirs:
        path = Path(d) / "training.csv" if Path(d).is_dir() else Path(d)
        if not path.is_file():
            p.error(f"{d}: no training.csv there")
        with path.open(encoding="utf-8") as f:
            rows = list(csv.DictReader(f))
        if len(rows) > 1 and int(rows[-1]["steps"]) - int(rows[-2]["steps"]) < 0.5 * (
            int(rows[-2]["steps"]) - int(rows[0]["steps"])
        ) / max(len(rows) - 2, 1):
            rows = rows[:-1]  # the closing row of a few episodes only
        steps = [int(r["steps"]) / 1e6 for r in rows]
        name = Path(d).name if Path(d).is_dir() else path.stem
        (line,) = ax.plot(steps, [float(r["from_s_success"]) for r in rows], label=f"{name}: from S")
        if args.all_starts:
            ax.plot(steps, [float(r["success"]) for r in rows], ls=":", color=line.get_color(), label="all starts")
        ax_d.plot(steps, [int(r["d_max"]) for r in rows], color=line.get_color())
    for k, (label, value) in enumerate(lines):
        # after the curves' colours, so that no two lines share one (up to ten in all)
        ax.axhline(value, color=f"C{(len(args.dirs) + k) % 10}", ls=("--", "-.", ":")[k % 3], lw=1)
        ax.annotate(
            label, (0, value), xycoords=("axes fraction", "data"), xytext=(3, 2), textcoords="offset points", fontsize=7
        )
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("training success (sampled actions)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    ax_d.set_ylabel("d_max")
    ax_d.set_xlabel("env steps (millions)")
    fig.tight_layout()
    for out in args.out:
        fig.savefig(out, dpi=120)
        print(f"wrote {out}")
    return 0


def demos(argv: list[str]) -> int:
    import time

    from mirl_learn.bridges.rl.demos import collect_demonstrations, save_demonstrations
    from mirl_learn.bridges.rl.watch import check_watch, fit_pool
    from mirl_learn.cli.rl import add_watch_options, watch_options

    p = argparse.ArgumentParser(prog="train_rl.py demos")
    p.add_argument("--config", default="hallway-v2")
    p.add_argument("--method", default="known-policy")
    p.add_argument("--observability", type=float, default=None)
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--first-seed", type=int, default=0)
    p.add_argument("--stack", type=int, default=1)
    p.add_argument("--stack-stride", type=int, default=1)
    p.add_argument("--observe-steps", type=int, default=0)
    p.add_argument("--gamma", type=float, default=0.995)
    add_watch_options(p)
    p.add_argument("--out", required=True)
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    watch = watch_options(args)
    pool = None
    if watch is not None:
        full = check_watch(watch)
        first, size = args.watch_pool_seed, args.watch_pool
        pool = fit_pool(
            args.config,
            full["learner"],
            range(first, first + size),
            observability=args.observability,
            steps=full["fit_at"],
            progress=True,
        )
        watch = watch | {"pool": {"size": size, "first_seed": first}}
    d = collect_demonstrations(
        args.config,
        args.method,
        list(range(args.first_seed, args.first_seed + args.episodes)),
        observability=args.observability,
        frames=args.stack,
        stride=args.stack_stride,
        observe_steps=args.observe_steps,
        gamma=args.gamma,
        watch=watch,
        pool=pool,
    )
    out = save_demonstrations(d, args.out)
    print(
        f"wrote {out}: {len(d['actions'])} pairs from {d['successes']} successes of {d['episodes']} episodes "
        f"({time.perf_counter() - t0:.0f} s)"
    )
    return 0


def run(argv: list[str]) -> int:
    """The subcommand of ``argv``; a user's error (bad options, files, models) is one line on
    stderr and exit code 2, not a traceback."""
    try:
        return _dispatch(argv)
    except (UsageError, FileNotFoundError, FileExistsError) as exc:
        name = argv[0] if argv and argv[0] in SUBCOMMANDS else "train"
        print(f"train_rl.py {name}: error: {exc}", file=sys.stderr)
        return 2


#: The subcommands besides ``train`` (the default), which is ``mirl train-rl``.
SUBCOMMANDS = ("compare", "evaluate", "paired", "curve", "demos", "train")


def _dispatch(argv: list[str]) -> int:
    if argv and argv[0] == "compare":
        return compare(argv[1:])
    if argv and argv[0] == "evaluate":
        return evaluate(argv[1:])
    if argv and argv[0] == "paired":
        return paired(argv[1:])
    if argv and argv[0] == "curve":
        return curve(argv[1:])
    if argv and argv[0] == "demos":
        return demos(argv[1:])
    if argv and argv[0] == "train":
        argv = argv[1:]
    return mirl_main(["train-rl", *argv])


if __name__ == "__main__":
    sys.exit(run(sys.argv[1:]))
