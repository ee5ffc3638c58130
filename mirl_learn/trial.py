"""One penetration trial: L observes, learns, plans a time-indexed route and start time, goes.

The subject agent sees only what L sees (``world.seen_now`` and the poses of the
patrollers it sees, its own pose, the time); the trial's evaluation reads the ground
truth separately. The loop is the paper's (Sec. 4): observe for ``observe_steps`` steps,
learn, project the patrollers from their last sightings, plan over (pose, t); go at the
best start time in the window if the start state's value is positive, else keep
observing and try again, until the episode's time limit. While it waits, L re-projects
and re-plans every ``replan_every`` steps (fresh sightings sharpen the projection; this
is cheap) and learns again every ``relearn_every`` steps (with the longer record).

A method that acts itself (``Method.acts``, e.g. ``rl``) replaces that loop: from t=0 it
chooses every action from ``subject_observation(world)``, the vector the gym env gives L,
and the action mask; ``observe_steps`` is recorded but does not hold it back (it was
trained to decide for itself when to leave S).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from mirl_env.config import EnvConfig
from mirl_env.constants import Action
from mirl_env.envs import subject_observation
from mirl_env.render import write_gif
from mirl_env.rollout import run_episode
from mirl_env.world import PatrolWorld, WorldModel, world_model
from mirl_learn.methods import Learned, Method, get_method
from mirl_learn.metrics import behaviour_accuracy
from mirl_learn.observations import from_sightings
from mirl_learn.paths import shortest_path_policy
from mirl_learn.planner import Plan, RoutePlan, plan, plan_routes, watch_from_poses
from mirl_learn.projection import occupancy, simulate

__all__ = ["SubjectAgent", "TrialResult", "run_trial"]


@dataclass
class TrialResult:
    """What one trial did and how well. ``lba`` is None for methods that learn nothing."""

    config: str
    method: str
    seed: int
    observability: float | None
    observe_steps: int
    max_steps: int
    outcome: str
    steps: int
    go_time: int | None
    rounds: int
    lba: dict[str, float] | None
    equilibrium: tuple[str, str] | None
    prediction: list[float] | None
    timings: dict[str, float]
    plan_value: float | None
    notes: list[str] = field(default_factory=list)
    log: str | None = None
    gif: str | None = None
    ascii_frames: list[str] = field(default_factory=list, repr=False)

    @property
    def success(self) -> bool:
        return self.outcome == "goal"

    @property
    def detected(self) -> bool:
        return self.outcome == "detected"

    @property
    def timed_out(self) -> bool:
        return self.outcome == "timeout"

    def as_dict(self) -> dict[str, Any]:
        return {
            "config": self.config,
            "method": self.method,
            "seed": self.seed,
            "observability": self.observability,
            "observe_steps": self.observe_steps,
            "max_steps": self.max_steps,
            "success": self.success,
            "detected": self.detected,
            "timed_out": self.timed_out,
            "outcome": self.outcome,
            "steps": self.steps,
            "go_time": self.go_time,
            "rounds": self.rounds,
            "lba": self.lba,
            "equilibrium": None if self.equilibrium is None else list(self.equilibrium),
            "prediction": self.prediction,
            "plan_value": self.plan_value,
            "timings": {k: round(v, 4) for k, v in self.timings.items()},
            "notes": self.notes,
            "log": self.log,
            "gif": self.gif,
        }


@dataclass(frozen=True)
class _Schedule:
    """A route plan as a time-indexed policy: STOP at S until the go time, then the route's
    shortest-path policy (which also recovers from L's own slips)."""

    policy: npt.NDArray[np.int64]  # (H, Ps)
    value: float
    cells: list[tuple[int, int, int]]

    @classmethod
    def from_route(cls, model: WorldModel, route: RoutePlan, *, slack: int) -> _Schedule:
        H = route.go_time + len(route.poses) + slack
        policy = np.tile(route.policy, (H, 1))
        policy[: route.go_time] = int(Action.STOP)
        rc = model.subject.pose_rc
        cells = [(route.go_time + k, int(rc[p, 0]), int(rc[p, 1])) for k, p in enumerate(route.poses)]
        return cls(policy, route.value, cells)

    @property
    def horizon(self) -> int:
        return int(self.policy.shape[0])

    def should_go(self) -> bool:
        return self.value > 0.0

    def path(self) -> list[tuple[int, int, int]]:
        return self.cells


class SubjectAgent:
    """L's decision loop, as a subject policy for :func:`mirl_env.rollout.run_episode`.

    Args:
        model: the compiled world (L knows the map, the kinematics and the detection rule).
        method: how L models the patrollers.
        observe_steps: steps to watch before the first decision.
        rng: L's own randomness (the random method's start time).
        window: how far ahead a start time may lie; plan_horizon: steps allowed after it.
        replan_every: steps between two plans while L waits.
        relearn_every: steps between two fits while L waits.
        n_rollouts: projections per plan.
        planner: ``"mdp"``, the paper's time-indexed MDP (caught with the per-step marginal
            watch probability), or ``"routes"``, the shortest route to each goal at every start
            time, scored rollout by rollout (:func:`~mirl_learn.planner.plan_routes`; keeps the
            projection's correlations over time, so it is far less pessimistic).
    """

    def __init__(
        self,
        model: WorldModel,
        method: Method,
        *,
        observe_steps: int,
        rng: np.random.Generator,
        window: int = 40,
        plan_horizon: int = 60,
        replan_every: int = 5,
        relearn_every: int = 100,
        n_rollouts: int = 400,
        planner: str = "routes",
    ):
        if planner not in ("mdp", "routes"):
            raise ValueError(f"planner must be 'mdp' or 'routes', got {planner!r}")
        self.planner = planner
        self.model = model
        self.method = method
        self.observe_steps = observe_steps
        self.rng = rng
        self.window = window
        self.plan_horizon = plan_horizon
        self.replan_every = replan_every
        self.relearn_every = relearn_every
        self.learned_at: int | None = None
        self.n_rollouts = n_rollouts
        self.sightings: list[list[int]] = []
        self.next_decision = observe_steps
        self.plan: Plan | _Schedule | None = None
        self.plan_t0: int | None = None
        self.go_time: int | None = None
        self.learned: Learned | None = None
        self.projection: npt.NDArray[np.float64] | None = None  # cells[k, n, c] from plan_t0
        self.watch: npt.NDArray[np.float64] | None = None
        self.rounds = 0
        self.learn_seconds = 0.0
        self.plan_seconds = 0.0
        self.notes: list[str] = []
        self._shortest = shortest_path_policy(model) if not method.plans and not method.acts else None
        self._random_go: int | None = None
        if method.acts:
            method.bind(model)

    # what L sees --------------------------------------------------------------------------
    def _record(self, world: PatrolWorld) -> None:
        while len(self.sightings) <= world.t:
            self.sightings.append([p if s else -1 for p, s in zip(world.patrollers, world.seen_now, strict=True)])

    def __call__(self, world: PatrolWorld) -> int:
        self._record(world)
        t = world.t
        if self.method.acts:  # e.g. a trained RL agent: the gym env's observation in, an action out
            action = self.method.act(subject_observation(world), self.model.subject.action_mask(world.subject))
            if self.go_time is None and action != Action.STOP:
                self.go_time = t
            return action
        if self._shortest is not None:  # the random baseline
            if self._random_go is None and t >= self.next_decision:
                self._random_go = t + int(self.rng.integers(0, self.window + 1))
            if self._random_go is None or t < self._random_go:
                return int(Action.STOP)
            if self.go_time is None:
                self.go_time = t
            return int(self._shortest[world.subject])
        if self.plan is None or self.plan_t0 is None:
            if t < self.next_decision:
                return int(Action.STOP)
            self._decide(world)
            if self.plan is None:
                self.next_decision = t + self.replan_every
                return int(Action.STOP)
        assert self.plan is not None
        assert self.plan_t0 is not None
        k = t - self.plan_t0
        if k >= self.plan.horizon:
            return int(Action.STOP)
        action = int(self.plan.policy[k, world.subject])
        if self.go_time is None and action != Action.STOP:
            self.go_time = t
        return action

    def _decide(self, world: PatrolWorld) -> None:
        model = self.model
        t = world.t
        seen = np.array(self.sightings, dtype=np.int64).T  # (N, t+1)
        obs = from_sightings(model, seen, model.visible(world.observability))
        t0 = time.perf_counter()
        if self.learned is None or self.learned_at is None or t - self.learned_at >= self.relearn_every:
            self.learned = self.method.learn(model, obs)
            self.learned_at = t
            self.rounds += 1
        learned = self.learned
        t1 = time.perf_counter()
        self.learn_seconds += t1 - t0
        self.notes.extend(n for n in learned.notes if n not in self.notes)
        starts = [obs.last_seen(n) for n in range(obs.n_patrollers)]
        begin = min([s[1] for s in starts if s is not None], default=t)
        horizon = self.window + self.plan_horizon
        rollouts = simulate(
            model,
            learned.policies,
            steps=t - begin + horizon,
            n_rollouts=self.n_rollouts,
            rng=self.rng,
            starts=starts,
            t0=begin,
            equilibria=learned.equilibria or None,
            equilibrium_weights=learned.equilibrium_weights if len(learned.equilibria) else None,
            interactions=learned.interactions,
            watched_cells=model.visible_patroller_cells(world.observability),
            condition_until=t,
        )
        occ = occupancy(rollouts, model.patroller.n_poses)[t - begin :]  # (horizon+1, N, P) from now
        watch = watch_from_poses(model, occ)
        candidate: Plan | _Schedule
        if self.planner == "mdp":
            candidate = plan(model, watch, start_pose=world.subject)
        else:
            route = plan_routes(
                model, rollouts.poses[:, t - begin :], rollouts.weights, window=self.window, start_pose=world.subject
            )
            candidate = _Schedule.from_route(model, route, slack=self.plan_horizon)
        self.plan_seconds += time.perf_counter() - t1
        if candidate.should_go():
            self.plan, self.plan_t0, self.watch = candidate, t, watch
            cells = np.zeros((occ.shape[0], occ.shape[1], model.patroller.n_cells))
            for n in range(occ.shape[1]):
                cells[:, n] = occ[:, n].reshape(occ.shape[0], -1, 4).sum(axis=2)
            self.projection = cells

    def overlay(self, world: PatrolWorld) -> dict[str, Any]:
        """Drawing extras for a frame: the predicted watch and L's plan."""
        out: dict[str, Any] = {}
        if self.plan is not None and self.plan_t0 is not None and self.watch is not None:
            k = world.t - self.plan_t0
            if 0 <= k < self.watch.shape[0]:
                grid = np.zeros(self.model.grid_map.chars.shape)
                cells = self.model.subject.cells
                grid[cells[:, 0], cells[:, 1]] = self.watch[k]
                out["occupancy"] = np.clip(grid, 0.0, 1.0)
            if k >= 0:
                out["plan"] = [(r, c) for _, r, c in self.plan.path()]
        return out


def run_trial(
    config: EnvConfig | str,
    method: str | Method = "mirl-interaction",
    *,
    observability: float | None = None,
    observe_steps: int = 200,
    seed: int = 0,
    max_steps: int | None = None,
    log_path: str | Path | None = None,
    gif_path: str | Path | None = None,
    fps: float = 6.0,
    ascii: bool = False,
    agent_options: dict[str, Any] | None = None,
    method_options: dict[str, Any] | None = None,
) -> TrialResult:
    """Observe ``observe_steps`` steps at ``observability``, learn, plan, act; evaluate.

    The episode (patrollers and L's noise) is seeded by ``seed``; L's own choices by a
    generator spawned from it. ``log_path`` / ``gif_path`` write the episode log and an
    animation (visible cells, predicted watch, L's plan, the outcome); ``ascii`` keeps a
    text frame per step in ``TrialResult.ascii_frames``. ``max_steps`` overrides the
    config's episode limit, which counts the observation steps too.
    """
    cfg = EnvConfig.load(config) if isinstance(config, str) else config
    if observability is not None:
        cfg = cfg.with_overrides(observability=observability)
    if max_steps is not None:
        cfg = cfg.with_overrides(max_steps=max_steps)
    model = world_model(cfg)
    meth = get_method(method, **(method_options or {})) if isinstance(method, str) else method
    episode_ss, agent_ss = np.random.SeedSequence(seed).spawn(2)
    episode_seed = int(episode_ss.generate_state(1)[0])
    agent = SubjectAgent(
        model, meth, observe_steps=observe_steps, rng=np.random.default_rng(agent_ss), **(agent_options or {})
    )
    truth: list[list[int]] = []

    def observer(world: PatrolWorld) -> None:
        while len(truth) <= world.t:
            truth.append(list(world.patrollers))

    t0 = time.perf_counter()
    summary = run_episode(
        model,
        seed=episode_seed,
        subject_policy=agent,
        log_path=log_path,
        overwrite=True,
        frames=gif_path is not None,
        ascii=ascii,
        overlay=agent.overlay,
        observer=observer,
    )
    total = time.perf_counter() - t0
    gif = str(write_gif(summary.frames, gif_path, fps=fps)) if gif_path is not None else None
    lba = behaviour_accuracy(model, agent.learned) if meth.learns and agent.learned is not None else None
    prediction = None
    if agent.projection is not None and agent.plan_t0 is not None:
        true_cells = np.array(truth[agent.plan_t0 :])[:, :] >> 2  # (k, N)
        K = min(len(true_cells), agent.projection.shape[0])
        probs = agent.projection[np.arange(K)[:, None], np.arange(true_cells.shape[1])[None, :], true_cells[:K]]
        prediction = [round(float(v), 4) for v in probs.mean(axis=1)]
    return TrialResult(
        config=cfg.name,
        method=meth.name,
        seed=seed,
        observability=cfg.sensing.observability,
        observe_steps=observe_steps,
        max_steps=cfg.max_steps,
        outcome=summary.outcome,
        steps=summary.steps,
        go_time=agent.go_time,
        rounds=agent.rounds,
        lba=lba,
        equilibrium=agent.learned.equilibrium if agent.learned is not None and meth.learns else None,
        prediction=prediction,
        timings={"learn_s": agent.learn_seconds, "plan_s": agent.plan_seconds, "total_s": total},
        plan_value=None if agent.plan is None else agent.plan.value,
        notes=agent.notes,
        log=None if summary.log_path is None else str(summary.log_path),
        gif=gif,
        ascii_frames=summary.ascii_frames,
    )
