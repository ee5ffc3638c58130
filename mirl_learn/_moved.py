"""The old import paths of the modules that moved into the subpackages, kept for one version.

``import mirl_learn.maxent`` (or ``from mirl_learn.sweep import run_sweep``) still works: a
finder on ``sys.meta_path``, installed when ``mirl_learn`` is imported, hands back the moved
module itself (every name, private ones included, is the same object under both paths)
and warns once per old path with a DeprecationWarning naming the new one.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import importlib.util
import sys
import types
import warnings

__all__ = ["MOVED", "install"]

#: Old module path -> where it lives now.
MOVED: dict[str, str] = {
    "mirl_learn.clairvoyant": "mirl_learn.subject.clairvoyant",
    "mirl_learn.dynamics": "mirl_learn.learners.dynamics",
    "mirl_learn.em": "mirl_learn.learners.em",
    "mirl_learn.evidence": "mirl_learn.learners.evidence",
    "mirl_learn.export": "mirl_learn.bridges.export",
    "mirl_learn.features": "mirl_learn.learners.features",
    "mirl_learn.games": "mirl_learn.learners.games",
    "mirl_learn.learned": "mirl_learn.learners.learned",
    "mirl_learn.maxent": "mirl_learn.learners.maxent",
    "mirl_learn.mdp": "mirl_learn.learners.mdp",
    "mirl_learn.methods": "mirl_learn.subject.methods",
    "mirl_learn.metrics": "mirl_learn.learners.metrics",
    "mirl_learn.mirl": "mirl_learn.learners.mirl",
    "mirl_learn.observations": "mirl_learn.learners.observations",
    "mirl_learn.paths": "mirl_learn.subject.paths",
    "mirl_learn.planner": "mirl_learn.subject.planner",
    "mirl_learn.planning": "mirl_learn.subject.planning",
    "mirl_learn.plots": "mirl_learn.experiments.plots",
    "mirl_learn.projection": "mirl_learn.learners.projection",
    "mirl_learn.react": "mirl_learn.subject.react",
    "mirl_learn.results": "mirl_learn.experiments.results",
    "mirl_learn.rl": "mirl_learn.bridges.rl",
    "mirl_learn.rl.artifacts": "mirl_learn.bridges.rl.artifacts",
    "mirl_learn.rl.cli": "mirl_learn.cli.rl",
    "mirl_learn.rl.demos": "mirl_learn.bridges.rl.demos",
    "mirl_learn.rl.evaluate": "mirl_learn.bridges.rl.evaluate",
    "mirl_learn.rl.policy": "mirl_learn.bridges.rl.policy",
    "mirl_learn.rl.train": "mirl_learn.bridges.rl.train",
    "mirl_learn.rl.watch": "mirl_learn.bridges.rl.watch",
    "mirl_learn.rl.wrappers": "mirl_learn.bridges.rl.wrappers",
    "mirl_learn.solvers": "mirl_learn.learners.solvers",
    "mirl_learn.sphere": "mirl_learn.learners.sphere",
    "mirl_learn.store": "mirl_learn.experiments.store",
    "mirl_learn.sweep": "mirl_learn.experiments.sweep",
    "mirl_learn.sweep.pool": "mirl_learn.experiments.sweep.pool",
    "mirl_learn.sweep.runs": "mirl_learn.experiments.sweep.runs",
    "mirl_learn.sweep.spec": "mirl_learn.experiments.sweep.spec",
    "mirl_learn.trial": "mirl_learn.subject.trial",
}


class _OldPaths(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Finds the old paths of :data:`MOVED` and loads each as its new module."""

    def find_spec(
        self, fullname: str, path: object = None, target: types.ModuleType | None = None
    ) -> importlib.machinery.ModuleSpec | None:
        if fullname not in MOVED:
            return None
        return importlib.util.spec_from_loader(fullname, self)

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> types.ModuleType:
        new = MOVED[spec.name]
        warnings.warn(
            f"{spec.name} moved to {new}; the old path works for one more version", DeprecationWarning, stacklevel=2
        )
        return importlib.import_module(new)

    def exec_module(self, module: types.ModuleType) -> None:
        """Nothing to run: the module is the moved one, already imported."""


def install() -> None:
    """Put the finder first on ``sys.meta_path`` (once)."""
    if not any(isinstance(f, _OldPaths) for f in sys.meta_path):
        sys.meta_path.insert(0, _OldPaths())
