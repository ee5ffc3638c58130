"""Timing of the learner core against the imitation library, on the same MDPs, in one run.

    .venv/bin/python scripts/bench_learn.py [--repeats 3] [--horizon 100] [--json]

For the hallway and office patroller MDPs and generated office floors of growing size
(up to about 10^5 states) it times, as the median of ``--repeats`` runs after one warm-up:

* finite-horizon soft value iteration plus state visitation (``--horizon`` steps), ours
  (sparse) and imitation's ``mce_partition_fh`` plus ``mce_occupancy_measures`` (dense),
  the latter through ``../shared/tools/anchor-imitation`` on the MDP saved with
  ``TabularMDP.save_npz``;
* discounted value iteration (gamma 0.95, tolerance 1e-8);
* one MaxEnt IRL fit on 2,000 steps of a patroller's true behaviour (up to
  ``--irl-max-states`` states).

Targets (issue 3): soft VI + visitation at least 20x faster than imitation at about 800
states, at least 50x at about 3,000, and 10^5 states in under 2 s.
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

import mirl_env
from mirl_env.maps import office_floor
from mirl_env.rollout import demonstrations
from mirl_env.world import world_model
from mirl_learn.maxent import maxent_irl
from mirl_learn.mdp import TabularMDP, patroller_mdp
from mirl_learn.solvers import soft_value_iteration, state_visitation, value_iteration

ROOT = Path(__file__).resolve().parent.parent
FLOORS = [(18, 18), (35, 35), (60, 60), (100, 100), (160, 160), (210, 210)]


def floor_config(width: int, height: int, directory: Path) -> mirl_env.EnvConfig:
    """An env config on a generated office floor: move, avoid rooms, no turning around."""
    grid = office_floor(width, height, seed=0)
    path = directory / f"floor-{width}x{height}.txt"
    path.write_text(str(grid) + "\n")
    weights = {"moved": 1.0, "turn_around@other": -1.0, "enter_room": -1.0, "in_room": -1.0, "leave_room": 0.0}
    return mirl_env.EnvConfig.from_dict(
        {
            "name": path.stem,
            "map": str(path),
            "patrollers": {
                "features": list(weights),
                "agents": {"patroller_0": {"weights": weights}, "patroller_1": {"weights": weights}},
            },
        }
    )


def median_time(fn, repeats: int) -> float:
    fn()  # warm-up: first touch of fresh memory is slow in a new process
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def imitation_ms(mdp: TabularMDP, anchor: Path | None, repeats: int) -> tuple[float | None, str]:
    S, A = mdp.n_states, mdp.n_actions
    dense_gib = S * A * S * 8 / 2**30
    if anchor is None:
        return None, "anchor tool not found"
    if dense_gib > 4:
        return None, f"dense T needs {dense_gib:.0f} GiB"
    with tempfile.TemporaryDirectory() as tmp:
        path = mdp.save_npz(Path(tmp) / "mdp.npz")
        out = subprocess.run(
            [str(anchor), str(path), "--repeats", str(repeats)], capture_output=True, text=True, check=False
        )
    if out.returncode != 0:
        return None, f"anchor failed: {out.stderr.strip()[-200:]}"
    result = json.loads(out.stdout.strip().splitlines()[-1])
    return result["soft_vi_ms"] + result["occupancy_ms"], ""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--horizon", type=int, default=100)
    parser.add_argument("--irl-max-states", type=int, default=120_000)
    parser.add_argument("--anchor", default=str(ROOT.parent / "shared" / "tools" / "anchor-imitation"))
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    anchor = Path(args.anchor) if Path(args.anchor).exists() else shutil.which("anchor-imitation")
    anchor = Path(anchor) if anchor else None
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        configs = [mirl_env.load_config("hallway"), mirl_env.load_config("office")]
        configs += [floor_config(w, h, Path(tmp)) for w, h in FLOORS]
        for cfg in configs:
            model = world_model(cfg)
            S = model.patroller.n_poses
            reward = np.random.default_rng(0).standard_normal(S)
            fh = patroller_mdp(model, reward=reward, horizon=args.horizon, gamma=None)

            def soft_and_visit(fh=fh):
                pi = soft_value_iteration(fh, keep_q=False).pi
                return state_visitation(fh, pi)

            ours = 1e3 * median_time(soft_and_visit, args.repeats)
            theirs, note = imitation_ms(fh, anchor, args.repeats)
            disc = patroller_mdp(model)
            vi = 1e3 * median_time(lambda disc=disc: value_iteration(disc), args.repeats)
            irl_s = None
            if args.irl_max_states >= S:
                demos = demonstrations(model, 2000, seed=0)
                irl_s = maxent_irl(disc, model.phi, demos).seconds
            rows.append(
                {
                    "map": cfg.name,
                    "states": S,
                    "soft_vi_visitation_ms": round(ours, 2),
                    "imitation_ms": None if theirs is None else round(theirs, 2),
                    "speedup": None if theirs is None else round(theirs / ours, 1),
                    "imitation_note": note,
                    "value_iteration_ms": round(vi, 2),
                    "maxent_fit_s": None if irl_s is None else round(irl_s, 3),
                }
            )
            if not args.json:
                r = rows[-1]
                imi = f"{r['imitation_ms']:>12.1f}" if theirs is not None else f"{'n/a':>12s}"
                sp = f"{r['speedup']:>8.1f}x" if theirs is not None else f"{'':>9s}"
                fit = f"{irl_s:>9.2f}" if irl_s is not None else f"{'-':>9s}"
                if len(rows) == 1:
                    print(
                        f"{'map':24s} {'states':>8s} {'softVI+vis ms':>14s} {'imitation ms':>12s} {'speedup':>9s} {'VI ms':>9s} {'IRL fit s':>9s}"
                    )
                print(f"{r['map']:24s} {S:8d} {ours:14.1f} {imi} {sp} {vi:9.1f} {fit}  {note}", flush=True)
    if args.json:
        print(json.dumps(rows))
    else:
        print("\ntargets: >= 20x imitation at ~800 states, >= 50x at ~3,000, 10^5 states under 2,000 ms")


if __name__ == "__main__":
    main()
