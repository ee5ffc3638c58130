"""The subject's planner: the shipped hallway, walls, brute-force expectimax on tiny maps,
waiting for a safe moment, detection maps from projected poses, and bad inputs."""

from __future__ import annotations

import functools
import itertools
import math
from types import SimpleNamespace

import numpy as np
import pytest
import scipy.sparse as sp

import mirl_env
from mirl_env.constants import SUBJECT_CELLS, WALL, Action, Heading
from mirl_env.maps import map_from_text
from mirl_env.model import action_noise, compile_motion
from mirl_learn.subject.planner import Plan, plan, watch_from_poses

STOP = int(Action.STOP)


@pytest.fixture(scope="module")
def hallway() -> mirl_env.WorldModel:
    return mirl_env.world_model(mirl_env.load_config("hallway-v0"))


def tiny(text: str, heading: int = Heading.E, success: float = 0.9) -> SimpleNamespace:
    """A model-like object with just what the planner reads (its documented protocol)."""
    grid = map_from_text(text)
    motion = compile_motion(grid, SUBJECT_CELLS)
    return SimpleNamespace(
        grid_map=grid,
        subject=motion,
        goal_cells=frozenset(int(motion.cell_index[r, c]) for r, c in grid.goals),
        subject_noise=action_noise(success, reliable_stop=True),
        subject_start=motion.pose(*grid.start, heading),
    )


def cell_of(model, row: int, col: int) -> int:
    return int(model.subject.cell_index[row, col])


def check_path(model, p: Plan) -> list[tuple[int, int, int]]:
    """The path is on free cells, moves by at most one 4-neighbour step per time step."""
    path = p.path()
    chars = model.grid_map.chars
    for t, r, c in path:
        assert chars[r, c] != WALL, (t, r, c)
        assert model.subject.cell_index[r, c] >= 0
    for (t0, r0, c0), (t1, r1, c1) in itertools.pairwise(path):
        assert t1 == t0 + 1
        assert abs(r1 - r0) + abs(c1 - c0) <= 1
    return path


# --- the shipped hallway ------------------------------------------------------------------


def test_hallway_no_patrollers_goes_now_and_reaches_a_goal(hallway):
    T = 60
    p = plan(hallway, np.zeros((T + 1, hallway.subject.n_cells)))
    Ps = hallway.subject.n_poses
    assert p.V.shape == (T + 1, Ps)
    assert p.success.shape == (T + 1, Ps)
    assert p.caught.shape == (T + 1, Ps)
    assert p.policy.shape == (T, Ps)
    assert p.policy.dtype.kind == "i"
    assert p.start_pose == hallway.subject_start
    assert p.go_time == 0
    assert p.should_go()
    assert p.success[0, p.start_pose] > 0.9
    assert p.value == pytest.approx(1.0 * p.success[0, p.start_pose], abs=1e-9)
    assert p.caught[0, p.start_pose] == 0.0
    np.testing.assert_array_equal(p.V[T], 0.0)
    path = check_path(hallway, p)
    assert path[0] == (0, *hallway.grid_map.start)
    assert hallway.subject.cell_index[path[-1][1], path[-1][2]] in hallway.goal_cells
    assert len(path) - 1 <= T


def test_value_is_goal_times_success_plus_caught_times_caught(hallway):
    rng = np.random.default_rng(3)
    T = 40
    watch = rng.random((T + 1, hallway.subject.n_cells)) * (rng.random((T + 1, hallway.subject.n_cells)) < 0.1)
    p = plan(hallway, watch, goal_reward=2.0, caught_reward=-3.0)
    np.testing.assert_allclose(p.V, 2.0 * p.success - 3.0 * p.caught, atol=1e-9)
    assert ((p.success >= 0) & (p.caught >= 0) & (p.success + p.caught <= 1 + 1e-12)).all()


