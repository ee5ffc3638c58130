"""Load a ``mirl export imitation`` directory as imitation's trajectories, and run imitation's tabular MCE IRL.

Run it with the python of the imitation environment (imitation 1.0.1 pins gymnasium 0.29, which cannot
share mirl's venv; ``python3 scripts/side_venv.py imitation`` builds ``.venv-imitation/`` on first use)::

    .venv/bin/mirl export imitation runs/logs --out runs/imitation
    .venv-imitation/bin/python scripts/imitation_load.py runs/imitation
    .venv-imitation/bin/python scripts/imitation_load.py runs/imitation --mce runs/patroller_mdp.npz [--horizon 20]

It imports imitation and numpy, never mirl, and reads every file with ``allow_pickle=False``. For each
patroller it builds ``imitation.data.types.TrajectoryWithRew`` objects from the export's arrays (``infos``
as dicts: ``t``, ``interacting``, ``intended``) and checks that imitation's own
``imitation.data.serialize.load`` reads the same file to the same trajectories (the export uses its npz
layout). It prints one JSON object: per patroller the number of trajectories, their lengths and
transitions.

``--mce MDP.npz`` runs ``imitation.algorithms.mce_irl.MCEIRL`` on the patroller MDP that
``TabularMDP.save_npz`` wrote (e.g. of ``mirl_learn.learners.mdp.patroller_mdp(model, horizon=20)``), with the
trajectories of ``--agent`` (default: the first) as demonstrations. **imitation's MCE IRL learns a
state-only reward r(s)**: its reward net sees only the state's row of the observation matrix (here the
identity, so r is a table over states), and its soft value iteration adds ``reward[:, None]`` to Q, so a
state-action reward ``R[s, a]`` such as mirl's patroller reward makes it fail on a broadcast. The saved
reward is therefore not handed to imitation when it is state-action (it is only reported), and the
learned reward is one number per state. imitation's MCE IRL is finite-horizon: the horizon ``H`` is the
MDP's, or ``--horizon`` for an MDP saved without one (then the MDP's discount, if any, is kept). Each
trajectory is cut into windows of ``H`` actions (``H + 1`` states; shorter rests are left out), as
imitation counts a demonstration's state occupancy over ``H + 1`` steps, and the initial state
distribution is the windows' first states (``--p0 mdp``: the MDP's ``p0``). It reports the largest gap
between the demonstrations' and the learned policy's state occupancy before training (zero reward) and
after, and the learned reward's range.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import warnings
from pathlib import Path
from typing import Any

FORMAT = "mirl-imitation-export"
VERSION = 1


def fail(message: str) -> None:
    print(f"imitation_load: error: {message}", file=sys.stderr)
    raise SystemExit(2)


def read_manifest(directory: Path) -> dict[str, Any]:
    path = directory / "manifest.json"
    if not path.is_file():
        fail(f"{directory}: no manifest.json (not a `mirl export imitation` directory)")
    manifest: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    if manifest.get("format") != FORMAT:
        fail(f"{path}: format {manifest.get('format')!r}, expected {FORMAT!r}")
    if not isinstance(manifest.get("version"), int) or manifest["version"] > VERSION:
        fail(f"{path}: export version {manifest.get('version')!r} is newer than this loader ({VERSION})")
    return manifest


def load_trajectories(path: Path) -> list[Any]:
    """imitation ``TrajectoryWithRew`` objects from one patroller's ``.npz`` of the export."""
    import numpy as np
    from imitation.data.types import TrajectoryWithRew

    with np.load(path, allow_pickle=False) as z:
        obs, acts, rews, infos = z["obs"], z["acts"], z["rews"], z["infos"]
        indices, terminal = z["indices"], z["terminal"]
    n = len(terminal)
    if n == 0:
        return []
    obs_parts = np.split(obs, indices + np.arange(n - 1) + 1)
    pieces = zip(
        obs_parts, np.split(acts, indices), np.split(rews, indices), np.split(infos, indices), terminal, strict=True
    )
    out = []
    for o, a, r, info, term in pieces:
        dicts = np.array([{name: record[name].item() for name in info.dtype.names} for record in info], dtype=object)
        out.append(TrajectoryWithRew(obs=o, acts=a, infos=dicts, terminal=bool(term), rews=r.astype(np.float64)))
    return out


