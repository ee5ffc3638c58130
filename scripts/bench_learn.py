"""Timing of the learner core against the imitation library, on the same MDPs, in one run.

    .venv/bin/python scripts/bench_learn.py [--repeats 3] [--horizon 100] [--max-states N] [--json]
                                            [--no-imitation]

For the hallway and office patroller MDPs, two held-out ring corridors and generated office
floors of growing size (up to about 10^5 states; ``--max-states`` leaves out the larger ones)
it times, as the median of ``--repeats`` runs after one warm-up:

* finite-horizon soft value iteration plus state visitation (``--horizon`` steps): ours
  (sparse) and imitation's ``mce_partition_fh`` plus ``mce_occupancy_measures`` (dense),
  the kernels its tabular MCE IRL runs at every gradient step;
* discounted value iteration (gamma 0.95, tolerance 1e-8);
* one MaxEnt IRL fit on 2,000 steps of a patroller's true behaviour (up to
  ``--irl-max-states`` states).

imitation (1.0.1) pins gymnasium 0.29, so it runs in a virtual environment of its own,
``.venv-imitation/`` in the repository (ignored by git), which ``scripts/side_venv.py``
creates on the first run (``python3 -m venv``, then ``pip install torch==2.13.0`` and
``imitation==1.0.1``: a few minutes). There ``scripts/imitation_kernels.py`` reads each MDP
from the .npz that ``TabularMDP.save_npz`` writes (arrays only, no pickle). ``--no-imitation`` skips it.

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

The held-out MDPs are patroller MDPs on maps no kernel was tuned on: ring corridors with
random walls (:func:`ring_corridor`, seeded), a 25 x 25 ring of 3 lanes (792 states) and a
56 x 56 ring of 5 lanes (2,980 states), built through the same map and config machinery as
the shipped maps and timed by the same rules in the same run; the table marks them
``held out`` (JSON: ``"held_out": true``).

Targets: soft VI + visitation at least 30x faster than imitation at about 800 states and at
least 50x at about 3,000, on the held-out rings as on the maps, and 10^5 states in under
2 s. The table ends with each measured MDP's verdict against them.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from collections import deque
from pathlib import Path

import numpy as np
from imitation_kernels import run_imitation
from side_venv import VenvError, imitation_python

import mirl_env
from mirl_env.constants import GOAL, HALLWAY, N_HEADINGS, PATROLLER_CELLS, START, WALL
from mirl_env.maps import GridMap, load_map, map_from_text, office_floor
from mirl_env.rollout import demonstrations
from mirl_env.world import world_model
from mirl_learn.cli.types import positive_int
from mirl_learn.learners.maxent import maxent_irl
from mirl_learn.learners.mdp import TabularMDP, patroller_mdp
from mirl_learn.learners.solvers import soft_value_iteration, state_visitation, value_iteration

FLOORS = [(18, 18), (35, 35), (60, 60), (100, 100), (160, 160), (210, 210)]
#: The held-out ring corridors: (width, height, lanes, seed); 792 and 2,980 patroller states.
RINGS = [(25, 25, 3, 0), (56, 56, 5, 0)]
MAX_DENSE_GIB = 4  # imitation's T[s, a, s'] is dense


def ring_corridor(width: int, height: int, lanes: int, seed: int, *, wall_p: float = 0.3) -> GridMap:
    """A ring corridor ``lanes`` cells wide around a walled block, with random walls.

    Every cell of the ring off its middle lane is a wall with probability ``wall_p``
    (``numpy.random.default_rng(seed)``), so the middle lane keeps the ring a loop while
    the walls make alcoves, narrows and dead ends. L's vantage point ``S`` is a niche in
    the block beside the middle of the ring's left side; cells that cannot be reached from
    it are walled; the goal is the ring cell farthest from ``S`` (breadth first).
    """
    rng = np.random.default_rng(seed)
    grid = np.full((height, width), WALL, dtype="<U1")
    grid[1:-1, 1:-1] = HALLWAY
    grid[1 + lanes : height - 1 - lanes, 1 + lanes : width - 1 - lanes] = WALL
    r, c = np.indices(grid.shape)
    lane = np.minimum.reduce([r - 1, c - 1, height - 2 - r, width - 2 - c])  # lane[row, col], 0 = outer
    grid[(grid == HALLWAY) & (lane != lanes // 2) & (rng.random(grid.shape) < wall_p)] = WALL
    start = (height // 2, 1 + lanes)
    grid[start] = START
    grid[start[0], start[1] - 1] = HALLWAY  # the niche opens onto the ring
    seen = np.zeros(grid.shape, dtype=bool)
    seen[start] = True
    queue, last = deque([start]), start
    while queue:
        last = (i, j) = queue.popleft()
        for a, b in ((i - 1, j), (i + 1, j), (i, j - 1), (i, j + 1)):
            if grid[a, b] != WALL and not seen[a, b]:
                seen[a, b] = True
                queue.append((a, b))
    grid[(grid == HALLWAY) & ~seen] = WALL
    grid[last] = GOAL
    text = "\n".join("".join(row) for row in grid)
    return map_from_text(text, name=f"ring-{width}x{height}-l{lanes}-s{seed}", source="<generated>")


def grid_config(grid: GridMap, directory: Path) -> mirl_env.EnvConfig:
    """An env config on a generated map: move, avoid rooms, no turning around."""
    path = directory / f"{grid.name}.txt"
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


def floor_config(width: int, height: int, directory: Path) -> mirl_env.EnvConfig:
    """An env config on a generated office floor: move, avoid rooms, no turning around."""
    grid = office_floor(width, height, seed=0)
    return grid_config(GridMap(f"floor-{width}x{height}", grid.rows, grid.source), directory)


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


def targets(rows: list[dict]) -> list[str]:
    """The targets against ``rows``: one line each, met or not (or not measured)."""
    lines = []
    for lo, hi, want in ((600, 1200, 30), (2000, 4500, 50)):
        for r in rows:
            if lo <= r["states"] <= hi and r["speedup"] is not None:
                verdict = "met" if r["speedup"] >= want else "NOT met"
                lines.append(f">= {want}x imitation at ~{r['states']} states ({r['map']}): {r['speedup']}x, {verdict}")
    big = [r for r in rows if r["states"] >= 90_000]
    for r in big:
        verdict = "met" if r["soft_vi_visitation_ms"] < 2000 else "NOT met"
        lines.append(f"10^5 states under 2,000 ms ({r['map']}): {r['soft_vi_visitation_ms']} ms, {verdict}")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=positive_int, default=3)
    parser.add_argument("--horizon", type=positive_int, default=100)
    parser.add_argument("--irl-max-states", type=positive_int, default=120_000)
    parser.add_argument(
        "--max-states", type=positive_int, default=None, help="leave out MDPs of more states (default: none)"
    )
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
        configs = [(mirl_env.load_config("hallway-v0"), False), (mirl_env.load_config("office-v0"), False)]
        configs += [(grid_config(ring_corridor(*ring), Path(tmp)), True) for ring in RINGS]
        configs += [(floor_config(w, h, Path(tmp)), False) for w, h in FLOORS]
        for cfg, held_out in configs:
            grid = load_map(cfg.map)
            n_poses = N_HEADINGS * int(np.isin(grid.chars, list(PATROLLER_CELLS)).sum())
            if args.max_states is not None and n_poses > args.max_states:
                continue  # before compiling: a 10^5-state world takes half a minute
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
                    "held_out": held_out,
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
                name = f"{r['map']} (held out)" if held_out else r["map"]
                imi = f"{r['imitation_ms']:>12.1f}" if theirs is not None else f"{'n/a':>12s}"
                sp = f"{r['speedup']:>8.1f}x" if theirs is not None else f"{'':>9s}"
                fit = f"{irl_s:>9.2f}" if irl_s is not None else f"{'-':>9s}"
                if len(rows) == 1:
                    print(
                        f"{'map':30s} {'states':>8s} {'softVI+vis ms':>14s} {'imitation ms':>12s} {'speedup':>9s} {'VI ms':>9s} {'IRL fit s':>9s}"
                    )
                print(f"{name:30s} {S:8d} {ours:14.2f} {imi} {sp} {vi:9.1f} {fit}  {note}", flush=True)
    if args.json:
        print(json.dumps(rows))
    else:
        print("\ntargets: >= 30x imitation at ~800 states, >= 50x at ~3,000, 10^5 states under 2,000 ms")
        for line in targets(rows):
            print("  " + line)


if __name__ == "__main__":
    main()
