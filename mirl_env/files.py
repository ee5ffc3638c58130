"""Files read and written safely: atomic writes (a file either keeps its old content or gets
all of the new one) and strict YAML reads (no aliases, no repeated keys), which configs and
sweep specs share."""

from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import yaml

__all__ = ["StrictYAMLError", "atomic_open", "load_strict_yaml", "read_yaml_mapping"]


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike[str]) -> Iterator[IO[bytes]]:
    """Open ``path`` for binary writing through a temporary file in the same directory,
    renamed over ``path`` only when the block finishes without error. The file gets the
    usual permissions (the umask applies), unlike ``tempfile.mkstemp``'s 0600."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    try:
        with open(tmp, "xb") as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, out)
    except BaseException:
        # the error that stopped the write is the one to report: on a read-only disk even
        # removing a file that was never made fails (EROFS, not ENOENT)
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        raise


class StrictYAMLError(ValueError):
    """YAML that :func:`load_strict_yaml` refuses: ``line`` (1-based) and what is wrong."""

    def __init__(self, line: int, message: str):
        super().__init__(message)
        self.line = line


class _StrictLoader(yaml.SafeLoader):
    """PyYAML's safe loader without aliases (``*name``: a few lines of them expand to an
    enormous structure) and with repeated mapping keys refused (YAML would keep the last)."""

    what = "this file"

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.AliasEvent):
            mark = self.peek_event().start_mark
            raise StrictYAMLError(
                mark.line + 1, f"YAML aliases (*name) are not allowed in {self.what}; write the values out"
            )
        return super().compose_node(parent, index)

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        self.flatten_mapping(node)  # merge keys (<<) first, as SafeLoader does
        seen: dict[Any, int] = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if not isinstance(key, str | int | float | bool | None):
                raise StrictYAMLError(key_node.start_mark.line + 1, "mapping keys must be plain values")
            if key in seen:
                raise StrictYAMLError(
                    key_node.start_mark.line + 1,
                    f"key {key!r} repeats the one on line {seen[key]} (the second would win)",
                )
            seen[key] = key_node.start_mark.line + 1
        return super().construct_mapping(node, deep=deep)


def load_strict_yaml(text: str, *, what: str) -> Any:
    """The data of a YAML document, read with PyYAML's safe loader but refusing aliases and
    repeated mapping keys (:class:`StrictYAMLError`, with the line; ``what`` names the kind
    of file in its message, e.g. ``"a config"``). Invalid YAML raises ``yaml.YAMLError``."""
    loader = _StrictLoader(text)
    loader.what = what
    try:
        return loader.get_single_data()
    finally:
        loader.dispose()


def read_yaml_mapping(path: Path, *, what: str, error: type[Exception]) -> dict[str, Any]:
    """The mapping in the YAML file ``path`` (:func:`load_strict_yaml`'s rules), or ``error``
    with one line naming the file (and line): not UTF-8, a repeated key or an alias, not
    valid YAML, or not a mapping. ``what`` names the kind of file ("a config")."""
    try:
        data = load_strict_yaml(path.read_text(encoding="utf-8"), what=what)
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except StrictYAMLError as exc:
        raise error(f"{path}, line {exc.line}: {exc}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f", line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise error(f"{path}{where}: not valid YAML ({getattr(exc, 'problem', exc)})") from None
    if not isinstance(data, dict):
        raise error(f"{path}: {what} must be a mapping of fields, got {type(data).__name__}")
    return data
