"""Timing of the learner core against the imitation library, on the same MDPs, in one run.

    .venv/bin/python scripts/bench_learn.py [--repeats 3] [--horizon 100] [--json] [--no-imitation]

For the hallway and office patroller MDPs and generated office floors of growing size
(up to about 10^5 states) it times, as the median of ``--repeats`` runs after one warm-up:

* finite-horizon soft value iteration plus state visitation (``--horizon`` steps): ours
  (sparse) and imitation's ``mce_partition_fh`` plus ``mce_occupancy_measures`` (dense),
  the kernels its tabular MCE IRL runs at every gradient step;
* discounted value iteration (gamma 0.95, tolerance 1e-8);
* one MaxEnt IRL fit on 2,000 steps of a patroller's true behaviour (up to
  ``--irl-max-states`` states).

imitation (1.0.1) pins gymnasium 0.29, so it runs in a virtual environment of its own,
``.venv-imitation/`` in the repository (ignored by git), which ``scripts/imitation_venv.py``
creates on the first run (``python3 -m venv``, then ``pip install torch==2.13.0`` and
``imitation==1.0.1``: a few minutes). There that script's runner reads each MDP from the
.npz that ``TabularMDP.save_npz`` writes (arrays only, no pickle). ``--no-imitation`` skips it.

How the comparison is kept fair:

* The same problem. imitation's MCE IRL has a state-only reward ``R[s]``
  (``mce_partition_fh`` broadcasts ``reward[:, None]`` over actions); mirl's solvers take a
  state-action reward ``R[s, a]``. Both get one seeded random state reward: imitation as
  ``R[s]``, mirl as the dense (S, A) array ``R[s, a] = R[s]``, so that mirl runs the general
  state-action path its IRL uses, with no shortcut for state rewards. T, p0 and the horizon
  are the same; both compute in float64.
* The same answer. The runner hands back imitation's ``pi[t, s, a]`` and ``D[t, s]``, and the
  largest differences from mirl's are printed (``|dpi|``, ``|dD|``; about 1e-14): a speedup
  only counts if the two agree.
* The same clock. Each side gets T in its own layout (mirl CSR, imitation the dense
  ``T[s, a, s']`` it requires, built before timing), runs in its own process on one core
  (mirl's sparse kernels are single-threaded; imitation's BLAS is held to one thread, which
  on this shared 2-core machine is also faster and steadier than two) and is timed as the
  median of ``--repeats`` runs after one warm-up.

Targets (issue 3): soft VI + visitation at least 20x faster than imitation at about 800
states, at least 50x at about 3,000, and 10^5 states in under 2 s.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from imitation_venv import VenvError, imitation_python, run_imitation

import mirl_env
from mirl_env.maps import office_floor
from mirl_env.rollout import demonstrations
from mirl_env.world import world_model
from mirl_learn.maxent import maxent_irl
from mirl_learn.mdp import TabularMDP, patroller_mdp
from mirl_learn.solvers import soft_value_iteration, state_visitation, value_iteration

FLOORS = [(18, 18), (35, 35), (60, 60), (100, 100), (160, 160), (210, 210)]
MAX_DENSE_GIB = 4  # imitation's T[s, a, s'] is dense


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


def imitation_run(python: Path, mdp: TabularMDP, ours, repeats: int) -> tuple[float | None, str]:
    """imitation's soft VI + occupancy milliseconds on ``mdp`` (a state reward), and a note: how far its
    ``pi[t, s, a]`` and ``D[t, s]`` are from ours (``ours()`` computes them), or why it did not run."""
    S, A = mdp.n_states, mdp.n_actions
    if S * A * S * 8 / 2**30 > MAX_DENSE_GIB:
        return None, f"dense T needs {S * A * S * 8 / 2**30:.0f} GiB"
    with tempfile.TemporaryDirectory() as tmp:
        path, their_pi, their_D = mdp.save_npz(Path(tmp) / "mdp.npz"), Path(tmp) / "pi.npy", Path(tmp) / "D.npy"
        try:
            options = ["--repeats", str(repeats), "--save-pi", str(their_pi), "--save-visitation", str(their_D)]
            result = run_imitation(python, path, *options)
        except VenvError as err:
            return None, str(err).splitlines()[-1][-120:]
        pi, D = ours()
        dpi, dD = np.abs(np.load(their_pi) - pi).max(), np.abs(np.load(their_D) - D).max()
    return result["soft_vi_ms"] + result["occupancy_ms"], f"|dpi| {dpi:.0e}, |dD| {dD:.0e}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--horizon", type=int, default=100)
    parser.add_argument("--irl-max-states", type=int, default=120_000)
    parser.add_argument("--no-imitation", action="store_true", help="time mirl only (no comparison environment)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    python, skipped = None, "imitation skipped (--no-imitation)"
    if not args.no_imitation:
        try:
            python = imitation_python()
        except VenvError as err:
            print(f"imitation skipped, no comparison environment: {err}", file=sys.stderr)
            skipped = "imitation skipped (no comparison environment)"
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        configs = [mirl_env.load_config("hallway"), mirl_env.load_config("office")]
        configs += [floor_config(w, h, Path(tmp)) for w, h in FLOORS]
        for cfg in configs:
            model = world_model(cfg)
            S, A = model.patroller.n_poses, model.patroller.n_actions
            reward = np.random.default_rng(0).standard_normal(S)  # R[s]: imitation's MCE IRL rewards states only
            # ours: the same reward as R[s, a] = R[s], dense (S, A), i.e. mirl's general state-action path
            fh = patroller_mdp(model, reward=np.repeat(reward[:, None], A, axis=1), horizon=args.horizon, gamma=None)

            def soft_and_visit(fh=fh):
                pi = soft_value_iteration(fh, keep_q=False).pi
                return pi, state_visitation(fh, pi)

            ours = 1e3 * median_time(soft_and_visit, args.repeats)
            theirs, note = None, skipped
            if python is not None:
                theirs, note = imitation_run(python, fh.with_reward(reward), soft_and_visit, args.repeats)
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
