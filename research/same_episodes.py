"""Run a method on another config over the very episodes of a sweep, and compare (McNemar).

    .venv/bin/python research/same_episodes.py runs/v2-misspecified-estimated --method known-policy \
        --config hallway-v2 [--workers 2]

A trial's episode is fixed by its seed and the world; two configs that differ only in what L
is told (``patrollers.model``, say) have the same world, so their trials on the same seed
meet the same patrollers and the same noise. This runs ``--method`` on ``--config`` at each
of the sweep's (observability, observe_steps, seed) for that method's rows, and prints both
success counts and the exact McNemar test on the pairs. It refuses configs whose worlds
differ (execution noise, map, rewards, interactions).
"""

from __future__ import annotations

import argparse
import sys
from concurrent.futures import ProcessPoolExecutor

from mirl_env.world import resolve_config, world_model
from mirl_learn.cli.types import workers
from mirl_learn.experiments.results import read_results
from mirl_learn.statistics import mcnemar_p
from mirl_learn.subject.trial import run_trial


def _one(job: tuple[str, str, float | None, int, int]) -> tuple[int, int]:
    config, method, obs, steps, seed = job
    r = run_trial(config, method, observability=obs, observe_steps=steps, seed=seed)
    return seed, int(r.success)


def _world(config: str) -> str:
    """The parts of a config that make its world (everything but L's model of it and the name)."""
    cfg = resolve_config(None, config)
    dump = cfg.model_dump(mode="json", exclude={"name"})
    dump["patrollers"].pop("model", None)
    model = world_model(cfg)
    return repr(dump) + repr(model.execution_noise.tolist())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("sweep", help="a sweep's results directory")
    parser.add_argument("--method", required=True)
    parser.add_argument("--config", required=True, help="the config to run the episodes on")
    parser.add_argument("--workers", type=workers, default=2)
    args = parser.parse_args()
    rows = [r for r in read_results(args.sweep) if r["method"] == args.method and not r.get("error")]
    if not rows:
        print(f"same_episodes: no {args.method} rows in {args.sweep}", file=sys.stderr)
        return 2
    configs = {r["config"] for r in rows}
    if any(_world(c) != _world(args.config) for c in configs):
        print(f"same_episodes: {args.config} is another world than {sorted(configs)}", file=sys.stderr)
        return 2
    jobs = [
        (
            args.config,
            args.method,
            None if r["observability"] == "" else float(r["observability"]),
            int(r["observe_steps"]),
            int(r["seed"]),
        )
        for r in rows
    ]
    swept = {int(r["seed"]): int(r["success"]) for r in rows}
    with ProcessPoolExecutor(max(1, args.workers)) as pool:
        here = dict(pool.map(_one, jobs))
    only_sweep = sum(swept[s] and not here[s] for s in swept)
    only_here = sum(here[s] and not swept[s] for s in swept)
    p = mcnemar_p(only_sweep, only_here)
    print(f"{args.method} on the {len(swept)} episodes of {args.sweep}:")
    print(f"  as swept ({', '.join(sorted(configs))}): {sum(swept.values())} successes")
    print(f"  on {args.config}: {sum(here.values())} successes")
    print(f"  only as swept {only_sweep}, only on {args.config} {only_here}, McNemar p = {p:.2g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
