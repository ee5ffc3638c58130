"""Model-free RL baselines: stable-baselines3 agents trained on the subject's Gymnasium env.

The question a reader of the paper asks first: how does learning the patrollers' rewards
compare with simply training an RL agent in the same env on the same partial view? This
module trains one (:func:`train_rl`), reloads it for a given env while refusing one of
another map or observability (:func:`load_rl`), evaluates it with stable-baselines3's
``evaluate_policy`` plus our trial metrics (:func:`evaluate_rl`), and runs many
:func:`~mirl_learn.trial.run_trial` episodes of any method for a comparison table
(:func:`trial_outcomes`, :func:`summarise`). The ``rl`` method of the registry
(:mod:`mirl_learn.methods`) drives L in a trial with a trained model (:class:`RLActor`).

A training run writes one directory::

    DIR/model.zip   the agent (stable-baselines3's own zip format)
    DIR/env.json    the exact env options used: env id, gym.make kwargs, the validated config,
                    map name and hash, observability, algorithm and its kwargs, timesteps,
                    seed, library versions, wall time
    DIR/tb/         TensorBoard logs (``tensorboard --logdir DIR/tb``)

stable-baselines3, sb3-contrib, torch and tensorboard are the optional ``rl`` extra
(``pip install "mirl[rl]"``); they are imported only when a function here needs them, and a
missing one raises :class:`RLDependencyError` saying what to install.

Seeding: ``set_random_seed(seed)`` (Python, numpy's global generator, torch), the
algorithm's ``seed=`` and each training env's first reset (``seed + i`` for env ``i``).
On CPU with the same thread count and library versions a run repeats exactly; across
machines, thread counts or torch builds the float reductions may differ in the last bits
and the trained weights drift apart (torch makes no cross-platform promise).
"""

from __future__ import annotations

import json
import math
import os
import platform
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import numpy.typing as npt

from mirl_env.world import WorldModel
from mirl_learn.metrics import wilson

__all__ = [
    "ALGOS",
    "ENV_JSON",
    "MODEL_ZIP",
    "GoalShaping",
    "RLActor",
    "RLDependencyError",
    "RLEvaluation",
    "evaluate_rl",
    "load_rl",
    "read_env_json",
    "summarise",
    "train_rl",
    "trial_outcomes",
    "wilson",
]

#: The algorithms :func:`train_rl` knows, all with an ``MlpPolicy``.
ALGOS = ("ppo", "dqn", "maskable-ppo")
MODEL_ZIP = "model.zip"
ENV_JSON = "env.json"
TB_DIR = "tb"
ENV_JSON_FORMAT = "mirl-rl/1"


class RLDependencyError(ImportError):
    """stable-baselines3 (or another piece of the ``rl`` extra) is not installed."""


def _require(module: str) -> Any:
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise RLDependencyError(
            f'{module.split(".")[0]} is not installed ({exc}); RL baselines need the rl extra: pip install "mirl[rl]"'
        ) from None


def _algo_class(algo: str) -> Any:
    if algo not in ALGOS:
        raise ValueError(f"unknown algorithm {algo!r}; choose one of {', '.join(ALGOS)}")
    if algo == "maskable-ppo":
        return _require("sb3_contrib").MaskablePPO
    sb3 = _require("stable_baselines3")
    return sb3.PPO if algo == "ppo" else sb3.DQN


def _importable(env_id: str) -> str:
    """``mirl/...`` ids as ``mirl_env:mirl/...``, so that gym.make imports mirl_env first.

    Needed in SubprocVecEnv's worker processes (forkserver or spawn), which do not share
    the parent's imports and so have no ``mirl`` namespace registered.
    """
    return f"mirl_env:{env_id}" if env_id.startswith("mirl/") else env_id


# --- intervals -------------------------------------------------------------------------------------------


# --- what a model was trained on --------------------------------------------------------------------------


def _identity(model: WorldModel) -> dict[str, Any]:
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


