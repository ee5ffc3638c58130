"""The ``rl`` method: a trained stable-baselines3 agent as L's policy in a trial."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from mirl_env.config import EnvConfig
from mirl_env.maps import GridMap
from mirl_learn.bridges.rl.artifacts import check_compatible, identity, load_model, read_env_json, world_identity
from mirl_learn.bridges.rl.watch import ProjectedWatch, check_watch, watch_learner
from mirl_learn.bridges.rl.wrappers import HistoryBuffer, input_size, stack_of
from mirl_learn.errors import UsageError
from mirl_learn.subject.methods import register_method
from mirl_learn.subject.policy import Report, SubjectPolicy, SubjectSettings, SubjectView

__all__ = ["RLPolicy"]


@register_method("rl")
class RLPolicy(SubjectPolicy):
    """A model-free agent trained by ``mirl train-rl`` (option ``model``: its output directory).

    It sees what the gym env gives L (``view.observation``, and ``view.action_mask`` for
    maskable-ppo), through the history stack it was trained with (env.json's
    ``wrappers.stack``, the same :class:`~mirl_learn.bridges.rl.wrappers.HistoryBuffer`), and acts
    from t=0, with ``deterministic`` (default True) actions; it decides itself how long to
    wait at S, so a trial's ``observe_steps`` does not hold it back. A plain agent learns
    nothing (no accuracy). The hybrid agent, trained with the projected watch (env.json's
    ``wrappers.watch``, :mod:`mirl_learn.bridges.rl.watch`), gets the watch here from its learner
    fitted on this trial's own sightings, and reports that model; the option
    ``watch_learner`` replaces that learner (e.g. ``known-policy``: the same agent with the
    true model's watch, for what the learned model's errors cost it). A model trained for
    another map, observability or time limit than the trial's is refused (UsageError, a
    ValueError).
    """

    def __init__(self, **options: Any):
        super().__init__(**options)
        if "model" not in options:
            raise UsageError("method 'rl' needs the option model=DIR, a directory written by `mirl train-rl`")
        self.out_dir = Path(options["model"])
        self.deterministic = bool(options.get("deterministic", True))
        self.watch_override = options.get("watch_learner")
        if self.watch_override is not None:
            watch_learner(str(self.watch_override))  # UsageError now, not at the first episode
        self.agent: Any = None
        self.algo = ""
        self.stack: tuple[int, int] = (1, 1)
        self.history: HistoryBuffer | None = None
        self._size = 0
        self._rng = np.random.default_rng(0)
        self.watch: ProjectedWatch | None = None
        self._last_t = -1
        self._last_input: np.ndarray | None = None

    @classmethod
    def option_names(cls) -> list[str]:
        return ["model", "deterministic", "watch_learner"]

    @classmethod
    def option_defaults(cls) -> dict[str, Any]:
        """``model`` is required; ``watch_learner: null`` reads the learner the agent was trained with."""
        return {"deterministic": True, "watch_learner": None}

    def check_world(self, config: EnvConfig, grid_map: GridMap) -> None:
        """The model directory holds a model (``env.json`` and ``model.zip``) trained for this world."""
        meta = read_env_json(self.out_dir)
        check_compatible(meta, world_identity(config, grid_map), self.out_dir, "sweep's world")

    def reset(self, view: SubjectView, *, rng: np.random.Generator, settings: SubjectSettings) -> None:
        meta = read_env_json(self.out_dir)
        check_compatible(meta, identity(view.model), self.out_dir, "trial's world")
        stack = stack_of(meta)
        watch = (meta.get("wrappers") or {}).get("watch")
        self.watch = None
        if self.watch_override is not None and not watch:
            raise UsageError(f"{self.out_dir} was trained without the projected watch: watch_learner does not apply")
        if watch:
            full = check_watch({k: v for k, v in watch.items() if k != "pool"})
            self.watch = ProjectedWatch(
                view.model,
                watch_learner(str(self.watch_override or full["learner"])),
                **{k: full[k] for k in ("fit_at", "horizon", "depth", "particles")},
            )
        size = input_size(meta, int(view.observation.shape[0]))
        if self.agent is None or self.algo != meta["algo"] or self.stack != stack or self._size != size:
            self.algo, self.stack, self._size = meta["algo"], stack, size
            obs_space = spaces.Box(0.0, 1.0, shape=(size,), dtype=np.float32)  # the wrapped gym env's
            self.agent = load_model(
                self.out_dir, self.algo, obs_space, spaces.Discrete(len(view.action_mask)), device="cpu"
            )
        self.history = HistoryBuffer(self.stack[0], self.stack[1], int(view.observation.shape[0]))
        self._rng = rng
        self._last_t = -1
        self._last_input = None

    def _input(self, view: SubjectView) -> np.ndarray:
        """The model's input at ``view.t``: the observation pushed once per step into the
        history, and the projected watch if the agent was trained with one."""
        assert self.history is not None
        if view.t == self._last_t and self._last_input is not None:
            return self._last_input
        first = self._last_t < 0
        vec = self.history.reset(view.observation) if first else self.history.push(view.observation)
        if self.watch is not None:
            feats = self.watch.reset(view, self._rng) if first else self.watch.features(view)
            vec = np.concatenate([vec, feats])
        self._last_t, self._last_input = view.t, vec
        return vec

    def report(self) -> Report:
        """The projected watch's learner's model, if the agent reads one (its accuracy is then reported)."""
        if self.watch is None:
            return Report()
        rep = self.watch.learner.report()  # the learner's own (known-policy's holds no model)
        return Report(learned=rep.learned, rounds=rep.rounds, learn_seconds=rep.learn_seconds, notes=rep.notes)

    def act(self, view: SubjectView) -> int:
        if self.agent is None:
            raise RuntimeError("method 'rl' acts only after reset(view)")
        obs = self._input(view)
        if self.algo == "maskable-ppo":
            mask = np.asarray(view.action_mask, dtype=bool)
            action, _ = self.agent.predict(obs, deterministic=self.deterministic, action_masks=mask)
        else:
            action, _ = self.agent.predict(obs, deterministic=self.deterministic)
        return int(action)
