"""What a training run leaves behind, and the checks on reading it back.

A training run writes one directory::

    DIR/model.zip   the agent (stable-baselines3's own zip format)
    DIR/env.json    the exact env options used: env id, gym.make kwargs, the validated config,
                    map name and hash, observability, algorithm and its kwargs, timesteps,
                    seed, library versions, wall time
    DIR/tb/         TensorBoard logs (``tensorboard --logdir DIR/tb``)

An agent is only valid in the world it was trained for (the observation vector means
something else on another map, at another observability or time scale):
:func:`check_compatible` refuses any other.
"""

from __future__ import annotations

import importlib
import json
import math
import platform
from pathlib import Path
from typing import Any

import gymnasium as gym

from mirl_env.world import WorldModel
from mirl_learn.errors import RLDependencyError, UsageError

__all__ = [
    "ALGOS",
    "ENV_JSON",
    "ENV_JSON_FORMAT",
    "MODEL_ZIP",
    "TB_DIR",
    "algo_class",
    "check_compatible",
    "check_env_id",
    "identity",
    "read_env_json",
    "require",
    "versions",
]

#: The algorithms :func:`~mirl_learn.rl.train.train_rl` knows, all with an ``MlpPolicy``.
ALGOS = ("ppo", "dqn", "maskable-ppo")
MODEL_ZIP = "model.zip"
ENV_JSON = "env.json"
TB_DIR = "tb"
ENV_JSON_FORMAT = "mirl-rl/1"


def require(module: str) -> Any:
    """Import ``module`` of the ``rl`` extra, or raise :class:`RLDependencyError` saying what to install."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise RLDependencyError(
            f'{module.split(".")[0]} is not installed ({exc}); RL baselines need the rl extra: pip install "mirl[rl]"'
        ) from None


def algo_class(algo: str) -> Any:
    """The stable-baselines3 (or sb3-contrib) class of ``algo``, one of :data:`ALGOS`."""
    if algo not in ALGOS:
        raise UsageError(f"unknown algorithm {algo!r}; choose one of {', '.join(ALGOS)}")
    if algo == "maskable-ppo":
        return require("sb3_contrib").MaskablePPO
    sb3 = require("stable_baselines3")
    return sb3.PPO if algo == "ppo" else sb3.DQN


def check_env_id(env_id: str) -> None:
    """UsageError unless ``env_id`` (optionally ``module:id``) is a registered Gymnasium id."""
    import mirl_env  # noqa: F401  (registers mirl's ids in this process)

    if env_id.split(":", 1)[-1] not in gym.registry:
        ours = sorted(k for k in gym.registry if k.startswith("mirl/"))
        raise UsageError(f"unknown Gymnasium id {env_id!r}; mirl's: {', '.join(ours)}")


def identity(model: WorldModel) -> dict[str, Any]:
    """What a trained agent depends on: the map (name, hash), observability, time scale."""
    cfg = model.config
    return {
        "map": model.grid_map.name,
        "map_hash": model.grid_map.hash,
        "observability": cfg.sensing.observability,
        "max_steps": cfg.max_steps,
    }


def _describe(ident: dict[str, Any]) -> str:
    obs = ident["observability"]
    at = "line of sight" if obs is None else f"observability {obs:g}"
    return f"map {ident['map']!r} (hash {ident['map_hash']}) at {at}, max_steps {ident['max_steps']}"


def check_compatible(meta: dict[str, Any], ident: dict[str, Any], out_dir: Path, what: str) -> None:
    """UsageError unless ``ident`` (an env's or a trial's world) matches what ``meta`` was trained on."""
    trained = {k: meta[k] for k in ("map", "map_hash", "observability", "max_steps")}
    a, b = trained["observability"], ident["observability"]
    same_obs = (a is None and b is None) or (a is not None and b is not None and math.isclose(a, b, abs_tol=1e-12))
    if trained["map_hash"] != ident["map_hash"] or not same_obs or trained["max_steps"] != ident["max_steps"]:
        raise UsageError(
            f"model in {out_dir} was trained on {_describe(trained)}; this {what} is {_describe(ident)}. "
            "Train a model for this one with `mirl train-rl` (its --env and --observability)"
        )


def read_env_json(out_dir: str | Path) -> dict[str, Any]:
    """The ``env.json`` of a training directory; FileNotFoundError / UsageError saying what is wrong."""
    out = Path(out_dir)
    path = out / ENV_JSON
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file; is {out} a directory written by `mirl train-rl`?")
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise UsageError(f"{path}: not valid JSON ({exc})") from None
    missing = [
        k for k in ("format", "env_id", "algo", "map", "map_hash", "observability", "max_steps") if k not in meta
    ]
    if missing or meta.get("format") != ENV_JSON_FORMAT:
        raise UsageError(f"{path}: not a {ENV_JSON_FORMAT} file (missing {missing or ['format']})")
    if not (out / MODEL_ZIP).is_file():
        raise FileNotFoundError(f"{out / MODEL_ZIP}: no such file (env.json without a model)")
    return dict(meta)


def versions() -> dict[str, str]:
    """The versions of Python and of the libraries a trained agent depends on."""
    import importlib.metadata as md

    def version(dist: str) -> str:
        try:
            return md.version(dist)
        except md.PackageNotFoundError:
            return "not installed"

    dists = ("mirl", "stable-baselines3", "sb3-contrib", "torch", "gymnasium", "numpy", "tensorboard")
    return {"python": platform.python_version()} | {d: version(d) for d in dists}
