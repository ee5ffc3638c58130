"""What L observed turned into learning data (mirl_learn.learners.observations), checked against the world's truth."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

import mirl_env
from mirl_env.constants import Action
from mirl_env.interaction import macro_length
from mirl_env.logs import LogError, read_episode_log
from mirl_env.rollout import run_episode
from mirl_env.world import PatrolWorld, WorldModel
from mirl_learn.learners.observations import Observations, concatenate, from_log, from_sightings

FORWARD, STOP = int(Action.FORWARD), int(Action.STOP)


def hallway(f: float | None) -> WorldModel:
    return mirl_env.world_model(mirl_env.load_config("hallway-v0").with_overrides(observability=f))


@dataclass
class Watch:
    """A watching window of the real world with its ground truth."""

    model: WorldModel
    f: float | None
    sightings: np.ndarray  # (N, T+1), -1 unseen
    executed: np.ndarray  # (N, T)
    seen: np.ndarray  # (N, T+1) bool
    starts: list[tuple[int, tuple[int, int], tuple[str, str]]]  # world interactions (t, agents, profile)
    macro: np.ndarray  # (N, T) int: macro step the patroller executed at t, -1 if none

    @property
    def obs(self) -> Observations:
        return from_sightings(self.model, self.sightings, self.model.visible(self.f))


def watch(f: float | None, steps: int, seed: int) -> Watch:
    model = hallway(f)
    world = PatrolWorld(model, observability=f)
    world.reset(np.random.default_rng(seed))
    N = world.n
    sightings = np.full((N, steps + 1), -1, dtype=np.int64)
    seen = np.zeros((N, steps + 1), dtype=bool)
    executed = np.zeros((N, steps), dtype=np.int64)
    macro = np.full((N, steps), -1, dtype=np.int64)
    starts = []
    for t in range(steps + 1):
        for n in range(N):
            seen[n, t] = world.seen_now[n]
            sightings[n, t] = world.patrollers[n] if world.seen_now[n] else -1
        if t == steps:
            break
        result = world.step(None, int(Action.STOP))
        executed[:, t] = result.executed
        for inter in result.interactions:
            macro[list(inter.agents), t] = inter.step
            if inter.step == 0:
                starts.append((t, tuple(inter.agents), tuple(inter.profile)))
    return Watch(model, f, sightings, executed, seen, starts, macro)


def test_pairs_are_the_executed_actions_between_consecutive_sightings() -> None:
    w = watch(0.5, 400, seed=1)
    obs = w.obs
    assert obs.n_patrollers == 2
    assert obs.n_steps == 400
    nxt = w.model.patroller.next_pose
    for n in range(2):
        pairs, times = obs.pairs[n], obs.pair_times[n]
        assert len(pairs) == len(times) == len(obs.in_interaction[n]) > 50
        assert (np.diff(times) > 0).all()
        # no pair spans an unseen step
        assert (w.sightings[n, times] >= 0).all()
        assert (w.sightings[n, times + 1] >= 0).all()
        assert (pairs[:, 0] == w.sightings[n, times]).all()
        # the action is the one the world executed
        assert (pairs[:, 1] == w.executed[n, times]).all()
        assert (nxt[pairs[:, 0], pairs[:, 1]] == w.sightings[n, times + 1]).all()
        # every unambiguous move L saw from start to end is a pair
        both = (w.sightings[n, :-1] >= 0) & (w.sightings[n, 1:] >= 0)
        start = np.maximum(w.sightings[n, :-1], 0)
        blocked = nxt[start, FORWARD] == start  # FORWARD into a wall leaves the pose as STOP does
        ambiguous = blocked & np.isin(w.executed[n], [FORWARD, STOP])
        assert set(times.tolist()) == set(np.flatnonzero(both & ~ambiguous).tolist())


def test_ambiguous_moves_are_left_out() -> None:
    w = watch(1.0, 400, seed=2)
    obs = w.obs
    nxt = w.model.patroller.next_pose
    found = 0
    for n in range(2):
        pose = w.sightings[n, :-1]
        blocked = nxt[pose, FORWARD] == pose
        ambiguous = np.flatnonzero(blocked & np.isin(w.executed[n], [FORWARD, STOP]))
        found += len(ambiguous)
        assert not np.isin(ambiguous, obs.pair_times[n]).any()
        # an explicit turn at a wall is still kept
        turns = np.flatnonzero(blocked & ~np.isin(w.executed[n], [FORWARD, STOP]))
        assert np.isin(turns, obs.pair_times[n]).all()
    assert found > 0  # the window did contain such moves


def test_hand_made_sightings() -> None:
    model = hallway(1.0)
    pat = model.patroller
    a = pat.pose(0, 1, 0)  # top-left corner facing north: FORWARD is into the wall
    b = pat.pose(0, 1, 1)  # turned right, facing east
    c = pat.pose(0, 2, 1)
    d = pat.pose(5, 1, 0)
    sightings = np.array(
        [
            [a, a, b, c, -1, c, pat.pose(3, 1, 2)],  # blocked/stop, turn, forward, unseen, jump (unexplained)
            [d, -1, -1, -1, -1, -1, -1],
        ]
    )
    obs = from_sightings(model, sightings, model.visible(1.0))
    assert obs.pairs[0].tolist() == [[a, int(Action.TURN_RIGHT)], [b, FORWARD]]
    assert obs.pair_times[0].tolist() == [1, 2]
    assert obs.pairs[1].shape == (0, 2)
    assert obs.first_seen(0) == (a, 0)
    assert obs.last_seen(0) == (pat.pose(3, 1, 2), 6)
    assert obs.first_seen(1) == obs.last_seen(1) == (d, 0)
    counts = obs.visit_counts(0)
    assert counts[a] == 2
    assert counts[c] == 2
    assert counts.sum() == 6
    assert obs.observed_states.all()


@pytest.mark.parametrize(("f", "seed"), [(1.0, 0), (1.0, 1), (0.5, 3), (0.5, 7)])
def test_observed_interactions_are_the_worlds_seen_ones(f: float, seed: int) -> None:
    w = watch(f, 400, seed)
    obs = w.obs
    # the world's interactions that L saw start: both patrollers in view as they trigger
    # it and on the next step (at f = 1 that is every interaction)
    expected = [(t, agents, prof) for t, agents, prof in w.starts if w.seen[list(agents), t : t + 2].all()]
    got = [(i.t, i.agents, i.profile) for i in obs.interactions]
    if f == 1.0:
        assert len(expected) == len(w.starts)
    assert expected, "the window should contain seen interactions"
    assert got == expected
    for i in obs.interactions:
        assert i.profile == ("stop", "sidestep")  # the config's equilibrium, first patroller first


def test_in_interaction_marks_the_macro_steps() -> None:
    # full view: every interaction is seen, so exactly the moves of the world's macros are marked
    # (seed 1 has no interaction right after a cooldown; those are checked by the test above)
    w = watch(1.0, 400, seed=1)
    obs = w.obs
    length = macro_length(("stop", "sidestep"))
    assert len(obs.interactions) >= 3
    for n in range(2):
        times, marked = obs.pair_times[n], obs.in_interaction[n]
        windows = [range(i.t, i.t + length) for i in obs.interactions if n in i.agents]
        assert marked.tolist() == [any(t in r for r in windows) for t in times]
        assert marked.tolist() == (w.macro[n, times] >= 0).tolist()
        assert marked.sum() >= 3
        # policy pairs without interactions drop exactly the marked ones
        kept = obs.policy_pairs(n, without_interactions=True)
        assert np.array_equal(kept, obs.pairs[n][~marked])
        assert np.array_equal(obs.policy_pairs(n, without_interactions=False), obs.pairs[n])


def _same(a: Observations, b: Observations) -> None:
    assert np.array_equal(a.sightings, b.sightings)
    assert np.array_equal(a.observed_states, b.observed_states)
    assert a.interactions == b.interactions
    for n in range(a.n_patrollers):
        assert np.array_equal(a.pairs[n], b.pairs[n])
        assert np.array_equal(a.pair_times[n], b.pair_times[n])
        assert np.array_equal(a.in_interaction[n], b.in_interaction[n])


@pytest.mark.parametrize("f", [0.5, 1.0])
def test_from_log_equals_from_sightings(tmp_path: Path, f: float) -> None:
    model = hallway(f)
    seed, steps = 4, 150
    summary = run_episode(model, seed=seed, max_steps=steps, log_path=tmp_path / "ep.jsonl")
    assert summary.steps == steps
    assert summary.outcome == "timeout"
    log = read_episode_log(tmp_path / "ep.jsonl")
    w = watch(f, steps, seed)  # the same episode: run_episode draws from default_rng(seed) too
    assert np.array_equal(log.truth_executed, w.executed)
    _same(from_log(model, log), w.obs)
    # only the first k steps
    k = 60
    part = from_log(model, log, steps=k)
    assert part.n_steps == k
    _same(part, from_sightings(model, w.sightings[:, : k + 1], model.visible(f)))


def test_concatenate_keeps_pairs_and_never_pairs_across_the_seam() -> None:
    a, b = watch(1.0, 120, seed=0), watch(1.0, 90, seed=1)
    oa, ob = a.obs, b.obs
    cat = concatenate([oa, ob])
    assert cat.n_patrollers == 2
    assert cat.sightings.shape == (2, 121 + 1 + 91)
    assert (cat.sightings[:, 121] == -1).all()  # the unseen step between the windows
    offset = 122
    for n in range(2):
        assert np.array_equal(cat.pairs[n], np.concatenate([oa.pairs[n], ob.pairs[n]]))
        assert np.array_equal(cat.pair_times[n], np.concatenate([oa.pair_times[n], ob.pair_times[n] + offset]))
        assert np.array_equal(cat.in_interaction[n], np.concatenate([oa.in_interaction[n], ob.in_interaction[n]]))
        t = cat.pair_times[n]
        assert (cat.sightings[n, t] == cat.pairs[n][:, 0]).all()
        assert (cat.sightings[n, t + 1] >= 0).all()
        assert not np.isin(t, [120, 121]).any()  # nothing from the last pose of a to the first of b
        # the concatenated record read afresh gives the same pairs: none crosses the seam
        again = from_sightings(a.model, cat.sightings, a.model.visible(1.0))
        assert np.array_equal(again.pairs[n], cat.pairs[n])
        assert np.array_equal(cat.visit_counts(n), oa.visit_counts(n) + ob.visit_counts(n))
    assert [i.t for i in cat.interactions] == [i.t for i in oa.interactions] + [i.t + offset for i in ob.interactions]
    assert cat.first_seen(0) == oa.first_seen(0)
    assert concatenate([oa]) is oa
    with pytest.raises(ValueError, match="no observations"):
        concatenate([])


def test_bad_sightings_raise_value_error() -> None:
    model = hallway(1.0)
    vis = model.visible(1.0)
    P = model.patroller.n_poses
    with pytest.raises(ValueError, match="shape"):
        from_sightings(model, np.zeros((3, 5), dtype=int), vis)
    with pytest.raises(ValueError, match="poses"):
        from_sightings(model, np.full((2, 5), P), vis)
    with pytest.raises(ValueError, match="poses"):
        from_sightings(model, np.full((2, 5), -2), vis)
    with pytest.raises(ValueError, match="visible"):
        from_sightings(model, np.zeros((2, 5), dtype=int), vis[:-1])


# --- bad logs ---------------------------------------------------------------------------------------------


def test_log_of_another_map_names_both_hashes(tmp_path: Path) -> None:
    office = mirl_env.world_model(mirl_env.load_config("office-v0"))
    hall = hallway(None)
    assert office.grid_map.hash != hall.grid_map.hash
    path = tmp_path / "office.jsonl"
    run_episode(office, seed=0, max_steps=5, log_path=path)
    log = read_episode_log(path)
    with pytest.raises(LogError) as info:
        from_log(hall, log)
    message = str(info.value)
    assert office.grid_map.hash in message
    assert hall.grid_map.hash in message
    assert str(path) in message


def _hallway_log(tmp_path: Path, steps: int = 10) -> Path:
    path = tmp_path / "ep.jsonl"
    run_episode(hallway(1.0), seed=0, max_steps=steps, log_path=path)
    return path


def test_corrupt_line_names_the_line(tmp_path: Path) -> None:
    path = _hallway_log(tmp_path)
    lines = path.read_text().splitlines(keepends=True)
    lines[4] = '{"type": "step", "t": 3, oops\n'
    path.write_text("".join(lines))
    with pytest.raises(LogError) as info:
        read_episode_log(path)
    assert info.value.line == 5
    assert "line 5" in str(info.value)


def test_out_of_order_step_names_the_line(tmp_path: Path) -> None:
    path = _hallway_log(tmp_path)
    lines = path.read_text().splitlines(keepends=True)
    record = json.loads(lines[6])
    record["t"] = 99
    lines[6] = json.dumps(record) + "\n"
    path.write_text("".join(lines))
    with pytest.raises(LogError) as info:
        read_episode_log(path)
    assert info.value.line == 7


def test_sighting_off_the_patrol_names_the_line(tmp_path: Path) -> None:
    path = _hallway_log(tmp_path)
    lines = path.read_text().splitlines(keepends=True)
    record = json.loads(lines[3])  # step t = 2
    record["seen"]["patroller_0"] = [0, 0, 0]  # a wall square: a valid pose record, not a patroller pose
    lines[3] = json.dumps(record) + "\n"
    path.write_text("".join(lines))
    log = read_episode_log(path)
    with pytest.raises(LogError) as info:
        from_log(hallway(1.0), log)
    assert info.value.line == 4
    assert "t=2" in str(info.value)
