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

``model.zip`` is untrusted input: stable-baselines3 stores what JSON cannot hold in its
``data`` entry as cloudpickle bytes, which run code when unpickled. :func:`load_model`
never unpickles them: it puts its own object in the place of every such entry (SB3's
``custom_objects``) and refuses a file with one it does not know. The weights (``*.pth``)
are read by torch with ``weights_only=True``.
"""

from __future__ import annotations

import collections
import importlib
import json
import math
import pickle
import platform
import zipfile
from pathlib import Path
from typing import Any

import gymnasium as gym
from gymnasium import spaces

from mirl_env.config import EnvConfig
from mirl_env.maps import GridMap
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
    "load_model",
    "read_env_json",
    "require",
    "versions",
    "world_identity",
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
    """UsageError unless ``env_id`` (optionally ``mirl_env:id``) is one of mirl's Gymnasium ids
    (the agents read mirl's world: another env, or a module to import, is refused)."""
    import mirl_env  # noqa: F401  (registers mirl's ids in this process)

    module, _, name = env_id.rpartition(":")
    spec = gym.registry.get(name)
    entry = getattr(spec, "entry_point", None)
    if module not in ("", "mirl_env") or not (isinstance(entry, str) and entry.startswith("mirl_env.")):
        ours = sorted(k for k, v in gym.registry.items() if str(getattr(v, "entry_point", "")).startswith("mirl_env."))
        what = "unknown Gymnasium id" if spec is None else "not one of mirl's Gymnasium ids"
        raise UsageError(f"{what} {env_id!r}; mirl's: {', '.join(ours)}")


def identity(model: WorldModel) -> dict[str, Any]:
    """What a trained agent depends on: the map (name, hash), observability, time scale."""
    return world_identity(model.config, model.grid_map)


def world_identity(config: EnvConfig, grid_map: GridMap) -> dict[str, Any]:
    """:func:`identity` of the world of ``config`` on ``grid_map``, without compiling it."""
    return {
        "map": grid_map.name,
        "map_hash": grid_map.hash,
        "observability": config.sensing.observability,
        "max_steps": config.max_steps,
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


#: The largest ``data`` entry (JSON) of a model.zip read, and the largest model.zip member.
MAX_DATA_BYTES = 16 * 1024 * 1024
MAX_MEMBER_BYTES = 1024 * 1024 * 1024
#: The ``data`` entries stable-baselines3 pickles for our algorithms, all of which
#: :func:`load_model` replaces: what it needs for predicting (the policy class, the spaces),
#: and placeholders for what only training uses (buffers, schedules, the last observation).
PICKLED_ENTRIES = (
    "policy_class",
    "observation_space",
    "action_space",
    "lr_schedule",
    "clip_range",
    "clip_range_vf",
    "exploration_schedule",
    "train_freq",
    "rollout_buffer_class",
    "replay_buffer_class",
    "_last_obs",
    "_last_episode_starts",
    "_last_original_obs",
    "ep_info_buffer",
    "ep_success_buffer",
)


def _model_data(path: Path) -> dict[str, Any]:
    """The ``data`` entry of a model.zip as plain JSON (nothing unpickled), size-checked."""
    try:
        with zipfile.ZipFile(path) as archive:
            infos = archive.infolist()
            big = [i.filename for i in infos if i.file_size > MAX_MEMBER_BYTES]
            if big:
                raise UsageError(f"{path}: members {big} are larger than {MAX_MEMBER_BYTES} bytes")
            info = next((i for i in infos if i.filename == "data"), None)
            if info is None:
                raise UsageError(f"{path}: no 'data' entry; not a stable-baselines3 model")
            if info.file_size > MAX_DATA_BYTES:
                raise UsageError(f"{path}: its 'data' entry has {info.file_size} bytes (at most {MAX_DATA_BYTES})")
            raw = archive.read(info)
    except (zipfile.BadZipFile, OSError) as exc:
        raise UsageError(f"{path}: not a readable zip file ({exc})") from None
    try:
        data = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise UsageError(f"{path}: its 'data' entry is not JSON ({exc})") from None
    if not isinstance(data, dict):
        raise UsageError(f"{path}: its 'data' entry is not a JSON object")
    return data


def _check_space(path: Path, data: dict[str, Any], key: str, space: spaces.Space) -> None:
    """UsageError when what the file says of its space (SB3 keeps a few attributes as JSON) differs from ``space``."""
    entry = data.get(key)
    if not isinstance(entry, dict):
        raise UsageError(f"{path}: data.{key} is missing")
    if isinstance(space, spaces.Box) and "_shape" in entry and list(entry["_shape"]) != list(space.shape):
        raise UsageError(
            f"{path}: trained on observations of shape {entry['_shape']}; this env's are {list(space.shape)}"
        )
    if isinstance(space, spaces.Discrete) and "n" in entry and str(entry["n"]) != str(int(space.n)):
        raise UsageError(f"{path}: trained with {entry['n']} actions; this env has {int(space.n)}")


def load_model(
    out_dir: str | Path,
    algo: str,
    observation_space: spaces.Space,
    action_space: spaces.Space,
    *,
    device: str = "cpu",
) -> Any:
    """The agent in ``DIR/model.zip`` for predicting, loaded without unpickling anything from the file.

    Every ``data`` entry stable-baselines3 pickled is replaced (``custom_objects``): the
    policy by ``algo``'s ``MlpPolicy``, the spaces by ``observation_space`` and
    ``action_space`` (the env's own; the file's shape and action count must agree), the
    training-only state (buffers, schedules, the last observation) by placeholders. A file
    with another pickled entry, or an ``env`` entry (SB3 would make that env), is refused
    (UsageError), as is one that is not a model of ``algo`` for these spaces.
    """
    cls = algo_class(algo)
    path = Path(out_dir) / MODEL_ZIP
    data = _model_data(path)
    pickled = sorted(k for k, v in data.items() if isinstance(v, dict) and ":serialized:" in v)
    unknown = [k for k in pickled if k not in PICKLED_ENTRIES]
    if unknown or "env" in data:
        raise UsageError(
            f"{path}: data entries {unknown or ['env']} would have to be unpickled (which can run any code); "
            "refusing to load it. Train the model again with `mirl train-rl`"
        )
    _check_space(path, data, "observation_space", observation_space)
    _check_space(path, data, "action_space", action_space)
    replacements: dict[str, Any] = {
        "policy_class": cls.policy_aliases["MlpPolicy"],
        "observation_space": observation_space,
        "action_space": action_space,
        "lr_schedule": 0.0,  # rebuilt from learning_rate (JSON) on loading
        "clip_range": 0.2,  # training only
        "clip_range_vf": None,
        "exploration_schedule": None,  # DQN rebuilds it from its JSON fields
        "train_freq": 4,
        "rollout_buffer_class": None,  # the algorithm's default buffer
        "replay_buffer_class": None,
        "_last_obs": None,
        "_last_episode_starts": None,
        "_last_original_obs": None,
        "ep_info_buffer": collections.deque(maxlen=100),
        "ep_success_buffer": collections.deque(maxlen=100),
    }
    custom = {k: replacements[k] for k in pickled}
    try:
        return cls.load(path, device=device, custom_objects=custom)
    except (ValueError, KeyError, RuntimeError, AssertionError, zipfile.BadZipFile, pickle.UnpicklingError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise UsageError(f"{path}: not a {algo} model for this env ({type(exc).__name__}: {first[:300]})") from None
