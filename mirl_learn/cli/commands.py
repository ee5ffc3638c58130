"""The ``mirl`` commands: each takes the parsed arguments, does its work through the library,
and prints what :mod:`mirl_learn.cli.reports` makes of the result. Returns the exit code."""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path
from typing import Any

from mirl_env.config import EnvConfig
from mirl_env.constants import Action
from mirl_env.logs import IncompleteLogWarning, LogError, read_episode_log
from mirl_env.render import write_gif
from mirl_env.rollout import log_differences, run_episode
from mirl_env.world import PatrolWorld, WorldModel, resolve_config, world_model
from mirl_learn.cli import reports
from mirl_learn.errors import UsageError
from mirl_learn.seeds import record_seed
from mirl_learn.subject.paths import shortest_path_policy, walk

__all__ = [
    "cmd_demo",
    "cmd_export_imitation",
    "cmd_export_minari",
    "cmd_fit",
    "cmd_penetrate",
    "cmd_plot",
    "cmd_record",
    "cmd_sweep",
    "cmd_sweep_export",
    "cmd_sweep_import",
]


def _config(args: argparse.Namespace) -> EnvConfig:
    overrides = {} if args.observability is None else {"observability": args.observability}
    return resolve_config(config=args.config, **overrides)


def _path_cells(model: WorldModel, policy: Any, pose: int) -> list[tuple[int, int]]:
    """The cells of L's noiseless path from ``pose`` under ``policy`` (each cell once in a row)."""
    cells: list[tuple[int, int]] = []
    for c in model.subject.pose_cell[walk(model.subject, policy, pose, model.goal_cells)]:
        rc = (int(model.subject.cells[c, 0]), int(model.subject.cells[c, 1]))
        if not cells or cells[-1] != rc:
            cells.append(rc)
    return cells


def cmd_demo(args: argparse.Namespace) -> int:
    cfg = _config(args)
    model = world_model(cfg)
    policy = shortest_path_policy(model)
    observe = args.observe_steps

    def subject(world: PatrolWorld) -> int:
        return int(Action.STOP) if world.t < observe else int(policy[world.subject])

    def overlay(world: PatrolWorld) -> dict:
        return {"plan": _path_cells(model, policy, world.subject)} if world.t >= observe else {}

    out = Path(args.out)
    t0 = time.perf_counter()
    summary = run_episode(
        model,
        seed=args.seed,
        subject_policy=subject,
        log_path=out / "episode.jsonl",
        overwrite=True,
        frames=not args.no_gif,
        ascii=args.ascii,
        overlay=overlay,
    )
    elapsed = time.perf_counter() - t0
    gif = None if args.no_gif else write_gif(summary.frames, out / "episode.gif", fps=args.fps)
    if args.ascii:
        print(reports.frames(summary.ascii_frames))
    result = summary.as_dict() | {
        "config": cfg.name,
        "observability": cfg.sensing.observability,
        "observe_steps": observe,
        "gif": None if gif is None else str(gif),
        "seconds": round(elapsed, 3),
    }
    print(reports.demo(result, model.agents, as_json=args.json))
    return 0


def cmd_record(args: argparse.Namespace) -> int:
    cfg = _config(args)
    model = world_model(cfg)
    out = Path(args.out)
    steps = cfg.max_steps if args.steps is None else args.steps
    todo = []
    for i in range(args.episodes):  # before any work: which episodes are done, and were they recorded so?
        path = out / f"episode-{i:05d}.jsonl"
        if path.exists() and not args.overwrite:
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", IncompleteLogWarning)  # no outcome: recorded again below
                    log = read_episode_log(path)
            except LogError:
                log = None  # a torn log from an interrupted run: record it again
            if log is not None and log.outcome is not None:
                seed = record_seed(args.seed, i)
                differ = [
                    d.replace(f"(now {seed})", f"(now {seed}: episode {i} of --seed {args.seed})")
                    for d in log_differences(log, model, seed=seed, max_steps=steps)
                ]
                if differ:
                    raise UsageError(
                        f"{path} was recorded with other arguments: {'; '.join(differ)}; "
                        "record into another --out, or pass --overwrite to record it again"
                    )
                continue
        todo.append(i)
    out.mkdir(parents=True, exist_ok=True)
    from tqdm import tqdm

    for i in tqdm(todo, desc="recording", unit="episode", disable=args.quiet):
        path = out / f"episode-{i:05d}.jsonl"
        run_episode(model, seed=record_seed(args.seed, i), max_steps=steps, log_path=path, overwrite=True)
    print(reports.record(len(todo), args.episodes - len(todo), steps, str(out)))
    return 0


def cmd_penetrate(args: argparse.Namespace) -> int:
    from mirl_learn.subject.trial import run_trial

    out = Path(args.out)
    result = run_trial(
        _config(args),
        args.method,
        method_options={"model": args.model} if args.model is not None else None,
        observe_steps=args.observe_steps,
        seed=args.seed,
        max_steps=args.max_steps,
        log_path=out / "episode.jsonl",
        gif_path=None if args.no_gif else out / "episode.gif",
        ascii=args.ascii,
        agent_options={
            "planner": args.planner,
            "threshold": args.threshold,
            "deadline": args.deadline,
            "dynamics": args.dynamics,
        },
    )
    if args.ascii:
        print(reports.frames(result.ascii_frames))
    print(reports.penetrate(result.as_dict(), as_json=args.json))
    return 0


