"""``mirl rl compare|evaluate|paired|curve|demos``: the RL baselines' tools beside
``mirl train-rl`` (the work is in :mod:`mirl_learn.bridges.rl`).

* ``compare``: each method (and ``rl`` with each ``--model``) on episode seeds 0..N-1,
  through the sweep's trial runner; every trial's row as CSV, a summary with 95% Wilson
  intervals as JSON beside it (:func:`~mirl_learn.bridges.rl.compare.compare_methods`);
* ``evaluate``: :func:`~mirl_learn.bridges.rl.evaluate.evaluate_rl` of a train-rl directory
  as one JSON object;
* ``paired``: every model and baseline on the same held-out episodes, one per seed, with
  95% Wilson intervals and exact McNemar tests
  (:func:`~mirl_learn.bridges.rl.compare.paired_evaluation`);
* ``curve``: the learning curves of ``training.csv``
  (:func:`~mirl_learn.bridges.rl.curves.draw_training_curves`);
* ``demos``: a demonstration file for ``train-rl --demonstrations``
  (:mod:`mirl_learn.bridges.rl.demos`).

torch and stable-baselines3 are imported only when a command runs, never to build the parser.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

from mirl_learn.cli.types import json_object, nonneg_int, observability, positive_int, unit_interval, workers

__all__ = ["add_rl_parser"]


def add_rl_parser(sub: Any) -> None:
    """``mirl rl TOOL ...``."""
    from mirl_learn.bridges.rl.names import BASELINES
    from mirl_learn.cli.rl import add_watch_options

    rl = sub.add_parser(
        "rl",
        help="the RL baselines' tools: compare, evaluate, paired, curve, demos (needs mirl[rl]; "
        "`mirl train-rl` trains)",
        description="Tools for the stable-baselines3 baselines that `mirl train-rl` trains.",
    )
    tools = rl.add_subparsers(dest="tool", required=True, metavar="TOOL")

    p = tools.add_parser(
        "compare",
        help="methods and trained models on the same trials; CSV of every trial and a JSON summary",
        description="Each method (and `rl` with each --model) on episode seeds 0..N-1 through the sweep's trial "
        "runner; writes every trial's sweep row (plus its model) as CSV and a summary with 95% Wilson intervals "
        "as JSON beside it (the same name, .json).",
    )
    p.add_argument("--config", default="hallway-v2", help="a shipped config name or a YAML path (default hallway-v2)")
    p.add_argument("--observability", type=observability, default=None, help="fraction of patrolled cells L sees")
    p.add_argument("--observe-steps", type=nonneg_int, default=200, help="steps L watches (default 200)")
    p.add_argument("--methods", nargs="*", default=["mirl-interaction", "known-policy", "random"])
    p.add_argument("--model", nargs="*", default=[], help="train-rl directories, each run as method `rl`")
    p.add_argument("--seeds", type=positive_int, default=30, help="trials per method: seeds 0..N-1 (default 30)")
    p.add_argument("--workers", type=workers, default=2, help="parallel trials (default 2)")
    p.add_argument("--out", required=True, help="CSV of every trial; the summary goes to the same name .json")
    p.set_defaults(func=cmd_rl_compare, command="rl compare")

    p = tools.add_parser("evaluate", help="evaluate a trained model (one JSON object)")
    p.add_argument("dir", help="a train-rl directory")
    p.add_argument("--episodes", type=positive_int, default=200, help="episodes (default 200)")
    p.add_argument("--seed", type=nonneg_int, default=1, help="seed of the evaluation (default 1)")
    p.add_argument("--env-kwargs", type=json_object, default={}, help="gym.make options over env.json's, as JSON")
    p.set_defaults(func=cmd_rl_evaluate, command="rl evaluate")

    p = tools.add_parser(
        "paired",
        help="models and baselines on the same held-out episodes, with McNemar tests",
        description="Every model (evaluate_rl with seeds=) and baseline on the same episodes, one per seed "
        "(first-seed .. first-seed + episodes - 1, held out: training seeds its envs 0 .. n_envs - 1 plus the "
        "seed); success with 95% Wilson intervals and the exact McNemar test of each model against each baseline.",
    )
    p.add_argument("models", nargs="+", help="train-rl directories (all of one env and observability)")
    p.add_argument("--first-seed", type=nonneg_int, default=100_000, help="the first episode seed (default 100000)")
    p.add_argument("--episodes", type=positive_int, default=200, help="episodes (default 200)")
    p.add_argument("--baselines", nargs="*", default=["shortest-path", "random", "random-actions"], choices=BASELINES)
    p.add_argument(
        "--observe-steps",
        type=nonneg_int,
        default=100,
        help="the random baseline's observation (benchmark: 100 at 1.0, 50 at 0.14)",
    )
    p.add_argument("--between-models", action="store_true", help="also test every model against every other (McNemar)")
    p.add_argument("--out", default=None, help="write the JSON here too")
    p.set_defaults(func=cmd_rl_paired, command="rl paired")

    p = tools.add_parser(
        "curve",
        help="learning curves of training.csv as images",
        description="The learning curves of training.csv: success of the episodes played from S (the benchmark's "
        "start), optionally of all training episodes, and the curriculum's farthest start.",
    )
    p.add_argument("dirs", nargs="+", help="train-rl directories with a training.csv, or training CSV files")
    p.add_argument("--out", required=True, nargs="+", help="image files (.png, .svg, ...)")
    p.add_argument(
        "--line",
        action="append",
        default=[],
        type=_reference_line,
        metavar="LABEL=VALUE",
        help="a horizontal reference line (e.g. 'bound=1.0', 'mIRL-EM=0.905'); repeatable",
    )
    p.add_argument("--all-starts", action="store_true", help="also draw the success of every training episode")
    p.set_defaults(func=cmd_rl_curve, command="rl curve")

    p = tools.add_parser(
        "demos",
        help="a demonstration file for `mirl train-rl --demonstrations`",
        description="Trials 0..N-1 of the method from t = 0, its successes kept, as (input, action) pairs; with "
        "--watch LEARNER (and --watch-pool, --watch-pool-seed and the --watch-* options of train-rl) the inputs "
        "hold the hybrid agent's projected watch, from a pool of the learner's fits.",
    )
    p.add_argument("--config", default="hallway-v2", help="a shipped config name or a YAML path (default hallway-v2)")
    p.add_argument("--method", default="known-policy", help="the demonstrating method (default known-policy)")
    p.add_argument("--observability", type=observability, default=None, help="fraction of patrolled cells L sees")
    p.add_argument("--episodes", type=positive_int, default=100, help="episodes (default 100)")
    p.add_argument("--first-seed", type=nonneg_int, default=0, help="the first episode seed (default 0)")
    p.add_argument("--stack", type=positive_int, default=1, help="observations in the agent's input (default 1)")
    p.add_argument("--stack-stride", type=positive_int, default=1, help="steps between stacked observations (1)")
    p.add_argument("--observe-steps", type=nonneg_int, default=0, help="steps L watches at S first (default 0)")
    p.add_argument("--gamma", type=unit_interval, default=0.995, help="discount of the returns (default 0.995)")
    add_watch_options(p)
    p.add_argument("--out", required=True, help="the .npz to write")
    p.set_defaults(func=cmd_rl_demos, command="rl demos")


def _reference_line(text: str) -> tuple[str, float]:
    label, sep, value = text.rpartition("=")
    try:
        number = float(value)
    except ValueError:
        number = None
    if not sep or not label or number is None:
        raise argparse.ArgumentTypeError(f"--line takes LABEL=VALUE, got {text!r}")
    return label, number


def cmd_rl_compare(args: argparse.Namespace) -> int:
    from mirl_learn.bridges.rl.compare import compare_methods

    out = Path(args.out)
    command = {k: v for k, v in vars(args).items() if k not in ("func", "command", "tool")}
    compare_methods(
        args.config,
        args.methods,
        args.model,
        args.seeds,
        out,
        observability=args.observability,
        observe_steps=args.observe_steps,
        workers=args.workers,
        command=command,
    )
    print(f"wrote {out} and {out.with_suffix('.json')}")
    return 0


def cmd_rl_evaluate(args: argparse.Namespace) -> int:
    from mirl_learn.bridges.rl import evaluate_rl

    ev = evaluate_rl(args.dir, n_episodes=args.episodes, seed=args.seed, **args.env_kwargs)
    print(json.dumps(ev.as_dict()))
    return 0


def cmd_rl_paired(args: argparse.Namespace) -> int:
    from mirl_env.files import atomic_open
    from mirl_learn.bridges.rl.compare import paired_evaluation

    seeds = range(args.first_seed, args.first_seed + args.episodes)
    result = paired_evaluation(
        args.models, seeds, args.baselines, observe_steps=args.observe_steps, between_models=args.between_models
    )
    if args.out:
        with atomic_open(Path(args.out)) as fh:
            fh.write((json.dumps(result, indent=2) + "\n").encode("utf-8"))
    return 0


def cmd_rl_curve(args: argparse.Namespace) -> int:
    from mirl_learn.bridges.rl.curves import draw_training_curves

    for out in draw_training_curves(args.dirs, args.out, lines=args.line, all_starts=args.all_starts):
        print(f"wrote {out}")
    return 0


def cmd_rl_demos(args: argparse.Namespace) -> int:
    from mirl_learn.bridges.rl.demos import collect_demonstrations, save_demonstrations
    from mirl_learn.bridges.rl.watch import check_watch, fit_pool
    from mirl_learn.cli.rl import watch_options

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
