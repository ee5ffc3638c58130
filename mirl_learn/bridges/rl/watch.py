"""The hybrid baseline's extra input: L's projected watch, from a model of the patrollers it learned.

Model-free RL sees the sightings and nothing else; the planners see a forecast of where
the patrollers will be, from the model L learned. The hybrid agent is the same RL agent
given that forecast as part of its observation, so that a comparison with plain RL and
with the planner shows what each lacks.

What the agent is given, at every step from the fit on (:class:`ProjectedWatch`):

* At ``fit_at`` (the trial's ``observe_steps``), a learner fits the patrollers from what L
  saw from S, exactly as a planning method does, and L's filter of the patrollers starts
  from their last sightings (:meth:`~mirl_learn.subject.planning.PlanningPolicy.track`, the
  reacting planner's own filter). At every later step it is stepped by the learned model
  and conditioned on that step's sightings.
* The filter's particles are stepped ``horizon`` steps ahead, and the agent reads the
  predicted detection risk on its way: ``risk[i, k]``, the fraction of particles in which
  some patroller detects L on the cell of the ``i``-th pose of its noiseless shortest path
  to the goal (``i = 0``: where it stands) at ``t + k``, for ``i = 0 .. depth`` and
  ``k = 1 .. horizon``. The diagonal ``k = i`` is the risk of going now; the rows are the
  risk of waiting for each cell. A first entry is 1 once the features exist (0 before the
  fit, when the rest is 0 too).

Where the model comes from:

* In a trial and in :func:`~mirl_learn.bridges.rl.evaluate.evaluate_rl`, from the named learner
  (``mirl-em``, ``maxent``, ``known-policy``, ...) on the episode's own sightings: the
  agent gets the same model a planning method would.
* In training and in demonstrations a fit per episode would cost seconds. There the model
  is drawn from a *pool* of fits made beforehand by the same learner on windows of other
  episodes (seeds that no evaluation uses, :func:`fit_pool`), so the agent trains with the
  learner's errors but not with this episode's own (a fit of this episode's sightings would
  also explain them better). The filter always follows the episode's own sightings.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from gymnasium import spaces

from mirl_env.config import EnvConfig
from mirl_env.world import WorldModel, resolve_config, world_model
from mirl_learn.errors import UsageError
from mirl_learn.learners.learned import Learned
from mirl_learn.learners.observations import Observations, watch_from_start
from mirl_learn.subject.paths import shortest_path_policy
from mirl_learn.subject.planner import dense_detects
from mirl_learn.subject.planning import PlanningPolicy
from mirl_learn.subject.policy import SubjectDriver, SubjectPolicy, SubjectSettings, SubjectView

__all__ = [
    "WATCH_DEFAULTS",
    "ModelPool",
    "ProjectedWatch",
    "WatchInput",
    "check_watch",
    "fit_pool",
    "watch_learner",
    "watch_size",
]

#: The projected watch's options and their defaults (``env.json``'s ``wrappers.watch``).
WATCH_DEFAULTS: dict[str, Any] = {"learner": "mirl-em", "fit_at": 50, "horizon": 8, "depth": 8, "particles": 100}


def watch_size(horizon: int, depth: int) -> int:
    """Floats the projected watch adds to the agent's input: a flag and (depth + 1) x horizon risks."""
    return 1 + (depth + 1) * horizon


def check_watch(options: Mapping[str, Any]) -> dict[str, Any]:
    """The watch options with their defaults; UsageError naming a bad or unknown one."""
    unknown = sorted(set(options) - set(WATCH_DEFAULTS) - {"pool"})
    if unknown:
        raise UsageError(f"unknown watch options {unknown}; it takes {', '.join(WATCH_DEFAULTS)}")
    full = WATCH_DEFAULTS | dict(options)
    watch_learner(str(full["learner"]))  # UsageError on an unknown or non-learning method
    for name, low in (("fit_at", 0), ("horizon", 1), ("depth", 0), ("particles", 1)):
        v = full[name]
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < low:
            raise UsageError(f"watch {name} must be a whole number >= {low}, got {v!r}")
    return full


class ModelPool(PlanningPolicy):
    """A "learner" that hands out one of the models of a pool, drawn at each fit with the
    episode's generator: the training stand-in for a learner (module doc)."""

    name = "pool"

    def __init__(self, pool: Sequence[Learned]):
        super().__init__()
        if not len(pool):
            raise UsageError("a model pool needs at least one fitted model")
        self.pool = list(pool)

    def learn(self, model: WorldModel, obs: Observations) -> Learned:
        return self.pool[int(self.rng.integers(len(self.pool)))]


