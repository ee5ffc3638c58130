"""Multi-agent training on the Patrol env (PettingZoo): RLlib with one module per role, or SuperSuit + SB3.

Two modes, each on the parallel env of a PettingZoo id (default ``mirl/Patrol-Hallway-v2``: agents
``patroller_0``, ``patroller_1``, ``subject_0``)::

    .venv-marl/bin/python scripts/train_marl.py rllib --iterations 5 --seed 0 --out runs/marl/rllib
    .venv/bin/python scripts/train_marl.py sb3 --timesteps 20000 --seed 0 --out runs/marl/sb3

``rllib``: PPO on RLlib's new API stack (RLModule, Learner, EnvRunner, ConnectorV2) through RLlib's
``ParallelPettingZooEnv``, with a ``MultiRLModuleSpec`` of two modules: ``patroller``, shared by both
patrollers (one set of weights, trained on both robots' experience), and ``subject``, the subject's own.
It prints each iteration's mean episode return per module (RLlib's: over its last 100 episodes, a module's
return the sum of its agents') and writes them to ``OUT/metrics.json``, and RLlib's checkpoint to
``OUT/checkpoint/`` (``RLModule.from_checkpoint(OUT/checkpoint/learner_group/learner/rl_module/patroller)``).
``ray[rllib]`` 2.61 pins ``gymnasium==1.2.2``, so this mode runs in ``.venv-marl/``
(``python3 scripts/marl_venv.py --setup`` builds it), not in mirl's dev venv (gymnasium 1.4).

``sb3``: parameter sharing with SuperSuit and stable-baselines3: one PPO policy acts for all three
agents. ``pettingzoo_env_to_vec_env_v1`` needs every agent to have the same spaces, and the patrollers
observe 14 numbers, the subject 25, so ``pad_observations_v0`` comes first (zero-padding the
patrollers' observations to 25); the action spaces already agree (``Discrete(5)``), so
``pad_action_space_v0`` is not needed. ``agent_indicator_v0(type_only=True)`` then appends a one-hot of
the agent's type (``patroller`` or ``subject``, from PettingZoo's ``<type>_<n>`` names) so the shared
policy knows which role it plays (``--no-agent-indicator`` leaves it out). Each agent is one slot of
the vector env, so ``--timesteps`` counts agent steps (3 per step of a world). It writes
``OUT/model.zip``, ``OUT/env.json`` (the env id, options, wrappers and seed: what rebuilds the env the
model acts in) and ``OUT/metrics.json`` (mean episode return per role after each rollout).

Both modes run on the CPU and are deterministic under ``--seed`` (same machine, thread count and library
versions).
"""

from __future__ import annotations

import argparse
import importlib.metadata as md
import json
import math
import os
import platform
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

DEFAULT_ENV = "mirl/Patrol-Hallway-v2"
#: The modules (RLlib) and roles (both modes) the agents map to.
MODULES = ("patroller", "subject")
#: Where a module lies in an RLlib checkpoint.
MODULE_PATH = "learner_group/learner/rl_module"
ROOT = Path(__file__).resolve().parent.parent


class UsageError(Exception):
    """Bad input, reported on one line with exit status 2."""


# --- the env ---------------------------------------------------------------------------------------------


def env_options(args: argparse.Namespace) -> dict[str, Any]:
    """The keyword arguments of the parallel env from the command line (only those given)."""
    options: dict[str, Any] = {}
    if args.observability is not None:
        options["observability"] = args.observability
    if args.max_steps is not None:
        options["max_steps"] = args.max_steps
    return options


def make_parallel(env_id: str, options: dict[str, Any]) -> Any:
    """The PettingZoo parallel env of ``env_id`` (a ``mirl/Patrol-*`` id) with ``options``."""
    import pettingzoo

    import mirl_env  # noqa: F401 -- registers the PettingZoo ids

    if env_id not in pettingzoo.parallel_registry:
        known = ", ".join(sorted(i for i in pettingzoo.parallel_registry if i.startswith("mirl/")))
        raise UsageError(f"--env {env_id}: not a registered PettingZoo parallel env (mirl's: {known})")
    try:
        return pettingzoo.make("parallel", env_id, **options)
    except (ValueError, TypeError) as exc:  # mirl's ConfigError is a ValueError
        raise UsageError(f"--env {env_id} {json.dumps(options)}: {' '.join(str(exc).split())}") from None


