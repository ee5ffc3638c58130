"""The ``rl`` method: a trained stable-baselines3 agent as L's policy in a trial."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from mirl_learn.errors import UsageError
from mirl_learn.methods import register_method
from mirl_learn.rl.artifacts import check_compatible, identity, load_model, read_env_json
from mirl_learn.rl.wrappers import HistoryBuffer, stack_of
from mirl_learn.subject import SubjectPolicy, SubjectSettings, SubjectView

__all__ = ["RLPolicy"]


@register_method("rl")
class RLPolicy(SubjectPolicy):
    """A model-free agent trained by ``mirl train-rl`` (option ``model``: its output directory).

    It sees what the gym env gives L (``view.observation``, and ``view.action_mask`` for
    maskable-ppo), through the history stack it was trained with (env.json's
    ``wrappers.stack``, the same :class:`~mirl_learn.rl.wrappers.HistoryBuffer`), and acts from t=0, with ``deterministic`` (default True) actions; it
    decides itself how long to wait at S, so a trial's ``observe_steps`` does not hold it
    back. It learns nothing (no accuracy). A model trained for another map, observability or
    time limit than the trial's is refused (UsageError, a ValueError).
    """

    def __init__(self, **options: Any):
        super().__init__(**options)
        if "model" not in options:
            raise UsageError("method 'rl' needs the option model=DIR, a directory written by `mirl train-rl`")
        self.out_dir = Path(options["model"])
        self.deterministic = bool(options.get("deterministic", True))
        self.agent: Any = None
        self.algo = ""
        self.stack: tuple[int, int] = (1, 1)
        self.history: HistoryBuffer | None = None
        self._last_t = -1

    @classmethod
    def option_names(cls) -> list[str]:
        return ["model", "deterministic"]

    def reset(self, view: SubjectView, *, rng: np.random.Generator, settings: SubjectSettings) -> None:
        meta = read_env_json(self.out_dir)
        check_compatible(meta, identity(view.model), self.out_dir, "trial's world")
        stack = stack_of(meta)
        if self.agent is None or self.algo != meta["algo"] or self.stack != stack:
            self.algo, self.stack = meta["algo"], stack
            frames, _ = stack
            size = int(view.observation.shape[0])
            obs_space = spaces.Box(0.0, 1.0, shape=(frames * size,), dtype=np.float32)  # the (stacked) gym env's
            self.agent = load_model(
                self.out_dir, self.algo, obs_space, spaces.Discrete(len(view.action_mask)), device="cpu"
            )
        self.history = HistoryBuffer(self.stack[0], self.stack[1], int(view.observation.shape[0]))
        self._last_t = -1

    def _input(self, view: SubjectView) -> np.ndarray:
        """The model's input at ``view.t``: the observation pushed once per step into the history."""
        assert self.history is not None
        if view.t == self._last_t:
            return self.history.vector()
        vec = self.history.reset(view.observation) if self._last_t < 0 else self.history.push(view.observation)
        self._last_t = view.t
        return vec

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
