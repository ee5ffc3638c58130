"""How well each candidate equilibrium explains what L saw: the evidence of a particle filter.

mIRL*+Interaction weighs the candidate equilibria (Table 1's profiles) it considers when L
saw no interaction. The paper's weights compare visitation *counts* (Eq. 11): by the end of
a window, two profiles that shift the patrollers' phase differently leave nearly the same
counts behind, so the weights come out nearly uniform (0.19-0.21 for five candidates every
time, as measured). What a profile changes is *when* L sees the patrollers after an
unseen interaction. :func:`equilibrium_evidence` scores exactly that: for each candidate it
runs a particle filter of the patrollers (:class:`~mirl_learn.learners.projection.Tracker`, the
learned policies, L's model noise, every particle interacting by that candidate) through
the observation window and sums the log of its normalising constants,

    log Z_e = sum_t log mean_b P(o_t | particle b),

the log-likelihood of the whole sighting record under that candidate. Each patroller's
observation at t is matched per particle: seen at pose p, then the particle must have it at
p; unseen, then its pose must be one L does not watch; a mismatch costs a factor ``slack``
instead of a zero. The slack is there because the learned policies are not the truth and a
finite filter can miss the exact pose, so that no candidate's evidence collapses to zero.
Particles are resampled by their weights each step, and seen patrollers placed where they
were seen.
The posterior under a uniform prior is ``softmax(log Z)``
(:func:`evidence_weights`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
from scipy.special import logsumexp

from mirl_env.world import WorldModel
from mirl_learn.learners.observations import Observations
from mirl_learn.learners.projection import Tracker

__all__ = ["equilibrium_evidence", "evidence_weights"]


def equilibrium_evidence(
    model: WorldModel,
    obs: Observations,
    policies: npt.ArrayLike,
    candidates: Sequence[tuple[str, str]],
    *,
    n_particles: int = 128,
    slack: float = 0.05,
    seed: int = 0,
) -> npt.NDArray[np.float64]:
    """``log Z[e]``, (E,): the log-likelihood of L's sightings under each candidate profile.

    Args:
        policies: ``pi[n, p]``, (N, P): the patrollers' (learned) policies.
        candidates: the profiles to score (strategy names, first patroller first).
        n_particles: particles per candidate.
        slack: the likelihood factor of a mismatched observation, in (0, 1].
        seed: the filters' random numbers (each candidate gets the same stream: common
            random numbers, so that differences come from the profiles).
    """
    if not 0.0 < slack <= 1.0:
        raise ValueError(f"slack must be in (0, 1], got {slack}")
    if n_particles < 1:
        raise ValueError(f"n_particles must be at least 1, got {n_particles}")
    sightings = obs.sightings  # (N, T+1)
    N, T1 = sightings.shape
    watched = obs.observed_states  # (P,)
    starts = [obs.first_seen(n) for n in range(N)]
    begin = min((s[1] for s in starts if s is not None), default=0)
    log_slack = float(np.log(slack))
    out = np.zeros(len(candidates))
    for e, profile in enumerate(candidates):
        rng = np.random.default_rng(seed)
        tracker = Tracker(
            model,
            policies,
            n_particles=n_particles,
            rng=rng,
            starts=starts,
            t0=begin,
            equilibria=[tuple(profile)],  # type: ignore[list-item]
        )
        total = 0.0
        for t in range(begin + 1, T1):
            tracker.step()
            poses = tracker.poses  # (B, N)
            misses = np.zeros(n_particles)
            for n in range(N):
                if tracker.begin[n] >= t:  # placed at its sighting on this very step, or not yet
                    continue
                p = poses[:, n]
                seen = sightings[n, t]
                ok = p == seen if seen >= 0 else ~watched[np.maximum(p, 0)]
                misses += ~ok
            logw = misses * log_slack  # (B,)
            step = logsumexp(logw) - np.log(n_particles)
            total += float(step)
            w = np.exp(logw - logw.max())
            src = rng.choice(n_particles, size=n_particles, p=w / w.sum())
            tracker.batch.copy_worlds(np.arange(n_particles), src)
            for k in np.flatnonzero(sightings[:, t] >= 0):
                tracker.batch.poses[:, k] = sightings[k, t]
        out[e] = total
    return out


def evidence_weights(log_evidence: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """The candidates' posterior under a uniform prior, ``softmax(log Z)``, (E,)."""
    z = np.asarray(log_evidence, dtype=np.float64)
    return np.exp(z - logsumexp(z))
