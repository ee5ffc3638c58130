"""The errors and warnings mirl_env raises about what a user gave it, in one light module.

Each is a ``ValueError`` (or a warning) whose message names the file and where in it; the
``mirl`` command prints them as one line. They are defined here, with no import beyond the
standard library, so that code which only needs to catch them (the command line's error
handling) does not load the config schema, numpy or the envs; :mod:`mirl_env.config`,
:mod:`mirl_env.maps`, :mod:`mirl_env.log_records` and :mod:`mirl_env.logs` re-export them.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["ConfigError", "IncompleteLogWarning", "LogError", "MapError", "UnknownOptionError"]


class ConfigError(ValueError):
    """An invalid environment config; the message names the file and the field."""


class UnknownOptionError(ConfigError, TypeError):
    """An override (an env's keyword argument) that names no config field.

    Both a :class:`ConfigError`, so the CLI prints it as one line, and a ``TypeError``, what
    Python raises for an unexpected keyword argument (RL libraries such as TorchRL catch a
    ``TypeError`` to retry an env's constructor without a keyword it does not take).
    """


class MapError(ValueError):
    """A map file that cannot be used; the message names the file, line and column."""


class LogError(ValueError):
    """An unreadable episode log; the message is ``"<file>, line <n>: <what is wrong>"``, or
    ``"<file>: <what is wrong>"`` for the file as a whole (``line`` None: not a regular file, too large)."""

    def __init__(self, path: str | Path, line: int | None, problem: str) -> None:
        self.path, self.line, self.problem = str(path), line, problem
        super().__init__(f"{path}: {problem}" if line is None else f"{path}, line {line}: {problem}")


class IncompleteLogWarning(UserWarning):
    """A log read without its end record: the episode was cut short, or is still being recorded.
    Such a log is valid (its outcome reads as None); a reader that expects it, such as one
    following a live recording, can ignore this category."""
