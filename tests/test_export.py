"""Bridges to imitation and Minari (mirl_learn.bridges.export, ``mirl export imitation | minari``).

The imitation library pins gymnasium 0.29, so ``scripts/imitation_load.py`` runs under the python of its
own environment (``scripts/side_venv.py`` builds ``.venv-imitation/`` on first use: that test runs
everywhere, CI included). Minari shares mirl's environment (``mirl[minari]``, in the dev extra).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from mirl_env.constants import Action
from mirl_env.logs import read_episode_log
from mirl_env.rollout import run_episode
from mirl_env.world import WorldModel, resolve_config, world_model
from mirl_learn.bridges.export import EXPORT_FORMAT, export_imitation
from mirl_learn.cli import main
from mirl_learn.learners.mdp import patroller_mdp

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = ROOT / "scripts"
STEPS = 200


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_error(code: int, err: str, needle: str) -> None:
    assert code == 2
    assert err.strip().count("\n") == 0, err
    assert "Traceback" not in err
    assert needle in err, err


def deterministic_model(observability: float | None = None) -> WorldModel:
    """The v2 hallway with patrollers whose every action happens (no noise)."""
    cfg = resolve_config(config="hallway-v2").with_overrides(patrollers__success=1.0, observability=observability)
    return world_model(cfg)


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, list[Path]]:
    """Two deterministic-noise episodes of 200 steps each, at L's line of sight and at full observability."""
    out: dict[str, list[Path]] = {}
    base = tmp_path_factory.mktemp("logs")
    for name, observability in (("los", None), ("full", 1.0)):
        model = deterministic_model(observability)
        out[name] = [
            run_episode(model, seed=seed, max_steps=STEPS, log_path=base / name / f"ep-{seed}.jsonl").log_path
            for seed in (3, 4)
        ]
    assert all(p is not None for paths in out.values() for p in paths)
    return out


