"""The errors mirl_learn raises for mistakes a user can fix (the ``mirl`` CLI shows them as one line).

Anything else that goes wrong is a bug and keeps its traceback.
"""

from __future__ import annotations

__all__ = ["MissingDependencyError", "RLDependencyError", "SpecError", "UsageError"]


class UsageError(ValueError):
    """A value the user gave cannot be used: a CLI option, a method or its options, a model or
    results directory. The message says what was wrong and what is allowed."""


class SpecError(ValueError):
    """A malformed sweep spec; the message names the file and the field."""


class MissingDependencyError(ImportError):
    """An optional extra that a feature needs is not installed; the message says what to install."""


class RLDependencyError(MissingDependencyError):
    """stable-baselines3 (or another piece of the ``rl`` extra) is not installed."""
