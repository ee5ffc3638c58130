"""The PettingZoo parallel environment of the patrollers and the subject."""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec_wrapper
from pettingzoo.utils.wrappers import OrderEnforcingWrapper

from mirl_env.config import EnvConfig
from mirl_env.constants import N_ACTIONS
from mirl_env.envs._common import (
    RENDER_FPS,
    RENDER_MODES,
    Renderer,
    ResetNeeded,
    check_action,
    patroller_observation,
    patroller_space,
    reset_options,
    start_poses,
    subject_observation,
    subject_space,
)
from mirl_env.world import PatrolWorld, resolve_config, world_model

#: The keys ``reset(options=...)`` takes.
RESET_OPTIONS = ("patrollers",)
#: The option PettingZoo's API tests pass to check that ``reset`` takes ``options``
#: (``options={"options": 1}``): ignored, where any other unknown key is refused.
PETTINGZOO_PROBE = "options"


class PatrolParallelEnv(ParallelEnv[str, npt.NDArray[np.float32], int]):
    """Patrollers and the subject robot as PettingZoo agents, acting simultaneously.

    ## Description

    The world of :class:`~mirl_env.envs.penetrate.PenetrateEnv` with every robot an agent.
    The patrollers' actions come from the caller (their true policies are in
    ``env.unwrapped.model.true_policy``, or use ``env.true_actions()``). When two
    patrollers meet head-on in a corridor, the world's equilibrium macro of the corridor
    game overrides their actions for up to 3 steps; ``infos`` say so.

    ## Agents

    ``patroller_0``, ``patroller_1`` (names from the config) and the subject, named by the
    config's ``subject.name``: ``subject_0`` on v2 (PettingZoo's convention; docs/environments.md for v0's).

    ## State

    :meth:`state` concatenates every agent's observation; ``state_space`` is its Box.

    ## Action Space

    ``Discrete(5)`` for every agent: FORWARD, STOP, TURN_LEFT, TURN_RIGHT, TURN_AROUND.
    A patroller's action happens as the config's execution noise says (v2: else a STOP with
    probability 0.1; docs/environments.md for the other versions); the
    subject's with ``subject.success``. ``infos[agent]["action_mask"]`` is a flat int8 mask
    (FORWARD into a wall masked).

    ## Observation Space

    * patrollers: ``Box(0, 1, (8 + 6 (N-1),), float32)`` = (14,): own row, column, heading
      one-hot, time / max_steps, interacting flag, then the other patroller's pose;
    * subject: ``Box(0, 1, (25,), float32)``, exactly the observation of ``PenetrateEnv``
      (on v2 its sightings come from the view of L's current cell once it leaves S).

    ## Rewards

    Each patroller: its true reward ``phi[pose, action] @ w`` for the action it took (the
    macro's action while interacting). Subject: +1 at a goal, -1 when detected, else 0.

    ## Episode End

    All agents terminate when the subject reaches a goal or is detected; all are truncated
    at ``max_steps``. Then :meth:`step` raises ``ResetNeeded`` until :meth:`reset`. The AEC
    form (:func:`env`) checks each action on its agent's own turn.

    ## Starting State

    As in ``PenetrateEnv``: ``reset(options={"patrollers": [(r, c, h), ...]})`` gives the
    patrollers' start poses, one int triple per patroller in ``possible_agents`` order.
    ``"patrollers"`` is the only reset option; the key ``"options"``, which PettingZoo's API
    tests pass to check that ``reset`` takes options, is ignored.

    ## Infos

    Patrollers: ``action_mask``, ``interacting``, ``partner``, ``profile`` (strategy names of
    the pair, first patroller first), ``macro_step`` (0-based, -1 when not interacting),
    ``intended``/``executed`` actions. Subject: ``action_mask``, ``seen``, ``detected``, ``at_goal``.

    ## Arguments

    ``mirl_env.parallel_env(map=None, config=None, render_mode=None, **overrides)``:
    ``map`` a shipped config name (default None: ``hallway-v2``; a bare ``"hallway"`` is
    ``"hallway-v2"``); ``config`` a name, YAML path or EnvConfig; ``observability``,
    ``max_steps`` (or PettingZoo's ``max_cycles``) and other overrides of
    :meth:`EnvConfig.with_overrides`.

    ## Errors

    The classes of ``PenetrateEnv``, in both forms: an unknown keyword argument
    ``UnknownOptionError`` (a ``ConfigError`` and a ``TypeError``); ``options`` not None or a
    dict ``TypeError``; an unknown option key or bad ``"patrollers"`` poses ``ValueError``;
    a bad action, or a missing or unknown agent, ``ValueError`` naming the agent; a step
    before the first reset or after the episode ended :class:`~mirl_env.envs.ResetNeeded`
    (a ``RuntimeError`` and ``gymnasium.error.ResetNeeded``).

    ## Version History

    * v2 (current): L's view moves with it once it leaves S; the default (``map=None``:
      ``hallway-v2``; the bare names ``hallway``, ``office`` are the v2 configs too). v1 and
      v0 stay registered, unchanged; what each is and what changed between them:
      docs/environments.md.
    """

    metadata: dict[str, Any] = {  # noqa: RUF012
        "name": "mirl_patrol_v0",
        "render_modes": RENDER_MODES,
        "render_fps": RENDER_FPS,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        map: str | None = None,
        config: str | Path | EnvConfig | None = None,
        render_mode: str | None = None,
        **overrides: Any,
    ):
        if "max_cycles" in overrides:
            overrides["max_steps"] = overrides.pop("max_cycles")
        self.config = resolve_config(map, config, **overrides)
        self.model = world_model(self.config)
        self.world = PatrolWorld(self.model)
        self.patroller_names = list(self.config.agent_names)
        self.subject_name = self.config.subject.name
        self.possible_agents = [*self.patroller_names, self.subject_name]
        self.agents = list(self.possible_agents)
        self.render_mode = render_mode
        self._renderer = Renderer(render_mode, f"mirl: {self.config.name}")
        n = self.world.n
        self._obs_spaces: dict[str, spaces.Box] = {a: patroller_space(n) for a in self.patroller_names}
        self._obs_spaces[self.subject_name] = subject_space(n)
        dims = sum(int(np.prod(sp.shape)) for sp in self._obs_spaces.values())
        #: The global state's space (:meth:`state`): every agent's observation, concatenated.
        self.state_space = spaces.Box(0.0, 1.0, shape=(dims,), dtype=np.float32)
        self._act_space = spaces.Discrete(N_ACTIONS)
        self._np_random: np.random.Generator | None = None
        self._last_infos: dict[str, dict[str, Any]] = {}
        #: why step() must wait for reset(), or None while an episode runs
        self._reset_needed: str | None = "step() called before reset()"

    @functools.cache  # noqa: B019 -- one space object per agent, as PettingZoo asks
    def observation_space(self, agent: str) -> spaces.Space:
        return self._obs_spaces[agent]

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Space:
        return self._act_space

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, npt.NDArray[np.float32]], dict[str, dict[str, Any]]]:
        opts = reset_options(options, RESET_OPTIONS, "PatrolParallelEnv", ignored=(PETTINGZOO_PROBE,))
        poses = start_poses(self.model, opts.get("patrollers"), "PatrolParallelEnv")
        if seed is not None or self._np_random is None:
            self._np_random, _ = seeding.np_random(seed)
        self.world.reset(self._np_random, patroller_poses=poses)
        self.agents = list(self.possible_agents)
        self._reset_needed = None
        infos = self._infos(None)
        return self._observations(), infos

    def true_actions(self) -> dict[str, int]:
        """The patrollers' true-policy actions in their current poses (handy for rollouts)."""
        return dict(zip(self.patroller_names, self.world.policy_actions(), strict=True))

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        if self._reset_needed is not None:
            raise ResetNeeded(f"{self._reset_needed}; call reset() first")
        missing = [a for a in self.agents if a not in actions]
        unknown = [a for a in actions if a not in self.possible_agents]
        if missing or unknown:
            raise ValueError(f"step() needs one action per live agent; missing {missing}, unknown {unknown}")
        world = self.world
        before = list(world.patrollers)
        pat = [check_action(actions[a], a) for a in self.patroller_names]
        result = world.step(pat, check_action(actions[self.subject_name], self.subject_name))
        rewards = {
            a: world.patroller_reward(i, before[i], result.intended[i]) for i, a in enumerate(self.patroller_names)
        }
        sc = self.config.subject
        rewards[self.subject_name] = (
            sc.detection_reward if result.detected else sc.goal_reward if result.at_goal else 0.0
        )
        done = result.detected or result.at_goal
        terminations = dict.fromkeys(self.agents, done)
        truncations = dict.fromkeys(self.agents, result.truncated and not done)
        observations = self._observations()
        infos = self._infos(result)
        if done or result.truncated:
            self.agents = []
            self._reset_needed = "step() called on a finished episode"
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    def _observations(self) -> dict[str, npt.NDArray[np.float32]]:
        obs = {a: patroller_observation(self.world, i) for i, a in enumerate(self.patroller_names)}
        obs[self.subject_name] = subject_observation(self.world)
        return obs

    def _infos(self, result: Any) -> dict[str, dict[str, Any]]:
        w = self.world
        profile = tuple(self.config.interaction.equilibrium)
        infos: dict[str, dict[str, Any]] = {}
        active = {}
        if result is not None:
            for inter in result.interactions:
                for role, i in enumerate(inter.agents):
                    active[i] = (inter.agents[1 - role], inter.step)
        for i, a in enumerate(self.patroller_names):
            partner, step = active.get(i, (None, -1))
            infos[a] = {
                "action_mask": w.model.patroller.action_mask(w.patrollers[i]),
                "interacting": partner is not None,
                "partner": None if partner is None else self.patroller_names[partner],
                "profile": profile if partner is not None else None,
                "macro_step": step,
                "intended": None if result is None else result.intended[i],
                "executed": None if result is None else result.executed[i],
            }
        infos[self.subject_name] = {
            "action_mask": w.model.subject.action_mask(w.subject),
            "seen": tuple(w.seen_now),
            "detected": w.detected,
            "at_goal": w.at_goal,
        }
        return infos

    def render(self) -> Any:
        if self.render_mode is None:
            return None
        return self._renderer.render(self.world)

    def close(self) -> None:
        self._renderer.close()

    def state(self) -> npt.NDArray[np.float32]:
        """The global state: every patroller's observation and the subject's, concatenated."""
        obs = self._observations()
        return np.concatenate([obs[a] for a in self.possible_agents])


