"""The ``mirl`` argument parser: the commands, their options, and the checks on each value
(a bad value is a usage message and exit code 2, before any work)."""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterator
from typing import Any

from mirl_learn.cli.grid import add_compare_parser, add_grid_parser
from mirl_learn.cli.rl_tools import add_rl_parser
from mirl_learn.cli.types import (
    MAX_WORKERS,
    finite_nonneg,
    finite_positive,
    json_object,
    nonneg_int,
    observability,
    positive_int,
    probability,
    workers,
)
from mirl_learn.subject.settings import DYNAMICS, PLANNERS, SubjectSettings

__all__ = ["CONFIG_RULE", "build_parser"]

#: What a --config argument means (mirl_env.config.load_config).
CONFIG_RULE = (
    "A word without / and without .yaml or .yml is always a shipped config (write ./NAME for a file NAME in "
    "the working directory); anything else is a path. A config's map paths are relative to its own file."
)


class _LazyChoices:
    """``choices`` for argparse read from ``module.name`` (a sequence, or a function giving
    one) when argparse first checks or shows them, not when the parser is built; the
    argument needs a ``metavar`` (argparse would list the choices in the usage line)."""

    def __init__(self, module: str, name: str) -> None:
        self.module, self.name = module, name

    def _values(self) -> list[str]:
        import importlib

        value = getattr(importlib.import_module(self.module), self.name)
        return list(value() if callable(value) else value)

    def __contains__(self, item: object) -> bool:
        return item in self._values()

    def __iter__(self) -> Iterator[str]:
        return iter(self._values())


