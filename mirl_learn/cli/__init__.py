"""The ``mirl`` command line.

``mirl penetrate`` runs one trial (L observes, learns, plans, goes) and writes its log and
an animated GIF; ``mirl fit`` learns from episode logs; ``mirl record`` writes observation
logs with L waiting at its vantage point; ``mirl demo`` runs one episode in which L takes
the shortest path; ``mirl sweep`` and ``mirl plot`` run a sweep spec and draw its figures;
``mirl train-rl`` trains a stable-baselines3 baseline on L's gym env and ``mirl rl``
compares, evaluates, plots and feeds it; ``mirl compare`` tables sweeps' successes with
paired tests; ``mirl grid`` fits the learners side by side on the same observations. Run
``mirl COMMAND --help`` for the options.

:mod:`~mirl_learn.cli.parser` holds the options (their types: :mod:`~mirl_learn.cli.types`;
``grid`` and ``compare``: :mod:`~mirl_learn.cli.grid`; ``rl``: :mod:`~mirl_learn.cli.rl_tools`),
:mod:`~mirl_learn.cli.commands` the commands, :mod:`~mirl_learn.cli.reports` what they
print. A mistake of the user's (:data:`USER_ERRORS`: a bad file, a bad value) is printed as
one line with exit code 2, as is a RecursionError ("input nested too deep": the readers limit
nesting, this is the last resort); anything else is a bug and raises with its traceback.
:data:`USER_WARNINGS` (a log without its end record, a bare config name that names the
current world) are printed as one line each.
"""

from __future__ import annotations

import functools
import sys
import warnings
from collections.abc import Callable, Sequence
from typing import Any

from mirl_env.errors import ConfigError, IncompleteLogWarning, LogError, MapError
from mirl_env.names import NameNotice
from mirl_learn.errors import MissingDependencyError, SpecError, UsageError

__all__ = ["USER_ERRORS", "USER_WARNINGS", "main"]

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


#: The warnings about the user's files and names, printed as one line like the errors.
USER_WARNINGS: tuple[type[Warning], ...] = (IncompleteLogWarning, NameNotice)


def _show_warning(
    command: str, show: Callable[..., None], message: Warning | str, category: type[Warning], *rest: Any, **kw: Any
) -> None:
    """``warnings.showwarning`` for the CLI: :data:`USER_WARNINGS` as one line, others as usual."""
    if not issubclass(category, USER_WARNINGS):
        show(message, category, *rest, **kw)
        return
    text = " ".join(str(message).splitlines())
    kind = "notice" if issubclass(category, NameNotice) else "warning"
    print(f"mirl {command}: {kind}: {text}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``mirl`` with ``argv`` (default ``sys.argv[1:]``); returns the exit code."""
    from mirl_learn.cli.parser import build_parser

    argv = list(sys.argv[1:] if argv is None else argv)
    if len(argv) > 1 and argv[0] == "sweep" and argv[1] in ("export", "import"):
        argv = [f"sweep-{argv[1]}", *argv[2:]]  # `mirl sweep export|import ...`: their own parsers
    args = build_parser().parse_args(argv)
    try:
        with warnings.catch_warnings():
            warnings.showwarning = functools.partial(_show_warning, args.command, warnings.showwarning)
            return int(args.func(args))
    except USER_ERRORS as exc:
        message = " ".join(str(exc).splitlines())  # one line, whatever the error's own layout
        print(f"mirl {args.command}: error: {message}", file=sys.stderr)
        return 2
    except RecursionError:  # the readers limit nesting; should input still get past them, no traceback
        print(f"mirl {args.command}: error: input nested too deep", file=sys.stderr)
        return 2
    except BrokenPipeError:  # e.g. `mirl demo --ascii | head`
        sys.stderr.close()
        return 0
    except KeyboardInterrupt:
        print(f"mirl {args.command}: interrupted", file=sys.stderr)
        return 130
