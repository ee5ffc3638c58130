"""A virtual environment of its own for a tool that cannot share mirl's, built once on first use.

imitation 1.0.1 pins gymnasium 0.29 (``scripts/imitation_venv.py``) and ``ray[rllib]`` 2.61 pins
gymnasium 1.2.2 (``scripts/marl_venv.py``), while mirl's own environment has gymnasium 1.4. Each gets a
directory at the repository's root (ignored by git) that :func:`ensure_venv` makes with ``python3 -m
venv``, then ``pip install`` of each requirement group in order (``--find-links /opt/wheels`` when that
directory exists, as in ``scripts/venv.sh``; pin ``torch==2.13.0`` in the first group, never a
multi-GB CUDA build), then a check that the packages import. A stamp in the directory records what was
installed: a change of the requirements rebuilds it, a change of only the ``extra`` stamp entries (e.g.
the hash of ``pyproject.toml``) reruns only the last group. A lock file beside it makes two runs started
at once build it once. Delete the directory to rebuild it.

Standard library only: the tools' own runners import this file under their own python.
"""

from __future__ import annotations

import fcntl
import json
import shutil
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

__all__ = ["WHEELS", "VenvError", "ensure_venv"]

WHEELS = Path("/opt/wheels")


class VenvError(RuntimeError):
    """The environment could not be made or run (the message ends with the tool's last lines)."""


def ensure_venv(
    venv: Path,
    requirements: Sequence[Sequence[str]],
    *,
    check: str,
    purpose: str,
    extra: Mapping[str, str] | None = None,
) -> Path:
    """The python of ``venv``, created and installed on first use (module docstring).

    Args:
        requirements: pip install arguments, one group per command, in order.
        check: python code the finished environment must run (its imports).
        purpose: what the environment is for, for the progress line.
        extra: more stamp entries; when only these change, only the last group is reinstalled.
    """
    python, stamp_file = venv / "bin" / "python", venv / ".mirl-ready"
    want = {"requirements": json.dumps([list(g) for g in requirements]), **(extra or {})}
    with open(venv.with_name(venv.name + ".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        have: dict[str, str] = {}
        if python.exists() and stamp_file.exists():
            try:
                loaded = json.loads(stamp_file.read_text())
                have = loaded if isinstance(loaded, dict) else {}
            except ValueError:
                have = {}
        if have == want:
            return python
        t0 = time.perf_counter()
        groups = list(requirements)
        if have.get("requirements") == want["requirements"]:
            print(f"updating {venv} ...", file=sys.stderr)
            groups = groups[-1:]
        else:
            print(f"setting up {venv} for {purpose} (first run: a few minutes) ...", file=sys.stderr)
            _run([shutil.which("python3") or sys.executable, "-m", "venv", "--clear", str(venv)], "python3 -m venv")
        pip = [str(python), "-m", "pip", "install", "--quiet", "--disable-pip-version-check"]
        if WHEELS.is_dir():
            pip += ["--find-links", str(WHEELS)]
        for packages in groups:
            _run([*pip, *packages], f"pip install {' '.join(packages)}")
        _run([str(python), "-c", check], f"the import check of {venv.name}")
        stamp_file.write_text(json.dumps(want))
        print(f"{venv} ready in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    return python


def _run(command: list[str], what: str) -> None:
    out = subprocess.run(command, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        tail = "\n".join((out.stdout + out.stderr).strip().splitlines()[-5:])
        raise VenvError(f"{what} failed (exit {out.returncode}):\n{tail}")
