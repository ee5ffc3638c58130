"""The reacting subject: its particle filter, its route scores and its per-step decision,
each against a brute-force reading of the same rules on a tiny map."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from mirl_env.constants import Action
from mirl_env.world import PatrolWorld, WorldModel, resolve_config, world_model
from mirl_learn.errors import UsageError
from mirl_learn.learners.projection import Tracker
from mirl_learn.subject.paths import goal_distance
from mirl_learn.subject.planner import caught_on, dense_detects
from mirl_learn.subject.policy import SubjectDriver, SubjectSettings
from mirl_learn.subject.react import RouteBook, decide, go_threshold
from mirl_learn.subject.routes import Exposure
from mirl_learn.subject.trial import run_trial

# A corridor of six cells with G at its east end; S two cells below its fourth cell, behind
# a room cell: from S, L goes north twice, turns east and walks three cells to G.
TINY_MAP = """\
########
#.....G#
###r####
###S####
########
"""
TINY_CONFIG = """\
name: tiny-react
map: tiny.txt
max_steps: 30
patrollers:
  success: 0.9
  failure: stall
  cells: ".G"
  features: [moved]
  agents:
    patroller_0:
      weights: {moved: 1.0}
interaction:
  enabled: false
subject:
  start_heading: N
"""


@pytest.fixture
def tiny(tmp_path: Path) -> WorldModel:
    (tmp_path / "tiny.txt").write_text(TINY_MAP, encoding="utf-8")
    (tmp_path / "tiny.yaml").write_text(TINY_CONFIG, encoding="utf-8")
    return world_model(resolve_config(None, tmp_path / "tiny.yaml"))


def _cells_of(model: WorldModel, poses: list[int]) -> list[int]:
    return [int(model.subject.pose_cell[p]) for p in poses]


def _brute_p(model: WorldModel, forecast: np.ndarray, t: int, cells: list[int]) -> float:
    """P(no detection) of L on subject cells ``cells[k - 1]`` at forecast index k = 1.., and 0
    if the walk does not end within the forecast or the episode: loop by loop."""
    B, T1, N = forecast.shape
    if len(cells) >= T1 or t + len(cells) > model.config.max_steps:
        return 0.0
    D = model.detects.toarray()
    free = 0
    for b in range(B):
        seen = False
        for k, c in enumerate(cells, start=1):
            for n in range(N):
                p = forecast[b, k, n]
                if p >= 0 and D[p, c]:
                    seen = True
        free += not seen
    return free / B


def _brute_options(model: WorldModel, forecast: np.ndarray, pose: int, t: int, window: int) -> dict[str, float]:
    """The best P(success) of each option kind, by explicit enumeration of L's timed cells."""
    book = RouteBook(model)
    here = int(model.subject.pose_cell[pose])
    out: dict[str, float] = {}
    waits = [0] if book.at_start(pose) else list(range(window + 1))
    for g in book.goals:
        route = _cells_of(model, book.route(g, pose)[1:])
        for tau in waits:
            kind = "go" if tau == 0 else "wait"
            p = _brute_p(model, forecast, t, [here] * tau + route)
            out[kind] = max(out.get(kind, -1.0), p)
    if not book.at_start(pose):
        back = book.route(-1, pose)
        for g in book.goals:
            again = _cells_of(model, book.route(g, back[-1])[1:])
            for tau in waits:
                cells = _cells_of(model, back[1:]) + [book.start_cell] * tau + again
                out["back"] = max(out.get("back", -1.0), _brute_p(model, forecast, t, cells))
    return out


def _random_forecast(model: WorldModel, rng: np.random.Generator, B: int, H: int, N: int = 1) -> np.ndarray:
    """Patroller poses drawn at random, with some inactive (-1) entries."""
    poses = model.patrol_start_poses[rng.integers(0, len(model.patrol_start_poses), size=(B, H + 1, N))]
    poses[rng.random(poses.shape) < 0.05] = -1
    return poses


