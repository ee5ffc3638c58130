"""The virtual environments of the tools that cannot share mirl's, built once on first use.

    python3 scripts/side_venv.py imitation   # builds .venv-imitation/ (a few minutes, about 1.7 GB), prints its python
    python3 scripts/side_venv.py marl        # builds .venv-marl/ (1.5 minutes, 1.7 GB), prints its python

(any python 3 will do). Two environments, :data:`ENVIRONMENTS`, while mirl's own has gymnasium 1.4:

* ``imitation``: imitation 1.0.1 pins gymnasium 0.29. ``.venv-imitation/`` gets ``torch==2.13.0``,
  then ``imitation==1.0.1`` (with seals, stable-baselines3, gymnasium 0.29); mirl is not installed
  there. ``scripts/imitation_load.py`` and ``scripts/imitation_kernels.py`` run under its python
  (:func:`imitation_python`; ``scripts/bench_learn.py``, ``tests/make_imitation_fixture.py`` and
  ``tests/test_export.py`` call it).
* ``marl``: ``ray[rllib]`` 2.61 pins ``gymnasium==1.2.2`` exactly (its ``rllib`` extra; ``pip install
  "ray[rllib]"`` in mirl's venv would downgrade gymnasium under every other package). ``.venv-marl/``
  gets ``torch==2.13.0``, then ``pip install -e ".[marl]" "ray[rllib]==2.61.0" "gymnasium==1.2.2"
  "supersuit==3.11.0"``: mirl from this checkout, editable, with the ``marl`` extra and without the dev
  extras (its own bound, ``gymnasium>=1.0``, admits 1.2.2). ``scripts/train_marl.py rllib`` and
  ``tests/test_marl.py`` run under its python (:func:`marl_python`); a change of ``pyproject.toml``
  reruns only the last install.

Each is a directory at the repository's root (ignored by git) that :func:`ensure_venv` makes with
``python3 -m venv``, then ``pip install`` of each requirement group in order (``--find-links
/opt/wheels`` when that directory exists, as in ``scripts/venv.sh``; ``torch==2.13.0`` pinned in the
first group, never a multi-GB CUDA build), then a check that the packages import. A stamp in the
directory records what was installed: a change of the requirements rebuilds it, a change of only the
``extra`` stamp entries (the hash of ``pyproject.toml``) reruns only the last group. A lock file beside
it makes two runs started at once build it once. Delete the directory to rebuild it.

Standard library only: the tools' runners import this file under their own python.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import shutil
import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

__all__ = ["ENVIRONMENTS", "WHEELS", "SideVenv", "VenvError", "ensure_venv", "imitation_python", "marl_python"]

WHEELS = Path("/opt/wheels")
ROOT = Path(__file__).resolve().parent.parent


@dataclass(frozen=True)
class SideVenv:
    """One tool's environment: where it lives, what it installs, what it must import."""

    venv: Path
    requirements: tuple[tuple[str, ...], ...]  # pip install arguments, one group per command, in order
    check: str  # python code the finished environment must run (its imports)
    purpose: str  # for the progress line
    extra: Callable[[], dict[str, str]] = dict  # more stamp entries (only the last group reruns on a change)

    def python(self) -> Path:
        """The python of this environment, created and installed on first use."""
        return ensure_venv(self.venv, self.requirements, check=self.check, purpose=self.purpose, extra=self.extra())


def _pyproject_hash() -> dict[str, str]:
    return {"pyproject": hashlib.sha256((ROOT / "pyproject.toml").read_bytes()).hexdigest()}


#: The versions the RLlib example is tested with (the ``marl`` extra gives the ranges).
MARL_PINS = ("ray[rllib]==2.61.0", "gymnasium==1.2.2", "supersuit==3.11.0")

ENVIRONMENTS = {
    "imitation": SideVenv(
        venv=ROOT / ".venv-imitation",
        requirements=(("torch==2.13.0",), ("imitation==1.0.1",)),
        check="import imitation.algorithms.mce_irl, seals.base_envs",
        purpose="the imitation library",
    ),
    "marl": SideVenv(
        venv=ROOT / ".venv-marl",
        requirements=(("torch==2.13.0",), ("-e", f"{ROOT}[marl]", *MARL_PINS)),
        check=(
            "import gymnasium, ray.rllib, supersuit, stable_baselines3, torch, mirl_env; "
            "from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv; "
            "assert gymnasium.__version__ == '1.2.2', gymnasium.__version__"
        ),
        purpose="RLlib",
        extra=_pyproject_hash,
    ),
}


def imitation_python() -> Path:
    """The python of ``.venv-imitation/``, created and installed on first use."""
    return ENVIRONMENTS["imitation"].python()


def marl_python() -> Path:
    """The python of ``.venv-marl/``, created and installed on first use."""
    return ENVIRONMENTS["marl"].python()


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


def main(argv: Sequence[str]) -> int:
    names = "|".join(ENVIRONMENTS)
    if len(argv) != 1 or argv[0] not in ENVIRONMENTS:
        print(
            f"usage: python3 scripts/side_venv.py {{{names}}}   (builds the environment, prints its python)",
            file=sys.stderr,
        )
        return 2
    try:
        print(ENVIRONMENTS[argv[0]].python())
    except VenvError as exc:
        print(f"side_venv: {' '.join(str(exc).splitlines())}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
