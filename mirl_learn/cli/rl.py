"""``mirl train-rl``'s training options (reward, stack, curriculum) and the command itself.

:func:`add_training_options` adds the options (with the hybrid agent's, :func:`add_watch_options`) to the ``train-rl`` parser (each bad value is a
usage message and exit code 2 before any work); :func:`train_rl_command` runs the command:
:func:`~mirl_learn.bridges.rl.train.train_rl` with every option, then the closing evaluation
(:func:`~mirl_learn.bridges.rl.evaluate.evaluate_rl`, which rebuilds the wrappers from env.json).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from mirl_learn.bridges.rl.names import CURRICULA, REWARDS
from mirl_learn.cli.types import finite_nonneg, nonneg_int, positive_int, unit_interval

__all__ = ["add_training_options", "add_watch_options", "train_rl_command", "watch_options"]


def add_training_options(p: argparse.ArgumentParser) -> None:
    """The ``train-rl`` options of the training wrappers (:mod:`mirl_learn.bridges.rl.wrappers`)."""
    p.add_argument(
        "--reward",
        choices=REWARDS,
        default="benchmark",
        help="benchmark (default): 1 on reaching a goal, 0 for detection or timeout, what a trial scores; "
        "env: the env's own (+1 goal, -1 detected, 0 timeout)",
    )
    p.add_argument(
        "--step-cost", type=finite_nonneg, default=0.0, help="taken off every step of the benchmark reward (0)"
    )
    p.add_argument("--stack", type=positive_int, default=1, help="observations in the agent's input (default 1: none)")
    p.add_argument(
        "--stack-stride", type=positive_int, default=1, help="steps between stacked observations (default 1)"
    )
    p.add_argument(
        "--curriculum",
        choices=CURRICULA,
        default="none",
        help="path: L walked toward the goal first, the agent taking over near it, then back to S (default none)",
    )
    p.add_argument(
        "--curriculum-from-s", type=unit_interval, default=None, help="share of episodes the agent plays from S (0.25)"
    )
    p.add_argument(
        "--curriculum-ramp", type=unit_interval, default=None, help="share of training until starts reach S (0.5)"
    )
    p.add_argument(
        "--curriculum-near", type=positive_int, default=None, help="the farthest first start, steps to a goal (3)"
    )
    p.add_argument(
        "--curriculum-max-wait", type=nonneg_int, default=None, help="longest wait at S before a walked start (200)"
    )
    p.add_argument("--log-every", type=positive_int, default=None, help="steps between rows of training.csv")
    p.add_argument("--demonstrations", default=None, help="a demonstration .npz (mirl rl demos) to clone first")
    p.add_argument("--bc-epochs", type=positive_int, default=20, help="behaviour-cloning epochs (default 20)")
    add_watch_options(p)


def add_watch_options(p: argparse.ArgumentParser, *, pool: bool = True) -> None:
    """The projected watch's options (the hybrid agent, :mod:`mirl_learn.bridges.rl.watch`)."""
    p.add_argument(
        "--watch",
        metavar="LEARNER",
        default=None,
        help="the hybrid agent: append L's projected watch from LEARNER's model (e.g. mirl-em) to the input",
    )
    p.add_argument("--watch-fit-at", type=nonneg_int, default=None, help="the step the learner fits at (50)")
    p.add_argument("--watch-horizon", type=positive_int, default=None, help="steps of the forecast (8)")
    p.add_argument("--watch-depth", type=nonneg_int, default=None, help="cells of the shortest path read ahead (8)")
    p.add_argument("--watch-particles", type=positive_int, default=None, help="particles of L's filter (100)")
    if pool:
        p.add_argument("--watch-pool", type=positive_int, default=64, help="fits in the training pool (64)")
        p.add_argument("--watch-pool-seed", type=nonneg_int, default=900_000, help="the pool's first episode seed")


def watch_options(args: argparse.Namespace) -> dict[str, Any] | None:
    """The ``--watch*`` options as :func:`~mirl_learn.bridges.rl.train.train_rl`'s ``watch`` (None
    without ``--watch``; UsageError when its sub-options come without it)."""
    from mirl_learn.errors import UsageError

    given = {
        k: v
        for k, v in (
            ("fit_at", args.watch_fit_at),
            ("horizon", args.watch_horizon),
            ("depth", args.watch_depth),
            ("particles", args.watch_particles),
        )
        if v is not None
    }
    if args.watch is None:
        if given:
            raise UsageError(
                "--watch-fit-at, --watch-horizon, --watch-depth and --watch-particles need --watch LEARNER"
            )
        return None
    return {"learner": args.watch, **given}


def _curriculum_options(args: argparse.Namespace) -> dict[str, Any] | None:
    opts = {
        k: v
        for k, v in (
            ("from_s", args.curriculum_from_s),
            ("ramp", args.curriculum_ramp),
            ("near", args.curriculum_near),
            ("max_wait", args.curriculum_max_wait),
        )
        if v is not None
    }
    return opts or None


def train_rl_command(args: argparse.Namespace) -> int:
    """``mirl train-rl``: train, evaluate (``--eval-episodes``), print where everything went."""
    from mirl_learn.bridges.rl import evaluate_rl, train_rl
    from mirl_learn.cli import reports
    from mirl_learn.errors import UsageError
    from mirl_learn.seeds import evaluation_seed

    if args.curriculum == "none" and _curriculum_options(args):
        raise UsageError(
            "--curriculum-from-s, --curriculum-ramp, --curriculum-near and --curriculum-max-wait need --curriculum path"
        )
    name = args.env.rsplit("/", 1)[-1]
    obs = "los" if args.observability is None else f"{args.observability:g}"
    out = Path(args.out) if args.out else Path("runs/rl") / f"{name}-{args.algo}-obs{obs}-s{args.seed}"
    t0 = time.perf_counter()
    train_rl(
        args.env,
        args.algo,
        args.timesteps,
        args.seed,
        args.observability,
        out,
        n_envs=args.n_envs,
        vec_env=args.vec_env,
        progress=not args.quiet,
        overwrite=args.overwrite,
        shaping=args.shaping,
        env_kwargs=args.env_kwargs,
        reward=args.reward,
        step_cost=args.step_cost,
        stack=args.stack,
        stack_stride=args.stack_stride,
        curriculum=args.curriculum,
        curriculum_options=_curriculum_options(args),
        log_every=args.log_every,
        demonstrations=args.demonstrations,
        bc_epochs=args.bc_epochs,
        watch=watch_options(args),
        watch_pool=args.watch_pool,
        watch_pool_seed=args.watch_pool_seed,
        **args.algo_kwargs,
    )
    seconds = time.perf_counter() - t0
    ev = None
    if args.eval_episodes:
        seed = evaluation_seed(args.seed) if args.eval_seed is None else args.eval_seed
        ev = evaluate_rl(out, n_episodes=args.eval_episodes, seed=seed)
    result = {
        "out": str(out),
        "seconds": seconds,
        "evaluation": None if ev is None else ev.as_dict(),
        "algo": args.algo,
        "env": args.env,
        "observability": args.observability,
        "seed": args.seed,
        "timesteps": args.timesteps,
        "model": str(out / "model.zip"),
        "env_json": str(out / "env.json"),
        "tensorboard": str(out / "tb") if (out / "tb").is_dir() else None,
    }
    print(reports.train_rl(result, None if ev is None else ev.summary(), as_json=args.json))
    return 0
