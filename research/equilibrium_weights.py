"""Do mIRL*+Interaction's equilibrium weights identify the true equilibrium? The paper's
distance weights beside the filter's evidence, with and without a seen interaction.

    .venv/bin/python research/equilibrium_weights.py [--config hallway-v2] [--seeds 8]
        [--observability 0.14 0.43 1.0] [--observe-steps 50 100 200] [--policies learned|true] [--json]

For each observability, observation time and seed, L watches from S (a ``PatrolWorld``
with L holding still), mIRL*+Interaction fits its model, and for its candidates and final
policies two sets of weights are compared:

* ``distance``, the paper's (Eq. 11 as mIRL*+Interaction computes them during its search):
  ``exp(-d_e)`` with ``d_e`` the L1 distance between projected and observed visitation
  per observation step;
* ``evidence`` (:func:`mirl_learn.learners.evidence.equilibrium_evidence`): the posterior from
  each candidate's particle-filter likelihood of the whole sighting record.

It prints, split by whether L saw an interaction (then the candidates are what it saw),
and otherwise by whether one really began in the window (the world knows; without one no
weighting can identify the profile), how often the true equilibrium gets the largest
weight, the mean weight it gets, and the weights' mean entropy (log 5 = 1.61 nats is
uniform over Table 1's five). ``--policies true`` scores the evidence with the
patrollers' true policies instead of the fit's: what the evidence could do with a
perfect learner.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from mirl_env.constants import Action
from mirl_env.world import PatrolWorld, WorldModel, resolve_config, world_model
from mirl_learn.cli.types import nonneg_int, observability, positive_int
from mirl_learn.learners.evidence import equilibrium_evidence, evidence_weights
from mirl_learn.learners.mirl import mirl_interaction
from mirl_learn.learners.observations import Observations, from_sightings


def watch(model: WorldModel, observability: float, steps: int, seed: int) -> tuple[Observations, int]:
    """What L sees from S in ``steps`` steps, and how many interactions really began."""
    world = PatrolWorld(model, observability=observability)
    world.reset(np.random.default_rng(seed))
    seen = np.full((len(model.agents), steps + 1), -1, dtype=np.int64)
    began = 0
    for t in range(steps + 1):
        if t:
            began += sum(i.step == 0 for i in world.step(None, int(Action.STOP)).interactions)
        seen[:, t] = [p if s else -1 for p, s in zip(world.patrollers, world.seen_now, strict=True)]
    return from_sightings(model, seen, model.visible(observability)), began


def entropy(w: np.ndarray) -> float:
    w = w[w > 0]
    return float(-(w * np.log(w)).sum())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", default="hallway-v2")
    parser.add_argument("--seeds", type=positive_int, default=8)
    parser.add_argument("--first-seed", type=nonneg_int, default=0)
    parser.add_argument("--observability", type=observability, nargs="+", default=[0.14, 0.43, 1.0])
    parser.add_argument("--observe-steps", type=positive_int, nargs="+", default=[50, 100, 200])
    parser.add_argument(
        "--policies",
        choices=["learned", "true"],
        default="learned",
        help="score the evidence with the fit's policies (default) or with the true ones",
    )
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    model = world_model(resolve_config(None, args.config))
    truth = tuple(model.config.interaction.equilibrium)
    rows = []
    for f in args.observability:
        for steps in args.observe_steps:
            for seed in range(args.first_seed, args.first_seed + args.seeds):
                obs, began = watch(model, f, steps, seed)
                learned = mirl_interaction(model, obs)
                cands = [tuple(c) for c in learned.equilibria]
                if truth not in cands:
                    continue
                k = cands.index(truth)
                dist = np.asarray(learned.equilibrium_weights)
                policies = learned.policies if args.policies == "learned" else model.true_policy
                evid = evidence_weights(equilibrium_evidence(model, obs, policies, cands))
                rows.append(
                    {
                        "observability": f,
                        "observe_steps": steps,
                        "seed": seed,
                        "seen_interaction": bool(obs.interactions),
                        "interactions": began,
                        "candidates": len(cands),
                        "distance": {
                            "named": bool(dist.argmax() == k),
                            "weight": float(dist[k]),
                            "entropy": entropy(dist),
                        },
                        "evidence": {
                            "named": bool(evid.argmax() == k),
                            "weight": float(evid[k]),
                            "entropy": entropy(evid),
                        },
                    }
                )
    if args.json:
        print(json.dumps({"args": vars(args), "rows": rows}))
        return 0
    print(f"{args.config}: the true equilibrium {'/'.join(truth)} among mIRL*+Interaction's candidates")
    print(
        f"{'interaction seen':16s} {'fits':>4s} {'weights':9s} {'true named':>10s} {'its weight':>10s} {'entropy':>8s}"
    )
    groups = {
        "seen": [r for r in rows if r["seen_interaction"]],
        "unseen, >= 1 began": [r for r in rows if not r["seen_interaction"] and r["interactions"]],
        "none began": [r for r in rows if not r["seen_interaction"] and not r["interactions"]],
    }
    for label, sub in groups.items():
        for kind in ("distance", "evidence"):
            if not sub:
                continue
            named = np.mean([r[kind]["named"] for r in sub])
            weight = np.mean([r[kind]["weight"] for r in sub])
            ent = np.mean([r[kind]["entropy"] for r in sub])
            print(f"{label:18s} {len(sub):4d} {kind:9s} {named:10.3f} {weight:10.3f} {ent:8.2f}")
    for f in args.observability:
        for steps in args.observe_steps:
            sub = [
                r for r in rows if r["observability"] == f and r["observe_steps"] == steps and not r["seen_interaction"]
            ]
            if sub:
                d = np.mean([r["distance"]["named"] for r in sub])
                e = np.mean([r["evidence"]["named"] for r in sub])
                print(
                    f"  unseen, observability {f}, {steps} steps: {len(sub)} fits, named by distance {d:.2f}, by evidence {e:.2f}"
                )
    return 0


if __name__ == "__main__":
    sys.exit(main())