def test_hallway_blocked_exits_never_go(hallway):
    """Every route out of L's room crosses column 2 of rows 7-9; watched always, no plan succeeds."""
    T = 60
    watch = np.zeros((T + 1, hallway.subject.n_cells))
    for r in (7, 8, 9):
        watch[:, cell_of(hallway, r, 2)] = 1.0
    p = plan(hallway, watch)
    assert p.value <= 0.0
    assert not p.should_go()
    assert p.go_time is None
    assert p.success[0, p.start_pose] == 0.0


# --- walls --------------------------------------------------------------------------------


def test_policy_only_reaches_valid_poses(hallway):
    rng = np.random.default_rng(0)
    watch = rng.random((31, hallway.subject.n_cells)) * 0.3
    p = plan(hallway, watch)
    nxt = hallway.subject.next_pose
    Ps, A = nxt.shape
    assert ((p.policy >= 0) & (p.policy < A)).all()
    M = hallway.subject_noise
    reach = nxt[:, None, :].repeat(p.horizon, axis=1)  # (Ps, T, A): next_pose[s, e]
    possible = M[p.policy.T] > 0  # (Ps, T, A): e with noise > 0 for the chosen action
    landed = reach[possible]
    assert ((landed >= 0) & (landed < Ps)).all()
    chars = hallway.grid_map.chars
    rows, cols = hallway.subject.cells[landed // 4].T
    assert (chars[rows, cols] != WALL).all()


def test_path_goes_around_a_wall():
    m = tiny("#####\n#S#G#\n#...#\n#####\n")
    T = 12
    p = plan(m, np.zeros((T + 1, m.subject.n_cells)))
    path = check_path(m, p)
    cells = [(r, c) for _, r, c in path]
    assert (1, 2) not in cells
    assert cells[-1] == (1, 3)
    assert {(2, 1), (2, 2), (2, 3)} <= set(cells)
    assert p.go_time == 0
    assert p.should_go()


# --- brute force ----------------------------------------------------------------------------


def brute_force_values(m, watch, M, gr, cr, step):
    """Expectimax by recursion over (t, pose): every action, every noise outcome, scalars only
    (memoised on (t, pose), which does not change the tree it evaluates)."""
    nxt = m.subject.next_pose.tolist()
    T = len(watch) - 1
    A = len(M)
    goals = m.goal_cells

    @functools.cache
    def V(t: int, s: int) -> float:
        if t == T:
            return 0.0
        best = -math.inf
        for a in range(A):
            q = step
            for e in range(A):
                if M[a][e] == 0.0:
                    continue
                s2 = nxt[s][e]
                c = s2 // 4
                w = watch[t + 1][c]
                after = gr if c in goals else V(t + 1, s2)
                q += M[a][e] * (w * cr + (1.0 - w) * after)
            best = max(best, q)
        return best

    return np.array([[V(t, s) for s in range(len(nxt))] for t in range(T + 1)])


def evaluate_policy(m, watch, M, policy):
    """(success, caught) of a time-indexed policy, by scalar recursion."""
    nxt = m.subject.next_pose.tolist()
    T = len(watch) - 1
    A = len(M)
    goals = m.goal_cells

    @functools.cache
    def ev(t: int, s: int) -> tuple[float, float]:
        if t == T:
            return 0.0, 0.0
        a = int(policy[t][s])
        win = lose = 0.0
        for e in range(A):
            if M[a][e] == 0.0:
                continue
            s2 = nxt[s][e]
            c = s2 // 4
            w = watch[t + 1][c]
            if c in goals:
                win += M[a][e] * (1.0 - w)
                lose += M[a][e] * w
            else:
                ws, wc = ev(t + 1, s2)
                win += M[a][e] * (1.0 - w) * ws
                lose += M[a][e] * (w + (1.0 - w) * wc)
        return win, lose

    out = np.array([[ev(t, s) for s in range(len(nxt))] for t in range(T + 1)])
    return out[..., 0], out[..., 1]


@pytest.mark.parametrize(
    ("text", "T", "rewards", "custom_noise", "seed"),
    [
        ("S.G", 3, (1.0, -1.0, 0.0), False, 0),
        ("S.G", 4, (1.0, -1.0, 0.0), True, 1),
        ("S..\n.#G", 3, (2.0, -0.5, -0.05), False, 2),
        ("S..\n.#G", 4, (1.0, -1.0, -0.01), True, 3),
        ("#S.\n#.G", 4, (1.0, -2.0, 0.0), False, 4),
    ],
)
def test_values_equal_brute_force(text, T, rewards, custom_noise, seed):
    rng = np.random.default_rng(seed)
    m = tiny(text, success=0.8)
    C = m.subject.n_cells
    watch = rng.random((T + 1, C)) * (rng.random((T + 1, C)) < 0.6)
    watch[:, sorted(m.goal_cells)] *= 0.5
    if custom_noise:
        M = rng.random((5, 5)) * (rng.random((5, 5)) < 0.7) + np.eye(5)
        M /= M.sum(axis=1, keepdims=True)
    else:
        M = m.subject_noise
    gr, cr, step = rewards
    p = plan(m, watch, goal_reward=gr, caught_reward=cr, step_cost=step, noise=M)
    expected = brute_force_values(m, watch.tolist(), M.tolist(), gr, cr, step)
    np.testing.assert_allclose(p.V, expected, rtol=0, atol=1e-12)
    win, lose = evaluate_policy(m, watch.tolist(), M.tolist(), p.policy.tolist())
    np.testing.assert_allclose(p.success, win, rtol=0, atol=1e-12)
    np.testing.assert_allclose(p.caught, lose, rtol=0, atol=1e-12)
    # the chosen actions are optimal (up to the documented tie tolerance)
    if step == 0.0:
        np.testing.assert_allclose(p.V, gr * p.success + cr * p.caught, rtol=0, atol=1e-10)


def test_success_matches_monte_carlo():
    m = tiny("S..\n.#G", success=0.7)
    T = 8
    rng = np.random.default_rng(5)
    watch = rng.random((T + 1, m.subject.n_cells)) * 0.4
    p = plan(m, watch)
    nxt = m.subject.next_pose
    M = m.subject_noise
    n = 40_000
    s = np.full(n, p.start_pose)
    alive = np.ones(n, dtype=bool)
    won = np.zeros(n, dtype=bool)
    lost = np.zeros(n, dtype=bool)
    goal = np.isin(np.arange(m.subject.n_cells), sorted(m.goal_cells))
    for t in range(T):
        a = p.policy[t, s]
        e = (rng.random(n)[:, None] > np.cumsum(M[a], axis=1)).sum(axis=1).clip(max=4)
        s = np.where(alive, nxt[s, e], s)
        c = s // 4
        hit = alive & (rng.random(n) < watch[t + 1, c])
        lost |= hit
        alive &= ~hit
        arrived = alive & goal[c]
        won |= arrived
        alive &= ~arrived
    assert won.mean() == pytest.approx(p.success[0, p.start_pose], abs=0.015)
    assert lost.mean() == pytest.approx(p.caught[0, p.start_pose], abs=0.015)


# --- waiting --------------------------------------------------------------------------------


def test_waits_until_the_corridor_is_clear():
    m = tiny("S.G")
    T = 15
    corridor = cell_of(m, 0, 1)
    watch = np.zeros((T + 1, m.subject.n_cells))
    watch[:5, corridor] = 1.0
    p = plan(m, watch)
    assert p.should_go()
    assert p.value > 0
    assert p.go_time is not None
    assert p.go_time >= 4  # FORWARD at t = 4 lands on the corridor at t = 5
    assert (p.policy[: p.go_time, p.start_pose] == STOP).all()
    path = check_path(m, p)
    assert path[0] == (p.go_time, 0, 0)
    assert all(t >= 5 for t, r, c in path if (r, c) == (0, 1))
    assert (path[-1][1], path[-1][2]) == (0, 2)
    assert p.caught[0, p.start_pose] < 1e-12


def test_never_goes_when_every_route_is_watched():
    m = tiny("S.G")
    T = 15
    watch = np.zeros((T + 1, m.subject.n_cells))
    watch[:, cell_of(m, 0, 1)] = 1.0
    p = plan(m, watch)
    assert p.value <= 0.0
    assert not p.should_go()
    assert p.go_time is None
    assert p.path() == [(t, 0, 0) for t in range(T + 1)]


def test_start_pose_and_step_cost():
    m = tiny("S..G")
    T = 10
    watch = np.zeros((T + 1, m.subject.n_cells))
    free = plan(m, watch)
    costly = plan(m, watch, step_cost=-0.01)
    assert costly.value < free.value
    assert costly.go_time == 0
    west = plan(m, watch, start_pose=m.subject.pose(0, 0, Heading.W))
    assert west.start_pose == m.subject.pose(0, 0, Heading.W)
    assert west.value < free.value  # it must turn around first
    with pytest.raises(ValueError, match="step_cost"):
        plan(m, watch, step_cost=0.1)
    with pytest.raises(ValueError, match="start_pose"):
        plan(m, watch, start_pose=m.subject.n_poses)
    with pytest.raises(ValueError, match=r"t0 must be in \[0, T\]"):
        free.path(T + 1)


# --- watch from projected poses ----------------------------------------------------------


def test_watch_from_one_hot_poses(hallway):
    D = hallway.detects.tocsr()
    p = int(np.flatnonzero(np.diff(D.indptr) > 0)[0])  # a pose that detects something
    seen = D.indices[D.indptr[p] : D.indptr[p + 1]]
    T, N, P = 3, 2, D.shape[0]
    occ = np.zeros((T + 1, N, P))
    occ[:, 0, p] = 1.0
    watch = watch_from_poses(hallway, occ)
    assert watch.shape == (T + 1, hallway.subject.n_cells)
    expected = np.zeros(hallway.subject.n_cells)
    expected[seen] = 1.0
    np.testing.assert_array_equal(watch, np.tile(expected, (T + 1, 1)))


def test_two_independent_patrollers_combine():
    detects = sp.csr_matrix(np.array([[1, 0, 0], [0, 0, 0], [1, 1, 0]], dtype=bool))  # (P=3, Cs=3)
    model = SimpleNamespace(detects=detects)
    occ = np.zeros((2, 2, 3))
    occ[:, 0, 0] = 0.5  # patroller 0 detects cell 0 with probability 0.5
    occ[:, 0, 1] = 0.5
    occ[:, 1, 2] = 0.5  # patroller 1 detects cells 0 and 1 with probability 0.5
    occ[:, 1, 1] = 0.5
    watch = watch_from_poses(model, occ)
    np.testing.assert_allclose(watch, [[0.75, 0.5, 0.0]] * 2)
    np.testing.assert_allclose(watch_from_poses(SimpleNamespace(detects=detects.toarray()), occ), watch)
    with pytest.raises(ValueError, match=r"\(T\+1, N, 3\).*\(2, 2, 4\)"):
        watch_from_poses(model, np.zeros((2, 2, 4)))
    with pytest.raises(ValueError, match=r"\(2, 2, 3\)"):
        watch_from_poses(model, np.full((2, 2, 3), 1.5))


def test_watch_feeds_the_planner(hallway):
    T = 20
    occ = np.zeros((T + 1, 2, hallway.patroller.n_poses))
    occ[:, :, 0] = 1.0
    watch = watch_from_poses(hallway, occ)
    p = plan(hallway, watch)
    assert p.V.shape == (T + 1, hallway.subject.n_poses)


# --- bad inputs -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("shape", "fill", "pattern"),
    [
        ((10, 4), 0.0, r"\(T\+1, 3\).*\(10, 4\)"),
        ((1, 3), 0.0, r"T >= 1.*\(1, 3\)"),
        ((5,), 0.0, r"\(5,\)"),
        ((5, 3, 1), 0.0, r"\(5, 3, 1\)"),
        ((5, 3), 1.5, r"\(5, 3\).*\[0, 1\]"),
        ((5, 3), -0.1, r"\(5, 3\).*\[0, 1\]"),
        ((5, 3), np.nan, r"\(5, 3\).*non-finite"),
        ((5, 3), np.inf, r"\(5, 3\).*non-finite"),
    ],
)
def test_bad_watch_raises(shape, fill, pattern):
    m = tiny("S.G")
    watch = np.zeros(shape)
    if watch.size:
        watch.flat[-1] = fill
    with pytest.raises(ValueError, match=pattern):
        plan(m, watch)