def roles(par: Any) -> dict[str, str]:
    """Each agent's role: both patrollers ``patroller``, the subject ``subject``."""
    mapping = dict.fromkeys(par.patroller_names, "patroller")
    mapping[par.subject_name] = "subject"
    return mapping


def versions(*dists: str) -> dict[str, str]:
    def version(dist: str) -> str:
        try:
            return md.version(dist)
        except md.PackageNotFoundError:
            return "not installed"

    return {"python": platform.python_version()} | {d: version(d) for d in ("mirl", "gymnasium", "pettingzoo", *dists)}


def write_json(path: Path, data: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, allow_nan=False) + "\n")
    os.replace(tmp, path)


def _mean(values: Sequence[float]) -> float | None:
    return float(sum(values) / len(values)) if values else None


def _fmt(x: float | None) -> str:
    return "n/a" if x is None else f"{x:+.3f}"


def _finite(x: Any) -> float | None:
    """A metric as a float, or None when RLlib has none yet (no finished episode: missing or NaN)."""
    try:
        value = float(x)
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None


# --- rllib: PPO on the new API stack, one module per role ------------------------------------------------


def rllib_gymnasium() -> str | None:
    """The gymnasium version that the installed ``ray[rllib]`` pins, if it pins one."""
    try:
        requires = md.requires("ray") or []
    except md.PackageNotFoundError:
        return None
    for req in requires:
        name, _, rest = req.partition("==")
        if name.strip() == "gymnasium" and 'extra == "rllib"' in rest:
            return rest.split(";")[0].strip()
    return None


