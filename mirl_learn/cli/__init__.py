"""The ``mirl`` command line.

``mirl penetrate`` runs one trial (L observes, learns, plans, goes) and writes its log and
an animated GIF; ``mirl fit`` learns from episode logs; ``mirl record`` writes observation
logs with L waiting at its vantage point; ``mirl demo`` runs one episode in which L takes
the shortest path; ``mirl sweep`` and ``mirl plot`` run a sweep spec and draw its figures;
``mirl train-rl`` trains a stable-baselines3 baseline on L's gym env. Run
``mirl COMMAND --help`` for the options.

:mod:`~mirl_learn.cli.parser` holds the options and their checks,
:mod:`~mirl_learn.cli.commands` the commands, :mod:`~mirl_learn.cli.reports` what they
print. A mistake of the user's (:data:`USER_ERRORS`: a bad file, a bad value) is printed as
one line with exit code 2; anything else is a bug and raises with its traceback.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from mirl_env.config import ConfigError
from mirl_env.logs import LogError
from mirl_env.maps import MapError
from mirl_learn.errors import MissingDependencyError, SpecError, UsageError

__all__ = ["USER_ERRORS", "main"]

#: The errors that are the user's to fix: their files and values, and a missing optional extra.
USER_ERRORS: tuple[type[BaseException], ...] = (
    ConfigError,
    MapError,
    LogError,
    SpecError,
    UsageError,
    MissingDependencyError,
    FileNotFoundError,
    FileExistsError,
    IsADirectoryError,
    NotADirectoryError,
    PermissionError,
)


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``mirl`` with ``argv`` (default ``sys.argv[1:]``); returns the exit code."""
    from mirl_learn.cli.parser import build_parser

    argv = list(sys.argv[1:] if argv is None else argv)
    if len(argv) > 1 and argv[0] == "sweep" and argv[1] in ("export", "import"):
        argv = [f"sweep-{argv[1]}", *argv[2:]]  # `mirl sweep export|import ...`: their own parsers
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except USER_ERRORS as exc:
        message = " ".join(str(exc).splitlines())  # one line, whatever the error's own layout
        print(f"mirl {args.command}: error: {message}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # e.g. `mirl demo --ascii | head`
        sys.stderr.close()
        return 0
    except KeyboardInterrupt:
        print(f"mirl {args.command}: interrupted", file=sys.stderr)
        return 130
