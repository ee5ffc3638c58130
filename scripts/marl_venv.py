"""RLlib in a virtual environment of its own: :func:`marl_python` builds ``.venv-marl/`` on first use.

``ray[rllib]`` 2.61 pins ``gymnasium==1.2.2`` exactly (its ``rllib`` extra), while mirl's own venv has
gymnasium 1.4 (``pip install "ray[rllib]"`` there would downgrade it under every other package), so
``scripts/train_marl.py rllib`` and ``tests/test_marl.py`` run under the python of a second environment,
``.venv-marl/`` at the repository's root (ignored by git), which :func:`marl_python` creates once::

    python3 -m venv .venv-marl
    .venv-marl/bin/python -m pip install torch==2.13.0        # first and pinned: never a multi-GB CUDA build
    .venv-marl/bin/python -m pip install -e ".[marl]" "ray[rllib]==2.61.0" "gymnasium==1.2.2" "supersuit==3.11.0"

(with ``--find-links /opt/wheels`` when that directory exists, as in ``scripts/venv.sh``). mirl itself is
installed from this checkout, editable, with the ``marl`` extra and without the dev extras: its own bound
(``gymnasium>=1.0``) admits 1.2.2. Delete the directory to rebuild it; a change of :data:`REQUIREMENTS`
rebuilds it by itself, and a change of ``pyproject.toml`` reruns only the last install.
``python3 scripts/marl_venv.py --setup`` builds it (any python 3 will do) and prints its python.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
VENV = ROOT / ".venv-marl"
WHEELS = Path("/opt/wheels")
#: The versions the example is tested with (the ``marl`` extra gives the ranges).
PINS = ("ray[rllib]==2.61.0", "gymnasium==1.2.2", "supersuit==3.11.0")
#: pip install commands, in this order; the last installs mirl from this checkout (the stamp records them).
REQUIREMENTS = (("torch==2.13.0",), ("-e", f"{ROOT}[marl]", *PINS))
#: What the finished environment must import.
CHECK = (
    "import gymnasium, ray.rllib, supersuit, stable_baselines3, torch, mirl_env; "
    "from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv; "
    "assert gymnasium.__version__ == '1.2.2', gymnasium.__version__"
)


class VenvError(RuntimeError):
    """The RLlib environment could not be made (the message ends with the tool's last lines)."""


def _stamp() -> dict[str, str]:
    project = hashlib.sha256((ROOT / "pyproject.toml").read_bytes()).hexdigest()
    return {"requirements": json.dumps(REQUIREMENTS), "pyproject": project}


def marl_python(venv: Path = VENV) -> Path:
    """The python of the RLlib environment ``venv``, created and installed on first use."""
    python, stamp_file, want = venv / "bin" / "python", venv / ".mirl-ready", _stamp()
    with open(venv.with_name(venv.name + ".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # two runs started at once build it once
        have: dict[str, str] = {}
        if python.exists() and stamp_file.exists():
            try:
                have = json.loads(stamp_file.read_text())
            except ValueError:
                have = {}
        if have == want:
            return python
        t0 = time.perf_counter()
        steps: tuple[tuple[str, ...], ...] = REQUIREMENTS
        if have.get("requirements") == want["requirements"]:  # only pyproject.toml changed: reinstall mirl
            print(f"updating mirl in {venv} ...", file=sys.stderr)
            steps = REQUIREMENTS[-1:]
        else:
            print(f"setting up {venv} for RLlib (first run: a few minutes) ...", file=sys.stderr)
            _run([shutil.which("python3") or sys.executable, "-m", "venv", "--clear", str(venv)], "python3 -m venv")
        pip = [str(python), "-m", "pip", "install", "--quiet", "--disable-pip-version-check"]
        if WHEELS.is_dir():
            pip += ["--find-links", str(WHEELS)]
        for packages in steps:
            _run([*pip, *packages], f"pip install {' '.join(packages)}")
        _run([str(python), "-c", CHECK], "importing RLlib")
        stamp_file.write_text(json.dumps(want))
        print(f"{venv} ready in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    return python


def _run(command: list[str], what: str) -> None:
    out = subprocess.run(command, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        tail = "\n".join((out.stdout + out.stderr).strip().splitlines()[-5:])
        raise VenvError(f"{what} failed (exit {out.returncode}):\n{tail}")


def main() -> None:
    if sys.argv[1:] != ["--setup"]:
        raise SystemExit("usage: python3 scripts/marl_venv.py --setup   (builds .venv-marl/ and prints its python)")
    try:
        print(marl_python())
    except VenvError as exc:
        raise SystemExit(f"marl_venv: {exc}") from None


if __name__ == "__main__":
    main()