def _command(name: str) -> Callable[[argparse.Namespace], int]:
    """``mirl_learn.cli.commands.<name>``, imported when the command runs: building the parser
    (``mirl --help``, a usage error) loads none of the worlds, learners or plots."""

    def run(args: argparse.Namespace) -> int:
        from mirl_learn.cli import commands

        return int(getattr(commands, name)(args))

    run.__name__ = run.__qualname__ = name
    return run


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mirl", description="Multi-robot IRL under occlusion with interactions.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def world_args(p: argparse.ArgumentParser) -> None:
        p.add_argument(
            "--config",
            default="hallway-v2",
            help="a shipped config name or a YAML path (default: hallway-v2, the current world, which the bare name "
            f"hallway also names; hallway-v1 is v1, hallway-v0 the paper's noise; docs/environments.md). {CONFIG_RULE}",
        )
        p.add_argument("--observability", type=observability, default=None, help="fraction of patrolled cells L sees")
        p.add_argument("--seed", type=nonneg_int, default=0, help="root seed (default 0)")

    p = sub.add_parser("penetrate", help="one trial: L observes, learns, plans and goes; writes a log and a GIF")
    world_args(p)
    p.add_argument(
        "--method",
        default="mirl-interaction",
        choices=_LazyChoices("mirl_learn.subject.methods", "available_methods"),
        metavar="METHOD",
        help="how L decides: %(choices)s (default %(default)s)",
    )
    p.add_argument(
        "--observe-steps", type=nonneg_int, default=200, help="steps L watches before deciding (default 200)"
    )
    p.add_argument(
        "--max-steps",
        type=positive_int,
        default=None,
        help="episode limit, observation included (default: the config's max_steps)",
    )
    p.add_argument("--model", default=None, help="with --method rl: a directory written by `mirl train-rl`")
    p.add_argument("--out", default="runs/penetrate", help="output directory (default runs/penetrate)")
    p.add_argument("--ascii", action="store_true", help="print every frame as text")
    p.add_argument("--no-gif", action="store_true", help="do not write the animation")
    p.add_argument(
        "--planner",
        choices=list(PLANNERS),
        default="react",
        help="react: re-plan at every step, go on, wait or turn back (default); routes: commit to the best "
        "shortest route and start time; mdp: the paper's time-indexed MDP",
    )
    p.add_argument(
        "--threshold",
        type=probability,
        default=SubjectSettings.threshold,
        help=f"react: leave S when the forecast P(success) reaches this (default {SubjectSettings.threshold})",
    )
    p.add_argument(
        "--dynamics",
        choices=list(DYNAMICS),
        default=SubjectSettings.dynamics,
        help="given: L models the patrollers' noise as the config says (default); estimated: it "
        "estimates it from its sightings",
    )
    p.add_argument(
        "--deadline",
        type=nonneg_int,
        default=SubjectSettings.deadline,
        help="react: the threshold falls to 0 over the last N steps in which a route still fits "
        f"(default {SubjectSettings.deadline}; 0: never)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the summary")
    p.set_defaults(func=_command("cmd_penetrate"))

    p = sub.add_parser("fit", help="learn the patrollers' rewards from episode logs")
    p.add_argument("logs", nargs="+", help="episode logs (.jsonl) of one world")
    p.add_argument(
        "--config",
        default=None,
        help=f"config of the world (default: the one in the first log's header). {CONFIG_RULE}",
    )
    p.add_argument("--method", default="mirl-interaction", choices=["maxent", "mirl", "mirl-interaction", "mirl-em"])
    p.add_argument("--steps", type=nonneg_int, default=None, help="use only the first N >= 1 steps of each log")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_command("cmd_fit"))

    p = sub.add_parser(
        "sweep",
        help="run a sweep spec's trials into DIR/results.sqlite (resumable; processes can share one DIR); "
        "`mirl sweep export DIR` / `mirl sweep import CSV --out DIR` convert",
        description="Run a sweep spec's trials into DIR/results.sqlite. Rerun the same command to resume: only "
        "missing (and failed) trials run; several processes can run the same sweep into one DIR together. "
        "A DIR holding another sweep (another spec, config or map content, or code version) is refused "
        "unless --force-identity. Also: `mirl sweep export DIR [--format csv|parquet] [--out FILE]` writes the "
        "table as a file; `mirl sweep import CSV --out DIR` makes a store from a results.csv (e.g. docs/results/*).",
    )
    p.add_argument("spec", help="a sweep spec (YAML), e.g. configs/sweeps/paper-hallway.yaml")
    p.add_argument("--out", required=True, help="results directory; rerun the same command to resume")
    p.add_argument("--backend", choices=["local", "ray"], default="local", help="process pool (default) or Ray")
    p.add_argument("--workers", type=workers, default=1, help=f"parallel trials (default 1, at most {MAX_WORKERS})")
    p.add_argument("--address", default=None, help="Ray cluster address (default: start a local Ray)")
    p.add_argument(
        "--runs-per-point",
        type=positive_int,
        default=None,
        help="run only the first N runs of each point (the same trials as the full sweep; rerun without it to extend)",
    )
    p.add_argument("--no-retry", action="store_true", help="keep the rows of failed trials (default: run them again)")
    p.add_argument(
        "--force-identity",
        action="store_true",
        help="sweep into a DIR that holds another sweep's results (another spec, config, map or code version): "
        "keep its rows as they are and record this sweep's identity",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_command("cmd_sweep"))

    # `mirl sweep export ...` and `mirl sweep import ...` (main() routes them here)
    p = sub.add_parser(
        "sweep-export", prog="mirl sweep export", description="Write a sweep's results table as CSV or Parquet."
    )
    p.add_argument("dir", help="a sweep's results directory")
    p.add_argument(
        "--format",
        choices=["csv", "parquet"],
        default="csv",
        help="csv (default: the columns and format of results.csv) or parquet (needs pyarrow)",
    )
    p.add_argument("--out", default=None, help="the file to write (default DIR/results.csv or DIR/results.parquet)")
    p.set_defaults(func=_command("cmd_sweep_export"), command="sweep export")
    p = sub.add_parser(
        "sweep-import",
        prog="mirl sweep import",
        description="Make a results store from a results.csv (each line checked; a bad one is named, and "
        "nothing is imported). A last row without its newline is imported; one cut short (fewer fields than "
        "the header, or a quote never closed) is refused unless --skip-torn-last-line.",
    )
    p.add_argument("csv", help="a results table, e.g. docs/results/paper-hallway-100/results.csv")
    p.add_argument("--out", required=True, help="a new results directory")
    p.add_argument(
        "--skip-torn-last-line",
        action="store_true",
        help="leave out a last line that is cut short (no newline at the end, and fewer fields than the header "
        "or a quote never closed: a write that was interrupted) and import the rows before it; the line is "
        "named in the summary (default: refuse the table)",
    )
    p.set_defaults(func=_command("cmd_sweep_import"), command="sweep import")

    p = sub.add_parser("plot", help="the paper's figures and a summary table from a sweep's results")
    p.add_argument("dir", help="a sweep's results directory (its results.sqlite, or a results.csv); figures go there")
    p.set_defaults(func=_command("cmd_plot"))

    from mirl_learn.bridges.rl.names import ALGOS
    from mirl_learn.cli.rl import add_training_options, train_rl_command

    p = sub.add_parser("train-rl", help="train a stable-baselines3 agent on L's gym env (needs mirl[rl])")
    p.add_argument(
        "--env", default="mirl/Penetrate-Hallway-v2", help="Gymnasium id (default mirl/Penetrate-Hallway-v2)"
    )
    p.add_argument("--algo", choices=ALGOS, default="ppo", help="default ppo")
    p.add_argument("--timesteps", type=positive_int, default=100_000, help="env steps to train (default 100000)")
    p.add_argument("--seed", type=nonneg_int, default=0, help="seed of torch, numpy, the algorithm and the envs")
    p.add_argument("--observability", type=observability, default=None, help="fraction of patrolled cells L sees")
    p.add_argument("--out", default=None, help="output directory (default runs/rl/ENV-ALGO-obsP-sSEED)")
    p.add_argument("--n-envs", type=positive_int, default=1, help="parallel envs (default 1)")
    p.add_argument(
        "--vec-env", choices=["dummy", "subproc"], default="dummy", help="in-process (default) or subprocesses"
    )
    p.add_argument(
        "--shaping", type=finite_nonneg, default=0.0, help="goal-distance potential shaping scale (default 0: none)"
    )
    p.add_argument(
        "--algo-kwargs", type=json_object, default={}, help="algorithm options as JSON, e.g. '{\"ent_coef\": 0.01}'"
    )
    p.add_argument(
        "--env-kwargs", type=json_object, default={}, help="more gym.make options as JSON (e.g. config overrides)"
    )
    p.add_argument("--eval-episodes", type=nonneg_int, default=20, help="episodes of the closing evaluation (0: none)")
    p.add_argument("--eval-seed", type=nonneg_int, default=None, help="seed of the evaluation (default SEED + 1)")
    p.add_argument("--overwrite", action="store_true", help="replace a model already in --out")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the summary")
    add_training_options(p)
    p.set_defaults(func=train_rl_command)

    p = sub.add_parser("demo", help="one episode: L observes, then walks the shortest path; writes a log and a GIF")
    world_args(p)
    p.add_argument("--observe-steps", type=nonneg_int, default=60, help="steps L waits at S first (default 60)")
    p.add_argument("--out", default="runs/demo", help="output directory (default runs/demo)")
    p.add_argument("--ascii", action="store_true", help="print every frame as text")
    p.add_argument("--no-gif", action="store_true", help="do not write the animation")
    p.add_argument("--fps", type=finite_positive, default=4.0, help="animation frames per second (default 4)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the summary")
    p.set_defaults(func=_command("cmd_demo"))

    p = sub.add_parser("record", help="record observation logs with L waiting at its vantage point")
    world_args(p)
    p.add_argument("--episodes", type=nonneg_int, default=1, help="number of episodes (default 1)")
    p.add_argument("--steps", type=nonneg_int, default=None, help="steps per episode (default: the config's max_steps)")
    p.add_argument(
        "--out",
        required=True,
        help="directory for episode-NNNNN.jsonl files; a rerun skips the complete ones, and refuses one recorded "
        "with other arguments (config, map, observability, seed, steps)",
    )
    p.add_argument("--overwrite", action="store_true", help="re-record episodes that already exist")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_command("cmd_record"))

    add_rl_parser(sub)
    add_compare_parser(sub)
    add_grid_parser(sub)
    _export_parsers(sub)
    return parser