def test_routes_are_shortest_walks_to_their_targets(tiny: WorldModel) -> None:
    book = RouteBook(tiny)
    for target, goals in [(g, frozenset({g})) for g in book.goals] + [(-1, frozenset({book.start_cell}))]:
        dist = goal_distance(tiny, goals)
        for pose in range(tiny.subject.n_poses):
            route = book.route(target, pose)
            assert len(route) - 1 == dist[pose]
            for a, b in itertools.pairwise(route):
                assert b in tiny.subject.next_pose[a]
            assert tiny.subject.pose_cell[route[-1]] in goals
            first = book.action(target, pose)
            assert (first == int(Action.STOP)) == (len(route) == 1)
            if len(route) > 1:
                assert tiny.subject.next_pose[pose, first] == route[1]


def test_caught_on_matches_a_loop_over_rollouts(tiny: WorldModel) -> None:
    rng = np.random.default_rng(5)
    D = dense_detects(tiny)
    for trial in range(20):
        forecast = _random_forecast(tiny, rng, B=12, H=int(rng.integers(4, 14)), N=2)
        cells = rng.integers(0, tiny.subject.n_cells, size=int(rng.integers(1, 5)))
        waits = np.arange(int(rng.integers(1, 5)))
        offset = int(rng.integers(0, 3))
        wait_cell = None if trial % 3 == 0 else int(rng.integers(0, tiny.subject.n_cells))
        caught, valid = caught_on(D, forecast, cells, waits=waits, offset=offset, wait_cell=wait_cell)
        for w, tau in enumerate(waits):
            timed = [wait_cell] * tau + list(cells)
            assert valid[w] == (offset + len(timed) < forecast.shape[1])
            for b in range(forecast.shape[0]):
                seen = False
                for k, c in enumerate(timed, start=1):
                    i = offset + k
                    if c is None or i >= forecast.shape[1]:
                        continue
                    seen |= any(p >= 0 and D[p, c] for p in forecast[b, i])
                assert caught[b, w] == seen, (trial, b, tau)


def test_long_routes_and_scattered_waits_match_the_loop(tiny: WorldModel) -> None:
    """Routes past one 64-bit word of steps, waits in any order, horizons that cut routes
    short: one :class:`Exposure` scores them all as the loop over rollouts does."""
    rng = np.random.default_rng(11)
    D = dense_detects(tiny)
    outcomes = set()
    for trial in range(12):
        forecast = _random_forecast(tiny, rng, B=6, H=int(rng.integers(60, 200)), N=2)
        forecast[rng.random(forecast.shape) < 0.985] = -1  # sparse sightings: not every route is seen
        seen = Exposure(D, forecast)
        for _ in range(3):
            cells = rng.integers(0, tiny.subject.n_cells, size=int(rng.integers(50, 150)))
            waits = rng.choice(60, size=int(rng.integers(1, 6)), replace=False)
            offset = int(rng.integers(0, 30))
            wait_cell = None if trial % 4 == 0 else int(rng.integers(0, tiny.subject.n_cells))
            caught, valid = seen.caught_on(cells, waits=waits, offset=offset, wait_cell=wait_cell)
            same = caught_on(D, forecast, cells, waits=waits, offset=offset, wait_cell=wait_cell)
            assert (same[0] == caught).all()
            assert (same[1] == valid).all()
            for w, tau in enumerate(waits):
                timed = [wait_cell] * int(tau) + list(cells)
                assert valid[w] == (offset + len(timed) < forecast.shape[1])
                for b in range(forecast.shape[0]):
                    seen_b = any(
                        any(p >= 0 and D[p, c] for p in forecast[b, offset + k])
                        for k, c in enumerate(timed, start=1)
                        if c is not None and offset + k < forecast.shape[1]
                    )
                    assert caught[b, w] == seen_b, (trial, b, int(tau))
                    outcomes.add(seen_b)
    assert outcomes == {False, True}


