"""Make the imitation-library fixture under tests/data (run once; the files are committed).

    .venv/bin/python tests/make_imitation_fixture.py [--out tests/data]

Saves the hallway patroller's MDP with a seeded random state reward and horizon 12 as
imitation_hallway.npz, then has imitation's ``mce_partition_fh`` compute its policy
``pi[t, s, a]`` into imitation_hallway_pi.npy. imitation runs in the comparison environment
``.venv-imitation/`` that ``scripts/side_venv.py`` creates on first use (imitation pins
gymnasium 0.29), where ``scripts/imitation_kernels.py`` reads the MDP from the .npz (arrays only,
no pickle).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

import mirl_env
from mirl_learn.learners.mdp import patroller_mdp

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))  # the side venv's builder and the imitation runner

from imitation_kernels import run_imitation  # noqa: E402
from side_venv import imitation_python  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=ROOT / "tests" / "data", help="directory of the two files")
    args = parser.parse_args()
    model = mirl_env.world_model(mirl_env.load_config("hallway-v0"))
    reward = 3.0 * np.random.default_rng(2014).standard_normal(model.patroller.n_poses)
    mdp = patroller_mdp(model, reward=reward, horizon=12, gamma=None)
    path, pi = mdp.save_npz(args.out / "imitation_hallway.npz"), args.out / "imitation_hallway_pi.npy"
    run_imitation(imitation_python(), path, "--repeats", "1", "--save-pi", str(pi))
    print(f"wrote {path} and {pi}")


if __name__ == "__main__":
    main()
