"""How cyclic are the patrols? Reversals away from the route's turning points, and lap times.

    .venv/bin/python research/patrol_stats.py [--configs hallway-v0 hallway-v1 office-v0 office-v1]
                                             [--episodes 20] [--steps 2000] [--seed 0]

Each patroller follows its true policy in the world (interactions included; L holds still
out of sight of the question). The *turning points* are the cells where the true policy,
run without noise, turns around on its cycle. A *reversal* is a move whose direction is
opposite to the patroller's previous move; one that starts away from every turning point
is a deviation from the cyclic patrol. A *lap* is the time between two arrivals of a
patroller at the same turning point with another turning point reached in between (an
interaction's sidestep past a turning point and back is no lap). Printed per config: reversals away from the turning
points per lap, the mean lap time and its coefficient of variation (std / mean).
"""

from __future__ import annotations

import argparse

import numpy as np

from mirl_env import PatrolWorld, load_config, world_model
from mirl_env.constants import HEADING_DELTA, Action
from mirl_env.world import WorldModel
from mirl_learn.cli.types import nonneg_int, positive_int


def turning_cells(model: WorldModel) -> set[int]:
    """Patroller cells where some noiseless cycle of the true policies turns around."""
    nxt, cells = model.patroller.next_pose, model.patroller.pose_cell
    out: set[int] = set()
    for pi in model.true_policy:
        for start in model.patrol_start_poses.tolist():
            seen: dict[int, int] = {}
            path: list[int] = []
            pose = int(start)
            while pose not in seen:
                seen[pose] = len(path)
                path.append(pose)
                pose = int(nxt[pose, pi[pose]])
            out |= {int(cells[p]) for p in path[seen[pose] :] if pi[p] == Action.TURN_AROUND}
    return out


def stats(name: str, *, episodes: int, steps: int, seed: int) -> dict[str, float]:
    model = world_model(load_config(name).with_overrides(max_steps=steps))
    turns = turning_cells(model)
    cells, rc = model.patroller.pose_cell, model.patroller.pose_rc
    reversals_away = 0
    laps: list[int] = []
    for ep in range(episodes):
        world = PatrolWorld(model)
        world.reset(np.random.default_rng([seed, ep]))
        n = world.n
        last_dir: list[tuple[int, int] | None] = [None] * n
        last_arrival: dict[tuple[int, int], int] = {}
        rounded: dict[tuple[int, int], bool] = {}  # reached another turning point since?
        at_turn = [int(cells[p]) in turns for p in world.patrollers]
        for t in range(steps):
            before = list(world.patrollers)
            world.step(None, int(Action.STOP))
            for i, (p, q) in enumerate(zip(before, world.patrollers, strict=True)):
                if cells[p] != cells[q]:  # a move: its direction is the heading it moved along
                    d = HEADING_DELTA[int(rc[q, 2])]
                    prev = last_dir[i]
                    if prev is not None and d == (-prev[0], -prev[1]) and int(cells[p]) not in turns:
                        reversals_away += 1
                    last_dir[i] = d
                now = int(cells[q]) in turns
                if now and not at_turn[i]:  # an arrival at a turning point
                    key = (i, int(cells[q]))
                    if key in last_arrival and rounded[key]:
                        laps.append(t + 1 - last_arrival[key])
                    last_arrival[key] = t + 1
                    rounded[key] = False
                    for other in turns - {int(cells[q])}:
                        rounded[(i, other)] = True
                at_turn[i] = now
    lap = np.array(laps, dtype=float)
    return {
        "laps": len(laps),
        "reversals_per_lap": reversals_away / max(len(laps), 1),
        "lap_mean": float(lap.mean()) if len(lap) else float("nan"),
        "lap_cv": float(lap.std() / lap.mean()) if len(lap) else float("nan"),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--configs", nargs="+", default=["hallway-v0", "hallway-v1", "office-v0", "office-v1"])
    parser.add_argument("--episodes", type=positive_int, default=20)
    parser.add_argument("--steps", type=positive_int, default=2000)
    parser.add_argument("--seed", type=nonneg_int, default=0)
    args = parser.parse_args()
    print(f"{'config':<26}{'laps':>8}{'reversals away / lap':>22}{'lap mean':>10}{'lap CV':>8}")
    for name in args.configs:
        s = stats(name, episodes=args.episodes, steps=args.steps, seed=args.seed)
        print(f"{name:<26}{s['laps']:>8}{s['reversals_per_lap']:>22.2f}{s['lap_mean']:>10.1f}{s['lap_cv']:>8.3f}")


if __name__ == "__main__":
    main()
