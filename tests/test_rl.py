"""Tests of the RL baselines (mirl_learn.bridges.rl), the `rl` method in trials and `mirl train-rl`.

The tests that train agents (the ``trained`` fixture and a few more) are ``expensive``; those
that need stable-baselines3 skip without it (the optional ``rl`` extra)."""

from __future__ import annotations

import json
import os
import re
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import mirl_env  # noqa: F401  (registers the ids)
from mirl_env.maps import load_map
from mirl_learn.bridges.rl import (
    ALGOS,
    evaluate_rl,
    load_rl,
    make_eval_env,
    read_env_json,
    summarise,
    train_rl,
    trial_outcomes,
    wilson,
)
from mirl_learn.cli import main
from mirl_learn.errors import RLDependencyError, UsageError
from mirl_learn.seeds import trial_seeds
from mirl_learn.subject.methods import get_method
from mirl_learn.subject.policy import SubjectView
from mirl_learn.subject.trial import run_trial

HALLWAY = "mirl/Penetrate-Hallway-v0"
OFFICE = "mirl/Penetrate-Office-v0"
OBS = 0.3
STEPS = 2048  # a few thousand steps: one PPO rollout, ~2000 DQN updates


@pytest.fixture(scope="module")
def sb3() -> None:
    """Skip without the rl extra."""
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("sb3_contrib")