def parallel_env(
    map: str | None = None,
    config: str | Path | EnvConfig | None = None,
    render_mode: str | None = None,
    **overrides: Any,
) -> PatrolParallelEnv:
    """The parallel env (see :class:`PatrolParallelEnv` for the card)."""
    return PatrolParallelEnv(map=map, config=config, render_mode=render_mode, **overrides)


class _CheckedAEC(parallel_to_aec_wrapper):
    """PettingZoo's conversion of the parallel env to turns, checking each action as it is given.

    The conversion collects a whole cycle of actions and hands them to the parallel
    :meth:`PatrolParallelEnv.step` at the last agent's turn, so a bad action of the first
    agent would be reported on another agent's turn: here it is refused on its own, naming
    its agent, and nothing is recorded."""

    def step(self, action: Any) -> None:
        agent = self.agent_selection
        if self.terminations[agent] or self.truncations[agent]:
            if action is not None:
                raise ValueError(f"{agent} is done: its step takes None (PettingZoo's dead step), got {action!r}")
        else:
            check_action(action, agent)
        super().step(action)


class _OrderEnforcing(OrderEnforcingWrapper):
    """PettingZoo's checks of the order of calls, where a step before reset (PettingZoo: an
    AssertionError) and a step after every agent has taken its final step (PettingZoo only
    warns and does nothing) raise :class:`~mirl_env.envs.ResetNeeded`, as in the parallel env."""

    _started = False  # reset() was called (our own flag: PettingZoo's is private)

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> None:
        self._started = True
        super().reset(seed=seed, options=options)

    def step(self, action: Any) -> None:
        if not self._started:
            raise ResetNeeded("step() called before reset(); call reset() first")
        if not self.agents:
            raise ResetNeeded("step() called after every agent finished the episode; call reset() first")
        super().step(action)


def env(
    map: str | None = None,
    config: str | Path | EnvConfig | None = None,
    render_mode: str | None = None,
    **overrides: Any,
) -> OrderEnforcingWrapper:
    """The AEC form of :func:`parallel_env` (agents act in turn; PettingZoo's conversion, with
    each action checked on its agent's turn)."""
    return _OrderEnforcing(_CheckedAEC(parallel_env(map=map, config=config, render_mode=render_mode, **overrides)))
