"""Steps per second of mirl's envs beside FrozenLake-v1 and MiniGrid-Empty-8x8-v0, in one run.

    .venv/bin/python scripts/bench_env.py [--steps 50000] [--repeats 3] [--vector-envs 1024]
                                          [--vector-steps 2000] [--json]

Every single env is built with ``gymnasium.make`` (so with Gymnasium's default wrappers) and
driven by uniformly random actions drawn beforehand from a seeded numpy Generator; episodes
are reset when they end. The native vector env (``gymnasium.make_vec(...,
vectorization_mode="vector_entry_point")``) runs ``--vector-envs`` sub-envs for
``--vector-steps`` steps of uniformly random actions (all valid), autoresetting as it does;
its rate is num_envs * steps / seconds. The best of ``--repeats`` runs is reported. Targets:
the subject env at least 3x MiniGrid-Empty-8x8 and at least 0.3x FrozenLake-v1, the parallel
env at least 20,000 steps per second on the hallway; the vector env at 1,024 envs at least
10x FrozenLake-v1's single-env steps per second.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings

import gymnasium as gym
import numpy as np

import mirl_env
from mirl_learn.cli.types import positive_int


def gym_steps_per_second(env_id: str, steps: int, seed: int = 0) -> float:
    env = gym.make(env_id)
    n_actions = int(env.action_space.n)
    actions = np.random.default_rng(seed).integers(0, n_actions, size=steps).tolist()
    env.reset(seed=seed)
    step = env.step
    t0 = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = step(a)
        if terminated or truncated:
            env.reset()
    elapsed = time.perf_counter() - t0
    env.close()
    return steps / elapsed


def parallel_steps_per_second(map_name: str, steps: int, seed: int = 0) -> float:
    env = mirl_env.parallel_env(map=map_name)
    agents = list(env.possible_agents)
    draws = np.random.default_rng(seed).integers(0, 5, size=(steps, len(agents))).tolist()
    actions = [dict(zip(agents, row, strict=True)) for row in draws]
    env.reset(seed=seed)
    t0 = time.perf_counter()
    for a in actions:
        env.step(a)
        if not env.agents:
            env.reset()
    return steps / (time.perf_counter() - t0)


def vector_steps_per_second(env_id: str, num_envs: int, steps: int, seed: int = 0) -> float:
    env = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point")
    actions = np.random.default_rng(seed).integers(0, int(env.single_action_space.n), size=(steps, num_envs))
    env.reset(seed=seed)
    step = env.step
    t0 = time.perf_counter()
    for a in actions:
        step(a)
    elapsed = time.perf_counter() - t0
    env.close()
    return num_envs * steps / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=positive_int, default=50_000)
    parser.add_argument("--repeats", type=positive_int, default=3)
    parser.add_argument("--vector-envs", type=positive_int, default=1024)
    parser.add_argument("--vector-steps", type=positive_int, default=2000)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    warnings.filterwarnings("ignore")
    try:
        import minigrid  # noqa: F401  (registers MiniGrid ids)

        peers = ["FrozenLake-v1", "MiniGrid-Empty-8x8-v0"]
    except ImportError:
        print("minigrid is not installed (pip install 'mirl[bench]'); comparing with FrozenLake only")
        peers = ["FrozenLake-v1"]
    ours = ["mirl/Penetrate-Hallway-v0", "mirl/Penetrate-Office-v0"]
    rates: dict[str, float] = {}
    for env_id in [*peers, *ours]:
        rates[env_id] = max(gym_steps_per_second(env_id, args.steps, seed=r) for r in range(args.repeats))
    for m in ("hallway-v0", "office-v0"):
        rates[f"parallel:{m}"] = max(parallel_steps_per_second(m, args.steps, seed=r) for r in range(args.repeats))
    vectors = []
    for env_id in ours:
        key = f"vector:{env_id}@{args.vector_envs}"
        rates[key] = max(
            vector_steps_per_second(env_id, args.vector_envs, args.vector_steps, seed=r) for r in range(args.repeats)
        )
        vectors.append(key)
    ratios = {}
    for env_id in ours:
        for peer in peers:
            ratios[f"{env_id} / {peer}"] = rates[env_id] / rates[peer]
    for key in vectors:
        ratios[f"{key} / FrozenLake-v1"] = rates[key] / rates["FrozenLake-v1"]
    if args.json:
        print(json.dumps({"steps_per_second": rates, "ratios": ratios}))
        return
    print(f"{'env':45s} {'steps/s':>12s}")
    for k, v in rates.items():
        print(f"{k:45s} {v:12,.0f}")
    print()
    for k, v in ratios.items():
        print(f"{k:65s} {v:6.2f}x")
    print(
        "\ntargets: subject env >= 3x MiniGrid-Empty-8x8 and >= 0.3x FrozenLake-v1; parallel hallway >= 20,000 steps/s;"
        f"\n         vector env at {args.vector_envs:,} envs >= 10x FrozenLake-v1"
    )


if __name__ == "__main__":
    main()