@pytest.mark.parametrize("on_start", [True, False])
def test_each_step_s_decision_matches_brute_force(tiny: WorldModel, on_start: bool) -> None:
    """At random poses and times, against random forecasts: the best option of each kind
    scores as enumerated, and the action is the rule's (go rule on S, best option off it)."""
    rng = np.random.default_rng(11)
    book = RouteBook(tiny)
    poses = [p for p in range(tiny.subject.n_poses) if book.at_start(p) == on_start]
    poses = [p for p in poses if tiny.subject.pose_cell[p] not in tiny.goal_cells]
    window, threshold, deadline = 4, 0.6, 6
    checked = 0
    for _ in range(60):
        pose = int(rng.choice(poses))
        t = int(rng.integers(0, 26))
        H = book.horizon(pose, window)
        forecast = _random_forecast(tiny, rng, B=16, H=H)
        # sparser patrollers: some forecasts admit safe routes
        forecast[rng.random(forecast.shape) < 0.6] = -1
        d = decide(tiny, forecast, pose=pose, t=t, routes=book, window=window, threshold=threshold, deadline=deadline)
        expected = _brute_options(tiny, forecast, pose, t, window)
        assert {k: o.p_success for k, o in d.best.items()} == pytest.approx(expected, abs=1e-12)
        go = d.best["go"]
        if on_start:
            steps = len(book.route(go.goal, pose)) - 1
            th = go_threshold(threshold, deadline, tiny.config.max_steps - t - steps)
            assert d.threshold == pytest.approx(th)
            leaves = go.p_success > 0 and go.p_success >= th
            assert d.action == (book.action(go.goal, pose) if leaves else int(Action.STOP))
        else:
            best_kind = max(
                ("go", "wait", "back"), key=lambda k: (expected.get(k, -1.0), -("go", "wait", "back").index(k))
            )
            assert d.chosen is not None
            assert d.chosen.kind == best_kind
            assert (
                d.action
                == {"go": book.action(go.goal, pose), "wait": int(Action.STOP), "back": book.action(-1, pose)}[
                    best_kind
                ]
            )
        checked += 1
    assert checked == 60