def watch_learner(name: str, pool: Sequence[Learned] | None = None) -> PlanningPolicy:
    """The planning method a watch reads: a :class:`ModelPool` of ``pool`` if one is given
    (training, demonstrations), else the method ``name`` itself (trials, evaluation)."""
    if pool is not None:
        return ModelPool(pool)
    from mirl_learn.subject.methods import get_method

    method = get_method(name)
    if not isinstance(method, PlanningPolicy):
        raise UsageError(f"watch learner {name!r} learns no model of the patrollers; name a planning method")
    return method


def fit_pool(
    config: EnvConfig | str | Path,
    learner: str,
    seeds: Sequence[int],
    *,
    observability: float | None,
    steps: int,
    progress: bool = False,
) -> list[Learned]:
    """``learner``'s fits of the windows L sees from S during the first ``steps`` steps of
    the episodes seeded by ``seeds`` (:func:`~mirl_learn.learners.observations.watch_from_start`):
    the pool of :class:`ModelPool`."""
    model = world_model(resolve_config(None, config))
    method = watch_learner(learner)
    it: Any = seeds
    if progress:
        from tqdm.auto import tqdm

        it = tqdm(seeds, desc=f"fitting {learner} on {len(seeds)} windows", unit="fit")
    return [method.learn(model, watch_from_start(model, observability, steps, int(s))) for s in it]


class ProjectedWatch:
    """The projected watch of one episode (module doc), from a :class:`SubjectView` per step.

    Args:
        model: the compiled world (L's model of its own motion, the map, detection).
        learner: the planning method whose model and filter the watch reads (its ``learn``
            is called once, at ``fit_at``).
        fit_at, horizon, depth, particles: as in :data:`WATCH_DEFAULTS`.

    :meth:`features` must see every step of the episode from ``fit_at`` on, in order.
    """

    def __init__(
        self,
        model: WorldModel,
        learner: PlanningPolicy,
        *,
        fit_at: int = WATCH_DEFAULTS["fit_at"],
        horizon: int = WATCH_DEFAULTS["horizon"],
        depth: int = WATCH_DEFAULTS["depth"],
        particles: int = WATCH_DEFAULTS["particles"],
    ):
        self.model, self.learner = model, learner
        self.fit_at, self.horizon, self.depth = int(fit_at), int(horizon), int(depth)
        self.settings = SubjectSettings(observe_steps=self.fit_at, n_rollouts=int(particles))
        self.size = watch_size(self.horizon, self.depth)
        self._detects = dense_detects(model)  # (P, Cs)
        # ahead[q, i]: the i-th pose of the noiseless shortest path to a goal from subject pose q
        route = shortest_path_policy(model)
        nxt = model.subject.next_pose
        ahead = np.empty((model.subject.n_poses, self.depth + 1), dtype=np.int64)
        ahead[:, 0] = np.arange(model.subject.n_poses)
        for i in range(self.depth):
            ahead[:, i + 1] = nxt[ahead[:, i], route[ahead[:, i]]]
        self._ahead_cells = model.subject.pose_cell[ahead]  # (Ps, depth + 1)
        self._started = False

    def reset(self, view: SubjectView, rng: np.random.Generator) -> npt.NDArray[np.float32]:
        """Start an episode at ``view`` (t = 0); returns its features."""
        self.learner.reset(view, rng=rng, settings=self.settings)
        self._started = False
        return self.features(view)

    @property
    def learned(self) -> Learned | None:
        """The model the watch was projected with (None before the fit)."""
        return self.learner.learned

    def features(self, view: SubjectView) -> npt.NDArray[np.float32]:
        """``[available, risk[0, 1..H], ..., risk[depth, 1..H]]``, (1 + (depth + 1) H,)
        float32, at ``view`` (:meth:`follow`, then :meth:`read`)."""
        self.follow(view)
        return self.read(view)

    def follow(self, view: SubjectView) -> None:
        """Bring L's filter to ``view.t`` (fit it at ``fit_at``), without forecasting: a
        step whose features nobody reads (a scripted walk) costs only this."""
        if view.t >= self.fit_at:
            self.learner.track(view, refit=not self._started)
            self._started = True

    def read(self, view: SubjectView) -> npt.NDArray[np.float32]:
        """The features at ``view`` from the filter as :meth:`follow` left it at ``view.t``."""
        out = np.zeros(self.size, dtype=np.float32)
        tracker = self.learner.tracker
        if view.t < self.fit_at or tracker is None:
            return out
        if tracker.t != view.t:
            raise RuntimeError(f"the watch's filter is at t={tracker.t}, not at the view's t={view.t}")
        forecast = tracker.forecast(self.horizon)[:, 1:]  # (B, H, N) poses at t+1..t+H
        cells = self._ahead_cells[view.pose]  # (depth + 1,)
        det = self._detects[:, cells][np.maximum(forecast, 0)] & (forecast >= 0)[..., None]  # (B, H, N, D+1)
        risk = det.any(axis=2).mean(axis=0)  # (H, D+1)
        out[0] = 1.0
        out[1:] = risk.T.ravel()
        return out


