"""Demonstrations from a planner and behaviour cloning: a warm start for the RL agent.

:func:`collect_demonstrations` runs trials of any method (``known-policy``, the reacting
planner with the true patroller model; ``clairvoyant``, the bound; ...) through
:func:`mirl_learn.subject.trial.run_trial` and records, at every step, the agent's input (the gym
env's observation in the :class:`~mirl_learn.bridges.rl.wrappers.HistoryBuffer` the agent will
use, so the same vector) and the method's action. :func:`behaviour_clone` fits a
stable-baselines3 actor-critic to them before PPO starts: the policy by cross-entropy on
the actions, the value by regression on each step's discounted benchmark return
(``gamma ** (T - 1 - t)`` on a success, 0 otherwise), so that PPO's first advantages are not
noise. A demonstration file is plain ``.npz`` (no pickles): ``obs``, ``actions``,
``returns``, ``episode`` and the options it was made with.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from mirl_learn.bridges.rl.watch import ProjectedWatch
from mirl_learn.bridges.rl.wrappers import HistoryBuffer
from mirl_learn.errors import UsageError
from mirl_learn.learners.learned import Learned
from mirl_learn.subject.policy import Report, SubjectPolicy, SubjectSettings, SubjectView

__all__ = ["Recorder", "behaviour_clone", "collect_demonstrations", "load_demonstrations"]


class Recorder(SubjectPolicy):
    """Another method as L, recording the agent's input and the method's action at every step."""

    name = "recorder"

    def __init__(self, inner: SubjectPolicy, frames: int = 1, stride: int = 1, watch: ProjectedWatch | None = None):
        super().__init__()
        self.inner = inner
        self.frames, self.stride = frames, stride
        self.watch = watch
        self.obs: list[npt.NDArray[np.float32]] = []
        self.actions: list[int] = []
        self._buffer: HistoryBuffer | None = None
        self._rng = np.random.default_rng(0)

    def foresee(self, future: Any) -> None:
        self.inner.foresee(future)

    def reset(self, view: SubjectView, *, rng: np.random.Generator, settings: SubjectSettings) -> None:
        self.inner.reset(view, rng=rng, settings=settings)
        self._buffer = HistoryBuffer(self.frames, self.stride, int(view.observation.shape[0]))
        self._rng = rng.spawn(1)[0]  # the watch's own draws; the inner method's stream is untouched
        self.obs, self.actions = [], []

    def act(self, view: SubjectView) -> int:
        assert self._buffer is not None
        first = not self.obs
        vec = self._buffer.reset(view.observation) if first else self._buffer.push(view.observation)
        if self.watch is not None:
            feats = self.watch.reset(view, self._rng) if first else self.watch.features(view)
            vec = np.concatenate([vec, feats])
        action = int(self.inner.act(view))
        self.obs.append(vec)
        self.actions.append(action)
        return action

    def report(self) -> Report:
        return self.inner.report()


def collect_demonstrations(
    config: str,
    method: str,
    seeds: Sequence[int],
    *,
    observability: float | None,
    frames: int = 1,
    stride: int = 1,
    observe_steps: int = 0,
    gamma: float = 0.995,
    successes_only: bool = True,
    method_options: dict[str, Any] | None = None,
    watch: Mapping[str, Any] | None = None,
    pool: Sequence[Learned] | None = None,
) -> dict[str, Any]:
    """Demonstrations of ``method`` on one trial per seed (see the module docstring).

    ``observe_steps`` is the trial's (0: the method decides from t = 0, as the agent does).
    With ``successes_only`` (the default) only episodes that reached the goal are kept.
    ``watch`` (options of :mod:`mirl_learn.bridges.rl.watch`, and a description of the pool under
    ``pool``) appends the projected watch to each input, from the models of ``pool`` (or,
    without one, the watch's learner fitted on each episode), for a hybrid agent.
    Returns the arrays of :func:`load_demonstrations` plus ``episodes`` and ``successes``.
    """
    from mirl_learn.subject.methods import get_method
    from mirl_learn.subject.trial import run_trial

    obs: list[npt.NDArray[np.float32]] = []
    actions: list[int] = []
    returns: list[float] = []
    episode: list[int] = []
    successes = 0
    from mirl_env.world import resolve_config, world_model
    from mirl_learn.bridges.rl.watch import check_watch, watch_learner

    options = None if watch is None else check_watch({k: v for k, v in watch.items() if k != "pool"})
    overrides = {} if observability is None else {"observability": observability}
    model = None if options is None else world_model(resolve_config(None, config, **overrides))
    for k, seed in enumerate(seeds):
        sensor = None
        if options is not None:
            assert model is not None
            sensor = ProjectedWatch(
                model,
                watch_learner(options["learner"], pool),
                **{key: options[key] for key in ("fit_at", "horizon", "depth", "particles")},
            )
        rec = Recorder(get_method(method, **(method_options or {})), frames, stride, sensor)
        result = run_trial(config, rec, observability=observability, observe_steps=observe_steps, seed=int(seed))
        won = result.outcome == "goal"
        successes += won
        if successes_only and not won:
            continue
        T = len(rec.actions)
        obs += rec.obs
        actions += rec.actions
        returns += [float(gamma ** (T - 1 - t)) if won else 0.0 for t in range(T)]
        episode += [k] * T
    if not actions:
        raise UsageError(f"{method} reached the goal in none of {len(seeds)} episodes: no demonstrations")
    return {
        "obs": np.stack(obs).astype(np.float32),
        "actions": np.asarray(actions, dtype=np.int64),
        "returns": np.asarray(returns, dtype=np.float32),
        "episode": np.asarray(episode, dtype=np.int64),
        "episodes": len(seeds),
        "successes": successes,
        "meta": {
            "config": config,
            "method": method,
            "observability": observability,
            "frames": frames,
            "stride": stride,
            "observe_steps": observe_steps,
            "gamma": gamma,
            "seeds": [int(seeds[0]), int(seeds[-1])] if len(seeds) else [],
            "watch": None if watch is None else dict(watch),
        },
    }


def save_demonstrations(demos: dict[str, Any], path: str | Path) -> Path:
    """Write :func:`collect_demonstrations`'s result as ``.npz`` (no pickled objects)."""
    import json

    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    meta = dict(demos["meta"]) | {"episodes": demos["episodes"], "successes": demos["successes"]}
    np.savez_compressed(
        out,
        obs=demos["obs"],
        actions=demos["actions"],
        returns=demos["returns"],
        episode=demos["episode"],
        meta=np.frombuffer(json.dumps(meta).encode("utf-8"), dtype=np.uint8),
    )
    return out


def load_demonstrations(path: str | Path) -> dict[str, Any]:
    """A demonstration file: ``obs`` (N, d) float32, ``actions`` (N,), ``returns`` (N,),
    ``episode`` (N,) and ``meta`` (the options it was made with)."""
    import json

    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{p}: no such demonstration file")
    with np.load(p, allow_pickle=False) as z:
        missing = [k for k in ("obs", "actions", "returns", "episode", "meta") if k not in z]
        if missing:
            raise UsageError(f"{p}: not a demonstration file (missing {missing})")
        out = {k: z[k] for k in ("obs", "actions", "returns", "episode")}
        out["meta"] = json.loads(z["meta"].tobytes().decode("utf-8"))
    return out


def behaviour_clone(
    model: Any,
    demos: dict[str, Any],
    *,
    epochs: int = 20,
    batch_size: int = 256,
    learning_rate: float = 1e-3,
    value_weight: float = 0.5,
    seed: int = 0,
) -> dict[str, float]:
    """Fit ``model.policy`` (an SB3 actor-critic) to ``demos``: cross-entropy on the actions
    plus ``value_weight`` times the squared error of the value on ``returns``. Returns the
    last epoch's mean losses and the accuracy of the greedy action on the demonstrations."""
    import torch

    policy = model.policy
    obs_dim = int(np.prod(policy.observation_space.shape))
    if demos["obs"].shape[1] != obs_dim:
        raise UsageError(
            f"demonstrations have inputs of {demos['obs'].shape[1]} floats; this agent reads {obs_dim} "
            "(collect them with the agent's stack and stride)"
        )
    obs = torch.as_tensor(demos["obs"], dtype=torch.float32)
    act = torch.as_tensor(demos["actions"], dtype=torch.int64)
    ret = torch.as_tensor(demos["returns"], dtype=torch.float32)
    opt = torch.optim.Adam(policy.parameters(), lr=learning_rate)
    gen = torch.Generator().manual_seed(seed)
    n = len(act)
    policy.set_training_mode(True)
    ce = vl = 0.0
    for _ in range(epochs):
        order = torch.randperm(n, generator=gen)
        ce_sum = vl_sum = 0.0
        for i in range(0, n, batch_size):
            idx = order[i : i + batch_size]
            values, log_prob, _ = policy.evaluate_actions(obs[idx], act[idx])
            loss_ce = -log_prob.mean()
            loss_v = torch.nn.functional.mse_loss(values.flatten(), ret[idx])
            loss = loss_ce + value_weight * loss_v
            opt.zero_grad()
            loss.backward()
            opt.step()
            ce_sum += loss_ce.item() * len(idx)
            vl_sum += loss_v.item() * len(idx)
        ce, vl = ce_sum / n, vl_sum / n
    policy.set_training_mode(False)
    with torch.no_grad():
        greedy = policy.get_distribution(obs).distribution.probs.argmax(dim=1)
    return {"cross_entropy": ce, "value_mse": vl, "accuracy": float((greedy == act).float().mean())}
