"""Minari datasets of L's episodes (``mirl export minari``).

:func:`export_minari` runs episodes of a Penetrate env with L on a
policy through ``minari.DataCollector`` and writes a Minari dataset (HDF5). Minari resolves a string
``eval_env`` (and ``env``) with ``gymnasium.spec``, which, unlike ``gymnasium.make``, does not import the
module named before a colon: a module-qualified id such as ``mirl_env:mirl/Penetrate-Hallway-v2`` fails
there with ``NamespaceNotFound`` even once mirl_env is imported (the registry holds the plain id). So
the env is made from the id as given, and Minari is handed the plain registered id.
"""

from __future__ import annotations

import contextlib
import io
import os
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from mirl_env.constants import Action
from mirl_learn.errors import MissingDependencyError, UsageError

__all__ = ["MINARI_POLICIES", "export_minari", "minari_policies", "plain_env_id"]

IntArray = npt.NDArray[np.int64]


#: L's policies of ``mirl export minari`` besides the subject's methods: uniform random actions, and the
#: shortest path to a goal (after ``observe_steps`` at S).
MINARI_POLICIES = ("random", "shortest")
#: The method ``random`` (a random start time on the shortest route) under the name it has here.
_RANDOM_START = "random-start"


def minari_policies() -> list[str]:
    """Every ``--policy`` of ``mirl export minari``: :data:`MINARI_POLICIES`, ``random-start`` (the
    method ``random``) and the subject's other methods but ``rl`` (it needs a trained model)."""
    from mirl_learn.subject.methods import available_methods

    methods = [m for m in available_methods() if m not in ("random", "rl")]
    return [*MINARI_POLICIES, _RANDOM_START, *methods]


@contextlib.contextmanager
def _datasets_root(root: str | Path | None) -> Iterator[None]:
    """Minari reads its datasets directory from ``MINARI_DATASETS_PATH`` at each call: set it for a while."""
    if root is None:
        yield
        return
    before = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(Path(root).resolve())
    try:
        yield
    finally:
        if before is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = before


def plain_env_id(env_id: str) -> str:
    """``mirl_env:mirl/Penetrate-Hallway-v2`` -> ``mirl/Penetrate-Hallway-v2`` (the id in the registry)."""
    return env_id.split(":", 1)[1] if ":" in env_id else env_id


