"""The argument types of every mirl parser: argparse ``type=`` callables that read one value
and refuse a bad one with an ``argparse.ArgumentTypeError`` (a usage message and exit code 2,
before any work), each naming what is allowed.

``mirl`` (:mod:`mirl_learn.cli.parser`), its ``grid``, ``compare`` and ``rl`` subcommands and
``scripts/train_marl.py`` all read their numbers through these.
"""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

from mirl_env.files import MAX_DEPTH, json_too_deep

__all__ = [
    "MAX_WORKERS",
    "finite_nonneg",
    "finite_positive",
    "json_object",
    "nonneg_int",
    "observability",
    "observation_setting",
    "positive_fraction",
    "positive_int",
    "probability",
    "unit_interval",
    "workers",
]

#: The most worker processes a command starts.
MAX_WORKERS = 256


def _number(text: str, allowed: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {allowed}, got {text!r}") from None


def _whole(text: str, allowed: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {allowed}, got {text!r}") from None


def unit_interval(text: str) -> float:
    """A number in [0, 1]."""
    v = _number(text, "a number in [0, 1]")
    if not 0.0 <= v <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1], got {v}")
    return v


def probability(text: str) -> float:
    """A probability: a number in [0, 1]."""
    v = _number(text, "a number in [0, 1]")
    if not 0.0 <= v <= 1.0:
        raise argparse.ArgumentTypeError(f"a probability must be in [0, 1], got {v}")
    return v


def observability(text: str) -> float:
    """A degree of observability: the fraction of patrolled cells L sees, in [0, 1]."""
    v = _number(text, "a number in [0, 1]")
    if not 0.0 <= v <= 1.0:
        raise argparse.ArgumentTypeError(f"observability must be in [0, 1], got {v}")
    return v


def observation_setting(text: str) -> tuple[float, int]:
    """``OBSERVABILITY:STEPS`` (e.g. ``1.0:100``): a degree of observability and the steps L
    watches."""
    obs, sep, steps = text.partition(":")
    if not sep:
        raise argparse.ArgumentTypeError(f"expected OBSERVABILITY:STEPS such as 1.0:100, got {text!r}")
    return observability(obs), nonneg_int(steps)


def positive_fraction(text: str) -> float:
    """A number in (0, 1]."""
    v = _number(text, "a number in (0, 1]")
    if not 0.0 < v <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a number in (0, 1], got {v}")
    return v


def nonneg_int(text: str) -> int:
    """A whole number >= 0."""
    v = _whole(text, "a whole number >= 0")
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got {v}")
    return v


def positive_int(text: str) -> int:
    """A whole number >= 1."""
    v = _whole(text, "a whole number >= 1")
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {v}")
    return v


def workers(text: str) -> int:
    """A count of worker processes: 1 to :data:`MAX_WORKERS`."""
    v = positive_int(text)
    if v > MAX_WORKERS:
        raise argparse.ArgumentTypeError(f"at most {MAX_WORKERS} workers, got {v}")
    return v


def finite_nonneg(text: str) -> float:
    """A finite number >= 0."""
    v = _number(text, "a finite number >= 0")
    if not (math.isfinite(v) and v >= 0):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {v}")
    return v


def finite_positive(text: str) -> float:
    """A finite number > 0."""
    v = _number(text, "a finite number > 0")
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {v}")
    return v


def _no_constant(name: str) -> float:
    raise ValueError(f"{name} is not allowed")


def _finite(text: str) -> float:
    v = float(text)
    if not math.isfinite(v):
        raise ValueError(f"{text} overflows a float")
    return v


#: The longest JSON object an option takes.
MAX_JSON_CHARS = 100_000


def json_object(text: str) -> dict[str, Any]:
    """A JSON object of finite numbers (no NaN or Infinity), at most :data:`MAX_JSON_CHARS`
    characters and ``MAX_DEPTH`` levels deep."""
    if len(text) > MAX_JSON_CHARS:
        raise argparse.ArgumentTypeError(
            f"expected a JSON object of at most {MAX_JSON_CHARS} characters, got {len(text)}"
        )
    if json_too_deep(text):
        raise argparse.ArgumentTypeError(f"expected a JSON object nested at most {MAX_DEPTH} levels deep")
    try:
        v = json.loads(text, parse_constant=_no_constant, parse_float=_finite)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected a JSON object, got {text!r} ({exc})") from None
    if not isinstance(v, dict):
        raise argparse.ArgumentTypeError(f"expected a JSON object such as '{{\"ent_coef\": 0.01}}', got {text!r}")
    return v
