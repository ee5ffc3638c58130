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

``model.zip`` is untrusted input (a model downloaded from someone else): stable-baselines3
stores what JSON cannot hold in its ``data`` entry as cloudpickle bytes, which run code when
unpickled. :func:`load_model` never unpickles them. It reads the archive once
(:func:`read_archive`, which refuses a zip that could be read two ways: repeated or
unexpected member names, bytes outside the members, encrypted or oddly compressed members),
checks its ``data`` entry, puts its own object in the place of every pickled entry (SB3's
``custom_objects``, refusing a file with one it does not know), and hands SB3 an archive
rebuilt in memory from the checked members with the pickled bytes dropped. The weights
(``*.pth``) are read by torch with ``weights_only=True``.
"""

from __future__ import annotations

import collections
import importlib
import io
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
from mirl_learn.bridges.rl.names import ALGOS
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
    "read_archive",
    "read_env_json",
    "require",
    "versions",
    "world_identity",
]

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
    """The ``env.json`` of a training directory; FileNotFoundError / UsageError saying what is wrong.

    Every field the loaders read is checked for its type (a model directory is untrusted
    input): ``env_id`` must be one of mirl's ids, ``algo`` one of :data:`ALGOS`, the world's
    identity plain values, ``env_kwargs`` and ``wrappers`` objects of the expected shape.
    """
    out = Path(out_dir)
    path = out / ENV_JSON
    if not path.is_file():
        what = "not a regular file" if path.exists() else "no such file"
        raise FileNotFoundError(f"{path}: {what}; is {out} a directory written by `mirl train-rl`?")
    if path.stat().st_size > MAX_DATA_BYTES:
        raise UsageError(f"{path}: larger than {MAX_DATA_BYTES} bytes; not an env.json of `mirl train-rl`")
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
        raise UsageError(f"{path}: not valid JSON ({type(exc).__name__}: {str(exc)[:200]})") from None
    if not isinstance(meta, dict):
        raise UsageError(f"{path}: not a {ENV_JSON_FORMAT} file (expected a JSON object)")
    missing = [
        k for k in ("format", "env_id", "algo", "map", "map_hash", "observability", "max_steps") if k not in meta
    ]
    if missing or meta.get("format") != ENV_JSON_FORMAT:
        raise UsageError(f"{path}: not a {ENV_JSON_FORMAT} file (missing {missing or ['format']})")
    _check_env_json(path, meta)
    if not (out / MODEL_ZIP).is_file():
        raise FileNotFoundError(f"{out / MODEL_ZIP}: no such file (env.json without a model)")
    return dict(meta)


def _check_env_json(path: Path, meta: dict[str, Any]) -> None:
    """UsageError naming the field of ``meta`` (an env.json at ``path``) whose type is wrong."""

    def bad(field: str, want: str) -> UsageError:
        got: Any = meta
        for part in field.split("."):
            got = got.get(part) if isinstance(got, dict) else None
        return UsageError(f"{path}: {field} must be {want}, got {json.dumps(got)[:80]}")

    def is_int(v: Any, low: int = 1, high: int = 10**9) -> bool:
        return isinstance(v, int) and not isinstance(v, bool) and low <= v <= high

    for key in ("env_id", "algo", "map", "map_hash"):
        if not isinstance(meta[key], str):
            raise bad(key, "a string")
    try:
        check_env_id(meta["env_id"])
    except UsageError as exc:
        raise UsageError(f"{path}: env_id: {exc}") from None
    if meta["algo"] not in ALGOS:
        raise bad("algo", f"one of {', '.join(ALGOS)}")
    obs = meta["observability"]
    if obs is not None and not (
        isinstance(obs, int | float) and not isinstance(obs, bool) and math.isfinite(obs) and 0 < obs <= 1
    ):
        raise bad("observability", "null or a number in (0, 1]")
    if not is_int(meta["max_steps"]):
        raise bad("max_steps", "a positive integer")
    if not isinstance(meta.get("env_kwargs", {}), dict):
        raise bad("env_kwargs", "an object")
    wrappers = meta.get("wrappers")
    if wrappers is None:
        return
    if not isinstance(wrappers, dict):
        raise bad("wrappers", "null or an object")
    for key in ("reward", "shaping", "stack", "curriculum", "watch"):
        if not isinstance(wrappers.get(key), dict | None):
            raise bad(f"wrappers.{key}", "null or an object")
    stack = wrappers.get("stack") or {}
    for key in ("frames", "stride"):
        if key in stack and not is_int(stack[key], 1, 1024):
            raise bad(f"wrappers.stack.{key}", "an integer from 1 to 1024")
    watch = wrappers.get("watch") or {}
    for key in ("horizon", "depth"):
        if watch and not is_int(watch.get(key), 1, 100_000):
            raise bad(f"wrappers.watch.{key}", "a positive integer")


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


#: The members a stable-baselines3 model.zip of our algorithms holds; :func:`read_archive`
#: refuses any other name (SB3 would torch-load any ``*.pth`` it finds).
ARCHIVE_MEMBERS = (
    "data",
    "pytorch_variables.pth",
    "policy.pth",
    "policy.optimizer.pth",
    "_stable_baselines3_version",
    "system_info.txt",
)
#: The largest model.zip read (its members are capped by :data:`MAX_MEMBER_BYTES` too).
MAX_ARCHIVE_BYTES = 2 * MAX_MEMBER_BYTES
_EOCD = b"PK\x05\x06"  # a zip's end-of-central-directory signature
_EOCD_SIZE = 22


def read_archive(path: Path) -> dict[str, bytes]:
    """The members of a model.zip by name, read once and only if the file says one thing.

    A zip can say two things: two members of one name (zipfile and SB3 read the last, a
    check by iteration sees the first), bytes before the first member or after the end
    record (a second archive, or one hidden in a comment), a name that differs between the
    central directory and a member's own header, a name that is a path. Each is refused
    (UsageError), as are encrypted members, compression other than stored and deflate, and
    members or files beyond the size caps. What SB3 then loads is rebuilt from these bytes
    (:func:`load_model`), so it reads exactly what was checked here.
    """
    if not path.is_file():
        what = "no such file" if not path.exists() else "not a regular file"
        raise UsageError(f"{path}: {what}")
    size = path.stat().st_size
    if size > MAX_ARCHIVE_BYTES:
        raise UsageError(f"{path}: {size} bytes (a model.zip has at most {MAX_ARCHIVE_BYTES})")
    raw = path.read_bytes()
    if len(raw) < _EOCD_SIZE or raw[-_EOCD_SIZE : -_EOCD_SIZE + 4] != _EOCD:
        raise UsageError(f"{path}: not a readable zip file (it does not end with one zip end record and no comment)")
    try:
        with zipfile.ZipFile(io.BytesIO(raw)) as archive:
            infos = archive.infolist()
            names = [i.filename for i in infos]
            repeated = sorted({n for n in names if names.count(n) > 1})
            if repeated:
                raise UsageError(f"{path}: members {repeated} appear more than once; refusing an ambiguous archive")
            unknown = sorted(n for n in names if n not in ARCHIVE_MEMBERS)
            if unknown:
                raise UsageError(
                    f"{path}: unexpected members {[n[:80] for n in unknown[:5]]}; "
                    f"a stable-baselines3 model holds only {', '.join(ARCHIVE_MEMBERS)}"
                )
            if "data" not in names:
                raise UsageError(f"{path}: no 'data' entry; not a stable-baselines3 model")
            if min((i.header_offset for i in infos), default=0) != 0 or archive.comment:
                raise UsageError(f"{path}: bytes before its first member or a comment after it; refusing it")
            members: dict[str, bytes] = {}
            for info in infos:
                if info.flag_bits & 0x1:
                    raise UsageError(f"{path}: member {info.filename!r} is encrypted")
                if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
                    raise UsageError(f"{path}: member {info.filename!r} uses compression {info.compress_type}")
                cap = MAX_DATA_BYTES if info.filename == "data" else MAX_MEMBER_BYTES
                if info.file_size > cap:
                    raise UsageError(f"{path}: member {info.filename!r} has {info.file_size} bytes (at most {cap})")
                members[info.filename] = archive.read(info)  # checks the member's own header name and CRC
            end = max(i.header_offset for i in infos)
            if archive.start_dir < end:
                raise UsageError(f"{path}: its central directory overlaps its members; refusing it")
    except (zipfile.BadZipFile, zipfile.LargeZipFile, NotImplementedError, ValueError, OSError, EOFError) as exc:
        if isinstance(exc, UsageError):
            raise
        raise UsageError(f"{path}: not a readable zip file ({exc})") from None
    return members


def _model_data(path: Path, raw: bytes) -> dict[str, Any]:
    """The ``data`` entry of a model.zip (``raw``, its bytes) as plain JSON; nothing unpickled."""
    try:
        data = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise UsageError(f"{path}: its 'data' entry is not JSON ({type(exc).__name__}: {str(exc)[:200]})") from None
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
    members = read_archive(path)
    data = _model_data(path, members["data"])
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
    # What SB3 reads is rebuilt from the members checked above, with every pickled entry's
    # bytes dropped: even an entry SB3 failed to replace would have nothing to unpickle.
    members["data"] = json.dumps({k: (None if k in custom else v) for k, v in data.items()}).encode()
    rebuilt = io.BytesIO()
    with zipfile.ZipFile(rebuilt, "w", zipfile.ZIP_DEFLATED) as archive:
        for name, content in members.items():
            archive.writestr(name, content)
    rebuilt.seek(0)
    try:
        return cls.load(rebuilt, device=device, custom_objects=custom)
    except (ValueError, KeyError, RuntimeError, AssertionError, zipfile.BadZipFile, pickle.UnpicklingError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise UsageError(f"{path}: not a {algo} model for this env ({type(exc).__name__}: {first[:300]})") from None
