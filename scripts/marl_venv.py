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

import hashlib
import sys
from pathlib import Path

from side_venv import VenvError, ensure_venv

__all__ = ["VenvError", "marl_python"]

ROOT = Path(__file__).resolve().parent.parent
VENV = ROOT / ".venv-marl"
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


def marl_python(venv: Path = VENV) -> Path:
    """The python of the RLlib environment ``venv``, created and installed on first use."""
    project = hashlib.sha256((ROOT / "pyproject.toml").read_bytes()).hexdigest()
    return ensure_venv(venv, REQUIREMENTS, check=CHECK, purpose="RLlib", extra={"pyproject": project})


def main() -> None:
    if sys.argv[1:] != ["--setup"]:
        raise SystemExit("usage: python3 scripts/marl_venv.py --setup   (builds .venv-marl/ and prints its python)")
    try:
        print(marl_python())
    except VenvError as exc:
        raise SystemExit(f"marl_venv: {exc}") from None


if __name__ == "__main__":
    main()
