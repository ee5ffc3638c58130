"""The v2 worlds' moving view (``sensing.moving_view``): L sees from the cell it stands on.

The sight table against the one sight rule, the rule itself (the vantage view on S's cell,
line of sight from L's cell elsewhere, every cell at observability 1) in the model and in the
scalar world along scripted walks, that the flag off keeps the vantage view, the config
field, the renderers, and the v2 ids in Gymnasium and PettingZoo.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import gymnasium
import numpy as np
import numpy.typing as npt
import pettingzoo
import pytest
from pettingzoo.test import api_test, parallel_api_test

import mirl_env
from mirl_env import ConfigError, PatrolWorld, load_config, world_model
from mirl_env.constants import WALL, Action
from mirl_env.envs import PatrolParallelEnv, PenetrateEnv, PenetrateVectorEnv
from mirl_env.render import render_ansi, render_rgb
from mirl_env.sensing import line_of_sight, sight_table
from mirl_env.world import WorldModel, resolve_config
from mirl_learn.subject.paths import shortest_path_policy

# configs/maps/hallway.txt: L starts at S = (8, 7) in the side room, facing west; row 8 runs
# west through the room to the corridor, column 1, which runs from (0, 1) to (16, 1)
S = (8, 7)
CORRIDOR_SOUTH = (15, 1)
CORRIDOR_NORTH = (2, 1)


# --- helpers ----------------------------------------------------------------------------------------------


def toward(model: WorldModel, target: tuple[int, int]) -> npt.NDArray[np.int64]:
    """``a[s]``: an action of subject pose ``s`` on a shortest noiseless path to cell ``target``."""
    return shortest_path_policy(model, frozenset({int(model.subject.cell_index[target])}))


def walk(world: PatrolWorld, targets: list[tuple[int, int]], seed: int) -> list[tuple[int, list[int], list[bool]]]:
    """Reset ``world`` and walk L through ``targets`` in turn (L's actions always happen, the
    patrollers' noise from ``default_rng(seed)``); then wait one step. Returns, at the reset and
    after every step, (L's pose, the patrollers' poses, seen_now)."""
    model = world.model
    rng = np.random.default_rng(seed)
    world.reset(np.random.default_rng(seed))
    out = [(world.subject, list(world.patrollers), list(world.seen_now))]
    for target in targets:
        policy = toward(model, target)
        cell = model.subject.cell_index[target]
        for _ in range(100):
            if model.subject.pose_cell[world.subject] == cell:
                break
            u = [*rng.random(world.n).tolist(), 0.0]  # 0.0: L's intended action happens
            world.step(None, int(policy[world.subject]), uniforms=u)
            out.append((world.subject, list(world.patrollers), list(world.seen_now)))
        else:
            raise AssertionError(f"L did not reach {target}")
    world.step(None, int(Action.STOP), uniforms=[*rng.random(world.n).tolist(), 0.0])
    out.append((world.subject, list(world.patrollers), list(world.seen_now)))
    return out


def expected_seen(model: WorldModel, observability: float | None, subject: int, patrollers: list[int]) -> list[bool]:
    """The moving view written out from its definition: the vantage set on S's cell, every
    cell at observability 1, else the sight table's row of L's cell."""
    cs = int(model.subject.pose_cell[subject])
    cells = model.patroller.pose_cell[patrollers]
    if cs == model.subject.cell_index[S] or observability == 1.0:
        vantage = model.visible_patroller_cells(observability)
        return [bool(vantage[c]) for c in cells]
    row = model.sight.toarray()[cs]
    return [bool(row[c]) for c in cells]


def hallway_v2() -> WorldModel:
    return world_model(load_config("hallway-v2"))


OUT_AND_BACK = [CORRIDOR_SOUTH, CORRIDOR_NORTH, S]  # from S into the corridor, along it, back to S


# --- the sight table --------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["hallway-v2", "office-v2"])
def test_sight_table_is_line_of_sight_pair_by_pair(name: str) -> None:
    model = world_model(load_config(name))
    assert "sight" in model.__dict__  # compiled with a moving-view model
    sight = model.sight
    Cs, C = model.subject.n_cells, model.patroller.n_cells
    assert sight.shape == (Cs, C)
    assert sight.dtype == np.bool_
    dense = sight.toarray()
    wall = model.grid_map.chars == WALL
    cs, c = np.divmod(np.arange(Cs * C), C)
    a, b = model.subject.cells[cs], model.patroller.cells[c]
    truth = line_of_sight(wall, a, b).reshape(Cs, C)
    same = (a == b).all(axis=1).reshape(Cs, C)
    assert np.array_equal(dense, truth | same)
    assert np.array_equal(dense[same], np.ones(int(same.sum()), dtype=bool))  # a cell sees itself
    # one pair at a time too (no chunk shares its sampling with another pair)
    rng = np.random.default_rng(0)
    for k in rng.choice(Cs * C, size=400, replace=False):
        one = bool(line_of_sight(wall, a[k : k + 1], b[k : k + 1])[0]) or bool(same.flat[k])
        assert dense.flat[k] == one, (tuple(a[k]), tuple(b[k]))
    assert 0.01 < dense.mean() < 0.9  # walls block some pairs, not all
    # the row of S is the vantage view of line of sight (observability None)
    start = model.subject.cell_index[model.grid_map.start]
    assert np.array_equal(dense[start], model.visible_patroller_cells(None))
    assert np.array_equal(dense, sight_table(model.grid_map, model.subject, model.patroller).toarray())


def test_a_model_without_the_moving_view_compiles_its_sight_table_only_when_asked() -> None:
    model = world_model(load_config("hallway-v1").with_overrides(max_steps=321))
    assert "sight" not in model.__dict__
    assert model.sight.shape == (model.subject.n_cells, model.patroller.n_cells)
    assert "sight" in model.__dict__


# --- the rule in the model -------------------------------------------------------------------------------


def test_model_views_follow_the_rule_and_are_cached_read_only() -> None:
    v2, v1 = hallway_v2(), world_model(load_config("hallway-v1"))
    sight = v2.sight.toarray()
    start = v2.subject.cell_index[S]
    on_start = [v2.subject.pose_of(start, h) for h in range(4)]
    for f in (None, 0.3, 1.0):
        vantage = v2.visible(f)
        assert vantage is v2.visible(f, None)
        for pose in on_start:  # on S's cell, whatever the heading: the vantage view itself
            assert v2.visible(f, pose) is vantage
            assert v2.visible_patroller_cells(f, pose) is v2.visible_patroller_cells(f)
        for pose in range(v2.subject.n_poses):  # v1: the vantage view everywhere
            assert v1.visible(f, pose) is v1.visible(f)
    assert v2.visible(1.0, v2.subject.pose(*CORRIDOR_SOUTH, 0)).sum() == (v2.grid_map.chars != WALL).sum()
    moved = 0
    for pose in range(v2.subject.n_poses):
        cs = int(v2.subject.pose_cell[pose])
        if cs == start:
            continue
        for f in (None, 0.3):  # off S the degree of observability does not matter
            seen = v2.visible_patroller_cells(f, pose)
            assert np.array_equal(seen, sight[cs]), pose
            grid = v2.visible(f, pose)
            assert np.array_equal(grid[v2.patroller.cells[:, 0], v2.patroller.cells[:, 1]], sight[cs])
            assert grid[tuple(v2.subject.cells[cs])]  # L's own cell
            assert v2.view_cell(f, pose) == cs
            assert v2.visible(f, pose) is grid  # cached
            for arr in (seen, grid):
                assert not arr.flags.writeable
        assert v2.view_cell(1.0, pose) is None
        moved += not np.array_equal(sight[cs], v2.visible_patroller_cells(None))
    assert moved > 50  # most cells see something else than S does
    assert v2.view_cell(None, on_start[0]) is None


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"pose": -1}, "subject pose id"),
        ({"pose": 10_000}, "subject pose id"),
        ({"pose": 1.5}, "subject pose id"),
        ({"pose": True}, "subject pose id"),
        ({"observability": 1.5, "pose": 0}, r"observability must be in \[0, 1\]"),
        ({"observability": -0.1}, r"observability must be in \[0, 1\]"),
    ],
)
@pytest.mark.parametrize("name", ["hallway-v1", "hallway-v2"])
def test_bad_poses_and_observabilities_are_refused(kwargs: dict, match: str, name: str) -> None:
    model = world_model(load_config(name))
    with pytest.raises(ValueError, match=match):
        model.visible(**kwargs)
    with pytest.raises(ValueError, match=match):
        model.visible_patroller_cells(**kwargs)


# --- the rule in the world --------------------------------------------------------------------------------


def test_moving_view_off_keeps_the_vantage_sightings_on_a_walk_off_s() -> None:
    """The v2 config with the flag turned off sees exactly what v1 sees: the vantage rule."""
    off = world_model(load_config("hallway-v2").with_overrides(sensing__moving_view=False))
    v1 = world_model(load_config("hallway-v1"))
    vantage = v1.visible_patroller_cells(None)
    for seed in range(3):
        a = walk(PatrolWorld(off), OUT_AND_BACK, seed)
        b = walk(PatrolWorld(v1), OUT_AND_BACK, seed)
        assert a == b
        cells = {int(v1.subject.pose_cell[s]) for s, _, _ in a}
        assert v1.subject.cell_index[CORRIDOR_SOUTH] in cells  # L walked off S, into the corridor
        for _, patrollers, seen in a:
            assert seen == [bool(vantage[c]) for c in v1.patroller.pose_cell[patrollers]]


@pytest.mark.parametrize("observability", [None, 0.3])
def test_hallway_v2_sees_from_l_s_cell_on_a_walk_into_the_corridor(observability: float | None) -> None:
    model = hallway_v2()
    start = model.subject.cell_index[S]
    differs = seen_off_start = 0
    for seed in range(6):
        world = PatrolWorld(model, observability=observability)
        steps = walk(world, OUT_AND_BACK, seed)
        v1 = walk(PatrolWorld(world_model(load_config("hallway-v1")), observability=observability), OUT_AND_BACK, seed)
        assert [(s, p) for s, p, _ in steps] == [(s, p) for s, p, _ in v1]  # the view changes no motion
        vantage = model.visible_patroller_cells(observability)
        for subject, patrollers, seen in steps:
            assert seen == expected_seen(model, observability, subject, patrollers), (seed, subject)
            old = [bool(vantage[c]) for c in model.patroller.pose_cell[patrollers]]
            differs += seen != old
            seen_off_start += any(seen) and model.subject.pose_cell[subject] != start
        # back on S at the end: the vantage view again
        subject, patrollers, seen = steps[-1]
        assert model.subject.pose_cell[subject] == start
        assert seen == [bool(vantage[c]) for c in model.patroller.pose_cell[patrollers]]
        assert world.visible_now is model.visible(observability)
        assert len(steps) > 40
    assert differs >= 10  # the walk saw what the view from S does not (and missed what it does)
    assert seen_off_start >= 10


def test_full_observability_stays_full_wherever_l_stands() -> None:
    model = hallway_v2()
    for seed in range(2):
        world = PatrolWorld(model, observability=1.0)
        steps = walk(world, OUT_AND_BACK, seed)
        assert all(all(seen) for _, _, seen in steps)
        assert len({int(model.subject.pose_cell[s]) for s, _, _ in steps}) >= 18  # S, the room, the corridor


def test_returning_to_s_restores_the_vantage_view_and_the_world_s_view_follows_l() -> None:
    model = hallway_v2()
    world = PatrolWorld(model)
    world.reset(np.random.default_rng(0))
    assert world.visible_now is model.visible(None)
    corridor = model.subject.pose(8, 1, 3)
    for _ in range(6):  # west along row 8, out of the room
        world.step(None, int(Action.FORWARD), uniforms=[0.5, 0.5, 0.0])
    assert world.subject == corridor
    assert world.visible_now is model.visible(None, corridor)
    assert not np.array_equal(world.visible_now, model.visible(None))
    world.step(None, int(Action.TURN_AROUND), uniforms=[0.5, 0.5, 0.0])
    for _ in range(6):  # and back east to S
        world.step(None, int(Action.FORWARD), uniforms=[0.5, 0.5, 0.0])
    assert model.subject.pose_rc[world.subject][:2].tolist() == list(S)
    assert world.visible_now is model.visible(None)
    vantage = model.visible_patroller_cells(None)
    assert world.seen_now == [bool(vantage[c]) for c in model.patroller.pose_cell[world.patrollers]]


# --- the config field ------------------------------------------------------------------------------------


@pytest.mark.parametrize("value", [1, 0, "yes", "true", 1.0, None, [True]])
def test_moving_view_takes_only_booleans(value: object, tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"sensing\.moving_view: Input should be a valid boolean"):
        load_config("hallway-v1").with_overrides(sensing__moving_view=value)
    path = tmp_path / "bad.yaml"
    path.write_text(f"extends: hallway-v1\nname: bad\nsensing:\n  moving_view: {value!r}\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"bad\.yaml: sensing\.moving_view: Input should be a valid boolean"):
        load_config(path)


def test_shipped_v2_configs_are_v1_with_the_moving_view() -> None:
    for title in ("hallway", "office"):
        v1, v2 = load_config(f"{title}-v1"), load_config(f"{title}-v2")
        assert v2.name == f"{title}-v2"
        assert v2.sensing.moving_view is True
        assert v1.sensing.moving_view is False
        assert v2.model_dump(exclude={"name", "sensing"}) == v1.model_dump(exclude={"name", "sensing"})
        assert v2.sensing.model_dump(exclude={"moving_view"}) == v1.sensing.model_dump()
        # false is today's rule and is left out of the dump (the v1 configs' hashes are as before)
        assert "moving_view" not in v1.model_dump()["sensing"]
        assert v2.model_dump()["sensing"]["moving_view"] is True
        assert resolve_config(config=v2).sensing.moving_view
    assert load_config("hallway-v1").with_overrides(sensing__moving_view=True).sensing.moving_view is True


# --- envs, registration and rendering --------------------------------------------------------------------


@pytest.mark.parametrize(("title", "name"), [("Hallway", "hallway-v2"), ("Office", "office-v2")])
def test_v2_ids_are_registered_and_make_works(title: str, name: str) -> None:
    gym_id = f"mirl/Penetrate-{title}-v2"
    assert gym_id in gymnasium.registry
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the newest version: no notice that it is out of date
        env = gymnasium.make(gym_id)
    assert isinstance(env.unwrapped, PenetrateEnv)
    assert env.unwrapped.config.name == name
    env.reset(seed=0)
    env.step(int(Action.STOP))
    vec = gymnasium.make_vec(gym_id, num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(vec, PenetrateVectorEnv)
    assert vec.config.name == name
    vec.reset(seed=0)
    vec.step(np.zeros(3, dtype=np.int64))
    par = pettingzoo.make("parallel", f"mirl/Patrol-{title}-v2")
    assert isinstance(par, PatrolParallelEnv)
    assert par.config.name == name
    assert par.possible_agents == ["patroller_0", "patroller_1", "subject_0"]
    par.reset(seed=0)
    par.step(dict.fromkeys(par.agents, int(Action.STOP)))
    aec = pettingzoo.make("aec", f"mirl/Patrol-{title}-v2")
    assert isinstance(aec.unwrapped, PatrolParallelEnv)
    assert aec.unwrapped.config.name == name
    aec.reset(seed=0)
    for _ in range(6):
        _, _, term, trunc, _ = aec.last()
        aec.step(None if term or trunc else int(Action.STOP))


def test_pettingzoo_api_tests_pass_on_patrol_hallway_v2() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        warnings.filterwarnings("ignore", message="Observations are different shapes")
        parallel_api_test(pettingzoo.make("parallel", "mirl/Patrol-Hallway-v2"), num_cycles=200)
    api_test(mirl_env.env(map="hallway-v2"), num_cycles=200)


def test_the_subject_env_renders_and_observes_the_current_view() -> None:
    """PenetrateEnv on v2: its frame tints what L sees now, and its "seen now" bits are the world's."""
    env = PenetrateEnv(map="hallway-v2", render_mode="ansi")
    env.reset(seed=0, options={"patrollers": [(12, 1, 2), (16, 4, 3)]})  # heading down the corridor, away from L
    model = env.model
    for _ in range(6):
        obs, *_ = env.step(int(Action.FORWARD))
    world = env.world
    assert world.subject == model.subject.pose(8, 1, 3)
    text = env.render()
    patrollers = [world.pose_rc(p) for p in world.patrollers]
    subject = world.pose_rc(world.subject, subject=True)
    vantage = render_ansi(model.grid_map, patrollers=patrollers, subject=subject, visible=model.visible(None))
    assert text != vantage + f"\nt={world.t}"  # not the view from S
    assert (
        text
        == render_ansi(
            model.grid_map,
            patrollers=patrollers,
            subject=subject,
            visible=model.visible(None, world.subject),
            detected=world.detected,
        )
        + f"\nt={world.t}"
    )
    assert (
        [bool(obs[7]), bool(obs[16])] == world.seen_now == expected_seen(model, None, world.subject, world.patrollers)
    )
    assert world.seen_now[0]  # the patroller in the corridor, out of the view from S
    assert not model.visible_patroller_cells(None)[model.patroller.pose_cell[world.patrollers[0]]]


def test_the_vector_env_renders_sub_env_zero_s_current_view() -> None:
    env = PenetrateVectorEnv(num_envs=2, map="hallway-v2", render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(6):
        env.step(np.full(2, int(Action.FORWARD)))
    m = env.model
    pose = int(env.subject_poses[0])
    assert m.view_cell(None, pose) is not None  # sub-env 0's L left S
    frame = render_rgb(
        m.grid_map,
        patrollers=[tuple(int(x) for x in m.patroller.pose_rc[p]) for p in env.patroller_poses[0]],
        subject=tuple(int(x) for x in m.subject.pose_rc[pose]),
        visible=m.visible(None, pose),
        detected=bool(env._detected[0]),
    )
    assert np.array_equal(env.render(), frame)