def train_rllib(args: argparse.Namespace) -> dict[str, Any]:
    venv_hint = "python3 scripts/marl_venv.py --setup, then .venv-marl/bin/python scripts/train_marl.py rllib ..."
    pinned, have = rllib_gymnasium(), versions()["gymnasium"]
    if pinned is not None and pinned != have:
        raise SystemExit(
            f"train_marl: ray[rllib] {md.version('ray')} needs gymnasium=={pinned}, this python has {have}; "
            f"run rllib mode in its own venv: {venv_hint}"
        )
    try:
        import ray
        from ray.rllib.algorithms.ppo import PPOConfig
        from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
        from ray.rllib.core.rl_module.rl_module import RLModuleSpec
        from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv
        from ray.tune.registry import register_env
    except ImportError as exc:
        raise SystemExit(
            f"train_marl: rllib mode needs ray[rllib] ({exc}); run it in its own venv: {venv_hint}"
        ) from None

    options = env_options(args)
    probe = make_parallel(args.env, options)  # fails here, on one line, on a bad id or option
    mapping = roles(probe)
    probe.close()

    def make_env(config: dict[str, Any]) -> Any:
        env = ParallelPettingZooEnv(make_parallel(config["id"], config["options"]))
        env.agents = list(env.par_env.possible_agents)  # the env's order, not a set's (seeded runs repeat)
        env.possible_agents = list(env.par_env.possible_agents)
        return env

    def policy_mapping_fn(agent_id: Any, episode: Any, **kwargs: Any) -> str:
        return mapping[agent_id]

    register_env("mirl_patrol", make_env)
    config = (
        PPOConfig()
        .api_stack(enable_rl_module_and_learner=True, enable_env_runner_and_connector_v2=True)
        .environment("mirl_patrol", env_config={"id": args.env, "options": options})
        .framework("torch")
        .multi_agent(policies=list(MODULES), policy_mapping_fn=policy_mapping_fn)
        .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs={m: RLModuleSpec() for m in MODULES}))
        .env_runners(num_env_runners=args.num_env_runners, num_envs_per_env_runner=1)
        .learners(num_learners=0)
        .training(
            train_batch_size_per_learner=args.batch_size,
            minibatch_size=min(args.minibatch_size, args.batch_size),
            num_epochs=args.epochs,
            lr=args.lr,
        )
        .debugging(seed=args.seed, log_level="ERROR")
    )
    t0 = time.perf_counter()
    ray.init(num_cpus=max(1, args.num_env_runners + 1), include_dashboard=False)
    algo = config.build_algo()
    print(f"rllib: PPO on {args.env}, modules {mapping} (built in {time.perf_counter() - t0:.1f} s)", flush=True)
    iterations: list[dict[str, Any]] = []
    try:
        for i in range(1, args.iterations + 1):
            t = time.perf_counter()
            result = algo.train()
            runners = result.get("env_runners", {})
            module_returns = runners.get("module_episode_returns_mean", {})
            row: dict[str, Any] = {
                "iteration": i,
                "env_steps": int(
                    result.get("num_env_steps_sampled_lifetime", runners.get("num_env_steps_sampled_lifetime", 0))
                ),
                "episodes": int(runners.get("num_episodes_lifetime", 0)),
                "module_episode_returns_mean": {m: _finite(module_returns.get(m)) for m in MODULES},
                "agent_episode_returns_mean": {
                    a: _finite(runners.get("agent_episode_returns_mean", {}).get(a)) for a in mapping
                },
                "episode_return_mean": _finite(runners.get("episode_return_mean")),
                "seconds": round(time.perf_counter() - t, 3),
            }
            iterations.append(row)
            r = row["module_episode_returns_mean"]
            print(
                f"iteration {i}/{args.iterations}: env steps {row['env_steps']}, episodes {row['episodes']}, "
                f"mean episode return per module: patroller {_fmt(r['patroller'])} (both patrollers), "
                f"subject {_fmt(r['subject'])} ({row['seconds']:.1f} s)",
                flush=True,
            )
        checkpoint = Path(args.out).resolve() / "checkpoint"
        algo.save_to_path(str(checkpoint))  # RLModule.from_checkpoint(checkpoint / MODULE_PATH / m): module m
        print(f"saved {checkpoint}", flush=True)
    finally:
        algo.stop()
        ray.shutdown()
    return {
        "mode": "rllib",
        "algorithm": "PPO (RLlib new API stack)",
        "env": args.env,
        "env_options": options,
        "seed": args.seed,
        "modules": list(MODULES),
        "policy_mapping": mapping,
        "settings": {
            "iterations": args.iterations,
            "train_batch_size_per_learner": args.batch_size,
            "minibatch_size": min(args.minibatch_size, args.batch_size),
            "num_epochs": args.epochs,
            "lr": args.lr,
            "num_env_runners": args.num_env_runners,
        },
        "iterations": iterations,
        "checkpoint": str(checkpoint),
        "seconds": round(time.perf_counter() - t0, 3),
        "versions": versions("ray", "torch"),
    }


# --- sb3: parameter sharing through SuperSuit -----------------------------------------------------------


def sb3_vec_env(
    env_id: str, options: dict[str, Any], n_envs: int, agent_indicator: bool
) -> tuple[Any, list[str], dict[str, str]]:
    """The Patrol env as one SB3 vector env of ``n_envs`` worlds x 3 agents, each slot's role, the roles."""
    import supersuit as ss
    from supersuit.vector.sb3_vector_wrapper import SB3VecEnvWrapper

    class SeededSB3VecEnv(SB3VecEnvWrapper):
        """SuperSuit's SB3 wrapper with the ``seed()`` that SB3 calls (``PPO(seed=...)``; SuperSuit
        3.11's has none and fails with ``'ConcatVecEnv' object has no attribute 'seed'``): the seed
        goes to the next reset, world ``i`` getting ``seed + i``, as in SB3's own vector envs."""

        _next_seed: int | None = None

        def seed(self, seed: int | None = None) -> list[int | None]:
            self._next_seed = seed
            return [None if seed is None else seed + i for i in range(self.num_envs)]

        def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
            seed, self._next_seed = (self._next_seed if seed is None else seed), None
            observations, self.reset_infos = self.venv.reset(seed=seed, options=options)
            return observations

        def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
            if attr_name == "render_mode":  # one per slot, as SB3 asks (SuperSuit's vector env has no get_attr)
                return [self.render_mode] * self.num_envs
            return list(super().get_attr(attr_name, indices))

    par = make_parallel(env_id, options)
    mapping = roles(par)
    slots = [mapping[a] for a in par.possible_agents] * n_envs
    env = ss.pad_observations_v0(par)  # patrollers (14,) -> (25,), the subject's size: one observation space
    if agent_indicator:
        try:
            env = ss.agent_indicator_v0(env, type_only=True)  # + one-hot of patroller / subject
        except AssertionError:
            raise UsageError(
                f"--env {env_id}: agent_indicator_v0(type_only=True) needs agent names <type>_<n> "
                f"({', '.join(par.possible_agents)}); use a v1 or v2 id, or --no-agent-indicator"
            ) from None
    vec = ss.pettingzoo_env_to_vec_env_v1(env)  # one slot per agent
    vec = ss.concat_vec_envs_v1(vec, n_envs, num_cpus=0, base_class="stable_baselines3")
    return SeededSB3VecEnv(vec.venv), slots, mapping


