"""Corridor interactions: the Table 1 game, the trigger and the macros in the running world."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import mirl_env
from mirl_env.constants import PATROLLER_CELLS, Action, Heading
from mirl_env.interaction import MACROS, STRATEGIES, TABLE1_PAYOFFS, interaction_partners, is_pure_equilibrium
from mirl_env.maps import map_from_text
from mirl_env.model import compile_motion
from mirl_env.world import PatrolWorld, world_model

N, E, S, W = Heading.N, Heading.E, Heading.S, Heading.W


def test_table1_has_exactly_the_papers_five_pure_equilibria():
    eq = {p for p in itertools.product(STRATEGIES, repeat=2) if is_pure_equilibrium(p)}
    assert eq == {
        ("sidestep", "sidestep"),
        ("sidestep", "turn_around"),
        ("sidestep", "stop"),
        ("turn_around", "sidestep"),
        ("stop", "sidestep"),
    }
    assert TABLE1_PAYOFFS.shape == (2, 5, 5)
    # spot values from the paper's table (row player I, column player J)
    assert tuple(TABLE1_PAYOFFS[:, STRATEGIES.index("turn_around"), STRATEGIES.index("turn_around")]) == (2, 2)
    assert tuple(TABLE1_PAYOFFS[:, STRATEGIES.index("stop"), STRATEGIES.index("turn_left")]) == (0, 1)


def test_macros_are_at_most_three_steps():
    assert set(MACROS) == set(STRATEGIES)
    assert all(1 <= len(m) <= 3 for m in MACROS.values())


CORRIDOR = "G....#..\n#......S\n"  # row 0: cells 0..4 free, a wall at 5, cells 6..7 free


@pytest.mark.parametrize(
    ("a", "b", "expected"),
    [
        ((0, 1, E), (0, 2, W), True),  # adjacent, facing
        ((0, 1, E), (0, 3, W), True),  # two apart, facing
        ((0, 0, E), (0, 3, W), False),  # three apart: beyond the default range 2
        ((0, 1, W), (0, 3, W), False),  # same row, same heading
        ((0, 1, W), (0, 3, E), False),  # back to back
        ((0, 1, E), (0, 2, E), False),  # one follows the other
        ((0, 4, E), (0, 6, W), False),  # a wall between
    ],
)
def test_trigger_cases(a, b, expected):
    grid = map_from_text(CORRIDOR)
    motion = compile_motion(grid, PATROLLER_CELLS)
    partners = interaction_partners(grid, motion, max_range=2)
    pa, pb = motion.pose(*a), motion.pose(*b)
    assert bool(partners[pa, pb]) is expected
    assert bool(partners[pb, pa]) is expected  # symmetric


def test_trigger_in_a_column_and_range_option():
    grid = map_from_text("G\n.\n.\n.\n.\nS\n")
    motion = compile_motion(grid, PATROLLER_CELLS)
    p, q = motion.pose(0, 0, S), motion.pose(3, 0, N)
    assert not interaction_partners(grid, motion, max_range=2)[p, q]
    assert interaction_partners(grid, motion, max_range=3)[p, q]
    with pytest.raises(ValueError, match="at least 1"):
        interaction_partners(grid, motion, max_range=0)


def _world(**overrides) -> PatrolWorld:
    cfg = mirl_env.load_config("hallway-v0").with_overrides(**overrides)
    return PatrolWorld(world_model(cfg))


def test_stop_sidestep_macro_overrides_policies_then_they_resume():
    world = _world()
    pat = world.model.patroller
    world.reset(np.random.default_rng(0), patroller_poses=[pat.pose(5, 1, S), pat.pose(7, 1, N)])
    trace = []
    for k in range(3):
        result = world.step(None, Action.STOP)
        assert len(result.interactions) == 1, f"step {k}: expected one interaction"
        inter = result.interactions[0]
        assert inter.agents == (0, 1)
        assert inter.profile == ("stop", "sidestep")
        assert inter.step == k
        assert result.executed == [Action.STOP, Action.FORWARD]  # macros run without noise
        trace.append([world.pose_rc(p) for p in world.patrollers])
    # the first stood still; the second sidestepped through it and past it
    assert [t[0] for t in trace] == [(5, 1, S)] * 3
    assert [t[1] for t in trace] == [(6, 1, N), (5, 1, N), (4, 1, N)]
    result = world.step(None, Action.STOP)
    assert result.interactions == []
    assert world.interaction_of(0) is None
    assert world.interaction_of(1) is None
    assert result.intended == [
        int(world.model.true_policy[i][p]) for i, p in enumerate([pat.pose(5, 1, S), pat.pose(4, 1, N)])
    ]


@pytest.mark.parametrize(
    "profile", [("sidestep", "turn_around"), ("turn_around", "sidestep"), ("sidestep", "sidestep")]
)
def test_other_equilibria_follow_their_macros(profile):
    world = _world(equilibrium=list(profile))
    pat = world.model.patroller
    world.reset(np.random.default_rng(0), patroller_poses=[pat.pose(5, 1, S), pat.pose(6, 1, N)])
    executed = []
    for _ in range(3):
        result = world.step(None, Action.STOP)
        assert result.interactions
        assert result.interactions[0].profile == profile
        executed.append(tuple(result.executed))
    assert [e[0] for e in executed] == [int(a) for a in MACROS[profile[0]]]
    assert [e[1] for e in executed] == [int(a) for a in MACROS[profile[1]]]


def test_interactions_can_be_switched_off():
    world = _world(interactions=False)
    pat = world.model.patroller
    world.reset(np.random.default_rng(0), patroller_poses=[pat.pose(5, 1, S), pat.pose(7, 1, N)])
    assert all(not world.step(None, Action.STOP).interactions for _ in range(2000))


def test_parallel_env_infos_report_the_interaction():
    env = mirl_env.parallel_env(map="hallway-v0")
    env.reset(seed=0, options={"patrollers": [(5, 1, S), (7, 1, N)]})
    for k in range(3):
        _, _, _, _, infos = env.step({**env.true_actions(), "subject": Action.STOP})
        for agent, partner in (("patroller_0", "patroller_1"), ("patroller_1", "patroller_0")):
            info = infos[agent]
            assert info["interacting"] is True
            assert info["partner"] == partner
            assert info["profile"] == ("stop", "sidestep")
            assert info["macro_step"] == k
    _, _, _, _, infos = env.step({**env.true_actions(), "subject": Action.STOP})
    assert infos["patroller_0"]["interacting"] is False
    assert infos["patroller_0"]["macro_step"] == -1