def _check_compatible(meta: dict[str, Any], ident: dict[str, Any], out_dir: Path, what: str) -> None:
    """ValueError unless ``ident`` (an env's or a trial's world) matches what ``meta`` was trained on."""
    trained = {k: meta[k] for k in ("map", "map_hash", "observability", "max_steps")}
    a, b = trained["observability"], ident["observability"]
    same_obs = (a is None and b is None) or (a is not None and b is not None and math.isclose(a, b, abs_tol=1e-12))
    if trained["map_hash"] != ident["map_hash"] or not same_obs or trained["max_steps"] != ident["max_steps"]:
        raise ValueError(
            f"model in {out_dir} was trained on {_describe(trained)}; this {what} is {_describe(ident)}. "
            "Train a model for this one with `mirl train-rl` (its --env and --observability)"
        )


def read_env_json(out_dir: str | Path) -> dict[str, Any]:
    """The ``env.json`` of a :func:`train_rl` directory; FileNotFoundError / ValueError saying what is wrong."""
    out = Path(out_dir)
    path = out / ENV_JSON
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file; is {out} a directory written by `mirl train-rl`?")
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from None
    missing = [
        k for k in ("format", "env_id", "algo", "map", "map_hash", "observability", "max_steps") if k not in meta
    ]
    if missing or meta.get("format") != ENV_JSON_FORMAT:
        raise ValueError(f"{path}: not a {ENV_JSON_FORMAT} file (missing {missing or ['format']})")
    if not (out / MODEL_ZIP).is_file():
        raise FileNotFoundError(f"{out / MODEL_ZIP}: no such file (env.json without a model)")
    return dict(meta)


def _write_json_atomic(path: Path, data: dict[str, Any]) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data, indent=2, default=str) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def _versions() -> dict[str, str]:
    import importlib.metadata as md

    def version(dist: str) -> str:
        try:
            return md.version(dist)
        except md.PackageNotFoundError:
            return "not installed"

    dists = ("mirl", "stable-baselines3", "sb3-contrib", "torch", "gymnasium", "numpy", "tensorboard")
    return {"python": platform.python_version()} | {d: version(d) for d in dists}


# --- reward shaping ---------------------------------------------------------------------------------------


class GoalShaping(gym.Wrapper):
    """Potential-based shaping toward the goal (Ng, Harada & Russell 1999), for training only.

    ``r' = r + gamma * Phi(s') - Phi(s)`` with ``Phi(s) = -scale * d(s) / d_max``, where
    ``d`` is L's noiseless shortest-path distance to a goal from its pose (what L knows:
    its own pose and the map) and ``Phi = 0`` at the end of an episode. With ``gamma`` the
    algorithm's discount the optimal policies are those of the unshaped env; the shaping
    only gives the agent a gradient before its first success. Wrap it outside ``Monitor``
    so that logged returns stay unshaped (``train_rl`` does).
    """

    def __init__(self, env: gym.Env, scale: float = 1.0, gamma: float = 0.99):
        super().__init__(env)
        from mirl_learn.paths import goal_distance

        dist = goal_distance(env.unwrapped.model)  # type: ignore[attr-defined]
        d_max = float(dist[np.isfinite(dist)].max()) or 1.0
        self._phi = np.where(np.isfinite(dist), -scale * dist / d_max, -scale).tolist()
        self.gamma = gamma
        self._last = 0.0

    def _potential(self) -> float:
        return float(self._phi[self.env.unwrapped.world.subject])  # type: ignore[attr-defined]

    def reset(self, **kwargs: Any) -> Any:
        out = self.env.reset(**kwargs)
        self._last = self._potential()
        return out

    def step(self, action: Any) -> Any:
        obs, reward, terminated, truncated, info = self.env.step(action)
        phi = 0.0 if terminated else self._potential()
        shaped = float(reward) + self.gamma * phi - self._last
        self._last = phi
        return obs, shaped, terminated, truncated, info


# --- training ---------------------------------------------------------------------------------------------


