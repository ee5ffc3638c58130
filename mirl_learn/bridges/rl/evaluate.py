"""Loading a trained agent for an env (:func:`load_rl`), evaluating it there with
stable-baselines3's ``evaluate_policy`` (:func:`evaluate_rl`), and comparing any methods
on the same trials (:func:`trial_outcomes`, through the sweep's one trial runner)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from mirl_env.world import WorldModel
from mirl_learn.bridges.rl.artifacts import (
    algo_class,
    check_compatible,
    check_env_id,
    identity,
    load_model,
    read_env_json,
)
from mirl_learn.bridges.rl.names import BASELINES
from mirl_learn.bridges.rl.wrappers import input_size, wrap_env
from mirl_learn.errors import UsageError
from mirl_learn.experiments.sweep import run_trials, seeded_trials
from mirl_learn.statistics import mcnemar_p, wilson

__all__ = [
    "BASELINES",
    "RLEvaluation",
    "evaluate_baseline",
    "evaluate_rl",
    "load_rl",
    "make_eval_env",
    "mcnemar",
    "model_observation_space",
    "outcome_of",
    "trial_outcomes",
]


def load_rl(out_dir: str | Path, env: Any, *, device: str = "cpu") -> Any:
    """The trained model in ``out_dir``, after checking that ``env`` is the world it was trained for.

    ``env`` is a Gymnasium env of ours (possibly wrapped). Raises UsageError (a ValueError)
    when its map (by hash), observability or ``max_steps`` differ from ``env.json``: the
    observation vector would mean something else there. Nothing in ``model.zip`` is
    unpickled (:func:`~mirl_learn.bridges.rl.artifacts.load_model`).
    """
    out = Path(out_dir)
    meta = read_env_json(out)
    base = getattr(env, "unwrapped", env)
    model = getattr(base, "model", None)
    if not isinstance(model, WorldModel):
        raise UsageError(f"load_rl needs one of mirl's Gymnasium envs, got {type(env).__name__}")
    check_compatible(meta, identity(model), out, "env")
    return load_model(out, meta["algo"], model_observation_space(meta, base), env.action_space, device=device)


def model_observation_space(meta: dict[str, Any], base: Any) -> spaces.Box:
    """The observation space the model of ``meta`` (an env.json) reads in the env ``base``:
    the env's own, or its :class:`~mirl_learn.bridges.rl.wrappers.HistoryStack` (``wrappers.stack``),
    with the projected watch after it (``wrappers.watch``)."""
    size = input_size(meta, int(base.observation_space.shape[0]))
    return spaces.Box(0.0, 1.0, shape=(size,), dtype=np.float32)


def make_eval_env(out_dir: str | Path, env_id: str | None = None, **env_kwargs: Any) -> gym.Env:
    """The env a trained model is evaluated in: ``env_id`` (default: the one it was trained
    on) with env.json's options updated by ``env_kwargs``, in ``Monitor`` and the wrappers
    that shape what the model sees (:func:`~mirl_learn.bridges.rl.wrappers.wrap_env`, ``training=False``:
    its stack; the env's own reward, no shaping, no curriculum)."""
    meta = read_env_json(out_dir)
    from stable_baselines3.common.monitor import Monitor

    env_id = env_id or meta["env_id"]
    check_env_id(env_id)
    make_kwargs = {**meta.get("env_kwargs", {}), **env_kwargs}
    env = gym.make(env_id, **make_kwargs)
    if not env_kwargs:  # the world env.json names must be the world its env id and options make
        check_compatible(meta, identity(env.unwrapped.model), Path(out_dir), f"env ({env_id})")  # type: ignore[attr-defined]
    return wrap_env(Monitor(env), meta.get("wrappers"), training=False)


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
    #: each episode's outcome, in order ("goal", "detected", "timeout")
    outcomes: tuple[str, ...] = ()
    #: the episode seeds of a paired evaluation (``seeds=``), else None
    seeds: tuple[int, ...] | None = None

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
        for k in ("success_ci", "detection_ci", "timeout_ci", "outcomes"):
            d[k] = list(d[k])
        d["seeds"] = None if self.seeds is None else list(self.seeds)
        return d

    def summary(self) -> str:
        def pct(k: int, ci: tuple[float, float]) -> str:
            return f"{k / self.n_episodes:.1%} [{ci[0]:.1%}, {ci[1]:.1%}]"

        which = f"seeds {self.seeds[0]}..{self.seeds[-1]}" if self.seeds else f"seed {self.seed}"
        return (
            f"{self.n_episodes} episodes ({which}): success {pct(self.successes, self.success_ci)}, "
            f"detected {pct(self.detections, self.detection_ci)}, timeout {pct(self.timeouts, self.timeout_ci)}, "
            f"mean length {self.mean_length:.1f}, mean reward {self.mean_reward:+.3f}"
        )


def evaluate_rl(
    out_dir: str | Path,
    env_id: str | None = None,
    n_episodes: int = 200,
    seed: int = 0,
    deterministic: bool = True,
    *,
    seeds: Sequence[int] | None = None,
    **env_kwargs: Any,
) -> RLEvaluation:
    """Evaluate the model in ``out_dir`` on ``n_episodes`` episodes with SB3's ``evaluate_policy``.

    The env is ``env_id`` (default: the one trained on) made with the options in env.json,
    updated by ``env_kwargs``, in the wrappers that make the model's input
    (:func:`make_eval_env`: its history stack; the env's own reward, no curriculum); a model
    of another map or observability is refused (:func:`load_rl`). One env runs the episodes
    in turn, its first reset seeded by ``seed`` and torch's generator by
    ``set_random_seed(seed)``, so the same call gives the same numbers. maskable-ppo is
    evaluated with its masks (sb3-contrib's ``evaluate_policy``). An episode's outcome is
    read from the env's last ``info``: ``detected``, else ``at_goal`` (success), else the
    time limit (the trials' rule).

    With ``seeds``, each episode instead starts from its own ``reset(seed=s)``, one per seed
    (``n_episodes`` is then ``len(seeds)``, ``seed`` seeds torch only): the same seeds give
    every agent, and :func:`evaluate_baseline`, the same episodes (L's actions do not change
    what the patrollers draw), for a paired comparison (:func:`mcnemar`).
    """
    if seeds is not None:
        seeds = [int(x) for x in seeds]
        n_episodes = len(seeds)
    if isinstance(n_episodes, bool) or not isinstance(n_episodes, int) or n_episodes < 1:
        raise UsageError(f"n_episodes must be a whole number >= 1, got {n_episodes!r}")
    meta = read_env_json(out_dir)
    algo_class(meta["algo"])  # RLDependencyError now if the rl extra is missing
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import DummyVecEnv

    env_id = env_id or meta["env_id"]
    env = make_eval_env(out_dir, env_id, **env_kwargs)
    model = load_rl(out_dir, env)
    model_identity = identity(env.unwrapped.model)  # type: ignore[attr-defined]
    set_random_seed(seed)
    if seeds is not None:
        masked = meta["algo"] == "maskable-ppo"

        def act(obs: Any, e: gym.Env) -> int:
            kw = {"action_masks": e.unwrapped.action_masks().astype(bool)} if masked else {}  # type: ignore[attr-defined]
            return int(model.predict(obs, deterministic=deterministic, **kw)[0])

        outcomes, rewards, lengths = _seeded_episodes(env, act, seeds)
    else:
        venv = DummyVecEnv([lambda: env])
        venv.seed(seed)
        outcomes = []

        def on_step(local: dict[str, Any], _globals: dict[str, Any]) -> None:
            if local["done"]:
                outcomes.append(outcome_of(local["info"]))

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
    return _evaluation(
        str(out_dir), env_id, meta["algo"], model_identity, seed, deterministic, outcomes, rewards, lengths, seeds
    )


def outcome_of(info: dict[str, Any]) -> str:
    """``"detected"``, ``"goal"`` or ``"timeout"`` from an episode's last info (detection first,
    as :func:`mirl_env.rollout` and the env's reward count a step that is both)."""
    return "detected" if info.get("detected") else "goal" if info.get("at_goal") else "timeout"


def _seeded_episodes(env: gym.Env, act: Any, seeds: Sequence[int]) -> tuple[list[str], list[float], list[int]]:
    """One episode per seed (``reset(seed=s)``) with ``act(obs, env)``: outcomes, returns, lengths."""
    outcomes, rewards, lengths = [], [], []
    for s in seeds:
        obs, info = env.reset(seed=int(s))
        total, steps = 0.0, 0
        while True:
            obs, r, terminated, truncated, info = env.step(act(obs, env))
            total += float(r)
            steps += 1
            if terminated or truncated:
                break
        outcomes.append(outcome_of(info))
        rewards.append(total)
        lengths.append(steps)
    return outcomes, rewards, lengths


def _evaluation(
    out_dir: str,
    env_id: str,
    algo: str,
    ident: dict[str, Any],
    seed: int,
    deterministic: bool,
    outcomes: list[str],
    rewards: Sequence[float],
    lengths: Sequence[int],
    seeds: Sequence[int] | None,
) -> RLEvaluation:
    n = len(outcomes)
    k = {o: outcomes.count(o) for o in ("goal", "detected", "timeout")}
    return RLEvaluation(
        out_dir=out_dir,
        env_id=env_id,
        algo=algo,
        observability=ident["observability"],
        n_episodes=n,
        seed=seed,
        deterministic=deterministic,
        mean_reward=float(np.mean(rewards)),
        std_reward=float(np.std(rewards)),
        successes=k["goal"],
        detections=k["detected"],
        timeouts=k["timeout"],
        success_ci=wilson(k["goal"], n),
        detection_ci=wilson(k["detected"], n),
        timeout_ci=wilson(k["timeout"], n),
        mean_length=float(np.mean(lengths)),
        outcomes=tuple(outcomes),
        seeds=None if seeds is None else tuple(int(x) for x in seeds),
    )


def evaluate_baseline(
    name: str,
    env_id: str,
    seeds: Sequence[int],
    *,
    observability: float | None,
    observe_steps: int = 100,
    window: int = 40,
    rng_seed: int = 0,
    **env_kwargs: Any,
) -> RLEvaluation:
    """A scripted L of :data:`BASELINES` on one episode per seed of ``env_id`` (the episodes
    :func:`evaluate_rl` plays with the same ``seeds``).

    ``shortest-path`` follows :func:`~mirl_learn.subject.paths.shortest_path_policy` from t = 0
    (the rl docs' "shortest path from t = 0"); ``random-actions`` samples uniformly from a
    generator seeded by ``rng_seed``; ``random`` waits at S for ``observe_steps`` steps and a
    further uniform 0 .. ``window`` steps (from the same generator), then takes the shortest
    path, as the ``random`` method of a trial does (the benchmark's lower bound: observe
    100 steps at observability 1.0, 50 at 0.14; ``window`` is the trials' default 40).
    """
    from mirl_learn.subject.paths import shortest_path_policy

    if name not in BASELINES:
        raise UsageError(f"unknown baseline {name!r}; choose one of {', '.join(BASELINES)}")
    check_env_id(env_id)
    env = gym.make(env_id, observability=observability, **env_kwargs)
    base: Any = env.unwrapped
    shortest = shortest_path_policy(base.model).tolist()
    rng = np.random.default_rng(rng_seed)
    go_at = [0]

    def act(_obs: Any, e: gym.Env) -> int:
        world = base.world
        if name == "random-actions":
            return int(rng.integers(5))
        if world.t == 0:
            go_at[0] = 0 if name == "shortest-path" else observe_steps + int(rng.integers(0, window + 1))
        return 1 if world.t < go_at[0] else int(shortest[world.subject])

    outcomes, rewards, lengths = _seeded_episodes(env, act, seeds)
    return _evaluation(name, env_id, name, identity(base.model), rng_seed, True, outcomes, rewards, lengths, seeds)


def mcnemar(a: RLEvaluation, b: RLEvaluation) -> dict[str, Any]:
    """Exact McNemar test of two paired evaluations (the same ``seeds``): ``only_a`` episodes
    that only ``a`` won, ``only_b`` those only ``b`` won, the two-sided p."""
    if a.seeds is None or a.seeds != b.seeds:
        raise UsageError("mcnemar needs two evaluations on the same seeds (evaluate_rl / evaluate_baseline seeds=)")
    wa = [o == "goal" for o in a.outcomes]
    wb = [o == "goal" for o in b.outcomes]
    only_a = sum(x and not y for x, y in zip(wa, wb, strict=True))
    only_b = sum(y and not x for x, y in zip(wa, wb, strict=True))
    return {"n": len(wa), "only_a": only_a, "only_b": only_b, "p": mcnemar_p(only_a, only_b)}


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
    """The sweep's result row (:func:`mirl_learn.experiments.sweep.run_one`) of one trial per episode seed,
    in seed order, with the ``model`` option (for ``rl``) as one more column.

    The same seeds give every method the same episodes (paired comparisons). With
    ``workers > 1`` the trials run in a process pool. A trial that fails raises RuntimeError
    with its error.
    """
    todo = seeded_trials(
        config,
        method,
        seeds,
        observability=observability,
        observe_steps=observe_steps,
        method_options=method_options,
    )
    order = {t.trial_id: i for i, t in enumerate(todo)}
    rows = sorted(run_trials(todo, workers=workers), key=lambda r: order[r["trial_id"]])
    failed = [r for r in rows if r["error"]]
    if failed:
        raise RuntimeError(f"{len(failed)} of {len(rows)} trials of {method} failed; the first: {failed[0]['error']}")
    model = (method_options or {}).get("model")
    return [r | {"model": model} for r in rows]