def trajectories(path: Path) -> list[dict[str, np.ndarray]]:
    """One agent file of an export, split as imitation splits it."""
    with np.load(path, allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    n = len(data["terminal"])
    obs = np.split(data["obs"], data["indices"] + np.arange(n - 1) + 1)
    obs_rc = np.split(data["obs_rc"], data["indices"] + np.arange(n - 1) + 1)
    rest = {k: np.split(data[k], data["indices"]) for k in ("acts", "rews", "infos")}
    return [
        {
            "obs": obs[i],
            "obs_rc": obs_rc[i],
            **{k: v[i] for k, v in rest.items()},
            "log": data["traj_log"][i],
            "start": data["traj_start"][i],
        }
        for i in range(n)
    ]


# --- the exporter ----------------------------------------------------------------------------------------


def test_truth_flag_is_one_trajectory_per_episode_following_the_kinematics(logs, tmp_path: Path) -> None:
    manifest = export_imitation(logs["los"], tmp_path / "out", source="truth", interactions="flag")
    model = deterministic_model()
    nxt = model.patroller.next_pose
    total_interacting = 0
    for n, agent in enumerate(model.agents):
        trajs = trajectories(tmp_path / "out" / f"{agent}.npz")
        assert len(trajs) == len(logs["los"])
        for traj in trajs:
            log = read_episode_log(logs["los"][traj["log"]])
            obs, acts, infos = traj["obs"], traj["acts"], traj["infos"]
            assert obs.shape == (STEPS + 1,)
            assert acts.shape == traj["rews"].shape == infos.shape == (STEPS,)
            assert traj["obs_rc"].shape == (STEPS + 1, 3)
            assert traj["start"] == 0
            np.testing.assert_array_equal(infos["t"], np.arange(STEPS))
            # every next pose is where the executed action leads
            np.testing.assert_array_equal(obs[1:], nxt[obs[:-1], acts])
            np.testing.assert_array_equal(traj["obs_rc"][:-1], log.truth_poses[n])
            np.testing.assert_array_equal(traj["obs_rc"][-1], log.end_info["poses"][agent])
            np.testing.assert_array_equal(acts, log.truth_executed[n])
            np.testing.assert_array_equal(infos["interacting"], log.interacting[n])
            # without noise, the executed action is the chosen one but in interaction macros
            free = ~infos["interacting"]
            np.testing.assert_array_equal(acts[free], infos["intended"][free])
            np.testing.assert_array_equal(acts[free], model.true_policy[n][obs[:-1][free]])
            np.testing.assert_allclose(traj["rews"], model.reward(n)[obs[:-1], acts])
            total_interacting += int(infos["interacting"].sum())
        assert manifest["agents"][agent]["interacting"] == sum(int(t["infos"]["interacting"].sum()) for t in trajs)
    assert total_interacting > 0, "the fixture's episodes should hold interactions"


def test_truth_drop_splits_at_interactions(logs, tmp_path: Path) -> None:
    export_imitation(logs["los"], tmp_path / "drop", source="truth", interactions="drop")
    model = deterministic_model()
    nxt = model.patroller.next_pose
    for n, agent in enumerate(model.agents):
        trajs = trajectories(tmp_path / "drop" / f"{agent}.npz")
        by_log: dict[int, int] = {}
        for traj in trajs:
            log = read_episode_log(logs["los"][traj["log"]])
            t = traj["infos"]["t"]
            assert len(traj["acts"]) >= 1
            assert len(traj["obs"]) == len(traj["acts"]) + 1
            np.testing.assert_array_equal(t, traj["start"] + np.arange(len(t)))  # one unbroken run
            assert not traj["infos"]["interacting"].any()
            assert not log.interacting[n][t].any()
            np.testing.assert_array_equal(traj["obs"][1:], nxt[traj["obs"][:-1], traj["acts"]])
            np.testing.assert_array_equal(traj["acts"], model.true_policy[n][traj["obs"][:-1]])  # the policy's own
            by_log[traj["log"]] = by_log.get(traj["log"], 0) + len(traj["acts"])
        for i, path in enumerate(logs["los"]):
            log = read_episode_log(path)
            assert by_log[i] == STEPS - int(log.interacting[n].sum())  # every other step is kept
        assert len(trajs) > len(logs["los"])  # split somewhere


def test_seen_marks_gaps_and_splits_at_them(logs, tmp_path: Path) -> None:
    manifest = export_imitation(logs["los"], tmp_path / "seen", source="seen", interactions="flag")
    assert manifest["source"] == "seen"
    model = deterministic_model()
    nxt = model.patroller.next_pose
    for n, agent in enumerate(model.agents):
        path = tmp_path / "seen" / f"{agent}.npz"
        with np.load(path, allow_pickle=False) as z:
            sightings = np.split(z["sightings"], z["sightings_indices"])
        assert [len(s) for s in sightings] == [STEPS + 1] * len(logs["los"])
        assert all((s == -1).any() and (s >= 0).any() for s in sightings)  # gaps, and sightings
        trajs = trajectories(path)
        assert trajs, "L saw the patroller move at least once"
        for traj in trajs:
            log = read_episode_log(logs["los"][traj["log"]])
            start, k = int(traj["start"]), len(traj["acts"])
            assert k >= 1
            assert (traj["obs"] >= 0).all()
            np.testing.assert_array_equal(traj["obs"], sightings[traj["log"]][start : start + k + 1])
            # what L saw is the truth, and the action it read off is the executed one
            np.testing.assert_array_equal(traj["obs_rc"][:k], log.truth_poses[n][start : start + k])
            np.testing.assert_array_equal(traj["acts"], log.truth_executed[n][start : start + k])
            np.testing.assert_array_equal(traj["obs"][1:], nxt[traj["obs"][:-1], traj["acts"]])
            assert (traj["infos"]["intended"] == -1).all()  # L cannot see what a patroller meant to do
        # a gap ends a trajectory: no trajectory runs through an unseen step
        for traj in trajs:
            seen = sightings[traj["log"]]
            start, k = int(traj["start"]), len(traj["acts"])
            assert (seen[start : start + k + 1] >= 0).all()
        assert manifest["agents"][agent]["transitions"] < STEPS * len(logs["los"])


def test_seen_drop_and_flag_of_the_interactions_L_saw(logs, tmp_path: Path) -> None:
    flag = export_imitation(logs["full"], tmp_path / "flag", source="seen", interactions="flag")
    drop = export_imitation(logs["full"], tmp_path / "drop", source="seen", interactions="drop")
    for agent in flag["agents"]:
        f, d = flag["agents"][agent], drop["agents"][agent]
        assert f["interacting"] > 0, "at full observability L sees the interactions"
        assert d["interacting"] == 0
        assert d["transitions"] == f["transitions"] - f["interacting"]
        assert d["trajectories"] > f["trajectories"]


def test_manifest(logs, tmp_path: Path) -> None:
    out = tmp_path / "out"
    manifest = export_imitation(logs["los"], out, source="truth", interactions="drop")
    on_disk = json.loads((out / "manifest.json").read_text())
    assert on_disk == manifest
    log = read_episode_log(logs["los"][0])
    model = deterministic_model()
    assert manifest["format"] == EXPORT_FORMAT
    assert manifest["version"] == 1
    assert (manifest["source"], manifest["interactions"]) == ("truth", "drop")
    assert manifest["map"] == {"name": log.map_name, "hash": log.map_hash}
    assert manifest["config"] == log.header["config"]
    assert manifest["n_states"] == model.patroller.n_poses
    assert manifest["n_actions"] == len(Action)
    assert [e["path"] for e in manifest["logs"]] == [str(p) for p in logs["los"]]
    assert [e["steps"] for e in manifest["logs"]] == [STEPS, STEPS]
    assert list(manifest["agents"]) == list(model.agents)
    assert sorted(manifest["files"]) == sorted(p.name for p in out.iterdir())  # and no temporary files
    for entry in manifest["agents"].values():
        trajs = trajectories(out / entry["file"])
        assert entry["trajectories"] == len(trajs)
        assert entry["lengths"] == [len(t["acts"]) for t in trajs]
        assert entry["transitions"] == sum(entry["lengths"])
    with np.load(out / "patroller_0.npz", allow_pickle=False) as z:  # plain arrays: no pickle needed
        assert not z["terminal"].any()
        assert z["obs"].dtype == z["acts"].dtype == np.int64


def test_options_are_checked(logs, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="source"):
        export_imitation(logs["los"], tmp_path / "a", source="heard")
    with pytest.raises(ValueError, match="interactions"):
        export_imitation(logs["los"], tmp_path / "b", interactions="keep")


# --- the command line ----------------------------------------------------------------------------------------


def test_cli_record_then_export(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(capsys, "record", "--episodes", "2", "--steps", "40", "--out", str(tmp_path / "logs"), "--quiet")
    assert code == 0, err
    out = tmp_path / "imitation"
    code, stdout, err = run(capsys, "export", "imitation", str(tmp_path / "logs"), "--out", str(out), "--json")
    assert code == 0, err
    manifest = json.loads(stdout)
    assert len(manifest["logs"]) == 2
    assert (manifest["source"], manifest["interactions"]) == ("truth", "drop")
    code, stdout, err = run(
        capsys, "export", "imitation", str(tmp_path / "logs" / "episode-00000.jsonl"), "--out", str(out), "--force",
        "--source", "seen", "--interactions", "flag",
    )  # fmt: skip
    assert code == 0, err
    assert "patroller_0:" in stdout
    assert "trajectories" in stdout
    assert json.loads((out / "manifest.json").read_text())["source"] == "seen"


def test_cli_errors(logs, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    los = [str(p) for p in logs["los"]]
    code, _, err = run(capsys, "export", "imitation", str(tmp_path / "missing.jsonl"), "--out", str(tmp_path / "o"))
    assert_one_line_error(code, err, "missing.jsonl: no such episode log")
    assert not (tmp_path / "o").exists()

    office = run_episode(
        world_model(resolve_config(config="office-v2")), seed=0, max_steps=5, log_path=tmp_path / "office.jsonl"
    ).log_path
    code, _, err = run(capsys, "export", "imitation", *los, str(office), "--out", str(tmp_path / "o"))
    assert_one_line_error(code, err, "office.jsonl, line 1: the log is of map")
    code, _, err = run(capsys, "export", "imitation", *los, "--config", "office-v2", "--out", str(tmp_path / "o"))
    assert_one_line_error(code, err, "not 'office")

    full = tmp_path / "full"
    full.mkdir()
    (full / "notes.txt").write_text("mine\n")
    code, _, err = run(capsys, "export", "imitation", *los, "--out", str(full))
    assert_one_line_error(code, err, "exists and is not empty; pass --force")
    assert sorted(p.name for p in full.iterdir()) == ["notes.txt"]
    code, _, err = run(capsys, "export", "imitation", *los, "--out", str(full), "--force")
    assert code == 0, err
    assert (full / "notes.txt").read_text() == "mine\n"

    # an observation-only log has no truth to export
    stripped = tmp_path / "seen-only.jsonl"
    lines = [json.loads(line) for line in Path(los[0]).read_text().splitlines()]
    for record in lines:
        record.pop("truth", None)
    stripped.write_text("".join(json.dumps(r) + "\n" for r in lines))
    code, _, err = run(capsys, "export", "imitation", str(stripped), "--out", str(tmp_path / "s"))
    assert_one_line_error(code, err, "no ground truth")
    code, _, err = run(capsys, "export", "imitation", str(stripped), "--out", str(tmp_path / "s"), "--source", "seen")
    assert code == 0, err

    with pytest.raises(SystemExit) as exc:  # argparse's usage error
        run(capsys, "export", "imitation", *los, "--out", str(tmp_path / "x"), "--source", "heard")
    assert exc.value.code == 2
    assert "invalid choice: 'heard'" in capsys.readouterr().err


# --- imitation, in its own environment -----------------------------------------------------------------------


def imitation_load(*args: str) -> subprocess.CompletedProcess[str]:
    sys.path.insert(0, str(SCRIPTS))
    try:
        from side_venv import imitation_python
    finally:
        sys.path.remove(str(SCRIPTS))
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env |= dict.fromkeys(("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"), "1")
    command = [str(imitation_python()), str(SCRIPTS / "imitation_load.py"), *args]
    return subprocess.run(command, capture_output=True, text=True, check=False, env=env, timeout=900)


@pytest.mark.expensive
def test_imitation_loads_the_export_and_runs_mce_irl_on_a_saved_mdp(logs, tmp_path: Path) -> None:
    truth = export_imitation(logs["los"], tmp_path / "truth", source="truth", interactions="flag")
    seen = export_imitation(logs["full"], tmp_path / "seen", source="seen", interactions="drop")
    model = deterministic_model()
    mdp = patroller_mdp(model, horizon=25).save_npz(tmp_path / "mdp.npz")  # mirl's reward: state-action R[s, a]
    assert patroller_mdp(model).reward.shape == (model.patroller.n_poses, len(Action))

    proc = imitation_load(str(tmp_path / "truth"), "--mce", str(mdp), "--iterations", "100")
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    for agent, entry in truth["agents"].items():
        got = result["agents"][agent]
        assert got["type"] == "TrajectoryWithRew"
        assert got["trajectories"] == entry["trajectories"] == 2
        assert got["lengths"] == entry["lengths"] == [STEPS, STEPS]
        assert got["interacting"] == entry["interacting"] > 0
        assert got["serialize_load"] is True  # imitation's own reader agrees
    mce = result["mce"]
    assert mce["agent"] == "patroller_0"
    assert "state-only" in mce["reward"]
    assert "state-action" in mce["reward"]
    assert (mce["n_states"], mce["horizon"], mce["windows"]) == (model.patroller.n_poses, 25, 2 * (STEPS // 25))
    assert mce["learned_reward"]["finite"]
    assert all(np.isfinite(mce[k]) for k in ("linf_start", "linf_end"))
    assert mce["linf_end"] < mce["linf_start"]  # MCE IRL moved the occupancy toward the demonstrations
    assert mce["policy_shape"] == [25, model.patroller.n_poses, len(Action)]

    # L's view: many short runs; an MDP saved without a horizon needs one for imitation
    unbounded = patroller_mdp(model).save_npz(tmp_path / "discounted.npz")
    proc = imitation_load(str(tmp_path / "seen"), "--mce", str(unbounded))
    assert proc.returncode == 2
    assert "pass --horizon" in proc.stderr
    proc = imitation_load(str(tmp_path / "seen"), "--mce", str(unbounded), "--horizon", "3", "--agent", "patroller_1")
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    for agent, entry in seen["agents"].items():
        assert result["agents"][agent]["trajectories"] == entry["trajectories"] > 2
        assert result["agents"][agent]["lengths"] == entry["lengths"]
        assert result["agents"][agent]["serialize_load"] is True
    assert result["mce"]["agent"] == "patroller_1"
    assert result["mce"]["discount"] == pytest.approx(model.config.patrollers.discount)
    assert result["mce"]["learned_reward"]["finite"]


# --- Minari ----------------------------------------------------------------------------------------------


def test_minari_dataset_of_penetrate_episodes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import minari

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    argv = ["export", "minari", "--episodes", "3", "--max-steps", "60", "--seed", "1", "--json"]
    code, stdout, err = run(capsys, *argv, "--dataset-id", "mirl/test/random-v0")
    assert code == 0, err
    summary = json.loads(stdout)
    assert summary["episodes"] == 3
    assert summary["path"] == str(tmp_path / "mirl" / "test" / "random-v0")
    dataset = minari.load_dataset("mirl/test/random-v0")
    assert dataset.total_episodes == 3
    episodes = list(dataset.iterate_episodes())
    assert [len(e.actions) for e in episodes] == summary["lengths"]
    assert dataset.total_steps == sum(summary["lengths"])
    assert all(1 <= n <= 60 for n in summary["lengths"])
    for e in episodes:
        assert e.observations.shape == (len(e.actions) + 1, 25)
        assert set(np.unique(e.actions)) <= set(range(len(Action)))
        assert e.terminations[-1] or e.truncations[-1]
    # the env options travel with the dataset, for evaluation too
    env = dataset.recover_environment(eval_env=True)
    assert env.spec.id == "mirl/Penetrate-Hallway-v2"
    assert env.unwrapped.config.max_steps == 60

    # the same id again: refused, then replaced with --force (the same seed, the same episodes)
    code, _, err = run(capsys, *argv, "--dataset-id", "mirl/test/random-v0")
    assert_one_line_error(code, err, "exists")
    code, stdout, err = run(capsys, *argv, "--dataset-id", "mirl/test/random-v0", "--force")
    assert code == 0, err
    assert json.loads(stdout)["lengths"] == summary["lengths"]


def test_minari_with_the_module_qualified_id(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import minari

    code, stdout, err = run(
        capsys, "export", "minari", "--env", "mirl_env:mirl/Penetrate-Hallway-v2", "--episodes", "2",
        "--policy", "shortest", "--observability", "0.3", "--root", str(tmp_path), "--json",
    )  # fmt: skip
    assert code == 0, err
    summary = json.loads(stdout)
    assert summary["eval_env"] == "mirl/Penetrate-Hallway-v2"
    assert summary["dataset_id"] == "mirl/penetrate-hallway-v2/shortest-v0"
    # the caveat: gym.make imports the module before the colon, gym.spec (Minari's resolver) does not
    assert gym.make("mirl_env:mirl/Penetrate-Hallway-v2").spec.id == "mirl/Penetrate-Hallway-v2"
    with pytest.raises(gym.error.Error, match="mirl_env:mirl"):
        gym.spec("mirl_env:mirl/Penetrate-Hallway-v2")
    # a Minari user recovers the env in a fresh process that never imported mirl_env
    code_ = (
        "import sys, warnings; warnings.filterwarnings('ignore'); import minari\n"
        "ds = minari.load_dataset('mirl/penetrate-hallway-v2/shortest-v0')\n"
        "env = ds.recover_environment(eval_env=True)\n"
        "print(ds.total_episodes, env.spec.id, env.unwrapped.observability)\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code_],
        capture_output=True,
        text=True,
        check=False,
        env={**os.environ, "MINARI_DATASETS_PATH": str(tmp_path)},
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["2", "mirl/Penetrate-Hallway-v2", "0.3"]
    assert minari  # imported: the extra is installed


def test_minari_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    root = ["--root", str(tmp_path)]
    code, _, err = run(capsys, "export", "minari", "--env", "mirl/Patrol-Hallway-v2", *root)
    assert_one_line_error(code, err, "--env 'mirl/Patrol-Hallway-v2'")
    code, _, err = run(capsys, "export", "minari", "--env", "CartPole-v1", *root)
    assert_one_line_error(code, err, "not a Penetrate env")
    code, _, err = run(capsys, "export", "minari", "--dataset-id", "no spaces allowed", *root)
    assert_one_line_error(code, err, "Malformed dataset ID")
    with pytest.raises(SystemExit) as exc:
        run(capsys, "export", "minari", "--policy", "teleport", *root)
    assert exc.value.code == 2
    assert "invalid choice: 'teleport'" in capsys.readouterr().err
