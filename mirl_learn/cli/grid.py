"""``mirl grid run|summary|compare``: the learner grid (:mod:`mirl_learn.experiments.grid`)
and ``mirl compare``: the paired success table of sweeps (:mod:`mirl_learn.experiments.paired`).

:func:`add_grid_parser` and :func:`add_compare_parser` add the commands to ``mirl``'s
parser; each bad value is a usage message and exit code 2 before any work, and a bad table
or directory is one line and exit code 2 (:class:`~mirl_learn.errors.UsageError`).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from mirl_learn.cli.types import nonneg_int, observability, positive_int
from mirl_learn.errors import UsageError
from mirl_learn.experiments.grid.defaults import (
    DEFAULT_CONFIG,
    DEFAULT_METHODS,
    DEFAULT_OBSERVABILITY,
    DEFAULT_SEEDS,
    DEFAULT_STEPS,
    DYNAMICS,
    FIRST_SEED,
)

__all__ = [
    "add_compare_parser",
    "add_grid_parser",
    "cmd_compare",
    "cmd_grid_compare",
    "cmd_grid_run",
    "cmd_grid_summary",
]

GRID_HELP = (
    "the learners side by side on paired observations: `mirl grid run --out DIR` fits them (resumes), "
    "`mirl grid summary DIR` reports, `mirl grid compare BEFORE AFTER --methods M` pairs two grids"
)


def add_grid_parser(sub: Any) -> None:
    """``mirl grid run|summary|compare``."""
    grid = sub.add_parser(
        "grid",
        help=GRID_HELP,
        description="The learner grid: for each observability, observation time and seed, L watches from S while "
        "it holds still and every method fits a model of the patrollers from the same observations, with the "
        "given and the estimated dynamics; each fit is scored (policy agreement, equilibrium identification, "
        "prediction, time) against the world's true model. Rows go to DIR/grid.csv, the runs to DIR/grid.json.",
    )
    tasks = grid.add_subparsers(dest="task", required=True, metavar="TASK")
    run = tasks.add_parser(
        "run",
        help="fit the grid (rerun the same command to resume)",
        description="Fit every window of the grid that --out does not hold yet. Rerun the same command to resume: "
        "fits already in the table are not redone (a method added later is fitted on the same observations). "
        "A directory of another config is refused. The rows do not depend on --jobs, only the timings do.",
    )
    run.add_argument(
        "--config", default=DEFAULT_CONFIG, help=f"a shipped config name or a YAML path (default {DEFAULT_CONFIG})"
    )
    run.add_argument("--observability", type=observability, nargs="+", default=list(DEFAULT_OBSERVABILITY))
    run.add_argument("--steps", type=positive_int, nargs="+", default=list(DEFAULT_STEPS), help="observed steps")
    run.add_argument("--seeds", type=positive_int, default=DEFAULT_SEEDS, help="how many seeds (windows per cell)")
    run.add_argument("--first-seed", type=nonneg_int, default=FIRST_SEED, help="the first seed (default: held out)")
    run.add_argument(
        "--methods",
        nargs="+",
        default=None,
        help=f"methods to fit (default: {' '.join(DEFAULT_METHODS)}, those registered)",
    )
    run.add_argument("--dynamics", nargs="+", choices=DYNAMICS, default=list(DYNAMICS))
    run.add_argument(
        "--max-evaluations", type=positive_int, default=None, help="for the methods that take it (default: theirs)"
    )
    run.add_argument(
        "--option",
        action="append",
        metavar="METHOD:KEY=VALUE",
        help="a method's option, e.g. mirl-em:noise=em (repeatable; rows already in the table are not "
        "refitted, so give a grid of other options its own --out)",
    )
    run.add_argument(
        "--particles",
        type=positive_int,
        default=400,
        help="particles of the prediction's filter (the planner's default)",
    )
    run.add_argument("--jobs", type=positive_int, default=1, help="processes (default 1)")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument("--out", required=True, help="the grid's directory")
    run.set_defaults(func=cmd_grid_run, command="grid run")
    summ = tasks.add_parser(
        "summary",
        help="tables and paired tests of a grid",
        description="Per cell (observability x steps), each method and dynamics: mean agreement (95% t interval), "
        "equilibrium identification (Wilson interval) and entropy with and without a seen interaction, prediction "
        "at +1 and +10, median fit time; paired tests (t and Wilcoxon) against the start and between the "
        "learners; and the grid's aims, each with its verdict.",
    )
    summ.add_argument("table", help="the grid's directory or its grid.csv")
    summ.add_argument("--markdown", default=None, help="also write the report to this file")
    summ.set_defaults(func=cmd_grid_summary, command="grid summary")
    comp = tasks.add_parser(
        "compare",
        help="the same methods in two grids of the same windows, paired",
        description="Per cell, dynamics and method, each metric's mean in BEFORE and in AFTER with the paired "
        "t-test over the windows both grids fitted (e.g. a method's fits at two commits).",
    )
    comp.add_argument("before", help="a grid's directory or its grid.csv")
    comp.add_argument("after", help="another grid of the same windows (e.g. a later commit)")
    comp.add_argument("--methods", nargs="+", required=True, help="the methods to compare")
    comp.add_argument("--metrics", nargs="+", default=["agreement_mean", "pred_mean"], help="columns, or pred_mean")
    comp.add_argument("--markdown", default=None, help="also write the table to this file")
    comp.set_defaults(func=cmd_grid_compare, command="grid compare")


def _emit(report: str, markdown: str | None) -> int:
    """Print ``report``, and write it to ``markdown`` too when given."""
    print(report)
    if markdown:
        try:
            Path(markdown).write_text(report + "\n")
        except OSError as exc:
            raise UsageError(f"cannot write {markdown}: {exc}") from None
    return 0


def cmd_grid_run(args: argparse.Namespace) -> int:
    from mirl_learn.experiments.grid import GridRequest, run_grid

    request = GridRequest(
        out=args.out,
        config=args.config,
        observability=args.observability,
        steps=args.steps,
        seeds=args.seeds,
        first_seed=args.first_seed,
        methods=args.methods,
        dynamics=args.dynamics,
        max_evaluations=args.max_evaluations,
        option=args.option,
        particles=args.particles,
        jobs=args.jobs,
        quiet=args.quiet,
        argv=sys.argv[1:],
    )
    run_grid(request)
    return 0


def cmd_grid_summary(args: argparse.Namespace) -> int:
    from mirl_learn.experiments.grid import grid_rows, summarise_grid

    return _emit(summarise_grid(grid_rows(args.table)), args.markdown)


def cmd_grid_compare(args: argparse.Namespace) -> int:
    from mirl_learn.experiments.grid import compare_grids, grid_rows

    report = compare_grids(grid_rows(args.before), grid_rows(args.after), args.methods, args.metrics)
    return _emit(report, args.markdown)


def add_compare_parser(sub: Any) -> None:
    """``mirl compare DIR[:LABEL]...``."""
    p = sub.add_parser(
        "compare",
        help="success of every method beside the bound, with Wilson intervals and paired McNemar tests, "
        "from one or more sweeps",
        description="Success of every method beside the bound, with 95% Wilson intervals and exact McNemar tests "
        "on the same episodes (paired by config, observability, observe_steps, max_steps and seed), from one or "
        "more sweeps' results. Each DIR may carry :LABEL, its methods then reported as `method (LABEL)`. Tested: "
        "each method against the bound, known-policy against the others, each against random, the learners "
        "against each other, each labelled method against its unlabelled twin, and every --pair; for the methods "
        "that learn, their mean policy agreement and paired t-tests of it.",
    )
    p.add_argument(
        "sweeps",
        nargs="+",
        metavar="DIR[:LABEL]",
        help="sweeps' results directories (a results.sqlite store or a results.csv in each)",
    )
    p.add_argument(
        "--pair",
        nargs=2,
        action="append",
        default=[],
        metavar=("FIRST", "SECOND"),
        help='also test these two methods as the tables name them (e.g. --pair "rl (hybrid)" mirl-em); repeatable',
    )
    p.add_argument("--json", action="store_true", help="print the report as one JSON list")
    p.set_defaults(func=cmd_compare)


def cmd_compare(args: argparse.Namespace) -> int:
    from mirl_learn.experiments.paired import format_report, paired_report

    try:
        report = paired_report(args.sweeps, [tuple(pair) for pair in args.pair])
    except UsageError:
        raise
    except ValueError as exc:  # a table that cannot be read as results
        raise UsageError(str(exc)) from None
    if args.json:
        print(json.dumps(report))
    elif report:
        print(format_report(report))
    return 0
