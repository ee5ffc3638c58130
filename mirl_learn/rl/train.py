"""Training a stable-baselines3 agent on the subject's Gymnasium env (:func:`train_rl`).

Seeding: ``set_random_seed(seed)`` (Python, numpy's global generator, torch), the
algorithm's ``seed=`` and each training env's first reset (``seed + i`` for env ``i``,
stable-baselines3's ``make_vec_env`` rule). On CPU with the same thread count and library
versions a run repeats exactly; across machines, thread counts or torch builds the float
reductions may differ in the last bits and the trained weights drift apart (torch makes no
cross-platform promise).
"""

from __future__ import annotations

import inspect
import json
import math
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from mirl_env.files import atomic_open
from mirl_learn.errors import UsageError
from mirl_learn.paths import goal_distance
from mirl_learn.rl.artifacts import (
    ALGOS,
    ENV_JSON,
    ENV_JSON_FORMAT,
    MODEL_ZIP,
    TB_DIR,
    algo_class,
    check_env_id,
    identity,
    require,
    versions,
)

__all__ = ["GoalShaping", "train_rl"]

#: Arguments of the algorithm that :func:`train_rl` sets itself.
_SET_HERE = ("policy", "env", "seed", "verbose", "tensorboard_log")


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


def _importable(env_id: str) -> str:
    """``mirl/...`` ids as ``mirl_env:mirl/...``, so that gym.make imports mirl_env first.

    Needed in SubprocVecEnv's worker processes (forkserver or spawn), which do not share
    the parent's imports and so have no ``mirl`` namespace registered.
    """
    return f"mirl_env:{env_id}" if env_id.startswith("mirl/") else env_id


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


def _check_algo_kwargs(cls: Any, algo: str, kwargs: dict[str, Any]) -> None:
    """UsageError on an option the algorithm does not take (or one :func:`train_rl` sets)."""
    params = inspect.signature(cls.__init__).parameters
    taken = [k for k in kwargs if k in _SET_HERE]
    if taken:
        raise UsageError(f"{algo} options {taken} are set by train_rl itself (the seed is its own argument)")
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        return
    unknown = sorted(set(kwargs) - set(params))
    if unknown:
        allowed = sorted(k for k in params if k not in (*_SET_HERE, "self"))
        raise UsageError(f"{algo} has no options {unknown}; it takes {', '.join(allowed)}")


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
        algo: one of :data:`~mirl_learn.rl.artifacts.ALGOS`; ``maskable-ppo`` uses the env's
            own ``action_masks()``.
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
        raise UsageError(f"unknown algorithm {algo!r}; choose one of {', '.join(ALGOS)}")
    if isinstance(timesteps, bool) or not isinstance(timesteps, int | np.integer) or timesteps < 1:
        raise UsageError(f"timesteps must be a whole number >= 1, got {timesteps!r}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise UsageError(f"seed must be a whole number >= 0, got {seed!r}")
    if not isinstance(n_envs, int) or n_envs < 1:
        raise UsageError(f"n_envs must be a whole number >= 1, got {n_envs!r}")
    if not isinstance(shaping, int | float) or not math.isfinite(shaping) or shaping < 0:
        raise UsageError(f"shaping must be a number >= 0, got {shaping!r}")
    if vec_env not in ("dummy", "subproc"):
        raise UsageError(f"vec_env must be 'dummy' or 'subproc', got {vec_env!r}")
    check_env_id(env_id)
    out = Path(out_dir)
    if (out / MODEL_ZIP).exists() and not overwrite:
        raise FileExistsError(f"{out / MODEL_ZIP} exists; choose another --out or pass --overwrite")
    cls = algo_class(algo)
    _check_algo_kwargs(cls, algo, kwargs)
    utils = require("stable_baselines3.common.utils")
    env_util = require("stable_baselines3.common.env_util")
    vec = require("stable_baselines3.common.vec_env")

    make_kwargs = {"observability": observability, **(env_kwargs or {})}
    try:
        probe = gym.make(env_id, **make_kwargs)  # validates the id and options before any work
    except TypeError as exc:
        if not env_kwargs:
            raise
        raise UsageError(f"--env-kwargs {json.dumps(env_kwargs)}: {env_id} does not take them ({exc})") from None
    base: Any = probe.unwrapped
    ident = identity(base.model)
    config = base.config.model_dump(mode="json")
    probe.close()

    tb: str | None = str(out / TB_DIR)  # made by SB3 when training starts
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
    user_kwargs = dict(kwargs)  # the caller's options (for the message when the algorithm refuses them)
    if algo == "dqn":
        # the default 10^6-transition buffer is ~200 MB for this 25-float observation; no run here needs more than its length
        kwargs.setdefault("buffer_size", int(min(1_000_000, max(10_000, timesteps))))
    kwargs.setdefault("device", "cpu")
    t0 = time.perf_counter()
    try:
        try:
            model = cls("MlpPolicy", venv, seed=seed, verbose=0, tensorboard_log=tb, **kwargs)
        except (AssertionError, TypeError, ValueError) as exc:
            if not user_kwargs:
                raise
            first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
            raise UsageError(
                f"--algo-kwargs {json.dumps(user_kwargs)}: {algo} refused them ({type(exc).__name__}: {first[:300]})"
            ) from None
        out.mkdir(parents=True, exist_ok=True)
        model.learn(
            total_timesteps=int(timesteps),
            callback=_progress_callback(int(timesteps)) if progress else None,
            tb_log_name=algo,
        )
        with atomic_open(out / MODEL_ZIP) as fh:
            model.save(fh)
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
        "versions": versions(),
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    with atomic_open(out / ENV_JSON) as fh:
        fh.write((json.dumps(meta, indent=2, default=str) + "\n").encode("utf-8"))
    return out
