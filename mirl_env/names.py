"""Config names: explicit versions, and the bare names that are aliases of the current one.

Every shipped world has an explicit, versioned name (``hallway-v0``, ``hallway-v1``,
``hallway-v2`` and the same for ``office``). A bare family name is an alias of the current
version (:data:`CURRENT_VERSION`): ``hallway`` is ``hallway-v2``, ``office`` is
``office-v2``, as are the envs' and the CLI's defaults. The versions and what changed
between them are told in docs/environments.md.

The bare names once named the v0 world (the paper's uniform noise), so the first use of one
in a process issues a :class:`NameNotice` saying what it names now. Results record the
explicit name (:func:`explicit_name`), never the alias, so that a result does not depend
on what an alias meant when it was made.
"""

from __future__ import annotations

import warnings

__all__ = [
    "ALIASES",
    "CURRENT_VERSION",
    "DEFAULT_CONFIG",
    "NameNotice",
    "explicit_name",
    "trial_key",
]

#: The version a bare name and every default give.
CURRENT_VERSION = "v2"
#: The shipped families of worlds, one per map.
FAMILIES = ("hallway", "office")
#: Each bare name and the explicit name it stands for.
ALIASES: dict[str, str] = {family: f"{family}-{CURRENT_VERSION}" for family in FAMILIES}
#: The config the envs and the CLI use when given none.
DEFAULT_CONFIG = ALIASES["hallway"]
#: The v0 configs' names before their version became explicit. A sweep keys its trials
#: (their ids and seeds) by these, so that the v0 tables made under the old names replay
#: under the new ones, trial for trial.
FORMER_NAMES: dict[str, str] = {f"{family}-v0": family for family in FAMILIES}

#: The bare names already noticed in this process.
_noticed: set[str] = set()


class NameNotice(UserWarning):
    """A bare config name (``hallway``, ``office``) was used: it names the current version,
    no longer the v0 world it named before. Issued once per name and process."""


def explicit_name(name: str) -> str:
    """The explicit config name of a shipped name: a bare name's current version (with a
    :class:`NameNotice` the first time in the process), any other name as it is."""
    explicit = ALIASES.get(name)
    if explicit is None:
        return name
    if name not in _noticed:
        _noticed.add(name)
        warnings.warn(
            NameNotice(
                f"config {name!r} names {explicit}, the current world; the paper's uniform-noise world "
                f"is {name}-v0 (docs/environments.md)"
            ),
            stacklevel=3,
        )
    return explicit


def trial_key(name: str) -> str:
    """The name a sweep keys a trial of config ``name`` by (its id and seed): the explicit name,
    but the v0 configs' former names (:data:`FORMER_NAMES`)."""
    return FORMER_NAMES.get(name, name)
