"""Multi-agent training on the Patrol env (PettingZoo): RLlib with one module per role, or SuperSuit + SB3.

    .venv-marl/bin/python scripts/train_marl.py rllib --iterations 5 --seed 0 --out runs/marl/rllib
    .venv/bin/python scripts/train_marl.py sb3 --timesteps 20000 --seed 0 --out runs/marl/sb3

The command line of :mod:`mirl_learn.bridges.marl` (the modes, their outputs and why ``rllib`` runs in
``.venv-marl/``, which ``python3 scripts/side_venv.py marl`` builds). Each run writes
``OUT/metrics.json``. A bad option or env is argparse's usage line and one error line, exit code 2.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mirl_learn.bridges.marl import DEFAULT_ENV, rllib_gymnasium, train_rllib, train_sb3
from mirl_learn.bridges.marl.common import write_json
from mirl_learn.cli.types import finite_positive, nonneg_int, positive_fraction, positive_int
from mirl_learn.errors import MissingDependencyError, UsageError

__all__ = ["build_parser", "main", "rllib_gymnasium"]

ROOT = Path(__file__).resolve().parent.parent


def env_options(args: argparse.Namespace) -> dict[str, Any]:
    """The keyword arguments of the parallel env from the command line (only those given)."""
    options: dict[str, Any] = {}
    if args.observability is not None:
        options["observability"] = args.observability
    if args.max_steps is not None:
        options["max_steps"] = args.max_steps
    return options


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="train_marl.py",
        usage="%(prog)s {rllib,sb3} [options]   (-h for the options)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("mode", choices=("rllib", "sb3"), help="rllib: one module per role; sb3: one shared policy")
    parser.add_argument("--env", default=DEFAULT_ENV, help=f"a PettingZoo parallel id (default {DEFAULT_ENV})")
    parser.add_argument("--observability", type=positive_fraction, help="the subject's degree of observability (0, 1]")
    parser.add_argument("--max-steps", type=positive_int, help="the episode limit (default: the config's, 400)")
    parser.add_argument("--seed", type=nonneg_int, default=0)
    parser.add_argument("--out", help="output directory (default runs/marl/MODE)")
    parser.add_argument("--lr", type=finite_positive, default=3e-4, help="learning rate (default 3e-4)")
    parser.add_argument("--epochs", type=positive_int, default=10, help="epochs per batch (default 10)")
    rl = parser.add_argument_group("rllib")
    rl.add_argument("--iterations", type=positive_int, default=5, help="training iterations (default 5)")
    rl.add_argument(
        "--batch-size",
        type=positive_int,
        default=None,
        help="rllib: env steps per iteration (default 2000); sb3: minibatch (default 256)",
    )
    rl.add_argument("--minibatch-size", type=positive_int, default=256, help="rllib: minibatch (default 256)")
    rl.add_argument(
        "--num-env-runners",
        type=nonneg_int,
        default=0,
        help="rllib: remote env runners (default 0: sample in the driver)",
    )
    sb = parser.add_argument_group("sb3")
    sb.add_argument("--timesteps", type=positive_int, default=20_000, help="agent steps to train (default 20000)")
    sb.add_argument("--envs", type=positive_int, default=4, help="worlds stepped side by side (default 4)")
    sb.add_argument("--n-steps", type=positive_int, default=128, help="steps per slot per rollout (default 128)")
    sb.add_argument("--no-agent-indicator", action="store_true", help="leave out agent_indicator_v0")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.mode == "rllib" and argv is None and "PYTHONHASHSEED" not in os.environ:
        # RLlib's episodes hand it the agents to act as a set (MultiAgentEpisode.get_agents_to_act), whose
        # order follows Python's string hashing, and so does which patroller gets which action sample of
        # the shared module: a fixed hash seed makes a seeded run repeat. Run again with one.
        os.execve(sys.executable, sys.orig_argv, os.environ | {"PYTHONHASHSEED": "0"})
    out = args.out or str(ROOT / "runs" / "marl" / args.mode)
    common = {"seed": args.seed, "epochs": args.epochs, "lr": args.lr}
    try:
        if args.mode == "rllib":
            metrics = train_rllib(
                args.env,
                env_options(args),
                out,
                iterations=args.iterations,
                batch_size=args.batch_size or 2000,
                minibatch_size=args.minibatch_size,
                num_env_runners=args.num_env_runners,
                **common,
            )
        else:
            metrics = train_sb3(
                args.env,
                env_options(args),
                out,
                timesteps=args.timesteps,
                envs=args.envs,
                n_steps=args.n_steps,
                batch_size=args.batch_size or 256,
                agent_indicator=not args.no_agent_indicator,
                **common,
            )
    except UsageError as exc:
        parser.error(str(exc))
    except MissingDependencyError as exc:
        raise SystemExit(f"train_marl: {exc}") from None
    path = Path(out) / "metrics.json"
    write_json(path, metrics)
    print(f"wrote {path} ({metrics['seconds']:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