def test_bad_noise_raises():
    m = tiny("S.G")
    watch = np.zeros((4, 3))
    with pytest.raises(ValueError, match=r"\(5, 5\).*\(4, 4\)"):
        plan(m, watch, noise=np.eye(4))
    with pytest.raises(ValueError, match="summing to 1"):
        plan(m, watch, noise=np.full((5, 5), 0.5))


# --- plan_routes: shortest routes scored rollout by rollout ----------------------------------------


def _hallway_model():
    import mirl_env

    return mirl_env.world_model(mirl_env.load_config("hallway-v0"))


def test_routes_keep_the_correlation_of_a_watching_patroller():
    """A patroller that, in 30% of rollouts, stands facing L's whole way out for the entire
    window catches L in exactly those rollouts: success 0.7, where independent per-step
    risks would multiply to far less."""
    from mirl_learn.subject.planner import plan_routes

    model = _hallway_model()
    pat = model.patroller
    B, T = 10, 80
    poses = np.full((B, T + 1, 2), pat.pose(16, 8, 3), dtype=np.int64)  # both parked far away, facing west
    poses[:3, :, 0] = pat.pose(8, 1, 1)  # in 3 of 10 rollouts patroller 0 sits at the door, facing L's room
    route = plan_routes(model, poses, np.full(B, 0.1), window=10)
    assert route.p_success == pytest.approx(0.7)
    assert route.should_go()
    assert route.poses[0] == model.subject_start
    assert (route.poses[-1] >> 2) in model.goal_cells