def test_a_patroller_ahead_turns_l_back(tiny: WorldModel) -> None:
    """L in the corridor, a patroller certain to watch the corridor (from its east end,
    facing west) for the next steps and gone later: going on is caught, waiting in the
    corridor is too; going back to S, waiting there and going again is not."""
    book = RouteBook(tiny)
    pose = tiny.subject.pose(1, 3, 2)  # on the corridor at S's column, facing south (back to S)
    H = book.horizon(pose, 6)
    west = tiny.patroller.pose(1, 5, 3)  # at the corridor's east end, facing west: sees L
    forecast = np.full((4, H + 1, 1), -1)
    forecast[:, : H // 2 + 1, 0] = west
    d = decide(tiny, forecast, pose=pose, t=0, routes=book, window=6, threshold=0.8, deadline=0)
    assert d.best["go"].p_success == 0.0
    assert d.best["wait"].p_success == 0.0
    assert d.best["back"].p_success == 1.0
    assert d.best["back"].wait > 0  # it waits at S until the patroller has gone
    assert d.chosen is not None
    assert d.chosen.kind == "back"
    assert d.action == book.action(-1, pose)


def test_the_go_threshold_falls_to_zero_at_the_deadline() -> None:
    assert go_threshold(0.8, 0, -5) == 0.8
    assert go_threshold(0.8, 10, 50) == 0.8
    assert go_threshold(0.8, 10, 5) == pytest.approx(0.4)
    assert go_threshold(0.8, 10, 0) == 0.0
    assert go_threshold(0.8, 10, -3) == 0.0


def test_the_tracker_places_sightings_and_drops_what_l_would_have_seen(tiny: WorldModel) -> None:
    rng = np.random.default_rng(0)
    tracker = Tracker(tiny, tiny.true_policy, n_particles=50, rng=rng, starts=[None], t0=0)
    tracker.step()
    watched = np.zeros(tiny.patroller.n_cells, dtype=bool)
    east = tiny.patroller.cell_index[1, 5]
    watched[east] = True
    before = tracker.poses.copy()
    on_east = tiny.patroller.pose_cell[before[:, 0]] == east
    assert on_east.any()
    assert not on_east.all()
    moved = tracker.observe(watched)
    assert moved is not None
    dst, src = moved
    assert set(dst) == set(np.flatnonzero(on_east))
    np.testing.assert_array_equal(tracker.poses[dst], before[src])
    assert not (tiny.patroller.pose_cell[tracker.poses[:, 0]] == east).any()
    # a sighting places the patroller in every particle (even on a watched cell)
    seen = tiny.patroller.pose(1, 5, 3)
    tracker.step()
    assert tracker.observe(watched, [seen]) is None
    assert (tracker.poses[:, 0] == seen).all()
    # forecasting does not move the tracker
    now = tracker.poses.copy()
    fc = tracker.forecast(7)
    assert fc.shape == (50, 8, 1)
    np.testing.assert_array_equal(fc[:, 0], now)
    np.testing.assert_array_equal(tracker.poses, now)
    assert tracker.t == 2
    # nowhere left to be: no consistent particle, all kept and flagged
    everywhere = np.ones(tiny.patroller.n_cells, dtype=bool)
    tracker.step()
    assert tracker.observe(everywhere) is None
    assert not tracker.consistent


def test_the_react_planner_must_act_at_every_step() -> None:
    from mirl_learn.subject.methods import get_method

    cfg = resolve_config(None, "hallway-v1", observability=1.0)
    model = world_model(cfg)
    policy = get_method("known-policy")
    driver = SubjectDriver(model, policy, rng=np.random.default_rng(0), settings=SubjectSettings(observe_steps=3))
    world = PatrolWorld(model, observability=1.0)
    world.reset(np.random.default_rng(1))
    for _ in range(5):
        world.step(None, driver(world))
    world.step(None, int(Action.STOP))  # a step the policy did not see
    with pytest.raises(RuntimeError, match="every step"):
        driver(world)


def test_settings_check_the_react_fields() -> None:
    assert SubjectSettings().planner == "react"
    with pytest.raises(UsageError, match="threshold"):
        SubjectSettings(threshold=1.5)
    with pytest.raises(UsageError, match="threshold"):
        SubjectSettings(threshold=True)
    with pytest.raises(UsageError, match="deadline"):
        SubjectSettings(deadline=-1)
    with pytest.raises(UsageError, match="react"):
        SubjectSettings(planner="astar")


def test_a_reacting_trial_beats_the_committed_route_on_a_known_episode() -> None:
    """Hallway v1, everything visible: on the first seeds the reacting known-policy subject
    reaches the goal at least as often as the route planner, and in every trial it only
    leaves S at or after its first decision."""
    react = [run_trial("hallway-v1", "known-policy", observability=1.0, observe_steps=100, seed=s) for s in range(6)]
    routes = [
        run_trial(
            "hallway-v1",
            "known-policy",
            observability=1.0,
            observe_steps=100,
            seed=s,
            agent_options={"planner": "routes"},
        )
        for s in range(6)
    ]
    assert sum(r.success for r in react) >= sum(r.success for r in routes)
    assert all(r.go_time is None or r.go_time >= 100 for r in react)
    assert all(r.plan_value is None or -1.0 <= r.plan_value <= 1.0 for r in react)


def test_the_reacting_subject_draws_its_forecast_and_route() -> None:
    """After its first decision the overlay holds the watch its forecast predicts for the
    frame's time (a probability per cell) and, once it goes, the route it chose."""
    from mirl_learn.subject.methods import get_method

    model = world_model(resolve_config(None, "hallway-v2", observability=1.0))
    policy = get_method("known-policy")
    driver = SubjectDriver(model, policy, rng=np.random.default_rng(0), settings=SubjectSettings(observe_steps=5))
    world = PatrolWorld(model, observability=1.0)
    world.reset(np.random.default_rng(2))
    assert driver.overlay(world) == {}
    planned = False
    for _ in range(120):
        action = driver(world)
        world.step(None, action)
        if world.detected or world.at_goal:
            break
        out = driver.overlay(world)
        if world.t > 6:
            grid = out["occupancy"]
            assert grid.shape == model.grid_map.chars.shape
            assert 0.0 <= grid.min() <= grid.max() <= 1.0
        if "plan" in out:
            planned = True
            assert all(model.subject.cell_index[r, c] >= 0 for r, c in out["plan"])
    assert planned