class WatchInput(gym.Wrapper):
    """The agent's observation with the projected watch appended: ``[obs, watch]`` (module doc).

    Put outside the history stack: the stack holds the env's observations, the watch is
    today's forecast. It builds L's view of the world through the trials' own
    :class:`~mirl_learn.subject.policy.SubjectDriver`, so the watch reads only what L sees.
    ``learner`` makes the planning method for each episode (a :class:`ModelPool` in
    training). Its generator comes from the first seeded reset.
    """

    def __init__(self, env: gym.Env, learner: PlanningPolicy, options: Mapping[str, Any]):
        super().__init__(env)
        space = env.observation_space
        if not isinstance(space, spaces.Box) or len(space.shape) != 1:
            raise UsageError(f"WatchInput needs a flat Box observation, got {space}")
        full = check_watch(options)
        self.world_model: WorldModel = env.unwrapped.model  # type: ignore[attr-defined]
        self.watch = ProjectedWatch(
            self.world_model,
            learner,
            fit_at=full["fit_at"],
            horizon=full["horizon"],
            depth=full["depth"],
            particles=full["particles"],
        )
        n = space.shape[0] + self.watch.size
        self.observation_space = spaces.Box(0.0, 1.0, shape=(n,), dtype=np.float32)
        self._rng: np.random.Generator | None = None
        self._fixed = False
        self._driver: SubjectDriver | None = None
        self._last_view: SubjectView | None = None
        #: While True, steps follow the filter but return zeros for the watch: for a scripted
        #: walk whose observations nobody reads (:class:`~mirl_learn.bridges.rl.wrappers.StartCurriculum`);
        #: :meth:`read_watch` then fills in the last one.
        self.quiet_watch = False

    def use_generator(self, rng: np.random.Generator) -> None:
        """Draw the watch's particles from ``rng`` from the next reset on (by default a
        generator seeded by the first seeded reset). A trial's ``rl`` method draws them from
        L's own generator; a test replays a trial with it."""
        self._rng = rng
        self._fixed = True

    def _view(self) -> SubjectView:
        assert self._driver is not None
        self._last_view = self._driver.view(self.env.unwrapped.world)  # type: ignore[attr-defined]
        return self._last_view

    def read_watch(self, obs: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
        """``obs`` (this wrapper's last observation) with the watch of the current step."""
        if self._last_view is None:
            raise RuntimeError("read_watch before reset")
        out = np.array(obs, dtype=np.float32)
        out[-self.watch.size :] = self.watch.read(self._last_view)
        return out

    def reset(self, **kwargs: Any) -> Any:
        obs, info = self.env.reset(**kwargs)
        if not self._fixed and (self._rng is None or kwargs.get("seed") is not None):
            seed = kwargs.get("seed")
            self._rng = np.random.default_rng(None if seed is None else [int(seed), 0x57A7C4])
        rng = self._rng
        assert rng is not None
        self._driver = SubjectDriver(self.world_model, SubjectPolicy(), rng=rng, settings=self.watch.settings)
        feats = self.watch.reset(self._view(), rng)
        return np.concatenate([np.asarray(obs, dtype=np.float32), feats]), info

    def step(self, action: Any) -> Any:
        obs, reward, terminated, truncated, info = self.env.step(action)
        feats = np.zeros(self.watch.size, dtype=np.float32)
        if not (terminated or truncated):
            view = self._view()
            if self.quiet_watch:
                self.watch.follow(view)
            else:
                feats = self.watch.features(view)
        return np.concatenate([np.asarray(obs, dtype=np.float32), feats]), reward, terminated, truncated, info
