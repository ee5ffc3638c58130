"""Names a package exports and loads on first use (PEP 562), so that importing the package,
or one light module of it, does not import everything it exports."""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["lazy_loader"]


def lazy_loader(package: str, exports: Mapping[str, str], namespace: dict[str, Any]) -> Callable[[str], Any]:
    """``load(name)``: ``exports[name]``'s module imported and its ``name`` returned, and kept
    in ``namespace`` (the package's globals) so that later lookups do not come back here;
    AttributeError for a name not exported. A package's ``__getattr__`` calls it."""

    def load(name: str) -> Any:
        module = exports.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        namespace[name] = value
        return value

    return load