# --- mirl export imitation | minari ---------------------------------------------------------------------


def _export_parsers(sub: Any) -> None:
    """``mirl export imitation LOG... --out DIR`` and ``mirl export minari``: bridges to imitation's
    trajectories and Minari's datasets (mirl_learn.bridges.export)."""
    export = sub.add_parser(
        "export",
        help="bridges to other libraries: `mirl export imitation LOG... --out DIR` (imitation's trajectories), "
        "`mirl export minari` (a Minari dataset of Penetrate episodes)",
        description="Write mirl's data for other libraries: imitation's Trajectory arrays from episode logs, or "
        "a Minari dataset of Penetrate episodes.",
    )
    formats = export.add_subparsers(dest="format", required=True, metavar="FORMAT")
    p = formats.add_parser(
        "imitation",
        help="episode logs as imitation Trajectory / TrajectoryWithRew arrays (one .npz per patroller)",
        description="Write each patroller's trajectories in LOG... as the arrays of imitation's Trajectory and "
        "TrajectoryWithRew (DIR/<agent>.npz, no pickle) and DIR/manifest.json. Load them with "
        "scripts/imitation_load.py under the imitation venv (imitation pins gymnasium 0.29); its --mce runs "
        "imitation's tabular MCE IRL on a saved patroller MDP (a state-only reward).",
    )
    p.add_argument("logs", nargs="+", help="episode logs (.jsonl) of one world, or directories of them")
    p.add_argument("--out", required=True, help="a new (or empty) output directory")
    p.add_argument(
        "--source",
        choices=_LazyChoices("mirl_learn.bridges.export", "SOURCES"),
        metavar="SOURCE",
        default="truth",
        help="truth: the true poses and executed actions (default); seen: L's sightings, each run of "
        "consecutive sightings a trajectory of its own",
    )
    p.add_argument(
        "--interactions",
        choices=_LazyChoices("mirl_learn.bridges.export", "INTERACTIONS"),
        metavar="WHAT",
        default="drop",
        help="drop: split the trajectories at the steps of interaction macros and leave those out (default); "
        "flag: keep them, infos['interacting'] marking them",
    )
    p.add_argument(
        "--config", default=None, help=f"the world (default: the one in the first log's header). {CONFIG_RULE}"
    )
    p.add_argument("--force", action="store_true", help="write into a non-empty --out")
    p.add_argument("--json", action="store_true", help="print the manifest as JSON")
    p.set_defaults(func=_command("cmd_export_imitation"), command="export imitation")

    p = formats.add_parser(
        "minari",
        help="a Minari dataset of Penetrate episodes (needs mirl[minari])",
        description="Run Penetrate episodes with L on a policy through minari.DataCollector and write them as a "
        "Minari dataset (HDF5). Minari is handed the plain registered id as its eval_env: it resolves ids with "
        "gymnasium.spec, which does not import the module of a module-qualified id (mirl_env:mirl/...).",
    )
    p.add_argument(
        "--env",
        default="mirl/Penetrate-Hallway-v2",
        help="a Penetrate id, plain or module-qualified (default mirl/Penetrate-Hallway-v2)",
    )
    p.add_argument("--episodes", type=positive_int, default=10, help="episodes to collect (default 10)")
    p.add_argument(
        "--policy",
        choices=_LazyChoices("mirl_learn.bridges.minari_export", "minari_policies"),
        metavar="POLICY",
        default="random",
        help="L's policy: random (uniform random actions; default), shortest (the shortest path to a goal after "
        "--observe-steps), random-start (the method random) or one of the subject's methods",
    )
    p.add_argument("--seed", type=nonneg_int, default=0, help="root seed of the episodes (default 0)")
    p.add_argument("--observability", type=observability, default=None, help="fraction of patrolled cells L sees")
    p.add_argument("--max-steps", type=positive_int, default=None, help="episode limit (default: the env's)")
    p.add_argument(
        "--observe-steps", type=nonneg_int, default=0, help="steps L watches at S first (not random; default 0)"
    )
    p.add_argument("--dataset-id", default=None, help="the dataset's id (default mirl/<env name>/<policy>-v0)")
    p.add_argument(
        "--root", default=None, help="the datasets directory (default: $MINARI_DATASETS_PATH or ~/.minari/datasets)"
    )
    p.add_argument("--force", action="store_true", help="replace a dataset of the same id")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_command("cmd_export_minari"), command="export minari")
