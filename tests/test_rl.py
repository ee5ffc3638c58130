"""Tests of the RL baselines (mirl_learn.rl), the `rl` method in trials and `mirl train-rl`.

The tests that train agents (the ``trained`` fixture and a few more) are ``expensive``; those
that need stable-baselines3 skip without it (the optional ``rl`` extra)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import mirl_env  # noqa: F401  (registers the ids)
from mirl_env.maps import load_map
from mirl_learn.cli import main
from mirl_learn.errors import RLDependencyError, UsageError
from mirl_learn.methods import get_method
from mirl_learn.rl import ALGOS, evaluate_rl, load_rl, read_env_json, summarise, train_rl, trial_outcomes, wilson
from mirl_learn.seeds import trial_seeds
from mirl_learn.subject import SubjectView
from mirl_learn.trial import run_trial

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

    from mirl_learn.rl.artifacts import ENV_JSON_FORMAT, identity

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
    run_trial("hallway", policy, observability=OBS, observe_steps=5, seed=0)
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
    from mirl_learn.rl import GoalShaping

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
    end = 0.0 if terminated else env._potential()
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
    result = run_trial("hallway", "rl", method_options={"model": str(d)}, observability=OBS, seed=5)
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
    result = run_trial("hallway", method, observability=OBS, seed=1)
    assert len(calls) == result.steps
    assert [v.t for v in calls] == list(range(result.steps))  # it acts from t=0, without an observe phase
    assert all(v.observation.shape == (25,) and v.observation.dtype == np.float32 for v in calls)
    assert calls[0].observation[6] == 0.0
    assert method.report().learned is None


@pytest.mark.expensive
def test_rl_method_refuses_a_mismatched_model(trained: dict[str, Path]) -> None:
    opts = {"model": str(trained["ppo"])}
    with pytest.raises(ValueError, match=r"observability 0\.5"):
        run_trial("hallway", "rl", method_options=opts, observability=0.5)
    with pytest.raises(ValueError, match="this trial's world is map 'office'"):
        run_trial("office", "rl", method_options=opts, observability=OBS)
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
    assert meta["shaping"] == {"kind": "goal-distance potential", "scale": 0.5, "gamma": 0.99}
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
        (["--timesteps", "-5"], "expected a number >= 0"),
        (["--timesteps", "0"], "expected a number >= 1"),
        (["--observability", "2"], "observability must be in [0, 1]"),
        (["--algo-kwargs", "[1]"], "expected a JSON object"),
        (["--shaping", "-1"], "expected a finite number >= 0"),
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
    rows = trial_outcomes("hallway", "random", [3, 0, 1], observability=OBS, observe_steps=20, workers=1)
    assert [r["seed"] for r in rows] == [3, 0, 1]
    assert all(r["model"] is None and r["error"] == "" and r["lba_patroller_0"] == "" for r in rows)
    for r in rows:
        t = run_trial("hallway", "random", observability=OBS, observe_steps=20, seed=r["seed"])
        assert (r["outcome"], r["steps"], r["go_time"]) == (t.outcome, t.steps, t.go_time)
    assert summarise(rows)["n"] == 3
    with pytest.raises(RuntimeError, match=r"failed; the first: .*no-such-config"):
        trial_outcomes("no-such-config", "random", [0], observability=OBS, observe_steps=20)
