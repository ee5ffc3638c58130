"""Why mIRL*'s search makes its MaxEnt start worse: the objective against the truth, fit by fit.

    .venv/bin/python research/diagnose_objective.py [--config hallway-v2] [--seeds 6] [--first-seed 0]
        [--observability 0.14 0.43 1.0] [--observe-steps 100] [--json]

For each observability and seed, L watches from S for ``--observe-steps`` steps (a
``PatrolWorld`` with L holding still) and, for each patroller, mIRL*'s objective
(:class:`mirl_learn.learners.mirl.StarObjective`, the paper's Lagrangian-gradient norm with the
noise and scale corrections) is evaluated

* at the MaxEnt start (the weights mIRL* starts from),
* along Nelder-Mead's search from there (every point it evaluates), and
* at the true weights,

beside the agreement of each point's greedy policy with the true policy over the poses,
and the same for the fix: the global search (a quasi-random screen, then the kept-best
search) and its end checked against the start by the sightings' log-likelihood
(:class:`mirl_learn.learners.em.SightingCheck`, shown as ``loglik``: higher is better).
It prints, per fit: the objective and agreement at the start, at the search's end and at
the truth, and the Spearman rank correlation between objective and agreement over the
points the search evaluated (negative: a lower objective means a better policy, as it
should). The summary counts the fits in which the search lowered the objective but also
the agreement, and those in which the truth scores *worse* than the start (an objective
that ranks the truth below a worse fit cannot be fixed by a better optimiser).
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np
from scipy import stats

from mirl_env.world import WorldModel, resolve_config, world_model
from mirl_learn.cli.types import nonneg_int, observability, positive_int
from mirl_learn.learners.chains import SightingCheck
from mirl_learn.learners.maxent import maxent_irl
from mirl_learn.learners.metrics import policy_agreement
from mirl_learn.learners.mirl import StarObjective, search_weights
from mirl_learn.learners.observations import Observations, watch_from_start


def diagnose(model: WorldModel, obs: Observations, n: int, max_evaluations: int) -> dict | None:
    f = StarObjective(model, obs, n)
    p = f.patroller
    if p.first is None or len(p.pairs) < 2:
        return None
    truth = model.true_policy[n]
    start = maxent_irl(p.mdp, model.phi, p.pairs).weights
    points: list[tuple[float, float]] = []

    def traced(x: np.ndarray) -> float:
        value, _, _, pi = f.terms(x)
        points.append((value, policy_agreement(pi, truth)))
        return value

    f0, _, _, pi0 = f.terms(start)
    x1, _, _ = search_weights(traced, start, max_evaluations=max_evaluations, search="paper")
    f1, _, _, pi1 = f.terms(x1)
    x2, _, _ = search_weights(f, start, max_evaluations=max_evaluations, search="best")
    f2, _, _, pi2 = f.terms(x2)
    ft, z5t, z8t, pit = f.terms(np.asarray(model.true_weights[n]))
    x3, _, _ = search_weights(f, start, max_evaluations=max_evaluations, search="global", seed=n)
    f3, _, _, pi3 = f.terms(x3)
    check = SightingCheck(model, obs)
    ll0, ll3, llt = (check.log_likelihood(n, q) for q in (pi0, pi3, pit))
    pi4, f4 = (pi3, f3) if ll3 > ll0 else (pi0, f0)
    values = np.array(points)
    rho = (
        float(stats.spearmanr(values[:, 0], values[:, 1]).statistic)
        if len(np.unique(values[:, 1])) > 1
        else float("nan")
    )
    return {
        "patroller": model.agents[n],
        "pairs": len(p.pairs),
        "start": {"objective": f0, "agreement": policy_agreement(pi0, truth)},
        "end": {"objective": f1, "agreement": policy_agreement(pi1, truth)},
        "best": {"objective": f2, "agreement": policy_agreement(pi2, truth)},
        "global": {"objective": f3, "agreement": policy_agreement(pi3, truth), "loglik": ll3},
        "checked": {"objective": f4, "agreement": policy_agreement(pi4, truth), "loglik": max(ll3, ll0)},
        "start_loglik": ll0,
        "truth": {
            "loglik": llt,
            "objective": ft,
            "agreement": policy_agreement(pit, truth),
            "z5": z5t,
            "z8_norm": float(np.linalg.norm(z8t)),
        },
        "spearman_objective_agreement": rho,
        "evaluations": len(points),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", default="hallway-v2")
    parser.add_argument("--seeds", type=positive_int, default=6)
    parser.add_argument(
        "--first-seed", type=nonneg_int, default=0, help="episode seeds first-seed .. first-seed + seeds - 1"
    )
    parser.add_argument("--observability", type=observability, nargs="+", default=[0.14, 0.43, 1.0])
    parser.add_argument("--observe-steps", type=positive_int, default=100)
    parser.add_argument("--max-evaluations", type=positive_int, default=150)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    model = world_model(resolve_config(None, args.config))
    rows = []
    for f in args.observability:
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            obs = watch_from_start(model, f, args.observe_steps, seed)
            for n in range(len(model.agents)):
                d = diagnose(model, obs, n, args.max_evaluations)
                if d is not None:
                    rows.append({"observability": f, "seed": seed, **d})
    if args.json:
        print(json.dumps({"args": vars(args), "rows": rows}))
        return 0
    print(f"{args.config}: mIRL*'s objective f (lower is better by its own measure) / agreement with the true policy")
    print(
        f"{'obs':>5s} {'seed':>4s} {'patroller':12s} {'pairs':>5s}  {'MaxEnt start':>15s}  {'paper search':>15s}"
        f"  {'kept-best':>15s}  {'global':>15s}  {'true weights':>15s} {'rho':>6s}"
        f"  {'loglik: start':>13s} {'global':>7s} {'truth':>7s} {'checked':>7s}"
    )
    for r in rows:
        cells = "  ".join(
            f"{r[k]['objective']:7.2f} / {r[k]['agreement']:.3f}" for k in ("start", "end", "best", "global", "truth")
        )
        cells += (
            f" {r['spearman_objective_agreement']:6.2f}  {r['start_loglik']:13.1f} {r['global']['loglik']:7.1f}"
            f" {r['truth']['loglik']:7.1f} {r['checked']['agreement']:7.3f}"
        )
        print(f"{r['observability']:5.2f} {r['seed']:4d} {r['patroller']:12s} {r['pairs']:5d}  {cells}")
    n = len(rows)

    def agr(key: str) -> float:
        return float(np.mean([r[key]["agreement"] for r in rows]))

    def count(key: str, sign: int) -> int:
        return sum(np.sign(r[key]["agreement"] - r["start"]["agreement"]) == sign for r in rows)

    lowered_but_worse = sum(
        r["end"]["objective"] < r["start"]["objective"] and r["end"]["agreement"] < r["start"]["agreement"]
        for r in rows
    )
    truth_better = sum(r["truth"]["objective"] < r["start"]["objective"] for r in rows)
    rhos = [x for r in rows if (x := r["spearman_objective_agreement"]) == x]
    print(
        f"\n{n} fits; mean agreement: MaxEnt start {agr('start'):.3f}, paper search {agr('end'):.3f}, kept-best {agr('best'):.3f}"
    )
    print(
        f"paper search: agreement below its start in {count('end', -1)}, above in {count('end', 1)}; "
        f"objective lowered while agreement fell in {lowered_but_worse}"
    )
    print(f"kept-best search: agreement below its start in {count('best', -1)}, above in {count('best', 1)}")
    print(
        f"global search: mean agreement {agr('global'):.3f}, below its start in {count('global', -1)}, above in "
        f"{count('global', 1)}; checked by the sightings: {agr('checked'):.3f}, below in {count('checked', -1)}, "
        f"above in {count('checked', 1)}"
    )
    truth_likelier = sum(r["truth"]["loglik"] > r["start_loglik"] for r in rows)
    print(f"the true policy explains the sightings better than the MaxEnt start's in {truth_likelier} of {n}")
    print(f"the true weights score better (lower f) than the MaxEnt start in {truth_better} of {n}")
    if rhos:
        print(
            f"Spearman rho (objective, agreement) over the paper search's points: median {np.median(rhos):.2f} over {len(rhos)} fits"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
