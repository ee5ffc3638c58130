"""Every seed mirl_learn derives from another, in one place.

The values are pinned: sweeps resume and compare by them, and the golden table
(tests/data/golden) replays them, so a derivation here never changes.

* :func:`trial_seeds`: a trial's seed -> the episode's seed (the world: patroller starts,
  every robot's noise) and L's own generator (its random start time, its projections).
* :func:`spec_seed`: a sweep's root seed and a trial's key -> the trial's seed.
* :func:`record_seed`: ``mirl record``'s root seed and an episode's index -> its seed.
* :func:`evaluation_seed`: ``mirl train-rl``'s seed -> the closing evaluation's default seed.

The RL baselines seed their training envs with stable-baselines3's own rule (env ``i`` of
``make_vec_env(seed=s)`` first resets with ``s + i``); nothing here changes that.
"""

from __future__ import annotations

import hashlib

import numpy as np

__all__ = ["evaluation_seed", "record_seed", "spec_seed", "trial_seeds"]


def trial_seeds(seed: int) -> tuple[int, np.random.Generator]:
    """``(episode_seed, subject_rng)`` of a trial: the two children of ``SeedSequence(seed)``,
    the first as a 32-bit seed for :func:`mirl_env.rollout.run_episode`."""
    episode_ss, subject_ss = np.random.SeedSequence(seed).spawn(2)
    return int(episode_ss.generate_state(1)[0]), np.random.default_rng(subject_ss)


def spec_seed(root: int, key: str) -> int:
    """The seed of the sweep trial with ``key`` under root seed ``root``: ``SeedSequence(root)``
    with the first 16 bytes of ``sha256(key)`` as its spawn key (four little-endian words)."""
    digest = hashlib.sha256(key.encode()).digest()
    words = [int.from_bytes(digest[i : i + 4], "little") for i in range(0, 16, 4)]
    return int(np.random.SeedSequence(entropy=root, spawn_key=words).generate_state(1)[0])


def record_seed(root: int, index: int) -> int:
    """The seed of episode ``index`` under root seed ``root`` (``SeedSequence([root, index])``)."""
    return int(np.random.SeedSequence([root, index]).generate_state(1, dtype=np.uint32)[0])


def evaluation_seed(train_seed: int) -> int:
    """The default seed of the evaluation after training with ``train_seed``: the next one, so
    that the evaluation episodes are not the first training episodes."""
    return train_seed + 1
