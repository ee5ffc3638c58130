"""Processes as Linux's /proc shows them, for the tests that kill a sweep and look for its workers."""

from __future__ import annotations

from pathlib import Path


def stat_fields(pid: int) -> list[str] | None:
    """The fields of /proc/PID/stat after the command name (state first, then the parent's pid), or None."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return text[text.rfind(")") + 2 :].split()  # the command name may hold spaces and parentheses


def children(pid: int) -> list[int]:
    """The pids whose parent is ``pid``."""
    return [
        int(d.name)
        for d in Path("/proc").iterdir()
        if d.name.isdigit() and (fields := stat_fields(int(d.name))) is not None and int(fields[1]) == pid
    ]


def running(pid: int) -> bool:
    """Whether ``pid`` exists and is neither a zombie nor dead."""
    fields = stat_fields(pid)
    return fields is not None and fields[0] not in ("Z", "X")
