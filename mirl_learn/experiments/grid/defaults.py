"""The learner grid's defaults: plain values, importing nothing, so that ``mirl grid --help``
shows them without loading the learners."""

from __future__ import annotations

__all__ = [
    "DEFAULT_CONFIG",
    "DEFAULT_METHODS",
    "DEFAULT_OBSERVABILITY",
    "DEFAULT_SEEDS",
    "DEFAULT_STEPS",
    "DYNAMICS",
    "FIRST_SEED",
]

#: The methods the grid fits by default (those registered).
DEFAULT_METHODS = ("maxent", "mirl", "mirl-interaction", "mirl-em")
#: The transition models L fits with: the config's, and its estimate from the sightings.
DYNAMICS = ("given", "estimated")
#: The grid's defaults (the grid its aims are judged on).
DEFAULT_CONFIG = "hallway-v1"
DEFAULT_OBSERVABILITY = (0.14, 0.29, 0.43, 1.0)
DEFAULT_STEPS = (50, 200)
DEFAULT_SEEDS = 100
FIRST_SEED = 2_000_000
