"""Multi-agent training on the Patrol env (``scripts/train_marl.py`` over ``mirl_learn.bridges.marl``).

The SuperSuit + stable-baselines3 path runs in mirl's dev venv (supersuit is in the dev extra), as a
subprocess: SuperSuit registers its own ``gymnasium.vector.utils.iterate`` for ``Discrete`` on import, which
the other tests' processes should not get. RLlib (``ray[rllib]`` 2.61) pins gymnasium 1.2.2, which cannot
share the dev venv (gymnasium 1.4), so its test runs the script under the python of ``.venv-marl/``, which
``scripts/side_venv.py marl`` builds on first use (a few minutes, once: that test runs everywhere, CI included).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = ROOT / "scripts"
SCRIPT = SCRIPTS / "train_marl.py"
AGENTS = {"patroller_0": "patroller", "patroller_1": "patroller", "subject_0": "subject"}


@pytest.fixture(scope="module")
def train_marl() -> Iterator[ModuleType]:
    sys.path.insert(0, str(SCRIPTS))
    try:
        import train_marl

        yield train_marl
    finally:
        sys.path.remove(str(SCRIPTS))


def run(python: Path | str, *args: str, timeout: float = 600) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env |= dict.fromkeys(("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"), "1")
    env["PYTHONPATH"] = str(ROOT)  # this checkout's mirl, whichever venv's python runs the script
    command = [str(python), str(SCRIPT), *args]
    return subprocess.run(command, capture_output=True, text=True, check=False, env=env, timeout=timeout, cwd=ROOT)


def without_times(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: v for k, v in row.items() if k != "seconds"} for row in rows]


# --- input errors (in this process: they stop before any training library is imported) --------------------


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["walk"], "argument mode: invalid choice: 'walk'"),
        (["rllib", "--iterations", "0"], "argument --iterations: expected a whole number >= 1, got 0"),
        (["sb3", "--timesteps", "-5"], "argument --timesteps: expected a whole number >= 1, got -5"),
        (["sb3", "--envs", "two"], "argument --envs: expected a whole number >= 1, got 'two'"),
        (["sb3", "--observability", "1.5"], "argument --observability: expected a number in (0, 1], got 1.5"),
        (["sb3", "--lr", "nan"], "argument --lr: expected a finite number > 0, got nan"),
        (["sb3", "--env", "mirl/Patrol-Nowhere-v2"], "--env mirl/Patrol-Nowhere-v2: not a registered PettingZoo"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(train_marl: ModuleType, capsys, argv: list[str], message: str) -> None:
    with pytest.raises(SystemExit) as exc:
        train_marl.main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2  # argparse's one-line usage, then the error
    assert err[0].startswith("usage: train_marl.py {rllib,sb3} [options]")
    assert message in err[1]


def test_rllib_mode_in_the_dev_venv_names_the_marl_venv(train_marl: ModuleType) -> None:
    import gymnasium

    pinned = train_marl.rllib_gymnasium()
    if pinned is None or pinned == gymnasium.__version__:
        pytest.fail(f"expected ray[rllib] to pin a gymnasium other than the dev venv's {gymnasium.__version__}")
    with pytest.raises(SystemExit) as exc:
        train_marl.main(["rllib", "--iterations", "1"])
    message = str(exc.value.code)
    assert f"needs gymnasium=={pinned}, this python has {gymnasium.__version__}" in message
    assert "python3 scripts/side_venv.py marl" in message
    assert ".venv-marl/bin/python scripts/train_marl.py rllib" in message


# --- SuperSuit + stable-baselines3: one policy shared by all agents, in the dev venv ------------------------


SB3_ARGS = ("sb3", "--timesteps", "384", "--envs", "2", "--n-steps", "32", "--max-steps", "40", "--seed", "3")


def test_sb3_parameter_sharing_trains_saves_and_repeats_under_its_seed(tmp_path: Path) -> None:
    runs = []
    for name in ("a", "b"):
        proc = run(sys.executable, *SB3_ARGS, "--out", str(tmp_path / name))
        assert proc.returncode == 0, proc.stderr
        runs.append(json.loads((tmp_path / name / "metrics.json").read_text()))
    assert "one policy shared by 3 agents x 2 worlds" in proc.stdout
    assert "timesteps 384/384" in proc.stdout
    metrics = runs[0]
    assert metrics["mode"] == "sb3"
    assert metrics["policy_mapping"] == AGENTS
    # 2 worlds x 3 agents x 32 steps = 192 agent steps a rollout; episodes of 40 steps end in each
    assert [r["timesteps"] for r in metrics["rollouts"]] == [192, 384]
    last = metrics["rollouts"][-1]
    assert last["episodes"]["patroller"] == 2 * last["episodes"]["subject"] > 0
    assert all(isinstance(last["role_episode_returns_mean"][m], float) for m in ("patroller", "subject"))
    assert without_times(runs[0]["rollouts"]) == without_times(runs[1]["rollouts"])  # deterministic under --seed

    out = tmp_path / "a"
    env = json.loads((out / "env.json").read_text())
    assert env["env"] == "mirl/Patrol-Hallway-v2"
    assert env["env_options"] == {"max_steps": 40}
    assert env["wrappers"][:3] == [
        "pad_observations_v0",
        "agent_indicator_v0(type_only=True)",
        "pettingzoo_env_to_vec_env_v1",
    ]
    assert env["slot_roles"] == ["patroller", "patroller", "subject"]
    assert env["observation_space"] == {"shape": [25 + 2]}  # padded to the subject's 25, + patroller/subject
    assert env["seed"] == 3
    with zipfile.ZipFile(out / "model.zip") as za, zipfile.ZipFile(tmp_path / "b" / "model.zip") as zb:
        assert za.read("policy.pth") == zb.read("policy.pth"), "same seed, same weights"


def test_sb3_agent_indicator_needs_pettingzoo_names(tmp_path: Path) -> None:
    # v0 names the subject "subject", not PettingZoo's "<type>_<n>" (v1 and v2: "subject_0")
    proc = run(sys.executable, "sb3", "--env", "mirl/Patrol-Hallway-v0", "--timesteps", "10", "--out", str(tmp_path))
    assert proc.returncode == 2
    assert "agent_indicator_v0(type_only=True) needs agent names <type>_<n>" in proc.stderr
    assert "--no-agent-indicator" in proc.stderr


# --- RLlib, new API stack, one module per role, in its own venv ---------------------------------------------


def marl_python() -> Path:
    sys.path.insert(0, str(SCRIPTS))
    try:
        from side_venv import marl_python as build
    finally:
        sys.path.remove(str(SCRIPTS))
    return build()


@pytest.mark.expensive
def test_rllib_one_iteration_with_a_module_per_role(tmp_path: Path) -> None:
    python = marl_python()  # builds .venv-marl/ on first use
    args = ("--iterations", "1", "--batch-size", "200", "--minibatch-size", "100", "--epochs", "1")
    proc = run(python, "rllib", *args, "--max-steps", "40", "--seed", "0", "--out", str(tmp_path))
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "iteration 1/1: env steps 200, episodes 5" in proc.stdout
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["mode"] == "rllib"
    assert metrics["modules"] == ["patroller", "subject"]
    assert metrics["policy_mapping"] == AGENTS  # both patrollers share one module
    assert metrics["versions"]["gymnasium"] == "1.2.2"
    (row,) = metrics["iterations"]
    assert (row["iteration"], row["env_steps"], row["episodes"]) == (1, 200, 5)
    returns = row["module_episode_returns_mean"]
    assert set(returns) == {"patroller", "subject"}
    assert all(isinstance(returns[m], float) for m in returns), returns
    agents = row["agent_episode_returns_mean"]
    assert returns["patroller"] == pytest.approx(agents["patroller_0"] + agents["patroller_1"])  # RLlib sums them
    assert returns["subject"] == pytest.approx(agents["subject_0"])
    for module in ("patroller", "subject"):  # each module saved apart, with its own observation space
        assert (tmp_path / "checkpoint" / "learner_group" / "learner" / "rl_module" / module).is_dir()


def test_the_side_venv_builder_names_its_environments() -> None:
    """``scripts/side_venv.py imitation|marl`` builds one; anything else is its usage line, exit 2."""
    for argv in ([], ["ray"], ["marl", "imitation"]):
        proc = subprocess.run(
            [sys.executable, str(SCRIPTS / "side_venv.py"), *argv], capture_output=True, text=True, check=False
        )
        assert proc.returncode == 2
        assert proc.stderr.strip() == (
            "usage: python3 scripts/side_venv.py {imitation|marl}   (builds the environment, prints its python)"
        )
    sys.path.insert(0, str(SCRIPTS))
    try:
        import side_venv
    finally:
        sys.path.remove(str(SCRIPTS))
    assert {n: e.venv.name for n, e in side_venv.ENVIRONMENTS.items()} == {
        "imitation": ".venv-imitation",
        "marl": ".venv-marl",
    }
    assert side_venv.ENVIRONMENTS["marl"].requirements[-1][:2] == ("-e", f"{ROOT}[marl]")
