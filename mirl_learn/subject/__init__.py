"""The subject L: what it may see, how it decides, and one trial of it.

* :mod:`.policy`: the policy protocol every method implements (:class:`SubjectPolicy`, the
  :class:`SubjectView` it is handed, its :class:`SubjectSettings` and :class:`Report`);
* :mod:`.methods`: the methods by name (and :func:`~.methods.register_method` for new ones);
* :mod:`.planning`: the planning methods' shared policy (observe, learn, project, plan, go),
  with its planners behind one protocol, chosen by name (:mod:`.planners`): :mod:`.react`
  (re-plan every step, the default), :mod:`.routes` (a shortest route and its best start
  time, over :mod:`.paths`) and :mod:`.planner` (the paper's time-indexed MDP);
* :mod:`.clairvoyant`: the bound on any subject; :mod:`.trial`: one penetration trial, judged.

``from mirl_learn.subject import SubjectView`` (the protocol's names) works as it did when
this package was one module.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from mirl_learn.subject.policy import Report, SubjectDriver, SubjectPolicy, SubjectSettings, SubjectView

__all__ = ["Report", "SubjectDriver", "SubjectPolicy", "SubjectSettings", "SubjectView"]


def __getattr__(name: str) -> Any:
    """The names of :mod:`.policy` (``SubjectView``, ``PLANNERS``, ...), as when this was one
    module, loaded on first use: importing :mod:`.settings` alone loads no world."""
    import importlib

    policy = importlib.import_module("mirl_learn.subject.policy")  # not `from . import`: that calls this again
    try:
        return getattr(policy, name)
    except AttributeError:
        raise AttributeError(f"module 'mirl_learn.subject' has no attribute {name!r}") from None