def test_routes_pick_the_unwatched_goal_and_wait_for_a_clear_window():
    from mirl_learn.subject.planner import plan_routes

    model = _hallway_model()
    pat = model.patroller
    B, T = 4, 120
    top_end, bottom_end = pat.pose(0, 7, 3), pat.pose(16, 7, 3)  # near each goal, facing west along the arm
    poses = np.full((B, T + 1, 2), -1, dtype=np.int64)
    poses[:, :, 0] = top_end  # the top arm is always watched
    poses[:, :, 1] = bottom_end
    poses[:, 30:, 1] = pat.pose(0, 1, 0)  # the bottom patroller leaves at t = 30 for the far corner
    route = plan_routes(model, poses, np.full(B, 0.25), window=40)
    goal_rc = tuple(int(v) for v in model.subject.cells[route.goal])
    assert goal_rc == (16, 8)
    g = sorted(model.goal_cells).index(route.goal)
    assert route.success[g, 0] == 0.0  # leaving now meets the patroller still on the bottom arm
    assert route.go_time > 0  # so it waits for the arm to clear...
    assert route.success[g, : route.go_time].max() < 1.0  # ...exactly until leaving is safe
    assert route.p_success == pytest.approx(1.0)
    assert route.success.shape == (2, 41)


def test_routes_never_go_when_every_route_is_watched():
    from mirl_learn.subject.planner import plan_routes

    model = _hallway_model()
    pat = model.patroller
    poses = np.full((5, 100, 2), pat.pose(8, 1, 1), dtype=np.int64)  # both at the door, facing the room
    route = plan_routes(model, poses, np.full(5, 0.2), window=20)
    assert route.p_success == 0.0
    assert not route.should_go()