def same_as_serialize_load(path: Path, trajectories: list[Any]) -> bool:
    """Whether imitation's own ``serialize.load`` reads ``path`` to the same obs, acts and rews."""
    import numpy as np
    from imitation.data import serialize

    theirs = serialize.load(path)
    return len(theirs) == len(trajectories) and all(
        np.array_equal(a.obs, b.obs) and np.array_equal(a.acts, b.acts) and np.array_equal(a.rews, b.rews)
        for a, b in zip(theirs, trajectories, strict=True)
    )


def dense_mdp(path: Path) -> dict[str, Any]:
    """The arrays of a ``TabularMDP.save_npz`` file, with the dense ``T[s, a, s']`` imitation needs."""
    import numpy as np

    with np.load(path, allow_pickle=False) as z:
        need = ["T_data", "T_indices", "T_indptr", "n_states", "n_actions", "reward", "p0", "horizon", "gamma"]
        missing = [k for k in need if k not in z.files]
        if missing:
            fail(f"{path}: not a mirl MDP file (TabularMDP.save_npz); missing {missing}")
        S, A = int(z["n_states"]), int(z["n_actions"])
        if S * A * S * 8 > 8 * 2**30:
            fail(f"{path}: a dense T[s, a, s'] of {S} states needs {S * A * S * 8 / 2**30:.1f} GiB")
        T = np.zeros((S * A, S))
        T[np.repeat(np.arange(S * A), np.diff(z["T_indptr"])), z["T_indices"]] = z["T_data"]
        return {
            "T": T.reshape(S, A, S),
            "reward": np.asarray(z["reward"], dtype=np.float64),
            "p0": np.asarray(z["p0"], dtype=np.float64),
            "horizon": int(z["horizon"]),
            "gamma": float(z["gamma"]),
        }


