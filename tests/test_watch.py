"""The hybrid baseline's projected watch (mirl_learn.bridges.rl.watch): features, wrappers, trials."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import mirl_env  # noqa: F401  (registers the envs)
from mirl_env.constants import Action
from mirl_env.world import resolve_config, world_model
from mirl_learn.bridges.rl.watch import (
    WATCH_DEFAULTS,
    ModelPool,
    ProjectedWatch,
    WatchInput,
    check_watch,
    fit_pool,
    watch_learner,
    watch_size,
)
from mirl_learn.bridges.rl.wrappers import input_size, wrap_env, wrapper_record
from mirl_learn.cli import main
from mirl_learn.seeds import trial_seeds
from mirl_learn.subject.methods import get_method
from mirl_learn.subject.paths import shortest_path_policy, walk
from mirl_learn.subject.planning import PlanningPolicy
from mirl_learn.subject.policy import SubjectDriver, SubjectPolicy, SubjectSettings
from mirl_learn.subject.trial import run_trial

V2 = "mirl/Penetrate-Hallway-v2"


@pytest.fixture(scope="module")
def model() -> Any:
    return world_model(resolve_config(None, "hallway-v2"))


def _views(model: Any, seed: int, steps: int, actions: Any = None) -> list[Any]:
    """L's views of an episode of the v2 hallway in which L waits (or takes ``actions``)."""
    from mirl_env.world import PatrolWorld

    world = PatrolWorld(model, observability=1.0)
    world.reset(np.random.default_rng(seed))
    driver = SubjectDriver(model, SubjectPolicy(), rng=np.random.default_rng(0), settings=SubjectSettings())
    out = [driver.view(world)]
    for t in range(steps):
        a = int(Action.STOP) if actions is None else int(actions(out[-1]))
        world.step(None, a)
        if world.detected or world.at_goal:
            break
        out.append(driver.view(world))
        assert out[-1].t == t + 1
    return out


