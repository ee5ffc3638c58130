"""Training a stable-baselines3 agent on the subject's Gymnasium env (:func:`train_rl`).

Seeding: ``set_random_seed(seed)`` (Python, numpy's global generator, torch), the
algorithm's ``seed=`` and each training env's first reset (``seed + i`` for env ``i``,
stable-baselines3's ``make_vec_env`` rule). On CPU with the same thread count and library
versions a run repeats exactly; across machines, thread counts or torch builds the float
reductions may differ in the last bits and the trained weights drift apart (torch makes no
cross-platform promise).
"""

from __future__ import annotations

import functools
import inspect
import json
import math
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from mirl_env.files import atomic_open
from mirl_learn.bridges.rl.artifacts import (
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
from mirl_learn.bridges.rl.watch import check_watch, fit_pool
from mirl_learn.bridges.rl.wrappers import GoalShaping, check_wrapper_options, wrap_env, wrapper_record
from mirl_learn.errors import UsageError

__all__ = ["TRAINING_CSV", "GoalShaping", "train_rl"]

#: The learning curve a run writes beside its model (:class:`_TrainingLog`).
TRAINING_CSV = "training.csv"
_CSV_FIELDS = (
    "steps",
    "seconds",
    "steps_per_s",
    "episodes",
    "success",
    "detected",
    "timeout",
    "from_s_episodes",
    "from_s_success",
    "from_s_detected",
    "from_s_mean_steps",
    "d_max",
)

#: Arguments of the algorithm that :func:`train_rl` sets itself.
_SET_HERE = ("policy", "env", "seed", "verbose", "tensorboard_log")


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


def _training_log(total: int, path: Path, every: int, curriculum: bool) -> Any:
    """A callback that writes the learning curve to ``path`` (CSV, one row every ``every`` steps)
    and TensorBoard (``mirl/*``), and moves the curriculum on (``set_progress``) at every rollout.

    Each row counts the episodes that ended since the last row: success (a goal reached
    undetected), detected, timeout; the same for the episodes the agent played from S
    (``walked == 0``, the benchmark's episodes; all of them without a curriculum) with their
    mean length; and the curriculum's farthest start then (``d_max``, steps to a goal).
    Actions are the policy's samples (training), not its deterministic choice.
    """
    import csv

    from stable_baselines3.common.callbacks import BaseCallback

    class TrainingLog(BaseCallback):
        def _on_training_start(self) -> None:
            self.t0 = time.perf_counter()
            self.fh = path.open("w", newline="", encoding="utf-8")
            self.writer = csv.DictWriter(self.fh, fieldnames=list(_CSV_FIELDS))
            self.writer.writeheader()
            self.last_steps, self.last_t = 0, self.t0
            self.d_max = 0
            self._zero()
            self._progress()

        def _zero(self) -> None:
            self.n = dict.fromkeys(("episodes", "goal", "detected", "timeout", "s", "s_goal", "s_detected", "s_len"), 0)

        def _progress(self) -> None:
            if curriculum:
                p = self.num_timesteps / total
                self.training_env.env_method("set_progress", p)
                self.d_max = int(self.training_env.get_attr("d_max", [0])[0])

        def _on_rollout_start(self) -> None:
            self._progress()

        def _on_step(self) -> bool:
            dones = self.locals["dones"]
            if dones.any():
                infos = self.locals["infos"]
                for i in np.flatnonzero(dones):
                    info = infos[i]
                    outcome = "detected" if info.get("detected") else "goal" if info.get("at_goal") else "timeout"
                    n = self.n
                    n["episodes"] += 1
                    n[outcome] += 1
                    if info.get("walked", 0) == 0:
                        n["s"] += 1
                        n["s_goal"] += outcome == "goal"
                        n["s_detected"] += outcome == "detected"
                        n["s_len"] += int(info.get("t", 0))
            if self.num_timesteps - self.last_steps >= every:
                self._row()
            return True

        def _row(self) -> None:
            now = time.perf_counter()
            n = self.n
            eps, s = max(n["episodes"], 1), max(n["s"], 1)
            row = {
                "steps": self.num_timesteps,
                "seconds": round(now - self.t0, 1),
                "steps_per_s": round((self.num_timesteps - self.last_steps) / max(now - self.last_t, 1e-9), 1),
                "episodes": n["episodes"],
                "success": round(n["goal"] / eps, 4),
                "detected": round(n["detected"] / eps, 4),
                "timeout": round(n["timeout"] / eps, 4),
                "from_s_episodes": n["s"],
                "from_s_success": round(n["s_goal"] / s, 4),
                "from_s_detected": round(n["s_detected"] / s, 4),
                "from_s_mean_steps": round(n["s_len"] / s, 1),
                "d_max": self.d_max,
            }
            self.writer.writerow(row)
            self.fh.flush()
            for k in ("success", "from_s_success", "from_s_detected", "d_max", "steps_per_s"):
                self.logger.record(f"mirl/{k}", row[k])
            self.last_steps, self.last_t = self.num_timesteps, now
            self._zero()

        def _on_training_end(self) -> None:
            if self.n["episodes"]:
                self._row()
            self.fh.close()

    return TrainingLog()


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
    reward: str = "benchmark",
    step_cost: float = 0.0,
    stack: int = 1,
    stack_stride: int = 1,
    curriculum: str = "none",
    curriculum_options: dict[str, Any] | None = None,
    log_every: int | None = None,
    demonstrations: str | Path | None = None,
    bc_epochs: int = 20,
    bc_value_weight: float = 0.0,
    watch: Mapping[str, Any] | None = None,
    watch_pool: int = 64,
    watch_pool_seed: int = 900_000,
    overwrite: bool = False,
    **kwargs: Any,
) -> Path:
    """Train ``algo`` (``ppo``, ``dqn`` or ``maskable-ppo``, MlpPolicy) for ``timesteps`` env steps.

    Args:
        env_id: a Gymnasium id, e.g. ``"mirl/Penetrate-Hallway-v0"``.
        algo: one of :data:`~mirl_learn.bridges.rl.artifacts.ALGOS`; ``maskable-ppo`` uses the env's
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
        shaping: scale of :class:`GoalShaping` during training (0, the default: none). Its
            potential is kept at the end of an episode (the fix of the first release's rule,
            which zeroed it; see the class). Evaluation always uses the unshaped env.
        reward: ``"benchmark"`` (the default): :class:`~mirl_learn.bridges.rl.wrappers.BenchmarkReward`,
            1 on reaching a goal undetected, 0 for a detection or a timeout, what a trial
            scores; ``"env"``: the env's own (+1 goal, ``subject.detection_reward``, 0).
        step_cost: taken off every step of the benchmark reward (default 0).
        stack: observations in the agent's input (:class:`~mirl_learn.bridges.rl.wrappers.HistoryStack`;
            1, the default: the observation alone); stack_stride: steps between them.
        curriculum: ``"none"`` or ``"path"``: :class:`~mirl_learn.bridges.rl.wrappers.StartCurriculum`
            (L walked toward the goal first, the agent taking over near it, then farther
            back, back to S), with ``curriculum_options`` ``from_s`` (0.25), ``ramp`` (0.5)
            and ``near`` (3).
        log_every: steps between two rows of the learning curve ``training.csv`` (default:
            ``timesteps / 100``, at least 2048).
        demonstrations: a demonstration file (:mod:`mirl_learn.bridges.rl.demos`, made with the
            same stack) to behaviour-clone for ``bc_epochs`` epochs before training
            (ppo and maskable-ppo only): the warm start. ``bc_value_weight`` (default 0)
            also fits the value to the demonstrations' returns; with demonstrations of
            successes only (the planners') that value is the demonstrator's, too high for
            the clone, so by default PPO's critic learns from its own rollouts.
        watch: the hybrid agent: append L's projected watch to the input
            (:mod:`mirl_learn.bridges.rl.watch`; options as :data:`~mirl_learn.bridges.rl.watch.WATCH_DEFAULTS`,
            ``{}`` for the defaults). In training its models come from a pool of
            ``watch_pool`` fits of the watch's learner, on the windows of the episodes seeded
            ``watch_pool_seed, watch_pool_seed + 1, ...`` (recorded in env.json).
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
    check_wrapper_options(reward, step_cost, stack, stack_stride, curriculum, curriculum_options)
    watch_options = None if watch is None else check_watch(watch)
    if watch_options is not None:
        for name, v in (("watch_pool", watch_pool), ("watch_pool_seed", watch_pool_seed)):
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < (1 if name == "watch_pool" else 0):
                raise UsageError(f"{name} must be a whole number >= {1 if name == 'watch_pool' else 0}, got {v!r}")
    if log_every is not None and (isinstance(log_every, bool) or not isinstance(log_every, int) or log_every < 1):
        raise UsageError(f"log_every must be a whole number >= 1, got {log_every!r}")
    every = log_every or max(2048, int(timesteps) // 100)
    demos = None
    if demonstrations is not None:
        from mirl_learn.bridges.rl.demos import load_demonstrations

        if algo == "dqn":
            raise UsageError("demonstrations warm-start an actor-critic: use ppo or maskable-ppo")
        if isinstance(bc_epochs, bool) or not isinstance(bc_epochs, int) or bc_epochs < 1:
            raise UsageError(f"bc_epochs must be a whole number >= 1, got {bc_epochs!r}")
        demos = load_demonstrations(demonstrations)
        made = (demos["meta"].get("frames"), demos["meta"].get("stride"))
        if made != (stack, stack_stride if stack > 1 else made[1]):
            raise UsageError(
                f"{demonstrations} was made with stack {made[0]} stride {made[1]}; this run stacks {stack} stride {stack_stride}"
            )
        made_watch = demos["meta"].get("watch")
        made_watch = None if made_watch is None else check_watch({k: v for k, v in made_watch.items() if k != "pool"})
        if made_watch != watch_options:
            raise UsageError(
                f"{demonstrations} was made with the projected watch {made_watch}; this run's is {watch_options}"
            )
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
    env_config = base.config
    config = env_config.model_dump(mode="json")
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

    pool = None
    watch_record = None
    if watch_options is not None:
        pool_seeds = range(int(watch_pool_seed), int(watch_pool_seed) + int(watch_pool))
        pool = fit_pool(
            env_config,
            watch_options["learner"],
            pool_seeds,
            observability=observability,
            steps=watch_options["fit_at"],
            progress=progress,
        )
        watch_record = watch_options | {"pool": {"size": int(watch_pool), "first_seed": int(watch_pool_seed)}}

    utils.set_random_seed(seed)
    gamma = float(kwargs.get("gamma", 0.99))  # PPO's and DQN's default discount
    record = wrapper_record(
        reward=reward,
        step_cost=step_cost,
        shaping=shaping,
        gamma=gamma,
        stack=stack,
        stack_stride=stack_stride,
        curriculum=curriculum,
        curriculum_options=curriculum_options,
        watch=watch_record,
    )
    venv = env_util.make_vec_env(
        _importable(env_id) if vec_env == "subproc" else env_id,
        n_envs=n_envs,
        seed=seed,
        env_kwargs=make_kwargs,
        vec_env_cls=vec.SubprocVecEnv if vec_env == "subproc" else vec.DummyVecEnv,
        wrapper_class=functools.partial(wrap_env, record=record, training=True, pool=pool),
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
        warm_start = None
        if demos is not None:
            from mirl_learn.bridges.rl.demos import behaviour_clone

            t_bc = time.perf_counter()
            stats = behaviour_clone(model, demos, epochs=bc_epochs, value_weight=bc_value_weight, seed=int(seed))
            warm_start = {
                "demonstrations": str(demonstrations),
                "made_with": demos["meta"],
                "pairs": len(demos["actions"]),
                "epochs": bc_epochs,
                "value_weight": bc_value_weight,
                **{k: round(v, 4) for k, v in stats.items()},
                "seconds": round(time.perf_counter() - t_bc, 2),
            }
        callbacks = [_training_log(int(timesteps), out / TRAINING_CSV, every, curriculum != "none")]
        if progress:
            callbacks.append(_progress_callback(int(timesteps)))
        model.learn(total_timesteps=int(timesteps), callback=callbacks, tb_log_name=algo)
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
        "shaping": record["shaping"],
        "wrappers": record,
        "training_csv": TRAINING_CSV,
        "warm_start": warm_start,
        "tensorboard": None if tb is None else TB_DIR,
        "train_seconds": round(seconds, 2),
        "versions": versions(),
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    with atomic_open(out / ENV_JSON) as fh:
        fh.write((json.dumps(meta, indent=2, default=str) + "\n").encode("utf-8"))
    return out
