"""RLlib mode: PPO on RLlib's new API stack, one module per role (runs in ``.venv-marl/``: ``ray[rllib]``
pins another gymnasium than mirl's venv; ``python3 scripts/side_venv.py marl`` builds it)."""

from __future__ import annotations

import importlib.metadata as md
import time
from pathlib import Path
from typing import Any

from mirl_learn.bridges.marl.common import MODULES, finite, fmt_return, make_parallel, rllib_gymnasium, roles, versions
from mirl_learn.errors import MissingDependencyError

__all__ = ["VENV_HINT", "train_rllib"]

#: How to run this mode where its gymnasium is.
VENV_HINT = "python3 scripts/side_venv.py marl, then .venv-marl/bin/python scripts/train_marl.py rllib ..."


def train_rllib(
    env_id: str,
    options: dict[str, Any],
    out: str | Path,
    *,
    seed: int = 0,
    iterations: int = 5,
    batch_size: int = 2000,
    minibatch_size: int = 256,
    epochs: int = 10,
    lr: float = 3e-4,
    num_env_runners: int = 0,
) -> dict[str, Any]:
    """Train PPO with a module per role on ``env_id`` for ``iterations``; each iteration's mean
    episode return per module is printed, RLlib's checkpoint saved to ``out/checkpoint``.
    Returns the metrics. MissingDependencyError in a python whose gymnasium ray[rllib] does not
    take, or without ray[rllib]."""
    pinned, have = rllib_gymnasium(), versions()["gymnasium"]
    if pinned is not None and pinned != have:
        raise MissingDependencyError(
            f"ray[rllib] {md.version('ray')} needs gymnasium=={pinned}, this python has {have}; "
            f"run rllib mode in its own venv: {VENV_HINT}"
        )
    try:
        import ray
        from ray.rllib.algorithms.ppo import PPOConfig
        from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
        from ray.rllib.core.rl_module.rl_module import RLModuleSpec
        from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv
        from ray.tune.registry import register_env
    except ImportError as exc:
        raise MissingDependencyError(
            f"rllib mode needs ray[rllib] ({exc}); run it in its own venv: {VENV_HINT}"
        ) from None

    probe = make_parallel(env_id, options)  # fails here, on one line, on a bad id or option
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
        .environment("mirl_patrol", env_config={"id": env_id, "options": options})
        .framework("torch")
        .multi_agent(policies=list(MODULES), policy_mapping_fn=policy_mapping_fn)
        .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs={m: RLModuleSpec() for m in MODULES}))
        .env_runners(num_env_runners=num_env_runners, num_envs_per_env_runner=1)
        .learners(num_learners=0)
        .training(
            train_batch_size_per_learner=batch_size,
            minibatch_size=min(minibatch_size, batch_size),
            num_epochs=epochs,
            lr=lr,
        )
        .debugging(seed=seed, log_level="ERROR")
    )
    t0 = time.perf_counter()
    ray.init(num_cpus=max(1, num_env_runners + 1), include_dashboard=False)
    algo = config.build_algo()
    print(f"rllib: PPO on {env_id}, modules {mapping} (built in {time.perf_counter() - t0:.1f} s)", flush=True)
    done: list[dict[str, Any]] = []
    try:
        for i in range(1, iterations + 1):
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
                "module_episode_returns_mean": {m: finite(module_returns.get(m)) for m in MODULES},
                "agent_episode_returns_mean": {
                    a: finite(runners.get("agent_episode_returns_mean", {}).get(a)) for a in mapping
                },
                "episode_return_mean": finite(runners.get("episode_return_mean")),
                "seconds": round(time.perf_counter() - t, 3),
            }
            done.append(row)
            r = row["module_episode_returns_mean"]
            print(
                f"iteration {i}/{iterations}: env steps {row['env_steps']}, episodes {row['episodes']}, "
                f"mean episode return per module: patroller {fmt_return(r['patroller'])} (both patrollers), "
                f"subject {fmt_return(r['subject'])} ({row['seconds']:.1f} s)",
                flush=True,
            )
        checkpoint = Path(out).resolve() / "checkpoint"
        algo.save_to_path(str(checkpoint))  # RLModule.from_checkpoint(checkpoint / MODULE_PATH / m): module m
        print(f"saved {checkpoint}", flush=True)
    finally:
        algo.stop()
        ray.shutdown()
    return {
        "mode": "rllib",
        "algorithm": "PPO (RLlib new API stack)",
        "env": env_id,
        "env_options": options,
        "seed": seed,
        "modules": list(MODULES),
        "policy_mapping": mapping,
        "settings": {
            "iterations": iterations,
            "train_batch_size_per_learner": batch_size,
            "minibatch_size": min(minibatch_size, batch_size),
            "num_epochs": epochs,
            "lr": lr,
            "num_env_runners": num_env_runners,
        },
        "iterations": done,
        "checkpoint": str(checkpoint),
        "seconds": round(time.perf_counter() - t0, 3),
        "versions": versions("ray", "torch"),
    }