def cmd_fit(args: argparse.Namespace) -> int:
    from mirl_learn.bridges.export import check_truth
    from mirl_learn.learners.metrics import behaviour_accuracy
    from mirl_learn.learners.observations import concatenate, from_log
    from mirl_learn.subject.methods import get_method
    from mirl_learn.subject.planning import PlanningPolicy

    method = get_method(args.method)
    if not isinstance(method, PlanningPolicy):
        raise UsageError(
            f"method {args.method!r} does not model the patrollers; use maxent, mirl, mirl-interaction or mirl-em"
        )
    if args.steps == 0:
        raise UsageError("--steps 0 leaves no step of the logs to learn from; give at least 1 (or leave it out)")
    logs = [read_episode_log(p) for p in args.logs]
    for log in logs:
        if log.n_steps == 0:
            raise UsageError(f"{log.path}: no step records, only the header: nothing to learn from")
    header_cfg = EnvConfig.from_dict(logs[0].header["config"], source=f"{args.logs[0]} (header config)")
    model = world_model(resolve_config(config=args.config) if args.config else header_cfg)
    obs = concatenate([from_log(model, log, steps=args.steps) for log in logs])
    for log in logs:
        check_truth(model, log)  # the accuracy is reported for logs whose truth is of this world
    learned = method.learn(model, obs)
    truth = all(log.has_truth for log in logs)
    out = {
        "method": args.method,
        "logs": [str(p) for p in args.logs],
        "steps": obs.n_steps,
        "pairs": [len(p) for p in obs.pairs],
        "interactions_seen": len(obs.interactions),
        "weights": {
            a: dict(zip(model.feature_names, map(float, w), strict=True))
            for a, w in zip(model.agents, learned.weights, strict=True)
        }
        if learned.weights is not None
        else None,
        "equilibrium": None if learned.equilibrium is None else list(learned.equilibrium),
        "equilibrium_weights": [round(float(w), 4) for w in learned.equilibrium_weights],
        "lba": behaviour_accuracy(model, learned) if truth else None,
        "seconds": round(learned.seconds, 3),
        "notes": learned.notes,
    }
    print(reports.fit(out, learned.equilibria, as_json=args.json))
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    from mirl_learn.experiments.sweep import load_spec, provenance_differences, run_sweep, with_runs_per_point

    spec = load_spec(args.spec)
    changed = provenance_differences(spec)  # a resolved spec made with other configs or code
    if changed:
        print(
            f"mirl sweep: warning: {args.spec} was resolved with other inputs ({'; '.join(changed)}): "
            "its rows may differ from the sweep it was written by",
            file=sys.stderr,
        )
    if args.runs_per_point is not None:  # a prefix of the full sweep: the same trials, ids and seeds
        spec = with_runs_per_point(spec, args.runs_per_point)
    counts = run_sweep(
        spec,
        args.out,
        backend=args.backend,
        workers=args.workers,
        address=args.address,
        progress=not args.quiet,
        retry=not args.no_retry,
        force_identity=args.force_identity,
    )
    print(reports.sweep(spec.name, counts, args.out))
    return 0


def cmd_sweep_export(args: argparse.Namespace) -> int:
    from mirl_learn.experiments.sweep import export_results

    out = export_results(args.dir, args.out, format=args.format)
    print(f"mirl sweep export: {out['rows']} row(s) of {args.dir} written to {out['path']}")
    return 0


def cmd_sweep_import(args: argparse.Namespace) -> int:
    from mirl_learn.experiments.results import import_results

    out = import_results(args.csv, args.out, skip_torn_last_line=args.skip_torn_last_line)
    torn = f" (line {out['torn']}, cut short without its newline, left out)" if out["torn"] else ""
    print(f"mirl sweep import: {out['rows']} row(s) of {args.csv} imported into {out['store']}{torn}")
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    from mirl_learn.experiments.plots import draw_figures

    out = draw_figures(args.dir)
    print(reports.plot(out["summary"], len(out["files"]), args.dir))
    return 0


# --- mirl export imitation | minari ---------------------------------------------------------------------


def cmd_export_imitation(args: argparse.Namespace) -> int:
    import json

    from mirl_learn.bridges.export import export_imitation

    manifest = export_imitation(
        args.logs, args.out, source=args.source, interactions=args.interactions, config=args.config, force=args.force
    )
    if args.json:
        print(json.dumps(manifest))
        return 0
    lines = [
        f"mirl export imitation: {len(manifest['logs'])} log(s), source {manifest['source']}, interactions "
        f"{manifest['interactions']}, {manifest['n_states']} states -> {args.out}"
    ]
    for agent, a in manifest["agents"].items():
        flagged = f", {a['interacting']} flagged interacting" if manifest["interactions"] == "flag" else ""
        lines.append(
            f"  {agent}: {a['trajectories']} trajectories, {a['transitions']} transitions{flagged} ({a['file']})"
        )
    print("\n".join(lines))
    return 0


def cmd_export_minari(args: argparse.Namespace) -> int:
    import json

    from mirl_learn.bridges.minari_export import export_minari

    out = export_minari(
        env_id=args.env,
        episodes=args.episodes,
        policy=args.policy,
        seed=args.seed,
        observability=args.observability,
        max_steps=args.max_steps,
        observe_steps=args.observe_steps,
        dataset_id=args.dataset_id,
        root=args.root,
        force=args.force,
    )
    if args.json:
        print(json.dumps(out))
        return 0
    outcomes = ", ".join(f"{k} {v}" for k, v in out["outcomes"].items())
    print(
        f"mirl export minari: {out['episodes']} episode(s), {out['steps']} steps of {out['env']} with L on "
        f"{out['policy']} ({outcomes}) -> Minari dataset {out['dataset_id']} at {out['path']}"
    )
    return 0