@pytest.fixture(scope="module")
def trained(sb3: None, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """One tiny model per algorithm, hallway at observability 0.3 (maskable-ppo on 2 subprocess envs)."""
    root = tmp_path_factory.mktemp("rl")
    out: dict[str, Path] = {}
    for algo in ALGOS:
        extra: dict = {"n_envs": 2, "vec_env": "subproc", "n_steps": 512} if algo == "maskable-ppo" else {}
        out[algo] = train_rl(HALLWAY, algo, STEPS, 0, OBS, root / algo, progress=False, **extra)
    return out


# --- training, saving, loading -----------------------------------------------------------------------------


@pytest.mark.expensive
@pytest.mark.parametrize("algo", ALGOS)
def test_training_writes_model_env_json_and_tensorboard(trained: dict[str, Path], algo: str) -> None:
    d = trained[algo]
    assert (d / "model.zip").is_file()
    assert list((d / "tb").rglob("events.out.tfevents.*")), "no TensorBoard event file"
    meta = json.loads((d / "env.json").read_text())
    env = gym.make(HALLWAY, observability=OBS)
    assert meta["env_id"] == HALLWAY
    assert meta["algo"] == algo
    assert meta["timesteps"] == STEPS
    assert meta["seed"] == 0
    assert meta["observability"] == OBS
    assert meta["env_kwargs"] == {"observability": OBS}
    assert meta["map"] == "hallway"
    assert meta["map_hash"] == load_map("hallway").hash
    assert meta["config"] == env.unwrapped.config.model_dump(mode="json")
    assert meta["versions"]["stable-baselines3"] != "not installed"
    assert not [p for p in d.iterdir() if p.name.endswith(".tmp") or ".tmp." in p.name]  # atomic writes left nothing


@pytest.mark.expensive
@pytest.mark.parametrize("algo", ALGOS)
def test_model_loads_and_predicts_valid_actions(trained: dict[str, Path], algo: str) -> None:
    env = gym.make(HALLWAY, observability=OBS)
    model = load_rl(trained[algo], env)
    obs, _ = env.reset(seed=3)
    for _ in range(50):
        kwargs = {"action_masks": env.unwrapped.action_masks().astype(bool)} if algo == "maskable-ppo" else {}
        action, _ = model.predict(obs, deterministic=True, **kwargs)
        assert env.action_space.contains(int(action))
        obs, _, terminated, truncated, _ = env.step(int(action))
        if terminated or truncated:
            obs, _ = env.reset()
    assert model.observation_space.shape == (25,)


@pytest.mark.expensive
def test_training_repeats_under_a_seed(trained: dict[str, Path], tmp_path: Path) -> None:
    again = train_rl(HALLWAY, "dqn", STEPS, 0, OBS, tmp_path / "dqn", progress=False)
    env = gym.make(HALLWAY, observability=OBS)
    a, b = load_rl(trained["dqn"], env), load_rl(again, env)
    for (na, pa), (nb, pb) in zip(
        a.policy.state_dict().items(), b.policy.state_dict().items(), strict=True
    ):  # same weights, bit for bit
        assert na == nb
        assert np.array_equal(pa.numpy(), pb.numpy()), na


@pytest.mark.expensive
def test_train_rl_rejects_bad_arguments(tmp_path: Path, trained: dict[str, Path]) -> None:
    with pytest.raises(ValueError, match="unknown algorithm 'a2c'"):
        train_rl(HALLWAY, "a2c", 100, 0, OBS, tmp_path / "x", progress=False)
    with pytest.raises(ValueError, match="timesteps must be"):
        train_rl(HALLWAY, "ppo", -5, 0, OBS, tmp_path / "x", progress=False)
    with pytest.raises(ValueError, match="shaping must be"):
        train_rl(HALLWAY, "ppo", 100, 0, OBS, tmp_path / "x", progress=False, shaping=-1.0)
    with pytest.raises(FileExistsError, match="overwrite"):
        train_rl(HALLWAY, "dqn", 100, 0, OBS, trained["dqn"], progress=False)


def test_read_env_json_says_what_is_missing(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="mirl train-rl"):
        read_env_json(tmp_path)
    (tmp_path / "env.json").write_text("{}")
    with pytest.raises(ValueError, match="mirl-rl/1"):
        read_env_json(tmp_path)


# --- untrusted model files ---------------------------------------------------------------------------------


class _Payload:
    """Unpickling this runs code: it writes ``marker``."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self) -> tuple:
        return (exec, (f"open({str(self.marker)!r}, 'w').write('code ran')",))


def _crafted_model(tmp_path: Path, entry: str) -> tuple[Path, Path]:
    """An untrained PPO saved by SB3 whose data entry ``entry`` is a pickle that runs code,
    with the env.json of a training run; returns (its directory, the payload's marker file)."""
    import base64
    import pickle
    import zipfile

    from stable_baselines3 import PPO

    from mirl_learn.bridges.rl.artifacts import ENV_JSON_FORMAT, identity

    env = gym.make(HALLWAY, observability=OBS)
    out = tmp_path / "model"
    out.mkdir()
    PPO("MlpPolicy", env, n_steps=64, device="cpu").save(out / "model.zip")
    marker = tmp_path / "marker"
    with zipfile.ZipFile(out / "model.zip") as z:
        members = {name: z.read(name) for name in z.namelist()}
    data = json.loads(members["data"])
    payload = base64.b64encode(pickle.dumps(_Payload(marker))).decode()
    data[entry] = {":type:": "<class 'abc.ABCMeta'>", ":serialized:": payload}
    members["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(out / "model.zip", "w") as z:
        for name, content in members.items():
            z.writestr(name, content)
    meta = {"format": ENV_JSON_FORMAT, "env_id": HALLWAY, "algo": "ppo", **identity(env.unwrapped.model)}  # type: ignore[attr-defined]
    (out / "env.json").write_text(json.dumps(meta))
    return out, marker


def test_a_model_file_is_loaded_without_unpickling_it(sb3: None, tmp_path: Path) -> None:
    from stable_baselines3 import PPO

    out, marker = _crafted_model(tmp_path, "policy_class")
    with pytest.raises(Exception):  # noqa: B017, PT011 - what fails after the payload ran does not matter
        PPO.load(out / "model.zip", device="cpu")
    assert marker.read_text() == "code ran", "the crafted file should run code under a plain SB3 load"
    marker.unlink()
    model = load_rl(out, gym.make(HALLWAY, observability=OBS))
    assert not marker.exists()
    action, _ = model.predict(np.zeros(25, dtype=np.float32), deterministic=True)
    assert 0 <= int(action) < 5
    # the rl method loads the same way
    policy = get_method("rl", model=str(out))
    run_trial("hallway-v0", policy, observability=OBS, observe_steps=5, seed=0)
    assert not marker.exists()


def test_a_model_file_with_an_unknown_pickled_entry_is_refused(sb3: None, tmp_path: Path) -> None:
    out, marker = _crafted_model(tmp_path, "surprise")
    with pytest.raises(UsageError, match=r"data entries \['surprise'\] would have to be unpickled"):
        load_rl(out, gym.make(HALLWAY, observability=OBS))
    assert not marker.exists()
    (out / "model.zip").write_bytes(b"not a zip")
    with pytest.raises(UsageError, match="not a readable zip file"):
        load_rl(out, gym.make(HALLWAY, observability=OBS))


def test_cli_train_rl_bad_env_and_algo_kwargs_are_one_line(
    sb3: None, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cases = [
        (["--env", "CartPole-v1"], "not one of mirl's Gymnasium ids 'CartPole-v1'"),
        (["--env", "os:mirl/Penetrate-Hallway-v0"], "not one of mirl's Gymnasium ids"),
        (["--algo-kwargs", '{"learning_rate": "fast"}'], '--algo-kwargs {"learning_rate": "fast"}: ppo refused them'),
        (["--algo-kwargs", '{"batch_size": 0}'], "ppo refused them (AssertionError: `batch_size` must be greater"),
        (["--env-kwargs", '{"nope": 1}'], "unknown override 'nope'"),
    ]
    for extra, message in cases:
        code = main(["train-rl", "--timesteps", "10", "--out", str(tmp_path / "x"), "--quiet", *extra])
        err = capsys.readouterr().err
        assert code == 2, (extra, err)
        lines = [line for line in err.splitlines() if "deprecat" not in line.lower() and "warn" not in line.lower()]
        assert len(lines) == 1, err
        assert message in lines[0]
        assert not (tmp_path / "x").exists()
    for bad in ('{"n_steps": NaN}', '{"n_steps": 1e400}'):
        with pytest.raises(SystemExit):
            main(["train-rl", "--out", str(tmp_path / "x"), "--algo-kwargs", bad])
        assert "expected a JSON object" in capsys.readouterr().err


def test_goal_shaping_is_a_potential_difference() -> None:
    """With gamma = 1 the shaped return telescopes: raw return + Phi(last) - Phi(first)."""
    from mirl_learn.bridges.rl import GoalShaping

    env = GoalShaping(gym.make(HALLWAY, observability=OBS), scale=2.0, gamma=1.0)
    env.reset(seed=4)
    phi0 = env._potential()
    assert -2.0 <= phi0 < 0.0
    raw = shaped = 0.0
    rng = np.random.default_rng(0)
    terminated = truncated = False
    while not (terminated or truncated):
        before = env._potential()
        _, r, terminated, truncated, info = env.step(int(rng.integers(5)))
        base = 1.0 if info["at_goal"] else -1.0 if info["detected"] else 0.0
        raw, shaped = raw + base, shaped + r
        if not terminated:
            assert r == pytest.approx(base + env._potential() - before)
    end = env._potential()  # kept at the end of the episode, a detection's too (the fix)
    assert shaped == pytest.approx(raw + end - phi0)
    step_toward = GoalShaping(gym.make(HALLWAY, observability=OBS), scale=1.0, gamma=0.99)
    step_toward.reset(seed=0)
    assert step_toward.step(0)[1] > 0  # L starts facing the door: FORWARD shortens its path


# --- vectorised envs -----------------------------------------------------------------------------------


def test_env_under_make_vec_env(sb3: None) -> None:
    from stable_baselines3.common.env_util import make_vec_env

    venv = make_vec_env(HALLWAY, n_envs=2, seed=0, env_kwargs={"observability": OBS})
    obs = venv.reset()
    assert obs.shape == (2, 25)
    for _ in range(20):
        obs, _, _, infos = venv.step(np.array([1, 4]))
        assert obs.shape == (2, 25)
        assert ((obs >= 0) & (obs <= 1)).all()
        assert len(infos) == 2
    masks = venv.env_method("action_masks")
    assert [m.shape for m in masks] == [(5,), (5,)]
    venv.close()


def test_env_under_subproc_vec_env(sb3: None) -> None:
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    # "mirl_env:" makes gym.make import mirl_env in the worker processes (forkserver does not share imports)
    venv = make_vec_env(
        "mirl_env:" + HALLWAY, n_envs=2, seed=0, vec_env_cls=SubprocVecEnv, env_kwargs={"observability": OBS}
    )
    try:
        obs = venv.reset()
        assert obs.shape == (2, 25)
        first = obs.copy()
        for _ in range(5):
            obs, _, _, _ = venv.step(np.array([1, 1]))
        assert obs[:, 6] == pytest.approx(5 / 400)  # time / max_steps advanced in both workers
        assert obs[:, :6] == pytest.approx(first[:, :6])  # STOP: L has not moved
        assert [m.tolist() for m in venv.env_method("action_masks")] == [[1] * 5, [1] * 5]
    finally:
        venv.close()


# --- evaluation ----------------------------------------------------------------------------------------


@pytest.mark.expensive
@pytest.mark.parametrize("deterministic", [True, False])
def test_evaluation_is_deterministic_under_a_seed(trained: dict[str, Path], deterministic: bool) -> None:
    a = evaluate_rl(trained["dqn"], n_episodes=6, seed=11, deterministic=deterministic)
    b = evaluate_rl(trained["dqn"], n_episodes=6, seed=11, deterministic=deterministic)
    assert a.as_dict() == b.as_dict()
    assert a.successes + a.detections + a.timeouts == 6
    assert 0 < a.mean_length <= 400
    lo, hi = a.success_ci
    assert lo <= a.success_rate <= hi


@pytest.mark.expensive
def test_maskable_evaluation_and_summary(trained: dict[str, Path]) -> None:
    ev = evaluate_rl(trained["maskable-ppo"], n_episodes=3, seed=0)
    assert ev.algo == "maskable-ppo"
    assert ev.observability == OBS
    assert ev.successes + ev.detections + ev.timeouts == 3
    assert "3 episodes (seed 0)" in ev.summary()


# --- refusing a model of another world -----------------------------------------------------------------


@pytest.mark.expensive
def test_load_refuses_another_map(trained: dict[str, Path]) -> None:
    office = gym.make(OFFICE, observability=OBS)
    with pytest.raises(ValueError, match=r"trained on map 'hallway' \(hash [0-9a-f]+\) at observability 0.3") as exc:
        load_rl(trained["ppo"], office)
    assert "this env is map 'office'" in str(exc.value)
    with pytest.raises(ValueError, match="map 'office'"):
        evaluate_rl(trained["ppo"], OFFICE, n_episodes=1)


@pytest.mark.expensive
def test_load_refuses_another_observability(trained: dict[str, Path]) -> None:
    with pytest.raises(ValueError, match=r"at observability 0.3, .*this env is map 'hallway' .* at observability 0.5"):
        load_rl(trained["ppo"], gym.make(HALLWAY, observability=0.5))
    with pytest.raises(ValueError, match="line of sight"):
        load_rl(trained["ppo"], gym.make(HALLWAY))
    with pytest.raises(ValueError, match="max_steps 100"):
        load_rl(trained["ppo"], gym.make(HALLWAY, observability=OBS, max_steps=100))


# --- the rl method in trials ---------------------------------------------------------------------------


@pytest.mark.expensive
@pytest.mark.parametrize("algo", ALGOS)
def test_rl_method_drives_l_as_in_the_gym_env(trained: dict[str, Path], algo: str) -> None:
    """The trial's L is the model acting on the gym env's observation: same episode, same outcome."""
    d = trained[algo]
    result = run_trial("hallway-v0", "rl", method_options={"model": str(d)}, observability=OBS, seed=5)
    assert result.method == "rl"
    assert result.lba is None
    env = gym.make(HALLWAY, observability=OBS)
    model = load_rl(d, env)
    obs, _ = env.reset(seed=trial_seeds(5)[0])  # run_trial's episode seed
    steps, first_move, info = 0, None, {}
    while True:
        kwargs = {"action_masks": env.unwrapped.action_masks().astype(bool)} if algo == "maskable-ppo" else {}
        action = int(model.predict(obs, deterministic=True, **kwargs)[0])
        if first_move is None and action != 1:
            first_move = steps
        obs, _, terminated, truncated, info = env.step(action)
        steps += 1
        if terminated or truncated:
            break
    outcome = "goal" if info["at_goal"] else "detected" if info["detected"] else "timeout"
    assert (result.outcome, result.steps, result.go_time) == (outcome, steps, first_move)


@pytest.mark.expensive
def test_rl_method_acts_every_step(trained: dict[str, Path], monkeypatch: pytest.MonkeyPatch) -> None:
    method = get_method("rl", model=str(trained["dqn"]))
    calls: list[SubjectView] = []
    original = type(method).act

    def spy(self, view):  # type: ignore[no-untyped-def]
        calls.append(view)
        return original(self, view)

    monkeypatch.setattr(type(method), "act", spy)
    result = run_trial("hallway-v0", method, observability=OBS, seed=1)
    assert len(calls) == result.steps
    assert [v.t for v in calls] == list(range(result.steps))  # it acts from t=0, without an observe phase
    assert all(v.observation.shape == (25,) and v.observation.dtype == np.float32 for v in calls)
    assert calls[0].observation[6] == 0.0
    assert method.report().learned is None


@pytest.mark.expensive
def test_rl_method_refuses_a_mismatched_model(trained: dict[str, Path]) -> None:
    opts = {"model": str(trained["ppo"])}
    with pytest.raises(ValueError, match=r"observability 0\.5"):
        run_trial("hallway-v0", "rl", method_options=opts, observability=0.5)
    with pytest.raises(ValueError, match="this trial's world is map 'office'"):
        run_trial("office-v0", "rl", method_options=opts, observability=OBS)
    with pytest.raises(ValueError, match="needs the option model=DIR"):
        get_method("rl")


def test_summarise_and_wilson() -> None:
    lo, hi = wilson(5, 10)
    assert (round(lo, 4), round(hi, 4)) == (0.2366, 0.7634)
    assert wilson(0, 10)[0] == 0.0
    assert round(wilson(0, 10)[1], 4) == 0.2775
    assert wilson(0, 0) == (0.0, 1.0)
    with pytest.raises(ValueError, match="successes <= n"):
        wilson(3, 2)
    rows = [{"outcome": o, "steps": s} for o, s in [("goal", 10), ("detected", 20), ("goal", 30), ("timeout", 40)]]
    s = summarise(rows)
    assert (s["n"], s["success"], s["detected"], s["timeout"], s["mean_steps"]) == (4, 2, 1, 1, 25.0)
    assert s["success_ci"] == list(wilson(2, 4))


# --- the command line ----------------------------------------------------------------------------------


@pytest.mark.expensive
def test_cli_train_rl_writes_model_env_json_and_logs(
    sb3: None, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    argv = ["train-rl", "--env", HALLWAY, "--algo", "ppo", "--timesteps", "256", "--seed", "2"]
    argv += ["--observability", "0.3", "--out", str(out), "--quiet", "--eval-episodes", "2"]
    argv += ["--algo-kwargs", '{"n_steps": 128, "batch_size": 64}', "--shaping", "0.5"]
    argv += ["--env-kwargs", '{"subject__detection_reward": 0.0}']
    code = main(argv)
    stdout, err = capsys.readouterr()
    assert code == 0, err
    assert (out / "model.zip").is_file()
    assert list((out / "tb").rglob("events.out.tfevents.*"))
    meta = read_env_json(out)
    assert (meta["algo"], meta["seed"], meta["observability"]) == ("ppo", 2, 0.3)
    assert meta["algo_kwargs"]["n_steps"] == 128
    assert meta["shaping"] == {"kind": "goal-distance potential", "scale": 0.5, "gamma": 0.99, "zero_at_end": False}
    assert meta["wrappers"]["reward"] == {"kind": "benchmark", "step_cost": 0.0, "timeout_terminal": True}
    assert meta["env_kwargs"] == {"observability": 0.3, "subject__detection_reward": 0.0}
    assert meta["config"]["subject"]["detection_reward"] == 0.0
    load_rl(out, gym.make(HALLWAY, observability=0.3))  # rewards differ, the observation does not: accepted
    assert str(out / "model.zip") in stdout
    assert str(out / "env.json") in stdout
    assert "evaluation: 2 episodes (seed 3)" in stdout
    # the same model drives `mirl penetrate --method rl`
    argv = ["penetrate", "--method", "rl", "--model", str(out), "--observability", "0.3"]
    code = main([*argv, "--out", str(tmp_path / "trial"), "--no-gif", "--json"])
    stdout, err = capsys.readouterr()
    assert code == 0, err
    assert json.loads(stdout.strip().splitlines()[-1])["method"] == "rl"


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--algo", "a2c"], "invalid choice: 'a2c'"),
        (["--timesteps", "-5"], "expected a whole number >= 1, got -5"),
        (["--timesteps", "0"], "expected a whole number >= 1, got 0"),
        (["--observability", "2"], "observability must be in [0, 1]"),
        (["--algo-kwargs", "[1]"], "expected a JSON object"),
        (["--shaping", "-1"], "expected a finite number >= 0"),
        (["--reward", "shaped"], "invalid choice: 'shaped'"),
        (["--step-cost", "-0.1"], "expected a finite number >= 0"),
        (["--step-cost", "inf"], "expected a finite number >= 0"),
        (["--stack", "0"], "expected a whole number >= 1"),
        (["--stack-stride", "x"], "expected a whole number >= 1"),
        (["--curriculum", "goal"], "invalid choice: 'goal'"),
        (["--curriculum", "path", "--curriculum-from-s", "1.5"], "expected a number in [0, 1]"),
        (["--curriculum", "path", "--curriculum-near", "0"], "expected a whole number >= 1"),
    ],
)
def test_cli_train_rl_rejects_bad_input(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], message: str
) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["train-rl", "--out", str(tmp_path / "x"), *argv])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


@pytest.mark.expensive
def test_cli_user_errors_exit_2(
    tmp_path: Path, trained: dict[str, Path], capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    code = main(["train-rl", "--timesteps", "10", "--out", str(trained["ppo"]), "--quiet"])
    assert code == 2
    assert "exists" in capsys.readouterr().err
    code = main(["penetrate", "--method", "rl", "--observability", "0.3", "--out", str(tmp_path / "p"), "--no-gif"])
    assert code == 2
    assert "needs the option model=DIR" in capsys.readouterr().err
    code = main(["penetrate", "--method", "rl", "--model", str(trained["ppo"]), "--no-gif", "--out", str(tmp_path)])
    assert code == 2  # trained at 0.3, this trial is line of sight
    assert "line of sight" in capsys.readouterr().err
    code = main(["train-rl", "--timesteps", "10", "--out", str(tmp_path / "z"), "--algo-kwargs", '{"n_stepz": 8}'])
    err = capsys.readouterr().err
    assert code == 2
    assert "ppo has no options ['n_stepz']" in err
    assert "n_steps" in err  # it lists the ones it takes
    assert not (tmp_path / "z").exists()


def test_cli_says_what_to_install_without_the_rl_extra(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)  # as if not installed
    monkeypatch.setitem(sys.modules, "sb3_contrib", None)
    code = main(["train-rl", "--timesteps", "10", "--out", str(tmp_path / "y"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2
    assert 'pip install "mirl[rl]"' in err
    assert "Traceback" not in err
    with pytest.raises(RLDependencyError, match="stable_baselines3 is not installed"):
        train_rl(HALLWAY, "dqn", 10, 0, OBS, tmp_path / "y", progress=False)
    assert not (tmp_path / "y").exists()


def test_train_rl_refuses_an_unknown_env_id(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(UsageError, match=r"unknown Gymnasium id 'mirl/Penetrate-Atrium-v0'; mirl's: .*Hallway"):
        train_rl("mirl/Penetrate-Atrium-v0", "ppo", 10, 0, OBS, tmp_path / "x", progress=False)
    code = main(["train-rl", "--env", "mirl/Nope-v0", "--timesteps", "10", "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert (code, err.count("\n")) == (2, 1)  # one line, no traceback
    assert "unknown Gymnasium id 'mirl/Nope-v0'" in err
    assert not (tmp_path / "x").exists()


def test_trial_outcomes_are_the_sweep_rows_of_the_given_seeds() -> None:
    """The RL comparison runs trials through the sweep's one runner, on episode seeds 0..N-1."""
    rows = trial_outcomes("hallway-v0", "random", [3, 0, 1], observability=OBS, observe_steps=20, workers=1)
    assert [r["seed"] for r in rows] == [3, 0, 1]
    assert all(r["model"] is None and r["error"] == "" and r["lba_patroller_0"] == "" for r in rows)
    for r in rows:
        t = run_trial("hallway-v0", "random", observability=OBS, observe_steps=20, seed=r["seed"])
        assert (r["outcome"], r["steps"], r["go_time"]) == (t.outcome, t.steps, t.go_time)
    assert summarise(rows)["n"] == 3
    with pytest.raises(RuntimeError, match=r"failed; the first: .*no-such-config"):
        trial_outcomes("no-such-config", "random", [0], observability=OBS, observe_steps=20)


# --- the training wrappers: benchmark reward, history stack, start curriculum --------------------------

V2 = "mirl/Penetrate-Hallway-v2"


def _shortest_path_episode(env: gym.Env, seed: int) -> tuple[list[float], dict]:
    """Rewards of an episode in which L follows the shortest path from t = 0, and the last info."""
    from mirl_learn.subject.paths import shortest_path_policy

    pi = shortest_path_policy(env.unwrapped.model)
    env.reset(seed=seed)
    rewards: list[float] = []
    while True:
        _, r, terminated, truncated, info = env.step(int(pi[env.unwrapped.world.subject]))
        rewards.append(float(r))
        if terminated or truncated:
            return rewards, info


def test_benchmark_reward_is_what_a_trial_scores() -> None:
    """Goal 1, detected 0, timeout 0 (the env's own reward beside it in info), step cost taken off."""
    from mirl_learn.bridges.rl import BenchmarkReward

    env = BenchmarkReward(gym.make(V2, observability=1.0))
    outcomes: dict[str, list[float]] = {}
    for seed in range(40):
        rewards, info = _shortest_path_episode(env, seed)
        outcome = "detected" if info["detected"] else "goal" if info["at_goal"] else "timeout"
        outcomes.setdefault(outcome, rewards)
        assert info["env_reward"] == {"goal": 1.0, "detected": -1.0}[outcome]
        assert info["benchmark_reward"] == rewards[-1]
        if len(outcomes) == 2:
            break
    assert sum(outcomes["goal"]) == 1.0
    assert outcomes["goal"][-1] == 1.0
    assert sum(outcomes["detected"]) == 0.0
    # a timeout: L waits at S (STOP) until the limit
    env = BenchmarkReward(gym.make(V2, observability=1.0, max_steps=30))
    env.reset(seed=0)
    total, steps = 0.0, 0
    while True:
        _, r, terminated, truncated, info = env.step(1)
        total, steps = total + r, steps + 1
        if terminated or truncated:
            break
    # a timeout is terminal for the learner (no bootstrapping past the limit), marked in info
    assert (terminated, truncated, total, steps, info["env_reward"], info["timeout"]) == (
        True,
        False,
        0.0,
        30,
        0.0,
        True,
    )
    loose = BenchmarkReward(gym.make(V2, observability=1.0, max_steps=5), timeout_terminal=False)
    loose.reset(seed=0)
    ends = [loose.step(1)[2:4] for _ in range(5)]
    assert ends[-1] == (False, True)
    # a step cost: 1 - c * T on a success
    costly = BenchmarkReward(gym.make(V2, observability=1.0), step_cost=0.01)
    seed = next(s for s in range(40) if _shortest_path_episode(env, s)[1]["at_goal"])
    rewards, info = _shortest_path_episode(costly, seed)
    assert info["at_goal"]
    assert sum(rewards) == pytest.approx(1.0 - 0.01 * len(rewards))
    with pytest.raises(ValueError, match="step_cost must be"):
        BenchmarkReward(gym.make(V2), step_cost=-1.0)


def test_goal_shaping_can_zero_the_end_as_the_first_release_did() -> None:
    """zero_at_end=True: every detection's shaped return is the same (-Phi(s0)), wherever it happens."""
    from mirl_learn.bridges.rl import BenchmarkReward, GoalShaping

    returns = {}
    for zero in (True, False):
        env = GoalShaping(BenchmarkReward(gym.make(V2, observability=1.0)), gamma=1.0, zero_at_end=zero)
        got = set()
        for seed in range(15):
            rewards, info = _shortest_path_episode(env, seed)
            if info["detected"]:
                got.add(round(sum(rewards), 9))
        returns[zero] = got
    assert len(returns[True]) == 1  # the defect: all failures alike
    assert len(returns[False]) > 1  # fixed: a detection nearer the goal returns more


def test_history_buffer_and_stack_hold_the_last_observations() -> None:
    from mirl_learn.bridges.rl import HistoryBuffer, HistoryStack

    buf = HistoryBuffer(3, 2, 2)
    v = buf.reset([1.0, -1.0])
    assert v.tolist() == [1, -1, 0, 0, 0, 0]  # before the episode: zeros
    for x in (2.0, 3.0, 4.0, 5.0):
        v = buf.push([x, -x])
    assert v.tolist() == [5, -5, 3, -3, 1, -1]  # newest first, every second step
    assert HistoryBuffer(1, 1, 2).reset([7.0, 8.0]).tolist() == [7, 8]
    with pytest.raises(ValueError, match="stack frames must be"):
        HistoryBuffer(0, 1, 2)

    raw = gym.make(V2, observability=1.0)
    env = HistoryStack(gym.make(V2, observability=1.0), frames=4, stride=3)
    assert env.observation_space.shape == (100,)
    obs, _ = env.reset(seed=5)
    first, _ = raw.reset(seed=5)
    assert obs.shape == (100,)
    assert obs.dtype == np.float32
    assert np.array_equal(obs[:25], first)
    assert not obs[25:].any()
    singles = [first]
    rng = np.random.default_rng(0)
    for _ in range(10):
        a = int(rng.integers(5))
        obs, *_ = env.step(a)
        singles.append(raw.step(a)[0])
        if env.unwrapped.world.detected or env.unwrapped.world.at_goal:
            break
    n = len(singles) - 1
    for j in range(4):
        want = singles[n - 3 * j] if n - 3 * j >= 0 else np.zeros(25)
        assert np.array_equal(obs[25 * j : 25 * (j + 1)], want), j
    assert env.observation_space.contains(obs)


def test_curriculum_starts_near_the_goal_first_then_at_s() -> None:
    from mirl_learn.bridges.rl import StartCurriculum
    from mirl_learn.subject.paths import goal_distance

    env = StartCurriculum(gym.make(V2, observability=1.0), from_s=0.2, ramp=0.5, near=3, max_wait=30)
    base = env.unwrapped
    dist = goal_distance(base.model)
    full = int(dist[base.model.subject_start])
    assert env.full == full == 23
    assert env.d_max == 3
    env.set_progress(0.25)
    assert env.d_max == 3 + round(20 * 0.5)
    env.set_progress(0.5)
    assert env.d_max == full
    env.set_progress(0.0)
    starts, waits = [], []
    for i in range(60):
        _, info = env.reset(seed=i) if i == 0 else env.reset()
        d = int(dist[base.world.subject])
        assert info["start_distance"] == d
        assert base.world.t == info["walked"]  # the walk is the env's own steps
        assert not (base.world.detected)
        assert not (base.world.at_goal)
        if info["walked"] == 0:
            assert base.world.subject == base.model.subject_start
            assert d == full
        else:
            assert 1 <= d <= 3
            assert full - d <= info["walked"] <= 30 + 4 * full  # a wait, then the walk
        starts.append(info["walked"] == 0)
        waits.append(info["walked"] - (full - d))
    assert 0 < sum(starts) < 30  # about a fifth from S
    assert max(waits) > 15  # the walker waited at S first
    _, _, _, _, info = env.step(1)
    assert "walked" in info
    assert "start_distance" in info
    # the same seed, the same starts
    a = StartCurriculum(gym.make(V2, observability=1.0))
    b = StartCurriculum(gym.make(V2, observability=1.0))
    ra = [a.reset(seed=3)[1]["walked"]] + [a.reset()[1]["walked"] for _ in range(5)]
    rb = [b.reset(seed=3)[1]["walked"]] + [b.reset()[1]["walked"] for _ in range(5)]
    assert ra == rb
    # every start at S: the benchmark's episodes
    only_s = StartCurriculum(gym.make(V2, observability=1.0), from_s=1.0)
    assert all(only_s.reset(seed=s)[1]["walked"] == 0 for s in range(5))
    with pytest.raises(ValueError, match="curriculum from_s must be"):
        StartCurriculum(gym.make(V2), from_s=1.5)


def test_wrapper_options_are_checked() -> None:
    from mirl_learn.bridges.rl.wrappers import check_wrapper_options

    ok = ("benchmark", 0.0, 1, 1, "none", None)
    check_wrapper_options(*ok)
    cases = [
        (("shaped", 0.0, 1, 1, "none", None), "reward must be one of benchmark, env"),
        (("benchmark", -1.0, 1, 1, "none", None), "step_cost must be"),
        (("env", 0.1, 1, 1, "none", None), "step_cost applies to the benchmark reward only"),
        (("benchmark", 0.0, 0, 1, "none", None), "stack must be"),
        (("benchmark", 0.0, 2, 0, "none", None), "stack_stride must be"),
        (("benchmark", 0.0, 1, 1, "goal", None), "curriculum must be one of none, path"),
        (("benchmark", 0.0, 1, 1, "none", {"ramp": 0.3}), "without a curriculum"),
        (("benchmark", 0.0, 1, 1, "path", {"speed": 1}), r"unknown curriculum options \['speed'\]"),
        (("benchmark", 0.0, 1, 1, "path", {"near": 0}), "near must be"),
        (("benchmark", 0.0, 1, 1, "path", {"max_wait": -1}), "max_wait must be"),
    ]
    for args, message in cases:
        with pytest.raises(ValueError, match=message):
            check_wrapper_options(*args)


@pytest.mark.expensive
def test_wrapped_training_round_trips_through_env_json(
    sb3: None, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`mirl train-rl` with the benchmark reward, a stack and the curriculum: env.json records
    them, training.csv is the learning curve, evaluate_rl and the rl method rebuild the stack."""
    out = tmp_path / "run"
    argv = ["train-rl", "--algo", "ppo", "--timesteps", "512", "--observability", "1.0", "--n-envs", "2"]
    argv += ["--out", str(out), "--quiet", "--eval-episodes", "2", "--stack", "4", "--stack-stride", "2"]
    argv += ["--curriculum", "path", "--curriculum-ramp", "0.5", "--curriculum-from-s", "0.5"]
    argv += ["--log-every", "128", "--algo-kwargs", '{"n_steps": 64, "batch_size": 64}']
    code = main(argv)
    stdout, err = capsys.readouterr()
    assert code == 0, err
    assert "evaluation: 2 episodes" in stdout
    meta = read_env_json(out)
    assert meta["env_id"] == V2  # the default env
    assert meta["wrappers"] == {
        "reward": {"kind": "benchmark", "step_cost": 0.0, "timeout_terminal": True},
        "shaping": None,
        "stack": {"frames": 4, "stride": 2},
        "curriculum": {"kind": "path", "from_s": 0.5, "ramp": 0.5, "near": 3, "max_wait": 200},
        "watch": None,
    }
    rows = (out / "training.csv").read_text().splitlines()
    assert rows[0].startswith("steps,seconds,steps_per_s,episodes,success")
    assert len(rows) >= 3
    # evaluation: the stack rebuilt, the env's own reward, no curriculum
    env = make_eval_env(out)
    assert env.observation_space.shape == (100,)
    model = load_rl(out, gym.make(V2, observability=1.0))  # a bare env: the stacked space from env.json
    assert model.observation_space.shape == (100,)
    ev = evaluate_rl(out, n_episodes=3, seed=0)
    assert ev.successes + ev.detections + ev.timeouts == 3
    paired = evaluate_rl(out, seeds=[10, 11, 12])
    assert paired.n_episodes == 3
    assert paired.seeds == (10, 11, 12)
    assert paired.as_dict() == evaluate_rl(out, seeds=[10, 11, 12]).as_dict()
    # the rl method in a trial: the same stacked input, the same episode as the gym env
    result = run_trial("hallway-v2", "rl", method_options={"model": str(out)}, observability=1.0, seed=2)
    env = make_eval_env(out)
    obs, _ = env.reset(seed=trial_seeds(2)[0])
    steps = 0
    while True:
        obs, _, terminated, truncated, info = env.step(int(model.predict(obs, deterministic=True)[0]))
        steps += 1
        if terminated or truncated:
            break
    outcome = "detected" if info["detected"] else "goal" if info["at_goal"] else "timeout"
    assert (result.outcome, result.steps) == (outcome, steps)
    # and through `mirl penetrate --method rl`
    code = main(
        [
            "penetrate",
            "--config",
            "hallway-v2",
            "--method",
            "rl",
            "--model",
            str(out),
            "--observability",
            "1.0",
            "--out",
            str(tmp_path / "trial"),
            "--no-gif",
            "--json",
        ]
    )
    assert code == 0, capsys.readouterr().err


def test_curriculum_options_need_a_curriculum(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["train-rl", "--timesteps", "10", "--out", str(tmp_path / "x"), "--curriculum-ramp", "0.3"])
    assert code == 2
    assert "need --curriculum path" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_baselines_on_paired_seeds() -> None:
    from mirl_learn.bridges.rl import evaluate_baseline, mcnemar

    seeds = list(range(20))
    sp = evaluate_baseline("shortest-path", V2, seeds, observability=1.0)
    # the shortest path from t = 0, as the gym loop of the rl docs plays it
    env = gym.make(V2, observability=1.0)
    wins = [_shortest_path_episode(env, s)[1]["at_goal"] for s in seeds]
    assert [o == "goal" for o in sp.outcomes] == wins
    assert sp.seeds == tuple(seeds)
    assert sp.n_episodes == 20
    ra = evaluate_baseline("random-actions", V2, seeds, observability=1.0)
    rnd = evaluate_baseline("random", V2, seeds, observability=1.0, observe_steps=10, window=5)
    assert (
        rnd.as_dict() == evaluate_baseline("random", V2, seeds, observability=1.0, observe_steps=10, window=5).as_dict()
    )
    assert rnd.mean_length >= 10  # it waits its observe_steps at S first
    test = mcnemar(sp, sp)
    assert (test["only_a"], test["only_b"], test["p"]) == (0, 0, 1.0)
    t2 = mcnemar(sp, ra)
    assert t2["n"] == 20
    assert t2["only_a"] >= t2["only_b"]
    with pytest.raises(ValueError, match="unknown baseline"):
        evaluate_baseline("oracle", V2, seeds, observability=1.0)
    with pytest.raises(ValueError, match="same seeds"):
        mcnemar(sp, evaluate_baseline("shortest-path", V2, [1, 2], observability=1.0))


def test_demonstrations_round_trip_and_clone(sb3: None, tmp_path: Path) -> None:
    """A planner's demonstrations hold the agent's stacked input and the planner's actions;
    behaviour cloning fits a PPO policy to them; train_rl records the warm start."""
    from stable_baselines3 import PPO

    from mirl_learn.bridges.rl.demos import (
        behaviour_clone,
        collect_demonstrations,
        load_demonstrations,
        save_demonstrations,
    )

    d = collect_demonstrations("hallway-v2", "clairvoyant", [0, 1, 2], observability=1.0, frames=2, stride=3)
    assert d["successes"] == 3  # the bound: every episode
    n = len(d["actions"])
    assert d["obs"].shape == (n, 50)
    assert d["returns"].max() == pytest.approx(1.0)  # the last step of a success
    assert (np.diff(d["episode"]) >= 0).all()
    # the first input of each episode is the gym env's first observation, with zeros before it
    env = gym.make(V2, observability=1.0)
    first, _ = env.reset(seed=trial_seeds(0)[0])
    assert np.array_equal(d["obs"][0, :25], first)
    assert not d["obs"][0, 25:].any()
    path = save_demonstrations(d, tmp_path / "demos.npz")
    back = load_demonstrations(path)
    assert np.array_equal(back["obs"], d["obs"])
    assert np.array_equal(back["actions"], d["actions"])
    assert back["meta"]["frames"] == 2
    assert back["meta"]["method"] == "clairvoyant"
    from mirl_learn.bridges.rl import HistoryStack

    model = PPO("MlpPolicy", HistoryStack(env, frames=2, stride=3), n_steps=64, seed=0, device="cpu")
    before = behaviour_clone(model, back, epochs=1, seed=0)
    stats = behaviour_clone(model, back, epochs=200, seed=0)
    assert stats["cross_entropy"] < before["cross_entropy"]
    assert stats["accuracy"] > 0.85
    with pytest.raises(ValueError, match="this agent reads 25"):
        behaviour_clone(PPO("MlpPolicy", env, n_steps=64, device="cpu"), back, epochs=1)
    out = train_rl(
        V2,
        "ppo",
        128,
        0,
        1.0,
        tmp_path / "bc",
        progress=False,
        stack=2,
        stack_stride=3,
        demonstrations=path,
        bc_epochs=2,
        n_steps=64,
        batch_size=64,
    )
    warm = read_env_json(out)["warm_start"]
    assert warm["pairs"] == n
    assert warm["epochs"] == 2
    with pytest.raises(ValueError, match="made with stack 2 stride 3"):
        train_rl(V2, "ppo", 128, 0, 1.0, tmp_path / "x", progress=False, stack=4, demonstrations=path)
    with pytest.raises(ValueError, match="use ppo or maskable-ppo"):
        train_rl(V2, "dqn", 128, 0, 1.0, tmp_path / "x", progress=False, stack=2, demonstrations=path)


def test_rl_curve_draws_reference_lines_into_every_image(tmp_path: Path) -> None:
    """``mirl rl curve``: a training CSV (or a train-rl directory) to PNG and SVG,
    with labelled reference lines; a malformed ``--line`` is a usage error, not a traceback."""
    import subprocess

    csv_path = tmp_path / "training.csv"
    header = "steps,seconds,steps_per_s,episodes,success,detected,timeout,from_s_episodes,from_s_success,from_s_detected,from_s_mean_steps,d_max"
    rows = [f"{k * 50000},{k},1000,10,0.5,0.3,0.2,5,{0.1 * k},0.4,100,{3 + k}" for k in range(1, 5)]
    csv_path.write_text("\n".join([header, *rows]) + "\n")
    mirl = [sys.executable, "-m", "mirl_learn.cli", "rl"]
    outs = [tmp_path / "c.png", tmp_path / "c.svg"]
    done = subprocess.run(
        [
            *mirl,
            "curve",
            str(csv_path),
            "--out",
            *map(str, outs),
            "--line",
            "mIRL-EM 0.905=0.905",
        ],
        capture_output=True,
        text=True,
        env={**os.environ, "MPLBACKEND": "Agg"},
    )
    assert done.returncode == 0, done.stderr
    assert all(p.stat().st_size > 0 for p in outs)
    assert "mIRL-EM 0.905" in outs[1].read_text()
    # four reference lines beside one curve: five lines, five colours of matplotlib's cycle
    lines = [f"line {k}={0.2 * k}" for k in range(1, 5)]
    done = subprocess.run(
        [*mirl, "curve", str(csv_path), "--out", str(outs[1])] + [a for line in lines for a in ("--line", line)],
        capture_output=True,
        text=True,
        env={**os.environ, "MPLBACKEND": "Agg"},
    )
    assert done.returncode == 0, done.stderr
    from matplotlib.colors import to_hex

    cycle = {to_hex(f"C{k}") for k in range(10)}
    strokes = set(re.findall(r"stroke: (#[0-9a-f]{6})", outs[1].read_text()))
    assert len(strokes & cycle) == 5, strokes
    bad = subprocess.run(
        [*mirl, "curve", str(csv_path), "--out", str(outs[0]), "--line", "no-value"],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2
    assert bad.stderr.strip().splitlines()[-1] == (
        "mirl rl curve: error: argument --line: --line takes LABEL=VALUE, got 'no-value'"
    )


@pytest.mark.expensive
def test_rl_paired_tests_models_against_each_other(trained: dict[str, Path], tmp_path: Path) -> None:
    """``mirl rl paired --between-models``: every model against every baseline and, with
    the flag, against every other model, McNemar on the same seeds; the JSON is the printout's."""
    import subprocess

    from mirl_learn.bridges.rl import mcnemar

    out = tmp_path / "deep" / "paired.json"
    models = [str(trained["ppo"]), str(trained["dqn"])]
    argv = [sys.executable, "-m", "mirl_learn.cli", "rl", "paired", *models, "--first-seed", "7", "--episodes", "6"]
    argv += ["--baselines", "shortest-path", "--observe-steps", "10", "--between-models", "--out", str(out)]
    done = subprocess.run(argv, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    result = json.loads(out.read_text())
    assert result["seeds"] == [7, 12]
    pairs = [(t["model"], t["baseline"]) for t in result["tests"]]
    assert pairs == [(models[0], "shortest-path"), (models[1], "shortest-path"), (models[0], models[1])]
    want = mcnemar(evaluate_rl(models[0], seeds=range(7, 13)), evaluate_rl(models[1], seeds=range(7, 13)))
    assert {k: result["tests"][2][k] for k in want} == want
