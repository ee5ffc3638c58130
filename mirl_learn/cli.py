"""The ``mirl`` command line.

``mirl penetrate`` runs one trial (L observes, learns, plans, goes) and writes its log and
an animated GIF; ``mirl fit`` learns from episode logs; ``mirl record`` writes observation
logs with L waiting at its vantage point; ``mirl demo`` runs one episode in which L takes
the shortest path; ``mirl train-rl`` trains a stable-baselines3 baseline on L's gym env.
Run ``mirl COMMAND --help`` for the options.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from mirl_env.config import ConfigError, EnvConfig, load_config
from mirl_env.constants import Action
from mirl_env.logs import LogError, read_episode_log
from mirl_env.maps import MapError
from mirl_env.render import write_gif
from mirl_env.rollout import run_episode
from mirl_env.world import PatrolWorld, world_model
from mirl_learn.paths import shortest_path_policy
from mirl_learn.rl import RLDependencyError

USER_ERRORS = (
    ConfigError,
    MapError,
    LogError,
    FileNotFoundError,
    FileExistsError,
    ValueError,
    RuntimeError,
    RLDependencyError,
)


def _observability(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1], got {text!r}") from None
    if not 0.0 <= v <= 1.0:
        raise argparse.ArgumentTypeError(f"observability must be in [0, 1], got {v}")
    return v


def _nonneg(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {v}")
    return v


def _positive(text: str) -> int:
    v = _nonneg(text)
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a number >= 1, got {v}")
    return v


def _shaping(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}") from None
    if not v >= 0 or v == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {v}")
    return v


def _json_object(text: str) -> dict:
    try:
        v = json.loads(text)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(f"expected a JSON object, got {text!r} ({exc})") from None
    if not isinstance(v, dict):
        raise argparse.ArgumentTypeError(f"expected a JSON object such as '{{\"ent_coef\": 0.01}}', got {text!r}")
    return v


def _config(args: argparse.Namespace) -> EnvConfig:
    cfg = load_config(args.config)
    if args.observability is not None:
        cfg = cfg.with_overrides(observability=args.observability)
    return cfg


def episode_seed(root: int, index: int) -> int:
    """The seed of episode ``index`` under root seed ``root`` (numpy SeedSequence)."""
    return int(np.random.SeedSequence([root, index]).generate_state(1, dtype=np.uint32)[0])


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
    gif = None
    if not args.no_gif:
        gif = write_gif(summary.frames, out / "episode.gif", fps=args.fps)
    if args.ascii:
        for t, frame in enumerate(summary.ascii_frames):
            print(f"--- t={t}\n{frame}")
    result = summary.as_dict() | {
        "config": cfg.name,
        "observability": cfg.sensing.observability,
        "observe_steps": observe,
        "gif": None if gif is None else str(gif),
        "seconds": round(elapsed, 3),
    }
    if args.json:
        print(json.dumps(result))
    else:
        seen = ", ".join(f"{a} {f:.0%}" for a, f in zip(model.agents, summary.seen_fraction, strict=True))
        print(f"mirl demo on {cfg.name} (seed {args.seed}): L observed {observe} steps, then took the shortest path.")
        print(f"  outcome: {summary.outcome} after {summary.steps} steps")
        print(f"  interactions: {summary.interactions} ({summary.interactions_seen} seen by L); L saw {seen}")
        print(f"  log: {summary.log_path}")
        if gif:
            print(f"  animation: {gif}")
    return 0


def _path_cells(model, policy, pose: int, limit: int = 200) -> list[tuple[int, int]]:
    cells: list[tuple[int, int]] = []
    seen: set[int] = set()
    nxt = model.subject.next_pose
    while pose not in seen and len(cells) < limit:
        seen.add(pose)
        r, c = model.subject.cells[pose >> 2]
        if not cells or cells[-1] != (int(r), int(c)):
            cells.append((int(r), int(c)))
        if (pose >> 2) in model.goal_cells:
            break
        pose = int(nxt[pose, policy[pose]])
    return cells


def cmd_record(args: argparse.Namespace) -> int:
    cfg = _config(args)
    model = world_model(cfg)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    from tqdm import tqdm

    written = skipped = 0
    for i in tqdm(range(args.episodes), desc="recording", unit="episode", disable=args.quiet):
        path = out / f"episode-{i:05d}.jsonl"
        if path.exists() and not args.overwrite:
            try:
                if read_episode_log(path).outcome is not None:
                    skipped += 1
                    continue
            except LogError:
                pass  # a torn log from an interrupted run: record it again
        run_episode(model, seed=episode_seed(args.seed, i), max_steps=args.steps, log_path=path, overwrite=True)
        written += 1
    print(f"recorded {written} episode(s) of {args.steps or cfg.max_steps} steps to {out} ({skipped} already complete)")
    return 0


def cmd_penetrate(args: argparse.Namespace) -> int:
    from mirl_learn.trial import run_trial

    cfg = _config(args)
    out = Path(args.out)
    result = run_trial(
        cfg,
        args.method,
        method_options={"model": args.model} if args.model is not None else None,
        observe_steps=args.observe_steps,
        seed=args.seed,
        max_steps=args.max_steps,
        log_path=out / "episode.jsonl",
        gif_path=None if args.no_gif else out / "episode.gif",
        ascii=args.ascii,
        agent_options={"planner": args.planner},
    )
    d = result.as_dict()
    if args.ascii:
        for t, frame in enumerate(result.ascii_frames):
            print(f"--- t={t}\n{frame}")
    if args.json:
        print(json.dumps(d))
        return 0
    obs = "line of sight" if d["observability"] is None else f"{d['observability']:.0%}"
    print(
        f"mirl penetrate: {d['method']} on {d['config']} (seed {d['seed']}, observability {obs}, observed {d['observe_steps']} steps)"
    )
    went = f"left S at t={d['go_time']}" if d["go_time"] is not None else "never found a safe start"
    print(f"  outcome: {d['outcome'].upper()} after {d['steps']} steps; L {went} ({d['rounds']} fit(s))")
    if d["lba"] is not None:
        per = ", ".join(f"{k} {v:.1%}" for k, v in d["lba"].items() if k != "joint")
        print(f"  learned behaviour accuracy: joint {d['lba']['joint']:.1%} ({per}); equilibrium {d['equilibrium']}")
    if d["prediction"]:
        ahead = ", ".join(f"+{k}: {d['prediction'][k]:.2f}" for k in (1, 5, 10, 20) if k < len(d["prediction"]))
        print(f"  predicted probability of the patrollers' true cells, by steps ahead: {ahead}")
    t = d["timings"]
    print(f"  time: learning {t['learn_s']:.2f} s, planning {t['plan_s']:.2f} s, whole trial {t['total_s']:.2f} s")
    for note in d["notes"]:
        print(f"  note: {note}")
    print(f"  log: {d['log']}")
    if d["gif"]:
        print(f"  animation: {d['gif']}")
    return 0


def cmd_fit(args: argparse.Namespace) -> int:
    from mirl_learn.methods import get_method
    from mirl_learn.metrics import behaviour_accuracy
    from mirl_learn.observations import concatenate, from_log

    logs = [read_episode_log(p) for p in args.logs]
    header_cfg = EnvConfig.from_dict(logs[0].header["config"], source=f"{args.logs[0]} (header config)")
    cfg = load_config(args.config) if args.config else header_cfg
    model = world_model(cfg)
    observations = [from_log(model, log, steps=args.steps) for log in logs]
    obs = concatenate(observations)
    method = get_method(args.method)
    if not method.learns:
        raise ValueError(f"method {args.method!r} learns nothing; use mirl or mirl-interaction")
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
    if args.json:
        print(json.dumps(out))
        return 0
    print(
        f"mirl fit: {args.method} on {len(logs)} log(s), {obs.n_steps} steps, pairs {out['pairs']}, {len(obs.interactions)} interaction(s) seen"
    )
    for agent, w in (out["weights"] or {}).items():
        print(f"  {agent}: " + ", ".join(f"{k} {v:+.3f}" for k, v in w.items()))
    if out["equilibrium"]:
        cands = ", ".join(
            f"{'/'.join(e)} {w:.2f}" for e, w in zip(learned.equilibria, out["equilibrium_weights"], strict=True)
        )
        print(f"  equilibrium: {'/'.join(out['equilibrium'])} (candidates: {cands})")
    if out["lba"] is not None:
        print(
            "  learned behaviour accuracy (ground truth in the logs): "
            + ", ".join(f"{k} {v:.1%}" for k, v in out["lba"].items())
        )
    else:
        print("  no ground truth in the logs: accuracy not computed")
    print(f"  time: {out['seconds']:.2f} s")
    for note in learned.notes:
        print(f"  note: {note}")
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    from mirl_learn.sweep import load_spec, run_sweep

    spec = load_spec(args.spec)
    if args.runs_per_point is not None:  # a prefix of the full sweep: the same trials, ids and seeds
        spec = spec.model_copy(update={"runs_per_point": args.runs_per_point})
    counts = run_sweep(
        spec, args.out, backend=args.backend, workers=args.workers, address=args.address, progress=not args.quiet
    )
    print(
        f"sweep {spec.name}: {counts['ran']} trial(s) run now, {counts['already_done']} already in {args.out}/results.csv, "
        f"{counts['failed']} failed, of {counts['total']} ({counts['seconds']} s)"
    )
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    from mirl_learn.plots import draw_figures

    out = draw_figures(args.dir)
    print(out["summary"])
    print(f"wrote {len(out['files'])} file(s) to {args.dir}")
    return 0


def cmd_train_rl(args: argparse.Namespace) -> int:
    from mirl_learn.rl import evaluate_rl, train_rl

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
        **args.algo_kwargs,
    )
    seconds = time.perf_counter() - t0
    ev = None
    eval_seed = args.seed + 1 if args.eval_seed is None else args.eval_seed
    if args.eval_episodes:
        ev = evaluate_rl(out, n_episodes=args.eval_episodes, seed=eval_seed)
    if args.json:
        print(json.dumps({"out": str(out), "seconds": round(seconds, 2), "evaluation": ev and ev.as_dict()}))
        return 0
    at = "line of sight" if args.observability is None else f"observability {args.observability:g}"
    print(
        f"mirl train-rl: {args.algo} on {args.env} at {at} (seed {args.seed}), {args.timesteps} steps in {seconds:.1f} s"
    )
    print(f"  model: {out / 'model.zip'}")
    print(f"  env options: {out / 'env.json'}")
    if (out / "tb").is_dir():
        print(f"  TensorBoard logs: {out / 'tb'} (tensorboard --logdir {out / 'tb'})")
    if ev is not None:
        print(f"  evaluation: {ev.summary()}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mirl", description="Multi-robot IRL under occlusion with interactions.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def world_args(p: argparse.ArgumentParser) -> None:
        p.add_argument("--config", default="hallway", help="a shipped config name or a YAML path (default: hallway)")
        p.add_argument("--observability", type=_observability, default=None, help="fraction of patrolled cells L sees")
        p.add_argument("--seed", type=_nonneg, default=0, help="root seed (default 0)")

    from mirl_learn.methods import available_methods

    p = sub.add_parser("penetrate", help="one trial: L observes, learns, plans and goes; writes a log and a GIF")
    world_args(p)
    p.add_argument("--method", default="mirl-interaction", choices=available_methods(), help="default mirl-interaction")
    p.add_argument("--observe-steps", type=_nonneg, default=200, help="steps L watches before deciding (default 200)")
    p.add_argument(
        "--max-steps",
        type=_positive,
        default=None,
        help="episode limit, observation included (default: the config's max_steps)",
    )
    p.add_argument("--model", default=None, help="with --method rl: a directory written by `mirl train-rl`")
    p.add_argument("--out", default="runs/penetrate", help="output directory (default runs/penetrate)")
    p.add_argument("--ascii", action="store_true", help="print every frame as text")
    p.add_argument("--no-gif", action="store_true", help="do not write the animation")
    p.add_argument(
        "--planner",
        choices=["routes", "mdp"],
        default="routes",
        help="routes: shortest routes scored rollout by rollout (default); mdp: the paper's time-indexed MDP",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the summary")
    p.set_defaults(func=cmd_penetrate)

    p = sub.add_parser("fit", help="learn the patrollers' rewards from episode logs")
    p.add_argument("logs", nargs="+", help="episode logs (.jsonl) of one world")
    p.add_argument("--config", default=None, help="config of the world (default: the one in the first log's header)")
    p.add_argument("--method", default="mirl-interaction", choices=["mirl", "mirl-interaction"])
    p.add_argument("--steps", type=_nonneg, default=None, help="use only the first N steps of each log")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_fit)

    p = sub.add_parser("sweep", help="run a sweep spec's trials (resumable) into DIR/results.csv")
    p.add_argument("spec", help="a sweep spec (YAML), e.g. configs/sweeps/paper-hallway.yaml")
    p.add_argument("--out", required=True, help="results directory; rerun the same command to resume")
    p.add_argument("--backend", choices=["local", "ray"], default="local", help="process pool (default) or Ray")
    p.add_argument("--workers", type=_positive, default=1, help="parallel trials (default 1)")
    p.add_argument("--address", default=None, help="Ray cluster address (default: start a local Ray)")
    p.add_argument(
        "--runs-per-point",
        type=_positive,
        default=None,
        help="run only the first N runs of each point (the same trials as the full sweep; rerun without it to extend)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("plot", help="the paper's figures and a summary table from a sweep's results")
    p.add_argument("dir", help="a sweep's results directory (holding results.csv)")
    p.set_defaults(func=cmd_plot)

    from mirl_learn.rl import ALGOS

    p = sub.add_parser("train-rl", help="train a stable-baselines3 agent on L's gym env (needs mirl[rl])")
    p.add_argument(
        "--env", default="mirl/Penetrate-Hallway-v0", help="Gymnasium id (default mirl/Penetrate-Hallway-v0)"
    )
    p.add_argument("--algo", choices=ALGOS, default="ppo", help="default ppo")
    p.add_argument("--timesteps", type=_positive, default=100_000, help="env steps to train (default 100000)")
    p.add_argument("--seed", type=_nonneg, default=0, help="seed of torch, numpy, the algorithm and the envs")
    p.add_argument("--observability", type=_observability, default=None, help="fraction of patrolled cells L sees")
    p.add_argument("--out", default=None, help="output directory (default runs/rl/ENV-ALGO-obsP-sSEED)")
    p.add_argument("--n-envs", type=_positive, default=1, help="parallel envs (default 1)")
    p.add_argument(
        "--vec-env", choices=["dummy", "subproc"], default="dummy", help="in-process (default) or subprocesses"
    )
    p.add_argument(
        "--shaping", type=_shaping, default=0.0, help="goal-distance potential shaping scale (default 0: none)"
    )
    p.add_argument(
        "--algo-kwargs", type=_json_object, default={}, help="algorithm options as JSON, e.g. '{\"ent_coef\": 0.01}'"
    )
    p.add_argument(
        "--env-kwargs", type=_json_object, default={}, help="more gym.make options as JSON (e.g. config overrides)"
    )
    p.add_argument("--eval-episodes", type=_nonneg, default=20, help="episodes of the closing evaluation (0: none)")
    p.add_argument("--eval-seed", type=_nonneg, default=None, help="seed of the evaluation (default SEED + 1)")
    p.add_argument("--overwrite", action="store_true", help="replace a model already in --out")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the summary")
    p.set_defaults(func=cmd_train_rl)

    p = sub.add_parser("demo", help="one episode: L observes, then walks the shortest path; writes a log and a GIF")
    world_args(p)
    p.add_argument("--observe-steps", type=_nonneg, default=60, help="steps L waits at S first (default 60)")
    p.add_argument("--out", default="runs/demo", help="output directory (default runs/demo)")
    p.add_argument("--ascii", action="store_true", help="print every frame as text")
    p.add_argument("--no-gif", action="store_true", help="do not write the animation")
    p.add_argument("--fps", type=float, default=4.0, help="animation frames per second")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the summary")
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("record", help="record observation logs with L waiting at its vantage point")
    world_args(p)
    p.add_argument("--episodes", type=_nonneg, default=1, help="number of episodes (default 1)")
    p.add_argument("--steps", type=_nonneg, default=None, help="steps per episode (default: the config's max_steps)")
    p.add_argument("--out", required=True, help="directory for episode-NNNNN.jsonl files")
    p.add_argument("--overwrite", action="store_true", help="re-record episodes that already exist")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_record)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except USER_ERRORS as exc:
        print(f"mirl {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # e.g. `mirl demo --ascii | head`
        sys.stderr.close()
        return 0
    except KeyboardInterrupt:
        print(f"mirl {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
