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

from mirl_env.world import WorldModel
from mirl_learn.errors import UsageError
from mirl_learn.metrics import wilson
from mirl_learn.rl.artifacts import algo_class, check_compatible, check_env_id, identity, load_model, read_env_json
from mirl_learn.sweep import run_trials, seeded_trials

__all__ = ["RLEvaluation", "evaluate_rl", "load_rl", "trial_outcomes"]


def load_rl(out_dir: str | Path, env: Any, *, device: str = "cpu") -> Any:
    """The trained model in ``out_dir``, after checking that ``env`` is the world it was trained for.

    ``env`` is a Gymnasium env of ours (possibly wrapped). Raises UsageError (a ValueError)
    when its map (by hash), observability or ``max_steps`` differ from ``env.json``: the
    observation vector would mean something else there. Nothing in ``model.zip`` is
    unpickled (:func:`~mirl_learn.rl.artifacts.load_model`).
    """
    out = Path(out_dir)
    meta = read_env_json(out)
    base = getattr(env, "unwrapped", env)
    model = getattr(base, "model", None)
    if not isinstance(model, WorldModel):
        raise UsageError(f"load_rl needs one of mirl's Gymnasium envs, got {type(env).__name__}")
    check_compatible(meta, identity(model), out, "env")
    return load_model(out, meta["algo"], env.observation_space, env.action_space, device=device)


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
        raise UsageError(f"n_episodes must be a whole number >= 1, got {n_episodes!r}")
    meta = read_env_json(out_dir)
    algo_class(meta["algo"])  # RLDependencyError now if the rl extra is missing
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import DummyVecEnv

    env_id = env_id or meta["env_id"]
    check_env_id(env_id)
    make_kwargs = {**meta.get("env_kwargs", {}), **env_kwargs}
    env = Monitor(gym.make(env_id, **make_kwargs))
    model = load_rl(out_dir, env)
    model_identity = identity(env.unwrapped.model)  # type: ignore[attr-defined]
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
    """The sweep's result row (:func:`mirl_learn.sweep.run_one`) of one trial per episode seed,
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