def run_mce(trajectories: list[Any], mdp_path: Path, n_states: int, args: argparse.Namespace) -> dict[str, Any]:
    import numpy as np
    import torch as th
    from imitation.algorithms import mce_irl
    from imitation.data.types import Trajectory
    from imitation.rewards.reward_nets import BasicRewardNet
    from imitation.util import logger as imit_logger
    from seals import base_envs

    mdp = dense_mdp(mdp_path)
    T = mdp["T"]
    S, A = T.shape[0], T.shape[1]
    if n_states != S:
        fail(f"{mdp_path}: an MDP of {S} states, the export's patroller has {n_states} (another map?)")
    H = args.horizon if args.horizon is not None else mdp["horizon"]
    if H < 1:
        fail(f"{mdp_path}: saved without a horizon; imitation's MCE IRL is finite-horizon: pass --horizon H")
    gamma = 1.0 if np.isnan(mdp["gamma"]) else mdp["gamma"]
    windows = [
        Trajectory(obs=t.obs[k * H : k * H + H + 1], acts=t.acts[k * H : (k + 1) * H], infos=None, terminal=False)
        for t in trajectories
        for k in range(len(t.acts) // H)
    ]
    if not windows:
        fail(f"no trajectory of {H} actions or more to cut into windows of the horizon; pass a smaller --horizon")
    if args.p0 == "demos":
        p0 = np.bincount([int(w.obs[0]) for w in windows], minlength=S).astype(np.float64)
        p0 /= p0.sum()
    else:
        p0 = mdp["p0"]
    saved = mdp["reward"]
    kind = "state-only" if saved.shape == (S,) else f"state-action {list(saved.shape)}"
    env = base_envs.TabularModelPOMDP(
        transition_matrix=T,
        observation_matrix=np.eye(S, dtype=np.float32),
        reward_matrix=saved if saved.shape == (S,) else np.zeros(S),  # imitation's reward is r(s)
        horizon=H,
        initial_state_dist=p0,
    )
    th.manual_seed(args.seed)
    reward_net = BasicRewardNet(
        env.observation_space, env.action_space, use_action=False, use_next_state=False, use_done=False, hid_sizes=[]
    )
    with tempfile.TemporaryDirectory() as logs:
        mce = mce_irl.MCEIRL(
            windows,
            env,
            reward_net,
            rng=np.random.default_rng(args.seed),
            discount=gamma,
            optimizer_kwargs={"lr": args.lr},
            log_interval=None,
            custom_logger=imit_logger.configure(logs, format_strs=[]),
        )
        assert mce.demo_state_om is not None
        _, start = mce_irl.mce_occupancy_measures(env, reward=np.zeros(S), discount=gamma)
        visitations = mce.train(max_iter=args.iterations)
        demo = mce.demo_state_om
    obs_mat = th.as_tensor(env.observation_matrix, dtype=reward_net.dtype)
    with th.no_grad():
        learned = reward_net(obs_mat, None, None, None).cpu().numpy().astype(np.float64)
    return {
        "mdp": str(mdp_path),
        "reward": "state-only r(s) (imitation's MCE IRL); the saved reward is "
        + (kind if kind == "state-only" else f"{kind}, not used"),
        "n_states": S,
        "n_actions": A,
        "horizon": H,
        "discount": gamma,
        "p0": args.p0,
        "windows": len(windows),
        "iterations": args.iterations,
        "linf_start": float(np.max(np.abs(demo - start))),
        "linf_end": float(np.max(np.abs(demo - visitations))),
        "learned_reward": {
            "min": float(learned.min()),
            "max": float(learned.max()),
            "mean": float(learned.mean()),
            "finite": bool(np.isfinite(learned).all()),
        },
        "policy_shape": list(mce.policy.pi.shape),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("export", type=Path, help="a directory written by `mirl export imitation`")
    parser.add_argument("--mce", type=Path, default=None, help="run MCE IRL on this MDP (TabularMDP.save_npz)")
    parser.add_argument("--agent", default=None, help="the patroller whose trajectories MCE IRL learns from")
    parser.add_argument("--horizon", type=int, default=None, help="MCE IRL's horizon (default: the MDP's)")
    parser.add_argument("--p0", choices=["demos", "mdp"], default="demos", help="initial state distribution")
    parser.add_argument("--iterations", type=int, default=200, help="MCE IRL's iterations (default 200)")
    parser.add_argument("--lr", type=float, default=0.05, help="Adam's learning rate (default 0.05)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    warnings.filterwarnings("ignore")  # gymnasium 0.29, seals and serialize.load's npz layout warn
    manifest = read_manifest(args.export)
    agents: dict[str, Any] = {}
    loaded: dict[str, list[Any]] = {}
    for agent, entry in manifest["agents"].items():
        path = args.export / entry["file"]
        trajectories = loaded[agent] = load_trajectories(path)
        agents[agent] = {
            "type": type(trajectories[0]).__name__ if trajectories else None,
            "trajectories": len(trajectories),
            "transitions": sum(len(t) for t in trajectories),
            "lengths": [len(t) for t in trajectories],
            "interacting": sum(int(info["interacting"]) for t in trajectories for info in t.infos),
            "serialize_load": same_as_serialize_load(path, trajectories),
        }
    result: dict[str, Any] = {"export": str(args.export), "source": manifest["source"], "agents": agents}
    if args.mce is not None:
        agent = args.agent or next(iter(manifest["agents"]))
        if agent not in loaded:
            fail(f"--agent {agent!r}: the export's patrollers are {list(loaded)}")
        result["mce"] = {"agent": agent, **run_mce(loaded[agent], args.mce, int(manifest["n_states"]), args)}
    print(json.dumps(result))


if __name__ == "__main__":
    main()
