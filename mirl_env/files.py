"""Files read and written safely: atomic writes (a file either keeps its old content or gets
all of the new one), bounded reads (regular files only, up to a size) and strict YAML reads
(no aliases, no repeated keys, at most :data:`MAX_DEPTH` levels of nesting), which configs
and sweep specs share. :func:`json_too_deep` is the same depth limit for JSON text."""

from __future__ import annotations

import contextlib
import errno
import os
import re
import secrets
import stat
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import yaml

__all__ = [
    "MAX_DEPTH",
    "InputLimitError",
    "StrictYAMLError",
    "atomic_open",
    "json_too_deep",
    "load_strict_yaml",
    "read_regular_file",
    "read_yaml_mapping",
]

#: How deeply lists and mappings may nest in the YAML and JSON that mirl reads (mirl's own
#: files nest a few levels; parsing thousands of levels would exhaust Python's stack).
MAX_DEPTH = 100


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


class InputLimitError(ValueError):
    """A file that :func:`read_regular_file` does not read; the message names the file."""

    def __init__(self, path: str | os.PathLike[str], problem: str):
        super().__init__(f"{path}: {problem}")
        self.path, self.problem = str(path), problem


def _file_kind(mode: int) -> str:
    for test, kind in (
        (stat.S_ISDIR, "a directory"),  # put in the file's place meanwhile
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return kind
    return "of another kind"


def read_regular_file(path: str | os.PathLike[str], max_bytes: int, *, limit: str) -> bytes:
    """The bytes of ``path``, which must be a regular file of at most ``max_bytes`` bytes.

    Other files raise :class:`InputLimitError`: ``"PATH: not a regular file (a FIFO)"``
    (a FIFO would block, ``/dev/zero`` never end), or ``"PATH: N bytes; LIMIT"`` with
    ``limit`` saying what the limit is (``"a sweep spec is at most 1,000,000 bytes"``).
    The file is opened without blocking and checked again on the open descriptor, so what
    is read is what was checked; a file that grows past the limit while read is refused
    too. A missing or unreadable file, or a directory, raises the usual OSError
    (``FileNotFoundError``, ``PermissionError``, ``IsADirectoryError``)."""
    mode = os.stat(path).st_mode
    if stat.S_ISDIR(mode):
        raise IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR), str(path))
    if not stat.S_ISREG(mode):
        raise InputLimitError(path, f"not a regular file ({_file_kind(mode)})")
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        if exc.errno == errno.ENXIO:  # a socket put in its place meanwhile
            raise InputLimitError(path, "not a regular file (a socket)") from None
        raise
    with open(fd, "rb") as fh:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise InputLimitError(path, f"not a regular file ({_file_kind(info.st_mode)})")
        if info.st_size > max_bytes:
            raise InputLimitError(path, f"{info.st_size:,} bytes; {limit}")
        data = fh.read(max_bytes + 1)
    if len(data) > max_bytes:
        raise InputLimitError(path, f"more than {max_bytes:,} bytes (it grew while read); {limit}")
    return data


#: A whole JSON string (the brackets in it are text), or one bracket.
_JSON_TOKENS = re.compile(rb'"(?:[^"\\]|\\.)*"|[\[\]{}]', re.DOTALL)


def json_too_deep(text: str | bytes, limit: int = MAX_DEPTH) -> bool:
    """Whether the JSON ``text`` nests arrays and objects deeper than ``limit`` levels: a
    cheap check before ``json.loads``, which exhausts the stack on deep enough text (and
    raises RecursionError). Brackets inside strings do not count; text with at most
    ``limit`` brackets is not even scanned."""
    data = text.encode("utf-8", "surrogatepass") if isinstance(text, str) else text
    if data.count(b"[") + data.count(b"{") <= limit:
        return False
    depth = 0
    for token in _JSON_TOKENS.finditer(data):
        bracket = token.group()
        if bracket in (b"[", b"{"):
            depth += 1
            if depth > limit:
                return True
        elif bracket in (b"]", b"}"):
            depth -= 1
    return False


class StrictYAMLError(ValueError):
    """YAML that :func:`load_strict_yaml` refuses: ``line`` (1-based), perhaps ``column``
    (1-based), and what is wrong."""

    def __init__(self, line: int, message: str, column: int | None = None):
        super().__init__(message)
        self.line, self.column = line, column

    @property
    def where(self) -> str:
        """``line N`` or ``line N, column M``."""
        return f"line {self.line}" if self.column is None else f"line {self.line}, column {self.column}"


class _StrictLoader(yaml.SafeLoader):
    """PyYAML's safe loader without aliases (``*name``: a few lines of them expand to an
    enormous structure), with repeated mapping keys refused (YAML would keep the last) and
    lists and mappings nested at most :data:`MAX_DEPTH` deep (composing recurses per level)."""

    what = "this file"
    depth = 0  # the lists and mappings open around the node being composed

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.AliasEvent):
            mark = self.peek_event().start_mark
            raise StrictYAMLError(
                mark.line + 1, f"YAML aliases (*name) are not allowed in {self.what}; write the values out"
            )
        if not self.check_event(yaml.SequenceStartEvent, yaml.MappingStartEvent):
            return super().compose_node(parent, index)
        if self.depth >= MAX_DEPTH:
            mark = self.peek_event().start_mark
            raise StrictYAMLError(
                mark.line + 1,
                f"lists and mappings nested deeper than {MAX_DEPTH} levels (mirl_env.files.MAX_DEPTH)",
                mark.column + 1,
            )
        self.depth += 1
        try:
            return super().compose_node(parent, index)
        finally:
            self.depth -= 1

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
    """The data of a YAML document, read with PyYAML's safe loader but refusing aliases,
    repeated mapping keys and nesting deeper than :data:`MAX_DEPTH` (:class:`StrictYAMLError`,
    with the line; ``what`` names the kind of file in its message, e.g. ``"a config"``).
    Invalid YAML raises ``yaml.YAMLError``."""
    loader = _StrictLoader(text)
    loader.what = what
    try:
        return loader.get_single_data()
    finally:
        loader.dispose()


def read_yaml_mapping(path: Path, *, what: str, error: type[Exception], max_bytes: int = 1_000_000) -> dict[str, Any]:
    """The mapping in the YAML file ``path`` (:func:`load_strict_yaml`'s rules), or ``error``
    with one line naming the file (and line): not a regular file, larger than ``max_bytes``,
    not UTF-8, a repeated key, an alias or too deep nesting, not valid YAML, or not a
    mapping. ``what`` names the kind of file ("a config")."""
    try:
        raw = read_regular_file(path, max_bytes, limit=f"{what} is at most {max_bytes:,} bytes")
        data = load_strict_yaml(raw.decode("utf-8"), what=what)
    except InputLimitError as exc:
        raise error(str(exc)) from None
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except StrictYAMLError as exc:
        raise error(f"{path}, {exc.where}: {exc}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f", line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise error(f"{path}{where}: not valid YAML ({getattr(exc, 'problem', exc)})") from None
    if not isinstance(data, dict):
        raise error(f"{path}: {what} must be a mapping of fields, got {type(data).__name__}")
    return data
