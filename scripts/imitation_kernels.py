"""Time the imitation library's MCE IRL kernels on a saved MDP; run by the imitation venv's python.

imitation 1.0.1 pins gymnasium 0.29, which cannot sit in mirl's environment, so this file runs under
the python of ``.venv-imitation/`` (``python3 scripts/side_venv.py imitation`` builds it). It imports
neither mirl nor pickle: it reads an MDP that ``TabularMDP.save_npz`` wrote (``T_data``, ``T_indices``,
``T_indptr``: CSR ``T[s*A + a, s']``; ``reward[s]``; ``p0[s]``; ``horizon``; ``gamma``), builds the dense
``T[s, a, s']`` that imitation needs, times ``mce_partition_fh`` (soft value iteration, ``pi[t, s, a]``)
and ``mce_occupancy_measures`` (state visitation ``D[t, s]``), each as the median of ``--repeats`` runs
after one warm-up, and prints one JSON object with the milliseconds::

    .venv-imitation/bin/python scripts/imitation_kernels.py MDP.npz [--repeats 3] [--save-pi PI.npy]
        [--save-visitation D.npy]

From mirl's side, :func:`run_imitation` runs it (``scripts/bench_learn.py``,
``tests/make_imitation_fixture.py``).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from side_venv import VenvError

__all__ = ["run_imitation"]


def run_imitation(python: Path, mdp_npz: Path, *options: str) -> dict[str, Any]:
    """Run this file with ``python`` (the imitation venv's) on ``mdp_npz``; its JSON result. BLAS gets
    one thread: one core, as mirl's sparse kernels use, and a steadier clock on a shared machine."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env |= dict.fromkeys(("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"), "1")
    command = [str(python), str(Path(__file__).resolve()), str(mdp_npz), *options]
    out = subprocess.run(command, capture_output=True, text=True, check=False, env=env)
    if out.returncode != 0:
        raise VenvError(f"the imitation runner failed: {out.stderr.strip()[-300:]}")
    result: dict[str, Any] = json.loads(out.stdout.strip().splitlines()[-1])
    return result


def _dense_mdp(path: str) -> tuple[Any, Any, Any, int, float]:
    """``T[s, a, s']`` (dense), ``R[s]``, ``p0[s]``, horizon and discount (1 for none) of a ``save_npz`` file."""
    import numpy as np

    with np.load(path, allow_pickle=False) as z:
        S, A, H, gamma = int(z["n_states"]), int(z["n_actions"]), int(z["horizon"]), float(z["gamma"])
        reward, p0 = np.asarray(z["reward"], dtype=np.float64), np.asarray(z["p0"], dtype=np.float64)
        if H < 1:
            raise SystemExit(f"{path}: imitation's MCE IRL needs a finite horizon")
        if reward.shape != (S,):
            raise SystemExit(f"{path}: imitation's MCE IRL takes a state reward of shape ({S},), not {reward.shape}")
        if S * A * S * 8 > 8 * 2**30:
            raise SystemExit(f"{path}: dense T[s, a, s'] needs {S * A * S * 8 / 2**30:.1f} GiB")
        T = np.zeros((S * A, S))
        T[np.repeat(np.arange(S * A), np.diff(z["T_indptr"])), z["T_indices"]] = z["T_data"]
    return T.reshape(S, A, S), reward, p0, H, 1.0 if np.isnan(gamma) else gamma


def _median_ms(fn: Callable[[], Any], repeats: int) -> tuple[float, Any]:
    """The median milliseconds of ``repeats`` calls after one warm-up, and the last result."""
    result, times = fn(), []
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        times.append(1e3 * (time.perf_counter() - t0))
    return statistics.median(times), result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("mdp", help="an MDP written by TabularMDP.save_npz")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--save-pi", help="write imitation's pi[t, s, a] here (.npy)")
    parser.add_argument("--save-visitation", help="write imitation's D[t, s], t < horizon, here (.npy)")
    args = parser.parse_args()
    import warnings

    warnings.filterwarnings("ignore")  # gymnasium 0.29 and seals warn on import
    import numpy as np
    from imitation.algorithms import mce_irl
    from seals import base_envs

    T, reward, p0, H, gamma = _dense_mdp(args.mdp)
    S = T.shape[0]
    env = base_envs.TabularModelPOMDP(
        transition_matrix=T,
        observation_matrix=np.eye(S, dtype=np.float32),
        reward_matrix=reward,
        horizon=H,
        initial_state_dist=p0,
    )
    soft_ms, (_, _, pi) = _median_ms(lambda: mce_irl.mce_partition_fh(env, discount=gamma), args.repeats)
    occ_ms, (D, _) = _median_ms(lambda: mce_irl.mce_occupancy_measures(env, pi=pi, discount=gamma), args.repeats)
    if args.save_pi:
        np.save(args.save_pi, pi)
    if args.save_visitation:
        np.save(args.save_visitation, D[:H])  # imitation also returns D[H], the state after the last step
    result = {"n_states": S, "n_actions": T.shape[1], "horizon": H, "soft_vi_ms": soft_ms, "occupancy_ms": occ_ms}
    print(json.dumps(result))


if __name__ == "__main__":
    main()