def _progress_callback(total: int) -> Any:
    """A tqdm progress bar over environment steps (SB3's own needs ``rich``, which we do not)."""
    from stable_baselines3.common.callbacks import BaseCallback
    from tqdm.auto import tqdm

    class TqdmProgress(BaseCallback):
        def _on_training_start(self) -> None:
            self.bar = tqdm(total=total, unit="step", desc="training", dynamic_ncols=True)

        def _on_step(self) -> bool:
            self.bar.update(self.training_env.num_envs)
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    return TqdmProgress()


def train_rl(
    env_id: str,
    algo: str,
    timesteps: int,
    seed: int,
    observability: float | None,
    out_dir: str | Path,
    *,
    n_envs: int = 1,
    progress: bool = True,
    vec_env: str = "dummy",
    env_kwargs: dict[str, Any] | None = None,
    shaping: float = 0.0,
    overwrite: bool = False,
    **kwargs: Any,
) -> Path:
    """Train ``algo`` (``ppo``, ``dqn`` or ``maskable-ppo``, MlpPolicy) for ``timesteps`` env steps.

    Args:
        env_id: a Gymnasium id, e.g. ``"mirl/Penetrate-Hallway-v0"``.
        algo: one of :data:`ALGOS`; ``maskable-ppo`` uses the env's own ``action_masks()``.
        timesteps: total environment steps (over all ``n_envs``).
        seed: seeds torch, numpy, the algorithm and the envs (env ``i`` first resets with ``seed + i``).
        observability: fraction of the patrolled cells L sees, or None for line of sight.
        out_dir: where ``model.zip``, ``env.json`` and ``tb/`` go.
        n_envs: parallel envs; vec_env: ``"dummy"`` (in-process, the fastest for this small
            env) or ``"subproc"`` (one process each; called from a script, that script needs
            the ``if __name__ == "__main__":`` guard, as with any multiprocessing start).
        progress: show a tqdm progress bar.
        env_kwargs: further ``gym.make`` options (e.g. ``max_steps``), recorded in env.json.
        shaping: scale of :class:`GoalShaping` during training (0, the default: none; the
            env's own sparse reward). Evaluation always uses the unshaped env.
        overwrite: replace a model already in ``out_dir`` (else FileExistsError).
        **kwargs: passed to the algorithm (``learning_rate=``, ``n_steps=``, ...).

    Returns:
        ``out_dir`` as a Path.
    """
    if algo not in ALGOS:
        raise ValueError(f"unknown algorithm {algo!r}; choose one of {', '.join(ALGOS)}")
    if isinstance(timesteps, bool) or not isinstance(timesteps, int | np.integer) or timesteps < 1:
        raise ValueError(f"timesteps must be a whole number >= 1, got {timesteps!r}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be a whole number >= 0, got {seed!r}")
    if not isinstance(n_envs, int) or n_envs < 1:
        raise ValueError(f"n_envs must be a whole number >= 1, got {n_envs!r}")
    if not isinstance(shaping, int | float) or not math.isfinite(shaping) or shaping < 0:
        raise ValueError(f"shaping must be a number >= 0, got {shaping!r}")
    if vec_env not in ("dummy", "subproc"):
        raise ValueError(f"vec_env must be 'dummy' or 'subproc', got {vec_env!r}")
    out = Path(out_dir)
    if (out / MODEL_ZIP).exists() and not overwrite:
        raise FileExistsError(f"{out / MODEL_ZIP} exists; choose another --out or pass --overwrite")
    algo_cls = _algo_class(algo)
    import mirl_env  # noqa: F401  (registers the ids in this process)

    utils = _require("stable_baselines3.common.utils")
    env_util = _require("stable_baselines3.common.env_util")
    vec = _require("stable_baselines3.common.vec_env")

    make_kwargs = {"observability": observability, **(env_kwargs or {})}
    probe = gym.make(env_id, **make_kwargs)  # validates the id and options before any work
    base: Any = probe.unwrapped
    ident = _identity(base.model)
    config = base.config.model_dump(mode="json")
    probe.close()

    out.mkdir(parents=True, exist_ok=True)
    tb: str | None = str(out / TB_DIR)
    try:
        import tensorboard  # noqa: F401
    except ImportError:
        import warnings

        warnings.warn(
            'tensorboard is not installed: training without TensorBoard logs (pip install "mirl[rl]")', stacklevel=2
        )
        tb = None

    utils.set_random_seed(seed)
    gamma = float(kwargs.get("gamma", 0.99))  # PPO's and DQN's default discount
    venv = env_util.make_vec_env(
        _importable(env_id) if vec_env == "subproc" else env_id,
        n_envs=n_envs,
        seed=seed,
        env_kwargs=make_kwargs,
        vec_env_cls=vec.SubprocVecEnv if vec_env == "subproc" else vec.DummyVecEnv,
        wrapper_class=GoalShaping if shaping > 0 else None,
        wrapper_kwargs={"scale": float(shaping), "gamma": gamma} if shaping > 0 else None,
    )
    if algo == "dqn":
        # the default 10^6-transition buffer is ~200 MB for this 25-float observation; no run here needs more than its length
        kwargs.setdefault("buffer_size", int(min(1_000_000, max(10_000, timesteps))))
    kwargs.setdefault("device", "cpu")
    t0 = time.perf_counter()
    try:
        model = algo_cls("MlpPolicy", venv, seed=seed, verbose=0, tensorboard_log=tb, **kwargs)
        model.learn(
            total_timesteps=int(timesteps),
            callback=_progress_callback(int(timesteps)) if progress else None,
            tb_log_name=algo,
        )
        tmp = out / f".model.{os.getpid()}.tmp.zip"
        model.save(tmp)
        os.replace(tmp, out / MODEL_ZIP)
    finally:
        venv.close()
    seconds = time.perf_counter() - t0
    meta = {
        "format": ENV_JSON_FORMAT,
        "env_id": env_id,
        "env_kwargs": make_kwargs,
        **ident,
        "config": config,
        "algo": algo,
        "policy": "MlpPolicy",
        "algo_kwargs": kwargs,
        "timesteps": int(timesteps),
        "seed": int(seed),
        "n_envs": n_envs,
        "vec_env": vec_env,
        "shaping": {"kind": "goal-distance potential", "scale": float(shaping), "gamma": gamma} if shaping else None,
        "tensorboard": None if tb is None else TB_DIR,
        "train_seconds": round(seconds, 2),
        "versions": _versions(),
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    _write_json_atomic(out / ENV_JSON, meta)
    return out


# --- loading and acting -----------------------------------------------------------------------------------


def load_rl(out_dir: str | Path, env: Any, *, device: str = "cpu") -> Any:
    """The trained model in ``out_dir``, after checking that ``env`` is the world it was trained for.

    ``env`` is a Gymnasium env of ours (possibly wrapped). Raises ValueError when its map
    (by hash), observability or ``max_steps`` differ from ``env.json``: the observation
    vector would mean something else there.
    """
    out = Path(out_dir)
    meta = read_env_json(out)
    base = getattr(env, "unwrapped", env)
    model = getattr(base, "model", None)
    if not isinstance(model, WorldModel):
        raise ValueError(f"load_rl needs one of mirl's Gymnasium envs, got {type(env).__name__}")
    _check_compatible(meta, _identity(model), out, "env")
    return _algo_class(meta["algo"]).load(out / MODEL_ZIP, device=device)


class RLActor:
    """A trained agent acting on subject observations (what the ``rl`` method drives L with)."""

    def __init__(self, out_dir: str | Path, model: WorldModel, *, deterministic: bool = True, device: str = "cpu"):
        self.out_dir = Path(out_dir)
        self.meta = read_env_json(self.out_dir)
        _check_compatible(self.meta, _identity(model), self.out_dir, "trial's world")
        self.algo = self.meta["algo"]
        self.model = _algo_class(self.algo).load(self.out_dir / MODEL_ZIP, device=device)
        self.deterministic = deterministic

    def act(self, observation: npt.NDArray[np.float32], action_mask: npt.NDArray[np.int8] | None = None) -> int:
        """The model's action for one observation (``action_mask`` is used by maskable-ppo only)."""
        if self.algo == "maskable-ppo" and action_mask is not None:
            action, _ = self.model.predict(
                observation, deterministic=self.deterministic, action_masks=np.asarray(action_mask, dtype=bool)
            )
        else:
            action, _ = self.model.predict(observation, deterministic=self.deterministic)
        return int(action)


# --- evaluation -------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RLEvaluation:
    """A trained agent over ``n_episodes`` episodes of the gym env, with 95% Wilson intervals."""

    out_dir: str
    env_id: str
    algo: str
    observability: float | None
    n_episodes: int
    seed: int
    deterministic: bool
    mean_reward: float
    std_reward: float
    successes: int
    detections: int
    timeouts: int
    success_ci: tuple[float, float]
    detection_ci: tuple[float, float]
    timeout_ci: tuple[float, float]
    mean_length: float

    @property
    def success_rate(self) -> float:
        return self.successes / self.n_episodes

    @property
    def detection_rate(self) -> float:
        return self.detections / self.n_episodes

    @property
    def timeout_rate(self) -> float:
        return self.timeouts / self.n_episodes

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d |= {
            "success_rate": self.success_rate,
            "detection_rate": self.detection_rate,
            "timeout_rate": self.timeout_rate,
        }
        for k in ("success_ci", "detection_ci", "timeout_ci"):
            d[k] = list(d[k])
        return d

    def summary(self) -> str:
        def pct(k: int, ci: tuple[float, float]) -> str:
            return f"{k / self.n_episodes:.1%} [{ci[0]:.1%}, {ci[1]:.1%}]"

        return (
            f"{self.n_episodes} episodes (seed {self.seed}): success {pct(self.successes, self.success_ci)}, "
            f"detected {pct(self.detections, self.detection_ci)}, timeout {pct(self.timeouts, self.timeout_ci)}, "
            f"mean length {self.mean_length:.1f}, mean reward {self.mean_reward:+.3f}"
        )


def evaluate_rl(
    out_dir: str | Path,
    env_id: str | None = None,
    n_episodes: int = 200,
    seed: int = 0,
    deterministic: bool = True,
    **env_kwargs: Any,
) -> RLEvaluation:
    """Evaluate the model in ``out_dir`` on ``n_episodes`` episodes with SB3's ``evaluate_policy``.

    The env is ``env_id`` (default: the one trained on) made with the options in env.json,
    updated by ``env_kwargs``; a model of another map or observability is refused
    (:func:`load_rl`). One env runs the episodes in turn, its first reset seeded by
    ``seed`` and torch's generator by ``set_random_seed(seed)``, so the same call gives
    the same numbers. maskable-ppo is evaluated with its masks (sb3-contrib's
    ``evaluate_policy``). An episode's outcome is read from the env's last ``info``:
    ``at_goal`` (success), ``detected``, or neither (the time limit).
    """
    if isinstance(n_episodes, bool) or not isinstance(n_episodes, int) or n_episodes < 1:
        raise ValueError(f"n_episodes must be a whole number >= 1, got {n_episodes!r}")
    meta = read_env_json(out_dir)
    _algo_class(meta["algo"])  # RLDependencyError now if the rl extra is missing
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import DummyVecEnv

    import mirl_env  # noqa: F401  (registers the ids)

    env_id = env_id or meta["env_id"]
    make_kwargs = {**meta.get("env_kwargs", {}), **env_kwargs}
    env = Monitor(gym.make(env_id, **make_kwargs))
    model = load_rl(out_dir, env)
    model_identity = _identity(env.unwrapped.model)  # type: ignore[attr-defined]
    venv = DummyVecEnv([lambda: env])
    venv.seed(seed)
    set_random_seed(seed)
    outcomes: list[str] = []

    def on_step(local: dict[str, Any], _globals: dict[str, Any]) -> None:
        if local["done"]:
            info = local["info"]
            outcomes.append("goal" if info.get("at_goal") else "detected" if info.get("detected") else "timeout")

    evaluate: Any
    if meta["algo"] == "maskable-ppo":
        from sb3_contrib.common.maskable.evaluation import evaluate_policy as evaluate
    else:
        from stable_baselines3.common.evaluation import evaluate_policy as evaluate
    try:
        rewards, lengths = evaluate(
            model,
            venv,
            n_eval_episodes=n_episodes,
            deterministic=deterministic,
            return_episode_rewards=True,
            callback=on_step,
            warn=False,
        )
    finally:
        venv.close()
    if len(outcomes) != n_episodes:  # pragma: no cover - a change in SB3's callback protocol
        raise RuntimeError(f"counted {len(outcomes)} episode ends for {n_episodes} episodes")
    k = {o: outcomes.count(o) for o in ("goal", "detected", "timeout")}
    return RLEvaluation(
        out_dir=str(out_dir),
        env_id=env_id,
        algo=meta["algo"],
        observability=model_identity["observability"],
        n_episodes=n_episodes,
        seed=seed,
        deterministic=deterministic,
        mean_reward=float(np.mean(rewards)),
        std_reward=float(np.std(rewards)),
        successes=k["goal"],
        detections=k["detected"],
        timeouts=k["timeout"],
        success_ci=wilson(k["goal"], n_episodes),
        detection_ci=wilson(k["detected"], n_episodes),
        timeout_ci=wilson(k["timeout"], n_episodes),
        mean_length=float(np.mean(lengths)),
    )


# --- comparison with the trial methods --------------------------------------------------------------------


def _one_trial(job: tuple[str, str, float | None, int, int, dict[str, Any]]) -> dict[str, Any]:
    from mirl_learn.trial import run_trial

    config, method, observability, observe_steps, seed, options = job
    r = run_trial(
        config,
        method,
        observability=observability,
        observe_steps=observe_steps,
        seed=seed,
        method_options=options or None,
    )
    return {
        "config": r.config,
        "method": method,
        "model": options.get("model"),
        "observability": r.observability,
        "observe_steps": observe_steps,
        "seed": seed,
        "outcome": r.outcome,
        "steps": r.steps,
        "go_time": r.go_time,
        "total_s": round(r.timings["total_s"], 3),
    }


def trial_outcomes(
    config: str,
    method: str,
    seeds: Sequence[int],
    *,
    observability: float | None,
    observe_steps: int = 200,
    method_options: dict[str, Any] | None = None,
    workers: int = 1,
) -> list[dict[str, Any]]:
    """One :func:`~mirl_learn.trial.run_trial` per seed; a row per trial (outcome, steps, go time).

    The same seeds give every method the same patroller starts (paired episodes). With
    ``workers > 1`` the trials run in a process pool; rows come back in seed order.
    """
    jobs = [(config, method, observability, observe_steps, int(s), dict(method_options or {})) for s in seeds]
    if workers <= 1:
        return [_one_trial(j) for j in jobs]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(_one_trial, jobs))


def summarise(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Success, detection and timeout rates of trial rows (or of an :class:`RLEvaluation`'s
    outcomes), each with its 95% Wilson interval, and the mean episode length."""
    n = len(rows)
    out: dict[str, Any] = {"n": n}
    for key, outcome in (("success", "goal"), ("detected", "detected"), ("timeout", "timeout")):
        k = sum(r["outcome"] == outcome for r in rows)
        lo, hi = wilson(k, n)
        out |= {f"{key}": k, f"{key}_rate": k / n if n else 0.0, f"{key}_ci": [lo, hi]}
    out["mean_steps"] = float(np.mean([r["steps"] for r in rows])) if n else 0.0
    return out
