"""Make the imitation-library fixture under tests/data (run once; the files are committed).

    .venv/bin/python scripts/make_imitation_fixture.py [--anchor ../shared/tools/anchor-imitation]

Saves the hallway patroller's MDP with a seeded random state reward and horizon 12 as
tests/data/imitation_hallway.npz, then has imitation's ``mce_partition_fh`` compute its
policy ``pi[t, s, a]`` into tests/data/imitation_hallway_pi.npy (through the anchor tool,
which keeps its own virtual environment: imitation pins gymnasium 0.29).
"""

from __future__ import annotations

import argparse
import subprocess
from pathlib import Path

import numpy as np

import mirl_env
from mirl_learn.mdp import patroller_mdp

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--anchor", default=str(ROOT.parent / "shared" / "tools" / "anchor-imitation"))
    args = parser.parse_args()
    model = mirl_env.world_model(mirl_env.load_config("hallway"))
    reward = 3.0 * np.random.default_rng(2014).standard_normal(model.patroller.n_poses)
    mdp = patroller_mdp(model, reward=reward, horizon=12, gamma=None)
    out = ROOT / "tests" / "data"
    path = mdp.save_npz(out / "imitation_hallway.npz")
    subprocess.run(
        [args.anchor, str(path), "--repeats", "1", "--save-pi", str(out / "imitation_hallway_pi.npy")], check=True
    )
    print(f"wrote {path} and {out / 'imitation_hallway_pi.npy'}")


if __name__ == "__main__":
    main()
