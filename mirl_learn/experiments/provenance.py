"""Where a result comes from: the git commit of the checkout mirl runs from.

The sweeps record it in a store's identity (:func:`mirl_learn.experiments.sweep.code_version`)
and the learner grid in every run of ``grid.json``.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

__all__ = ["git_commit"]


def git_commit() -> str | None:
    """The commit of the checkout mirl runs from (read-only ``git rev-parse HEAD``), or None
    when it does not run from one, or git is not there."""
    import mirl_learn

    root = Path(mirl_learn.__file__).resolve().parents[1]  # the checkout holding the package
    if not (root / ".git").exists():
        return None
    try:
        proc = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10, check=False
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return proc.stdout.strip() or None if proc.returncode == 0 else None