def export_minari(
    *,
    env_id: str = "mirl/Penetrate-Hallway-v2",
    episodes: int = 3,
    policy: str = "random",
    seed: int = 0,
    observability: float | None = None,
    max_steps: int | None = None,
    observe_steps: int = 0,
    dataset_id: str | None = None,
    root: str | Path | None = None,
    force: bool = False,
) -> dict[str, Any]:
    """Run ``episodes`` episodes of the Penetrate env ``env_id`` (a registered id, or a module-qualified
    one) with L on ``policy`` through ``minari.DataCollector`` and write them as the Minari dataset
    ``dataset_id`` (default ``mirl/<env name>/<policy>-v0``) under ``root`` (default: Minari's own,
    ``$MINARI_DATASETS_PATH`` or ``~/.minari/datasets``). Episode ``i`` is seeded by
    ``trial_seeds(record_seed(seed, i))``: the env's reset seed and L's generator. ``force`` replaces
    a dataset of the same id. Returns a summary (id, path, episode lengths and outcomes)."""
    try:
        import minari
        from minari.dataset.minari_dataset import parse_dataset_id
        from minari.storage import get_dataset_path
    except ImportError as exc:
        raise MissingDependencyError(f'mirl export minari needs Minari: pip install "mirl[minari]" ({exc})') from None
    import gymnasium as gym

    from mirl_env import PenetrateEnv  # importing mirl_env registers the ids
    from mirl_learn.seeds import record_seed, trial_seeds

    choices = minari_policies()
    if policy not in choices:
        raise UsageError(f"policy must be one of {choices}, got {policy!r}")
    if episodes < 1:
        raise UsageError(f"episodes must be at least 1, got {episodes}")
    plain = plain_env_id(env_id)
    dataset_id = dataset_id or f"mirl/{plain.rsplit('/', 1)[-1].lower()}/{policy}-v0"
    try:
        parse_dataset_id(dataset_id)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    kwargs: dict[str, Any] = {}
    if observability is not None:
        kwargs["observability"] = observability
    if max_steps is not None:
        kwargs["max_steps"] = max_steps
    try:
        env = gym.make(env_id, **kwargs)
    except gym.error.Error as exc:
        raise UsageError(f"--env {env_id!r}: {exc}") from None
    if not isinstance(env.unwrapped, PenetrateEnv):
        env.close()
        raise UsageError(f"--env {env_id!r} is not a Penetrate env (mirl/Penetrate-*)")
    with _datasets_root(root):
        path = get_dataset_path(dataset_id)
        if path.exists():
            if not force:
                env.close()
                raise UsageError(f"Minari dataset {dataset_id} exists in {path.parent}; pass --force to replace it")
            with contextlib.redirect_stdout(io.StringIO()):  # it prints that it did
                minari.delete_dataset(dataset_id)
        collector = minari.DataCollector(env, data_format="hdf5")
        try:
            lengths, outcomes = [], []
            for i in range(episodes):
                episode_seed, rng = trial_seeds(record_seed(seed, i))
                act = _subject(collector.unwrapped, policy, episode_seed, rng, observe_steps)
                collector.reset(seed=episode_seed)
                steps, done, info = 0, False, {}
                while not done:
                    _, _, terminated, truncated, info = collector.step(act())
                    steps += 1
                    done = terminated or truncated
                lengths.append(steps)
                outcomes.append("detected" if info["detected"] else "goal" if info["at_goal"] else "timeout")
            eval_env: Any = plain if not kwargs else env.spec  # an EnvSpec keeps the options; its id is plain
            with warnings.catch_warnings():
                warnings.filterwarnings("ignore", message=r"`(code_permalink|author|author_email)` is set to None")
                dataset = collector.create_dataset(
                    dataset_id=dataset_id,
                    eval_env=eval_env,
                    algorithm_name=f"mirl:{policy}",
                    description=f"{episodes} episode(s) of {plain} {kwargs or ''} with the subject L on the "
                    f"policy {policy!r}, seed {seed} (mirl export minari)",
                    requirements=_requirements(),
                )
        finally:
            collector.close()
        return {
            "dataset_id": dataset_id,
            "path": str(path),
            "env": env_id,
            "eval_env": plain,
            "env_kwargs": kwargs,
            "policy": policy,
            "seed": seed,
            "episodes": int(dataset.total_episodes),
            "steps": int(dataset.total_steps),
            "lengths": lengths,
            "outcomes": {o: outcomes.count(o) for o in ("goal", "detected", "timeout")},
        }


def _requirements() -> list[str] | None:
    from importlib import metadata

    try:
        return [f"mirl=={metadata.version('mirl')}"]
    except metadata.PackageNotFoundError:
        return None


def _subject(env: Any, policy: str, episode_seed: int, rng: np.random.Generator, observe_steps: int) -> Any:
    """L's action at each step of the Penetrate env ``env`` (unwrapped): a callable of no arguments."""
    world, model = env.world, env.model
    if policy == "random":
        return lambda: int(rng.integers(env.action_space.n))
    if policy == "shortest":
        from mirl_learn.subject.paths import shortest_path_policy

        route = shortest_path_policy(model)
        return lambda: int(Action.STOP) if world.t < observe_steps else int(route[world.subject])
    from mirl_learn.subject.methods import get_method
    from mirl_learn.subject.policy import SubjectDriver, SubjectSettings

    method = get_method("random" if policy == _RANDOM_START else policy)
    if method.name == "clairvoyant":
        from mirl_learn.subject.clairvoyant import realised_future

        method.foresee(realised_future(model, episode_seed))  # the env seeds its world as run_episode does
    driver = SubjectDriver(model, method, rng=rng, settings=SubjectSettings(observe_steps=observe_steps))
    return lambda: driver(world)
