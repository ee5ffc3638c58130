"""Who holds a claim on a trial of a sweep's store, and whether that process still lives.

A claim (the store's ``claims`` table) names its process by host, pid and the pid's start
time, so that a claim survives neither its process nor the pid's reuse by another one:
:func:`claim_alive` tells a live claim from one to take over (:mod:`mirl_learn.experiments.store`).
"""

from __future__ import annotations

import os
import secrets
import socket
import sys
from dataclasses import dataclass
from pathlib import Path

__all__ = ["FOREIGN_CLAIM_SECONDS", "Owner", "claim_alive", "process_start"]

#: A claim made on another host is taken over when it is older than this (a day): its
#: process cannot be asked whether it is alive (and SQLite's WAL mode does not work across hosts anyway).
FOREIGN_CLAIM_SECONDS = 24 * 3600.0


def process_start(pid: int) -> str:
    """When process ``pid`` started (Linux: clock ticks since boot, /proc/PID/stat field 22), "" if unknown.

    Told apart from the pid alone, a claim survives the pid's reuse by another process."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return ""
    fields = stat[stat.rfind(")") + 2 :].split()  # after the command name, which may hold spaces
    return fields[19] if len(fields) > 19 else ""


def _process_state(pid: int) -> str:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return ""
    fields = stat[stat.rfind(")") + 2 :].split()
    return fields[0] if fields else ""


@dataclass(frozen=True)
class Owner:
    """A process that claims trials: its host, pid and start time, and a random token."""

    host: str
    pid: int
    pid_start: str
    token: str

    @classmethod
    def this_process(cls) -> Owner:
        pid = os.getpid()
        return cls(socket.gethostname(), pid, process_start(pid), secrets.token_hex(4))

    @property
    def id(self) -> str:
        return f"{self.host}/{self.pid}/{self.token}"


def claim_alive(host: str, pid: int, pid_start: str, claimed_at: float, now: float) -> bool:
    """Whether the process that made a claim may still be running it."""
    if host != socket.gethostname():
        return now - claimed_at < FOREIGN_CLAIM_SECONDS
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # alive, someone else's
    if sys.platform.startswith("linux"):
        if _process_state(pid) in ("Z", "X", ""):
            return False  # a zombie (or gone since the kill above)
        if pid_start and process_start(pid) != pid_start:
            return False  # the pid now belongs to another process
    return True
