"""sb3 mode: parameter sharing with SuperSuit and stable-baselines3, one PPO policy for all three agents
(runs in mirl's dev venv: supersuit is in the dev extra)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from mirl_learn.bridges.marl.common import MODULES, fmt_return, make_parallel, mean, roles, versions, write_json
from mirl_learn.errors import MissingDependencyError, UsageError

__all__ = ["sb3_vec_env", "train_sb3"]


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


def train_sb3(
    env_id: str,
    options: dict[str, Any],
    out: str | Path,
    *,
    seed: int = 0,
    timesteps: int = 20_000,
    envs: int = 4,
    n_steps: int = 128,
    batch_size: int = 256,
    epochs: int = 10,
    lr: float = 3e-4,
    agent_indicator: bool = True,
) -> dict[str, Any]:
    """Train one PPO policy shared by all agents of ``envs`` worlds of ``env_id`` for ``timesteps``
    agent steps; writes ``out/model.zip`` and ``out/env.json``, prints each rollout's mean episode
    return per role. Returns the metrics. MissingDependencyError without stable-baselines3 and
    supersuit."""
    make_parallel(env_id, options).close()  # a bad id or option fails here, before the slow imports
    try:
        import supersuit  # noqa: F401
        import torch
        from stable_baselines3 import PPO
        from stable_baselines3.common.callbacks import BaseCallback
        from stable_baselines3.common.vec_env import VecMonitor
    except ImportError as exc:
        raise MissingDependencyError(
            f'sb3 mode needs stable-baselines3 and supersuit ({exc}): pip install "mirl[marl]" (both are in the dev venv)'
        ) from None

    t0 = time.perf_counter()
    torch.set_num_threads(1)  # one thread: the same floats run to run, and small nets are no faster on more
    vec, slots, mapping = sb3_vec_env(env_id, options, envs, agent_indicator)
    vec = VecMonitor(vec)
    rollout = n_steps * vec.num_envs
    batch_size = max(d for d in range(1, min(batch_size, rollout) + 1) if rollout % d == 0)  # divides it
    model = PPO(
        "MlpPolicy",
        vec,
        n_steps=n_steps,
        batch_size=batch_size,
        n_epochs=epochs,
        learning_rate=lr,
        seed=seed,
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
                "role_episode_returns_mean": {m: mean(v) for m, v in self.returns.items()},
                "seconds": round(time.perf_counter() - self.t, 3),
            }
            rollouts.append(row)
            r = row["role_episode_returns_mean"]
            print(
                f"timesteps {row['timesteps']}/{timesteps}: episodes {row['episodes']['subject']}, "
                f"mean episode return per role: patroller {fmt_return(r['patroller'])} (each), "
                f"subject {fmt_return(r['subject'])} ({row['seconds']:.1f} s)",
                flush=True,
            )
            self.returns = {m: [] for m in MODULES}
            self.t = time.perf_counter()

    print(
        f"sb3: PPO, one policy shared by {vec.num_envs // envs} agents x {envs} world{'s' * (envs > 1)} of {env_id}, "
        f"rollouts of {rollout} agent steps",
        flush=True,
    )
    model.learn(total_timesteps=timesteps, callback=RoleReturns())
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    model.save(out / "model.zip")
    settings = {
        "timesteps": timesteps,
        "envs": envs,
        "n_steps": n_steps,
        "batch_size": batch_size,
        "n_epochs": epochs,
        "learning_rate": lr,
    }
    wrappers = ["pad_observations_v0"]
    if agent_indicator:
        wrappers.append("agent_indicator_v0(type_only=True)")
    wrappers += [
        "pettingzoo_env_to_vec_env_v1",
        f"concat_vec_envs_v1({envs}, base_class='stable_baselines3')",
        "VecMonitor",
    ]
    env_json = {
        "format": "mirl-marl-sb3/1",
        "env": env_id,
        "env_options": options,
        "wrappers": wrappers,
        "agent_indicator": agent_indicator,
        "slot_roles": slots[: len(slots) // envs],
        "observation_space": {"shape": list(vec.observation_space.shape or ())},
        "action_space": {"n": int(getattr(vec.action_space, "n", 0))},
        "algorithm": "PPO",
        "seed": seed,
        "settings": settings,
        "versions": versions("stable-baselines3", "supersuit", "torch"),
    }
    write_json(out / "env.json", env_json)
    vec.close()
    return {
        "mode": "sb3",
        "algorithm": "PPO (stable-baselines3, parameter sharing through SuperSuit)",
        "env": env_id,
        "env_options": options,
        "seed": seed,
        "roles": list(MODULES),
        "policy_mapping": mapping,
        "settings": settings,
        "rollouts": rollouts,
        "seconds": round(time.perf_counter() - t0, 3),
        "versions": env_json["versions"],
    }
