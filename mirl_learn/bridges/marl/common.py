"""What the two multi-agent modes share: the Patrol env, each agent's role, the library versions
a run records, and the metrics' formatting."""

from __future__ import annotations

import importlib.metadata as md
import json
import math
import os
import platform
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mirl_learn.errors import UsageError

__all__ = [
    "DEFAULT_ENV",
    "MODULES",
    "MODULE_PATH",
    "finite",
    "fmt_return",
    "make_parallel",
    "mean",
    "rllib_gymnasium",
    "roles",
    "versions",
    "write_json",
]

DEFAULT_ENV = "mirl/Patrol-Hallway-v2"
#: The modules (RLlib) and roles (both modes) the agents map to.
MODULES = ("patroller", "subject")
#: Where a module lies in an RLlib checkpoint.
MODULE_PATH = "learner_group/learner/rl_module"


def make_parallel(env_id: str, options: dict[str, Any]) -> Any:
    """The PettingZoo parallel env of ``env_id`` (a ``mirl/Patrol-*`` id) with ``options``."""
    import pettingzoo

    import mirl_env  # noqa: F401 -- registers the PettingZoo ids

    if env_id not in pettingzoo.parallel_registry:
        known = ", ".join(sorted(i for i in pettingzoo.parallel_registry if i.startswith("mirl/")))
        raise UsageError(f"--env {env_id}: not a registered PettingZoo parallel env (mirl's: {known})")
    try:
        return pettingzoo.make("parallel", env_id, **options)
    except (ValueError, TypeError) as exc:  # mirl's ConfigError is a ValueError
        raise UsageError(f"--env {env_id} {json.dumps(options)}: {' '.join(str(exc).split())}") from None


def roles(par: Any) -> dict[str, str]:
    """Each agent's role: both patrollers ``patroller``, the subject ``subject``."""
    mapping = dict.fromkeys(par.patroller_names, "patroller")
    mapping[par.subject_name] = "subject"
    return mapping


def versions(*dists: str) -> dict[str, str]:
    """The versions of python, mirl, gymnasium, pettingzoo and ``dists``."""

    def version(dist: str) -> str:
        try:
            return md.version(dist)
        except md.PackageNotFoundError:
            return "not installed"

    return {"python": platform.python_version()} | {d: version(d) for d in ("mirl", "gymnasium", "pettingzoo", *dists)}


def write_json(path: Path, data: dict[str, Any]) -> None:
    """Write ``data`` as JSON (no NaN), through a temporary file and ``os.replace``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, allow_nan=False) + "\n")
    os.replace(tmp, path)


def mean(values: Sequence[float]) -> float | None:
    """The mean, or None for no values."""
    return float(sum(values) / len(values)) if values else None


def fmt_return(x: float | None) -> str:
    """A mean return as printed (``n/a`` when there is none yet)."""
    return "n/a" if x is None else f"{x:+.3f}"


def finite(x: Any) -> float | None:
    """A metric as a float, or None when RLlib has none yet (no finished episode: missing or NaN)."""
    try:
        value = float(x)
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None


def rllib_gymnasium() -> str | None:
    """The gymnasium version that the installed ``ray[rllib]`` pins, if it pins one."""
    try:
        requires = md.requires("ray") or []
    except md.PackageNotFoundError:
        return None
    for req in requires:
        name, _, rest = req.partition("==")
        if name.strip() == "gymnasium" and 'extra == "rllib"' in rest:
            return rest.split(";")[0].strip()
    return None
