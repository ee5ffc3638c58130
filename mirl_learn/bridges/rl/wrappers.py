"""Training wrappers of the subject's gym env: the benchmark's reward, a stacked history of
the observation, and a curriculum over L's start.

The order in which :func:`wrap_env` applies them (innermost first), and why::

    PenetrateEnv (+ Monitor)       the env's own reward: +1 goal, -1 detected, 0 timeout
    BenchmarkReward                what the benchmark scores: 1 on reaching a goal, 0 for
                                   detection or timeout (minus an optional step cost); the
                                   env's own reward stays in ``info["env_reward"]``
    GoalShaping (optional)         potential-based progress toward the goal
    HistoryStack (optional)        the last K observations, every S steps: memory of sightings
    StartCurriculum (training)     L walked along the shortest path for the first steps, so
                                   that the agent takes over near the goal; the walk goes
                                   through the stack, so the history holds it

Everything but the curriculum is also applied at evaluation (:func:`wrap_env` with
``training=False``) and by the ``rl`` method in trials (:class:`HistoryBuffer`), from what
``env.json`` records (:func:`wrapper_record`): a model sees the same vector everywhere.
No wrapper changes the world: the patrollers, L's dynamics, detection and the episode's end
are the registered env's. The curriculum only decides, at reset, how many of the first
steps a scripted walker takes for the agent (those steps are the env's own steps).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from gymnasium import spaces

from mirl_learn.bridges.rl.names import CURRICULA, REWARDS
from mirl_learn.bridges.rl.watch import WatchInput, watch_learner, watch_size
from mirl_learn.errors import UsageError
from mirl_learn.learners.learned import Learned
from mirl_learn.subject.paths import goal_distance, shortest_path_policy

__all__ = [
    "CURRICULA",
    "REWARDS",
    "BenchmarkReward",
    "GoalShaping",
    "HistoryBuffer",
    "HistoryStack",
    "StartCurriculum",
    "check_wrapper_options",
    "input_size",
    "stack_of",
    "wrap_env",
    "wrapper_record",
]

#: The curriculum's options and their defaults (:class:`StartCurriculum`).
CURRICULUM_DEFAULTS: dict[str, Any] = {"from_s": 0.25, "ramp": 0.5, "near": 3, "max_wait": 200}


def _world(env: gym.Env) -> Any:
    return env.unwrapped.world  # type: ignore[attr-defined]


class BenchmarkReward(gym.Wrapper):
    """The reward the benchmark scores: 1 on the step L reaches a goal undetected, else 0.

    A detection and a timeout both give 0, as a trial counts them both as failures (a step
    on which L is detected on a goal cell is a detection, the trials' rule). ``step_cost``
    (default 0) is taken off every step.

    A timeout is a terminal failure here: the step that reaches ``max_steps`` is returned
    with ``terminated=True, truncated=False`` (``timeout_terminal=True``, the default), so a
    learner does not bootstrap a value past the limit. Stable-baselines3 adds
    ``gamma * V(last observation)`` to the reward of a truncated step; the observation
    holds the time, so the limit is part of the state, and bootstrapping would make waiting
    at S until the limit look as good as the value of S itself, not a failure worth 0.
    ``info["timeout"]`` marks such a step. Beware: with a step cost, an early detection costs
    less than waiting, so a positive cost pushes the agent to leave (or die) sooner.

    The env's own reward is kept in ``info["env_reward"]`` and the benchmark's (before the
    step cost) in ``info["benchmark_reward"]``, so a log can show both.
    """

    def __init__(self, env: gym.Env, step_cost: float = 0.0, *, timeout_terminal: bool = True):
        super().__init__(env)
        self.timeout_terminal = timeout_terminal
        if not isinstance(step_cost, int | float) or not math.isfinite(step_cost) or step_cost < 0:
            raise UsageError(f"step_cost must be a finite number >= 0, got {step_cost!r}")
        self.step_cost = float(step_cost)

    def step(self, action: Any) -> Any:
        obs, reward, terminated, truncated, info = self.env.step(action)
        success = bool(info.get("at_goal")) and not bool(info.get("detected"))
        info["env_reward"] = float(reward)
        info["benchmark_reward"] = 1.0 if success else 0.0
        if truncated and not terminated:
            info["timeout"] = True
            if self.timeout_terminal:
                terminated, truncated = True, False
        return obs, info["benchmark_reward"] - self.step_cost, terminated, truncated, info


class GoalShaping(gym.Wrapper):
    """Potential-based shaping toward the goal (Ng, Harada & Russell 1999), for training only.

    ``r' = r + gamma * Phi(s') - Phi(s)`` with ``Phi(s) = -scale * d(s) / d_max``, where
    ``d`` is L's noiseless shortest-path distance to a goal from its pose (what L knows:
    its own pose and the map). Wrap it outside ``Monitor`` so that logged returns stay
    unshaped (``train_rl`` does).

    The potential of the state an episode ends in: with ``zero_at_end=False`` (the default)
    it is that state's own, so a detection near the goal returns more than one far from it.
    With ``zero_at_end=True`` (the first release's rule, for reproducing its runs) it is 0:
    then, when detection costs nothing, every failure has the same shaped return
    (``-Phi(s_0)`` and the discounting aside), so only a success could teach anything. Keeping
    the end's potential is not policy-invariant in the strict sense (it pays progress made
    before a detection); a truncated episode keeps it either way.
    """

    def __init__(self, env: gym.Env, scale: float = 1.0, gamma: float = 0.99, *, zero_at_end: bool = False):
        super().__init__(env)
        dist = goal_distance(env.unwrapped.model)  # type: ignore[attr-defined]
        d_max = float(dist[np.isfinite(dist)].max()) or 1.0
        self._phi = np.where(np.isfinite(dist), -scale * dist / d_max, -scale).tolist()
        self.gamma = gamma
        self.zero_at_end = zero_at_end
        self._last = 0.0

    def _potential(self) -> float:
        return float(self._phi[_world(self.env).subject])

    def reset(self, **kwargs: Any) -> Any:
        out = self.env.reset(**kwargs)
        self._last = self._potential()
        return out

    def step(self, action: Any) -> Any:
        obs, reward, terminated, truncated, info = self.env.step(action)
        phi = 0.0 if terminated and self.zero_at_end else self._potential()
        shaped = float(reward) + self.gamma * phi - self._last
        self._last = phi
        return obs, shaped, terminated, truncated, info


class HistoryBuffer:
    """The last ``frames`` observations, ``stride`` steps apart, as one flat vector.

    ``vector()`` is ``[o_t, o_(t-s), ..., o_(t-(K-1)s)]`` (newest first), each ``o`` the env's
    observation; slots before the episode's first observation are zeros (the env's own
    observation is never all zeros: its heading one-hot has a 1). ``frames=1`` is the
    observation itself. :class:`HistoryStack` and the ``rl`` method both use this class, so
    training, evaluation and trials build the same vector.
    """

    def __init__(self, frames: int, stride: int, size: int):
        if isinstance(frames, bool) or not isinstance(frames, int) or frames < 1:
            raise UsageError(f"stack frames must be a whole number >= 1, got {frames!r}")
        if isinstance(stride, bool) or not isinstance(stride, int) or stride < 1:
            raise UsageError(f"stack stride must be a whole number >= 1, got {stride!r}")
        self.frames, self.stride, self.size = frames, stride, size
        self._span = (frames - 1) * stride + 1
        self._ring = np.zeros((self._span, size), dtype=np.float32)
        self._count = 0
        self._head = -1

    def reset(self, obs: npt.ArrayLike) -> npt.NDArray[np.float32]:
        self._ring[:] = 0.0
        self._count = 0
        self._head = -1
        return self.push(obs)

    def push(self, obs: npt.ArrayLike) -> npt.NDArray[np.float32]:
        self._head = (self._head + 1) % self._span
        self._ring[self._head] = np.asarray(obs, dtype=np.float32)
        self._count += 1
        return self.vector()

    def vector(self) -> npt.NDArray[np.float32]:
        out = np.zeros((self.frames, self.size), dtype=np.float32)
        for j in range(self.frames):
            back = j * self.stride
            if back < self._count:
                out[j] = self._ring[(self._head - back) % self._span]
        return out.reshape(-1)


class HistoryStack(gym.ObservationWrapper):
    """The observation as the last ``frames`` observations, ``stride`` steps apart (:class:`HistoryBuffer`).

    ``Box(0, 1, (frames * 25,), float32)`` on the hallway: a memory of the sightings and of
    L's own moves that a feed-forward policy can use to time a crossing.
    """

    def __init__(self, env: gym.Env, frames: int = 8, stride: int = 1):
        super().__init__(env)
        space = env.observation_space
        if not isinstance(space, spaces.Box) or len(space.shape) != 1:
            raise UsageError(f"HistoryStack needs a flat Box observation, got {space}")
        self.buffer = HistoryBuffer(frames, stride, space.shape[0])
        self.observation_space = spaces.Box(0.0, 1.0, shape=(frames * space.shape[0],), dtype=np.float32)

    def reset(self, **kwargs: Any) -> Any:
        obs, info = self.env.reset(**kwargs)
        return self.buffer.reset(obs), info

    def observation(self, observation: Any) -> Any:
        return self.buffer.push(observation)


class StartCurriculum(gym.Wrapper):
    """A curriculum over L's start, for training only: near the goal first, then back to S.

    At each reset a distance ``d`` (steps to a goal) is drawn: ``d = D`` (L's own start, S,
    ``D`` its shortest-path distance to a goal) with probability ``from_s``, else uniformly
    from ``1 .. d_max``. For the second kind, a walker first waits at S for a uniform
    ``0 .. max_wait`` steps, then walks L along the shortest path (the env's own steps, with
    L's action noise; the patrollers move as always) until it is ``d`` steps from a goal, and
    the agent takes over. The wait spreads the hand-over over the episode's clock (the
    observation holds the time) and over the patrols' phases, as a subject that watched
    first would meet them; without it every walked start would be at t < D. ``d_max`` grows linearly with the training progress (set by
    :meth:`set_progress`, from 0 to 1) from ``near`` to ``D`` over the first ``ramp`` of
    training (``ramp=0``: ``D`` from the start); after that every start distance is drawn.
    If L is detected during the walk the episode is reset again (up to 20 times, then L
    starts at S).

    Every step's info carries ``walked`` (the steps the walker took; 0: the agent started
    at S, the benchmark's episode) and ``start_distance`` (L's distance to a goal when the
    agent took over). Clock and time limit are the env's: a walked episode has fewer steps
    left. The wrapper's own draws come from a generator seeded by the first seeded reset.
    """

    MAX_TRIES = 20

    def __init__(self, env: gym.Env, from_s: float = 0.25, ramp: float = 0.5, near: int = 3, max_wait: int = 200):
        super().__init__(env)
        check_curriculum(from_s, ramp, near, max_wait)
        model = env.unwrapped.model  # type: ignore[attr-defined]
        self._dist = goal_distance(model)
        self._policy = shortest_path_policy(model).tolist()
        self.full = int(self._dist[model.subject_start])
        self.from_s, self.ramp, self.near, self.max_wait = float(from_s), float(ramp), int(near), int(max_wait)
        self.progress = 0.0
        self._rng = np.random.default_rng()
        self._walked = 0
        self._start = self.full

    def set_progress(self, progress: float) -> None:
        """The share of training done, in [0, 1] (a callback sets it; see ``d_max``)."""
        self.progress = min(1.0, max(0.0, float(progress)))

    @property
    def d_max(self) -> int:
        """The farthest start (steps to a goal) drawn now, ``near`` .. ``D``."""
        if self.ramp <= 0 or self.progress >= self.ramp:
            return self.full
        lo = min(self.near, self.full)
        return lo + round((self.full - lo) * self.progress / self.ramp)

    def draw_start(self) -> tuple[int, int]:
        """(distance to a goal, steps to wait at S first) of the next start; (D, 0) is S at t = 0."""
        if self._rng.random() < self.from_s:
            return self.full, 0
        d = int(self._rng.integers(1, self.d_max + 1))
        return d, int(self._rng.integers(0, self.max_wait + 1)) if self.max_wait else 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        if seed is not None:
            self._rng = np.random.default_rng([int(seed), 0x5EED])
        target, wait = self.draw_start()
        obs, info = self.env.reset(seed=seed, options=options)
        quiet = self.env.has_wrapper_attr("quiet_watch")  # a projected watch: forecast only what the agent reads
        if quiet:
            self.env.set_wrapper_attr("quiet_watch", True)
        try:
            for _ in range(self.MAX_TRIES):
                obs, info, walked, ok = self._walk(obs, info, target, wait)
                if ok:
                    break
                obs, info = self.env.reset(options=options)
            else:  # never got there undetected: the benchmark's start
                walked = 0
        finally:
            if quiet:
                self.env.set_wrapper_attr("quiet_watch", False)
        if quiet and walked:
            obs = self.env.get_wrapper_attr("read_watch")(obs)
        self._walked = walked
        self._start = int(self._dist[_world(self.env).subject])
        return obs, self._tag(info)

    def _walk(self, obs: Any, info: dict[str, Any], target: int, wait: int) -> tuple[Any, dict[str, Any], int, bool]:
        world = _world(self.env)
        walked = 0
        for _ in range(wait):
            obs, _, terminated, truncated, info = self.env.step(1)  # STOP at S
            walked += 1
            if terminated or truncated:
                return obs, info, walked, False
        limit = wait + 4 * self.full  # L's noise can turn it off the path; the walker corrects
        while self._dist[world.subject] > target and walked < limit:
            obs, _, terminated, truncated, info = self.env.step(self._policy[world.subject])
            walked += 1
            if terminated or truncated:
                return obs, info, walked, False
        return obs, info, walked, True

    def _tag(self, info: dict[str, Any]) -> dict[str, Any]:
        info["walked"] = self._walked
        info["start_distance"] = self._start
        return info

    def step(self, action: Any) -> Any:
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, self._tag(info)


def check_curriculum(from_s: Any, ramp: Any, near: Any, max_wait: Any = 0) -> None:
    """UsageError on a curriculum option out of range."""
    for name, v in (("from_s", from_s), ("ramp", ramp)):
        if isinstance(v, bool) or not isinstance(v, int | float) or not 0.0 <= v <= 1.0:
            raise UsageError(f"curriculum {name} must be a number in [0, 1], got {v!r}")
    if isinstance(near, bool) or not isinstance(near, int) or near < 1:
        raise UsageError(f"curriculum near must be a whole number >= 1, got {near!r}")
    if isinstance(max_wait, bool) or not isinstance(max_wait, int) or max_wait < 0:
        raise UsageError(f"curriculum max_wait must be a whole number >= 0, got {max_wait!r}")


def check_wrapper_options(
    reward: Any, step_cost: Any, stack: Any, stack_stride: Any, curriculum: Any, curriculum_options: Any
) -> None:
    """UsageError naming the first bad option of :func:`wrap_env`."""
    if reward not in REWARDS:
        raise UsageError(f"reward must be one of {', '.join(REWARDS)}, got {reward!r}")
    if isinstance(step_cost, bool) or not isinstance(step_cost, int | float) or not math.isfinite(step_cost):
        raise UsageError(f"step_cost must be a finite number >= 0, got {step_cost!r}")
    if step_cost < 0:
        raise UsageError(f"step_cost must be a finite number >= 0, got {step_cost!r}")
    if step_cost and reward != "benchmark":
        raise UsageError("step_cost applies to the benchmark reward only (reward='benchmark')")
    for name, v in (("stack", stack), ("stack_stride", stack_stride)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise UsageError(f"{name} must be a whole number >= 1, got {v!r}")
    if curriculum not in CURRICULA:
        raise UsageError(f"curriculum must be one of {', '.join(CURRICULA)}, got {curriculum!r}")
    opts = dict(curriculum_options or {})
    unknown = sorted(set(opts) - set(CURRICULUM_DEFAULTS))
    if unknown:
        raise UsageError(f"unknown curriculum options {unknown}; it takes {', '.join(CURRICULUM_DEFAULTS)}")
    if curriculum == "none" and opts:
        raise UsageError("curriculum options given without a curriculum (curriculum='path')")
    full = CURRICULUM_DEFAULTS | opts
    check_curriculum(full["from_s"], full["ramp"], full["near"], full["max_wait"])


def wrapper_record(
    *,
    reward: str = "env",
    step_cost: float = 0.0,
    shaping: float = 0.0,
    gamma: float = 0.99,
    stack: int = 1,
    stack_stride: int = 1,
    curriculum: str = "none",
    curriculum_options: Mapping[str, Any] | None = None,
    watch: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """What env.json's ``wrappers`` entry records: enough for :func:`wrap_env` to rebuild them
    (``watch``: the projected watch's options, :data:`~mirl_learn.bridges.rl.watch.WATCH_DEFAULTS`
    and the training pool's ``pool``; None: no watch)."""
    return {
        "reward": {"kind": reward, "step_cost": float(step_cost), "timeout_terminal": reward == "benchmark"},
        "shaping": None
        if not shaping
        else {"kind": "goal-distance potential", "scale": float(shaping), "gamma": float(gamma), "zero_at_end": False},
        "stack": {"frames": int(stack), "stride": int(stack_stride)},
        "curriculum": None
        if curriculum == "none"
        else {"kind": curriculum, **CURRICULUM_DEFAULTS} | dict(curriculum_options or {}),
        "watch": None if watch is None else dict(watch),
    }


def stack_of(meta: Mapping[str, Any]) -> tuple[int, int]:
    """(frames, stride) of a training run's env.json (1, 1 for a run without a stack)."""
    stack = (meta.get("wrappers") or {}).get("stack") or {}
    return int(stack.get("frames", 1)), int(stack.get("stride", 1))


def input_size(meta: Mapping[str, Any], obs_size: int) -> int:
    """Floats in the input of the model of ``meta`` (an env.json) on an env whose observation
    has ``obs_size``: the stack's frames, then the projected watch's (:func:`watch_size`)."""
    frames, _ = stack_of(meta)
    watch = (meta.get("wrappers") or {}).get("watch")
    extra = 0 if not watch else watch_size(int(watch["horizon"]), int(watch["depth"]))
    return frames * int(obs_size) + extra


def wrap_env(
    env: gym.Env, record: Mapping[str, Any] | None, *, training: bool, pool: Sequence[Learned] | None = None
) -> gym.Env:
    """``env`` in the wrappers a :func:`wrapper_record` names (None: none).

    With ``training=False`` (evaluation, trials) only the observation's wrappers (the stack,
    the projected watch) are applied: the env's own reward, no shaping and no curriculum, so
    an evaluation's episodes are the benchmark's, from S at t = 0 (its outcomes are read
    from ``info``). The projected watch (:class:`~mirl_learn.bridges.rl.watch.WatchInput`) fits its
    learner on each episode in evaluation, and draws from ``pool`` (the fits
    :func:`~mirl_learn.bridges.rl.watch.fit_pool` made) in training, where ``pool`` is required.
    """
    if not record:
        return env
    rew = record.get("reward") or {"kind": "env"}
    if training and rew.get("kind") == "benchmark":
        env = BenchmarkReward(
            env, step_cost=float(rew.get("step_cost", 0.0)), timeout_terminal=bool(rew.get("timeout_terminal", True))
        )
    shaping = record.get("shaping")
    if training and shaping:
        env = GoalShaping(
            env, scale=float(shaping["scale"]), gamma=float(shaping["gamma"]), zero_at_end=bool(shaping["zero_at_end"])
        )
    stack = record.get("stack") or {"frames": 1, "stride": 1}
    if int(stack["frames"]) > 1:
        env = HistoryStack(env, frames=int(stack["frames"]), stride=int(stack["stride"]))
    watch = record.get("watch")
    if watch:
        options = {k: v for k, v in watch.items() if k != "pool"}
        if training and pool is None:
            raise UsageError("training with the projected watch needs its pool of fitted models (fit_pool)")
        env = WatchInput(env, watch_learner(options["learner"], pool if training else None), options)
    cur = record.get("curriculum")
    if training and cur:
        env = StartCurriculum(
            env,
            from_s=float(cur["from_s"]),
            ramp=float(cur["ramp"]),
            near=int(cur["near"]),
            max_wait=int(cur.get("max_wait", 0)),
        )
    return env