def train_sb3(args: argparse.Namespace) -> dict[str, Any]:
    options = env_options(args)
    make_parallel(args.env, options).close()  # a bad id or option fails here, before the slow imports
    try:
        import supersuit  # noqa: F401
        import torch
        from stable_baselines3 import PPO
        from stable_baselines3.common.callbacks import BaseCallback
        from stable_baselines3.common.vec_env import VecMonitor
    except ImportError as exc:
        raise SystemExit(
            f'train_marl: sb3 mode needs stable-baselines3 and supersuit ({exc}): pip install "mirl[marl]" '
            "(both are in the dev venv)"
        ) from None

    t0 = time.perf_counter()
    torch.set_num_threads(1)  # one thread: the same floats run to run, and small nets are no faster on more
    vec, slots, mapping = sb3_vec_env(args.env, options, args.envs, not args.no_agent_indicator)
    vec = VecMonitor(vec)
    rollout = args.n_steps * vec.num_envs
    batch_size = max(d for d in range(1, min(args.batch_size, rollout) + 1) if rollout % d == 0)  # divides it
    model = PPO(
        "MlpPolicy",
        vec,
        n_steps=args.n_steps,
        batch_size=batch_size,
        n_epochs=args.epochs,
        learning_rate=args.lr,
        seed=args.seed,
        device="cpu",
        verbose=0,
    )
    rollouts: list[dict[str, Any]] = []

    class RoleReturns(BaseCallback):
        """Episode returns by role (slot ``j`` is agent ``j % 3`` of world ``j // 3``), printed per rollout."""

        def __init__(self) -> None:
            super().__init__()
            self.returns: dict[str, list[float]] = {m: [] for m in MODULES}
            self.t = time.perf_counter()

        def _on_step(self) -> bool:
            for j, info in enumerate(self.locals["infos"]):
                if "episode" in info:
                    self.returns[slots[j]].append(float(info["episode"]["r"]))
            return True

        def _on_rollout_end(self) -> None:
            row: dict[str, Any] = {
                "rollout": len(rollouts) + 1,
                "timesteps": int(self.num_timesteps),
                "episodes": {m: len(v) for m, v in self.returns.items()},
                "role_episode_returns_mean": {m: _mean(v) for m, v in self.returns.items()},
                "seconds": round(time.perf_counter() - self.t, 3),
            }
            rollouts.append(row)
            r = row["role_episode_returns_mean"]
            print(
                f"timesteps {row['timesteps']}/{args.timesteps}: episodes {row['episodes']['subject']}, "
                f"mean episode return per role: patroller {_fmt(r['patroller'])} (each), "
                f"subject {_fmt(r['subject'])} ({row['seconds']:.1f} s)",
                flush=True,
            )
            self.returns = {m: [] for m in MODULES}
            self.t = time.perf_counter()

    print(
        f"sb3: PPO, one policy shared by {vec.num_envs // args.envs} agents x {args.envs} world{'s' * (args.envs > 1)} of {args.env}, "
        f"rollouts of {rollout} agent steps",
        flush=True,
    )
    model.learn(total_timesteps=args.timesteps, callback=RoleReturns())
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    model.save(out / "model.zip")
    settings = {
        "timesteps": args.timesteps,
        "envs": args.envs,
        "n_steps": args.n_steps,
        "batch_size": batch_size,
        "n_epochs": args.epochs,
        "learning_rate": args.lr,
    }
    wrappers = ["pad_observations_v0"]
    if not args.no_agent_indicator:
        wrappers.append("agent_indicator_v0(type_only=True)")
    wrappers += [
        "pettingzoo_env_to_vec_env_v1",
        f"concat_vec_envs_v1({args.envs}, base_class='stable_baselines3')",
        "VecMonitor",
    ]
    env_json = {
        "format": "mirl-marl-sb3/1",
        "env": args.env,
        "env_options": options,
        "wrappers": wrappers,
        "agent_indicator": not args.no_agent_indicator,
        "slot_roles": slots[: len(slots) // args.envs],
        "observation_space": {"shape": list(vec.observation_space.shape or ())},
        "action_space": {"n": int(getattr(vec.action_space, "n", 0))},
        "algorithm": "PPO",
        "seed": args.seed,
        "settings": settings,
        "versions": versions("stable-baselines3", "supersuit", "torch"),
    }
    write_json(out / "env.json", env_json)
    vec.close()
    return {
        "mode": "sb3",
        "algorithm": "PPO (stable-baselines3, parameter sharing through SuperSuit)",
        "env": args.env,
        "env_options": options,
        "seed": args.seed,
        "roles": list(MODULES),
        "policy_mapping": mapping,
        "settings": settings,
        "rollouts": rollouts,
        "seconds": round(time.perf_counter() - t0, 3),
        "versions": env_json["versions"],
    }


# --- the command line -------------------------------------------------------------------------------------


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {value}")
    return value


def _nonnegative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be 0 or more, got {value}")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return value


def _fraction(text: str) -> float:
    value = _positive_float(text)
    if value > 1:
        raise argparse.ArgumentTypeError(f"must be in (0, 1], got {text}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="train_marl.py",
        usage="%(prog)s {rllib,sb3} [options]   (-h for the options)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("mode", choices=("rllib", "sb3"), help="rllib: one module per role; sb3: one shared policy")
    parser.add_argument("--env", default=DEFAULT_ENV, help=f"a PettingZoo parallel id (default {DEFAULT_ENV})")
    parser.add_argument("--observability", type=_fraction, help="the subject's degree of observability (0, 1]")
    parser.add_argument("--max-steps", type=_positive_int, help="the episode limit (default: the config's, 400)")
    parser.add_argument("--seed", type=_nonnegative_int, default=0)
    parser.add_argument("--out", help="output directory (default runs/marl/MODE)")
    parser.add_argument("--lr", type=_positive_float, default=3e-4, help="learning rate (default 3e-4)")
    parser.add_argument("--epochs", type=_positive_int, default=10, help="epochs per batch (default 10)")
    rl = parser.add_argument_group("rllib")
    rl.add_argument("--iterations", type=_positive_int, default=5, help="training iterations (default 5)")
    rl.add_argument(
        "--batch-size",
        type=_positive_int,
        default=None,
        help="rllib: env steps per iteration (default 2000); sb3: minibatch (default 256)",
    )
    rl.add_argument("--minibatch-size", type=_positive_int, default=256, help="rllib: minibatch (default 256)")
    rl.add_argument(
        "--num-env-runners",
        type=_nonnegative_int,
        default=0,
        help="rllib: remote env runners (default 0: sample in the driver)",
    )
    sb = parser.add_argument_group("sb3")
    sb.add_argument("--timesteps", type=_positive_int, default=20_000, help="agent steps to train (default 20000)")
    sb.add_argument("--envs", type=_positive_int, default=4, help="worlds stepped side by side (default 4)")
    sb.add_argument("--n-steps", type=_positive_int, default=128, help="steps per slot per rollout (default 128)")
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
    if args.batch_size is None:
        args.batch_size = 2000 if args.mode == "rllib" else 256
    args.out = args.out or str(ROOT / "runs" / "marl" / args.mode)
    train: Callable[[argparse.Namespace], dict[str, Any]] = train_rllib if args.mode == "rllib" else train_sb3
    try:
        metrics = train(args)
    except UsageError as exc:
        parser.error(str(exc))
    path = Path(args.out) / "metrics.json"
    write_json(path, metrics)
    print(f"wrote {path} ({metrics['seconds']:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