def test_features_count_detections_over_the_forecast_along_the_shortest_path(
    model: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    """risk[i, k] is the share of forecast particles in which some patroller detects L on the
    cell of the i-th pose of its shortest path at t + k, counted here pose by pose."""
    watch = ProjectedWatch(model, get_method("known-policy"), fit_at=3, horizon=5, depth=4, particles=40)
    forecasts: list[np.ndarray] = []
    original = type(watch.learner.tracker) if watch.learner.tracker is not None else None
    assert original is None
    from mirl_learn.learners.projection import Tracker

    real = Tracker.forecast

    def spy(self: Tracker, steps: int) -> np.ndarray:
        out = real(self, steps)
        forecasts.append(out)
        return out

    monkeypatch.setattr(Tracker, "forecast", spy)
    route = shortest_path_policy(model)
    views = _views(model, seed=4, steps=30, actions=lambda v: Action.STOP if v.t < 10 else route[v.pose])
    assert len(views) > 14
    feats = [watch.reset(views[0], np.random.default_rng(1))] + [watch.features(v) for v in views[1:]]
    assert all(f.shape == (watch_size(5, 4),) and f.dtype == np.float32 for f in feats)
    assert not any(f.any() for f in feats[:3])  # nothing before the fit
    assert all(f[0] == 1.0 for f in feats[3:])
    assert len(forecasts) == len(views) - 3
    detects = model.detects.tocsr()
    nonzero = 0
    for view, f, fc in zip(views[3:], feats[3:], forecasts, strict=True):
        poses = walk(model.subject, route, view.pose, set())[: watch.depth + 1]
        poses += [poses[-1]] * (watch.depth + 1 - len(poses))  # a walk stops at the goal; the path stays there
        risk = np.zeros((watch.depth + 1, watch.horizon))
        for i, q in enumerate(poses):
            cell = int(model.subject.pose_cell[q])
            for k in range(1, watch.horizon + 1):
                hits = [
                    any(p >= 0 and detects[p, cell] for p in fc[b, k]) for b in range(fc.shape[0])
                ]  # some patroller in particle b detects L there
                risk[i, k - 1] = np.mean(hits)
        assert np.allclose(f[1:], risk.ravel(), atol=1e-6)
        nonzero += int(risk.any())
    assert nonzero > 0  # the episode passes a patroller's watch at least once


def test_the_watch_follows_l_s_filter_step_by_step(model: Any) -> None:
    watch = ProjectedWatch(model, get_method("known-policy"), fit_at=0, horizon=2, depth=1, particles=8)
    views = _views(model, seed=0, steps=3)
    watch.reset(views[0], np.random.default_rng(0))
    with pytest.raises(RuntimeError, match="must follow every step"):
        watch.features(views[2])  # t = 1 skipped
    learner = get_method("known-policy")
    assert isinstance(learner, PlanningPolicy)
    learner.reset(views[0], rng=np.random.default_rng(0), settings=SubjectSettings(observe_steps=0, n_rollouts=4))
    tracker = learner.track(views[0])
    assert tracker.t == 0
    assert learner.track(views[1]).t == 1
    assert learner.track(views[2], refit=True).t == 2  # refit: a new filter from the sightings


def test_a_pool_hands_out_its_fits(model: Any) -> None:
    pool = fit_pool("hallway-v2", "maxent", [11, 12, 13], observability=0.14, steps=20)
    assert len(pool) == 3
    assert all(p.policies.shape == (2, model.patroller.n_poses) for p in pool)
    learner = ModelPool(pool)
    views = _views(model, seed=0, steps=1)
    got = set()
    for s in range(12):
        learner.reset(views[0], rng=np.random.default_rng(s), settings=SubjectSettings(observe_steps=0))
        got.add(id(learner.learn(model, None)))  # type: ignore[arg-type]
    assert got <= {id(p) for p in pool}
    assert len(got) > 1
    with pytest.raises(ValueError, match="at least one fitted model"):
        ModelPool([])


def test_watch_options_are_checked(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert check_watch({}) == WATCH_DEFAULTS
    assert check_watch({"learner": "maxent", "horizon": 3})["horizon"] == 3
    with pytest.raises(ValueError, match=r"unknown watch options \['horizn'\]"):
        check_watch({"horizn": 3})
    with pytest.raises(ValueError, match="watch horizon must be a whole number >= 1"):
        check_watch({"horizon": 0})
    with pytest.raises(ValueError, match="learns no model of the patrollers"):
        check_watch({"learner": "random"})
    with pytest.raises(ValueError, match="unknown method"):
        watch_learner("no-such-learner")
    record = wrapper_record(
        watch={"learner": "known-policy", **{k: WATCH_DEFAULTS[k] for k in ("fit_at", "horizon", "depth", "particles")}}
    )
    with pytest.raises(ValueError, match="needs its pool"):
        wrap_env(gym.make(V2, observability=1.0), record, training=True)
    assert input_size({"wrappers": record}, 25) == 25 + watch_size(8, 8)
    code = main(["train-rl", "--timesteps", "10", "--out", str(tmp_path / "x"), "--watch-horizon", "3"])
    assert code == 2
    assert "need --watch LEARNER" in capsys.readouterr().err


def test_the_wrapper_appends_the_watch_to_the_observation() -> None:
    env = gym.make(V2, observability=0.14)
    pool = fit_pool("hallway-v2", "maxent", [5], observability=0.14, steps=4)
    wrapped = WatchInput(env, ModelPool(pool), {"learner": "maxent", "fit_at": 4, "horizon": 3, "depth": 2})
    size = watch_size(3, 2)
    assert wrapped.observation_space.shape == (25 + size,)
    obs, _ = wrapped.reset(seed=3)
    assert obs.shape == (25 + size,)
    assert not obs[25:].any()
    bare = gym.make(V2, observability=0.14)
    bare_obs, _ = bare.reset(seed=3)
    assert np.array_equal(obs[:25], bare_obs)
    for t in range(1, 8):
        obs, _, terminated, truncated, _ = wrapped.step(int(Action.STOP))
        bare_obs, *_ = bare.step(int(Action.STOP))
        assert np.array_equal(obs[:25], bare_obs)  # the world is the env's
        assert obs[25] == (1.0 if t >= 4 else 0.0)
        assert wrapped.observation_space.contains(obs)
        assert not terminated
        assert not truncated


@pytest.mark.expensive
def test_a_hybrid_agent_trains_and_acts_in_a_trial_as_in_the_gym_env(tmp_path: Path) -> None:
    """train_rl with the watch: env.json records it and its pool; demonstrations must carry
    the same watch; the rl method in a trial feeds the model the vector the gym env does
    (same episode, same outcome), and reports its learner's model."""
    pytest.importorskip("stable_baselines3")
    from mirl_learn.bridges.rl import load_rl, make_eval_env, read_env_json, train_rl
    from mirl_learn.bridges.rl.demos import collect_demonstrations, save_demonstrations

    watch = {"learner": "maxent", "fit_at": 2, "horizon": 3, "depth": 8, "particles": 16}
    pool = fit_pool("hallway-v2", "maxent", [900, 901], observability=1.0, steps=2)
    demos = collect_demonstrations(
        "hallway-v2",
        "known-policy",
        [0, 1],
        observability=1.0,
        frames=2,
        stride=2,
        observe_steps=10,
        watch=watch | {"pool": {"size": 2, "first_seed": 900}},
        pool=pool,
    )
    assert demos["obs"].shape[1] == 2 * 25 + watch_size(3, 8)
    assert demos["obs"][:, 50].max() == 1.0  # the watch's flag after the fit
    path = save_demonstrations(demos, tmp_path / "demos.npz")
    kw: dict[str, Any] = {"progress": False, "stack": 2, "stack_stride": 2, "n_steps": 64, "batch_size": 64}
    with pytest.raises(ValueError, match="made with the projected watch"):
        train_rl(V2, "ppo", 64, 0, 1.0, tmp_path / "x", demonstrations=path, **kw)
    out = train_rl(
        V2,
        "ppo",
        128,
        0,
        1.0,
        tmp_path / "hyb",
        watch=watch,
        watch_pool=2,
        watch_pool_seed=900,
        demonstrations=path,
        bc_epochs=2,
        **kw,
    )
    meta = read_env_json(out)
    assert meta["wrappers"]["watch"] == watch | {"pool": {"size": 2, "first_seed": 900}}
    assert load_rl(out, gym.make(V2, observability=1.0)).observation_space.shape == (50 + watch_size(3, 8),)
    # a trial and the gym env: the same input at every step, so the same episode
    from mirl_learn.bridges.rl.policy import RLPolicy

    peak = 0.0
    for seed in (2, 3, 4, 5):
        inputs: list[np.ndarray] = []
        real_input = RLPolicy._input

        def spy(
            self: RLPolicy, view: Any, inputs: list[np.ndarray] = inputs, real_input: Any = real_input
        ) -> np.ndarray:
            vec = real_input(self, view)
            if not inputs or view.t != len(inputs) - 1:
                inputs.append(vec.copy())
            return vec

        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(RLPolicy, "_input", spy)
            result = run_trial("hallway-v2", "rl", method_options={"model": str(out)}, observability=1.0, seed=seed)
        episode_seed, subject_rng = trial_seeds(seed)
        env = make_eval_env(out)
        layer = env
        while not isinstance(layer, WatchInput):
            layer = layer.env  # type: ignore[assignment]
        layer.use_generator(subject_rng)
        agent = load_rl(out, env)
        obs, _ = env.reset(seed=episode_seed)
        seen = [obs]
        steps = 0
        while True:
            obs, _, terminated, truncated, info = env.step(int(agent.predict(obs, deterministic=True)[0]))
            steps += 1
            if terminated or truncated:
                break
            seen.append(obs)
        assert len(inputs) == len(seen)
        assert all(np.array_equal(a, b) for a, b in zip(inputs, seen, strict=True))
        peak = max(peak, *(float(v[50 + 1 :].max()) for v in seen))
        outcome = "detected" if info["detected"] else "goal" if info["at_goal"] else "timeout"
        assert (result.outcome, result.steps) == (outcome, steps)
        assert result.lba is not None  # maxent's model, fitted on the trial's own window
    assert peak > 0  # some risk on the way: the watch itself was compared, not only zeros
    # the same agent with another learner's watch: known-policy's (no model reported)
    told = run_trial(
        "hallway-v2",
        "rl",
        method_options={"model": str(out), "watch_learner": "known-policy"},
        observability=1.0,
        seed=2,
    )
    assert told.lba is None
    with pytest.raises(ValueError, match="unknown method"):
        get_method("rl", model=str(out), watch_learner="oracle")
    plain = train_rl(V2, "ppo", 64, 0, 1.0, tmp_path / "plain", progress=False, n_steps=64, batch_size=64)
    with pytest.raises(ValueError, match="trained without the projected watch"):
        run_trial(
            "hallway-v2", "rl", method_options={"model": str(plain), "watch_learner": "maxent"}, observability=1.0
        )


def test_a_curriculum_walk_follows_the_filter_but_forecasts_only_the_agent_s_first_input(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The walker's steps are the env's own (the filter follows each), but nobody reads their
    observations: one forecast per walked start, for the input the agent takes over with."""
    from mirl_learn.learners.projection import Tracker

    calls: list[int] = []
    real = Tracker.forecast

    def spy(self: Tracker, steps: int) -> np.ndarray:
        calls.append(self.t)
        return real(self, steps)

    monkeypatch.setattr(Tracker, "forecast", spy)
    tracked: list[int] = []
    real_track = PlanningPolicy.track

    def spy_track(self: PlanningPolicy, view: Any, *, refit: bool = False) -> Any:
        tracked.append(view.t)
        return real_track(self, view, refit=refit)

    monkeypatch.setattr(PlanningPolicy, "track", spy_track)
    pool = fit_pool("hallway-v2", "maxent", [5], observability=0.14, steps=4)
    record = wrapper_record(
        reward="benchmark",
        stack=2,
        curriculum="path",
        curriculum_options={"from_s": 0.0, "ramp": 0.0, "max_wait": 30},
        watch={"learner": "maxent", "fit_at": 4, "horizon": 3, "depth": 2, "particles": 8},
    )
    env = wrap_env(gym.make(V2, observability=0.14), record, training=True, pool=pool)
    walked_any = False
    for seed in range(6):
        calls.clear()
        tracked.clear()
        obs, info = env.reset(seed=seed)
        assert env.get_wrapper_attr("quiet_watch") is False
        t = env.unwrapped.world.t  # type: ignore[attr-defined]
        if info["walked"] and t >= 4:
            walked_any = True
            # the filter followed every step from the fit on (after any walk that was caught and redone)
            assert tracked[-(t - 3) :] == list(range(4, t + 1))
            assert calls == [t]  # and forecast once, now
            assert obs[50] == 1.0
        obs, *_ = env.step(int(Action.STOP))
        assert obs[50] == (1.0 if env.unwrapped.world.t >= 4 else 0.0)  # type: ignore[attr-defined]
    assert walked_any


def test_rl_demos_refuses_a_bad_watch_in_one_line(tmp_path: Path) -> None:
    import subprocess
    import sys

    for bad, message in (("nope", "unknown method 'nope'"), ("random", "learns no model of the patrollers")):
        argv = [
            sys.executable,
            "-m",
            "mirl_learn.cli",
            "rl",
            "demos",
            "--episodes",
            "1",
            "--watch",
            bad,
            "--out",
            str(tmp_path / "d.npz"),
        ]
        done = subprocess.run(argv, capture_output=True, text=True)
        assert done.returncode == 2
        assert done.stderr.startswith("mirl rl demos: error:")
        assert message in done.stderr
        assert "Traceback" not in done.stderr
    assert not (tmp_path / "d.npz").exists()
