"""Tests of mirl_env.model: the compiled kinematics and the action-noise transition model."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from mirl_env.constants import (
    HEADING_DELTA,
    N_ACTIONS,
    N_HEADINGS,
    PATROLLER_CELLS,
    ROOM,
    START,
    SUBJECT_CELLS,
    Action,
    Heading,
)
from mirl_env.maps import GridMap, load_map, map_from_text
from mirl_env.model import Motion, action_noise, compile_motion

SUCCESS = 0.67
OTHER = (1.0 - SUCCESS) / 4  # 0.0825

# A small hand-made map: a hallway ring around a wall block, a room with the vantage point.
TINY = map_from_text(
    "\n".join(
        [
            "#######",
            "#....G#",
            "#.##.##",
            "#....r#",
            "####rS#",
            "#######",
        ]
    ),
    name="tiny",
)

MAPS = {
    "hallway": load_map("hallway"),
    "office": load_map("office"),
    "tiny": TINY,
}
CELLSETS = {"patroller": PATROLLER_CELLS, "subject": SUBJECT_CELLS}


def _motions() -> list[tuple[str, GridMap, frozenset[str], Motion]]:
    out = []
    for mname, m in MAPS.items():
        for kind, chars in CELLSETS.items():
            out.append((f"{mname}-{kind}", m, chars, compile_motion(m, chars)))
    return out


MOTIONS = _motions()
MOTION_IDS = [x[0] for x in MOTIONS]


def _passable(m: GridMap, chars: frozenset[str], r: int, c: int) -> bool:
    return 0 <= r < m.height and 0 <= c < m.width and m.rows[r][c] in chars


# --- cells and poses -----------------------------------------------------------------------


@pytest.mark.parametrize(("label", "m", "chars", "motion"), MOTIONS, ids=MOTION_IDS)
def test_cells_are_exactly_the_passable_cells_in_reading_order(
    label: str, m: GridMap, chars: frozenset[str], motion: Motion
) -> None:
    expected = [(r, c) for r in range(m.height) for c in range(m.width) if m.rows[r][c] in chars]
    assert [tuple(x) for x in motion.cells.tolist()] == expected
    assert motion.n_cells == len(expected)
    assert motion.n_poses == 4 * len(expected)
    assert motion.n_actions == N_ACTIONS
    assert motion.next_pose.shape == (4 * len(expected), N_ACTIONS)
    assert motion.cell_index.shape == (m.height, m.width)
    for r in range(m.height):
        for c in range(m.width):
            idx = int(motion.cell_index[r, c])
            if m.rows[r][c] in chars:
                assert tuple(motion.cells[idx]) == (r, c)
            else:
                assert idx == -1


def test_patrollers_never_stand_on_the_vantage_point_but_subject_does() -> None:
    for m in MAPS.values():
        pat = compile_motion(m, PATROLLER_CELLS)
        sub = compile_motion(m, SUBJECT_CELLS)
        assert pat.cell_index[m.start] == -1
        assert sub.cell_index[m.start] >= 0
        assert m.chars[m.start] == START
        rooms = np.argwhere(m.chars == ROOM)
        for r, c in rooms:
            assert pat.cell_index[r, c] >= 0
            assert sub.cell_index[r, c] >= 0


def test_pose_encoding() -> None:
    motion = compile_motion(TINY, PATROLLER_CELLS)
    for c, (r, col) in enumerate(motion.cells.tolist()):
        for h in Heading:
            p = motion.pose(r, col, h)
            assert p == c * 4 + int(h)
            assert motion.pose_cell[p] == c
            assert motion.pose_heading[p] == int(h)
            assert tuple(motion.pose_rc[p]) == (r, col, int(h))


@pytest.mark.parametrize(("r", "c", "h"), [(0, 0, 0), (4, 5, 0), (1, 1, 4), (1, 1, -1), (99, 1, 0), (-1, 1, 0)])
def test_pose_rejects_bad_arguments(r: int, c: int, h: int) -> None:
    motion = compile_motion(TINY, PATROLLER_CELLS)  # (4, 5) is the vantage point 'S'
    with pytest.raises(ValueError, match=r"not a cell|heading must be"):
        motion.pose(r, c, h)


# --- next_pose ---------------------------------------------------------------------------


@pytest.mark.parametrize(("label", "m", "chars", "motion"), MOTIONS, ids=MOTION_IDS)
def test_next_pose_against_direct_rules(label: str, m: GridMap, chars: frozenset[str], motion: Motion) -> None:
    for p in range(motion.n_poses):
        c, h = divmod(p, N_HEADINGS)
        r, col = (int(x) for x in motion.cells[c])
        dr, dc = HEADING_DELTA[h]
        if _passable(m, chars, r + dr, col + dc):
            want_fwd = int(motion.cell_index[r + dr, col + dc]) * 4 + h
        else:
            want_fwd = p
        assert motion.next_pose[p, Action.FORWARD] == want_fwd, (label, r, col, h)
        assert motion.next_pose[p, Action.STOP] == p
        assert motion.next_pose[p, Action.TURN_LEFT] == c * 4 + (h - 1) % 4
        assert motion.next_pose[p, Action.TURN_RIGHT] == c * 4 + (h + 1) % 4
        assert motion.next_pose[p, Action.TURN_AROUND] == c * 4 + (h + 2) % 4


@pytest.mark.parametrize(("label", "m", "chars", "motion"), MOTIONS, ids=MOTION_IDS)
def test_next_pose_stays_on_passable_cells(label: str, m: GridMap, chars: frozenset[str], motion: Motion) -> None:
    nxt = motion.next_pose
    assert nxt.min() >= 0
    assert nxt.max() < motion.n_poses
    rc = motion.cells[nxt // 4]
    assert all(m.rows[r][c] in chars for r, c in rc.reshape(-1, 2).tolist())
    # only FORWARD changes the cell; it moves at most one step
    cell_from = np.arange(motion.n_poses) // 4
    for a in (Action.STOP, Action.TURN_LEFT, Action.TURN_RIGHT, Action.TURN_AROUND):
        np.testing.assert_array_equal(nxt[:, a] // 4, cell_from)
    step = np.abs(motion.cells[nxt[:, Action.FORWARD] // 4] - motion.cells[cell_from]).sum(axis=1)
    assert set(step.tolist()) <= {0, 1}
    np.testing.assert_array_equal(nxt[:, Action.FORWARD] % 4, np.arange(motion.n_poses) % 4)


@pytest.mark.parametrize(
    ("r", "c", "h", "want"),
    [
        (1, 1, Heading.E, (1, 2, Heading.E)),
        (1, 1, Heading.S, (2, 1, Heading.S)),
        (1, 1, Heading.N, (1, 1, Heading.N)),  # wall above
        (1, 1, Heading.W, (1, 1, Heading.W)),  # wall to the left
        (1, 4, Heading.S, (2, 4, Heading.S)),
        (1, 5, Heading.E, (1, 5, Heading.E)),  # goal cell, wall beyond
        (1, 5, Heading.S, (1, 5, Heading.S)),  # wall below the goal
        (3, 4, Heading.E, (3, 5, Heading.E)),  # into the room
        (3, 5, Heading.S, (3, 5, Heading.S)),  # 'S' below: not a patroller cell
        (4, 4, Heading.E, (4, 4, Heading.E)),  # 'S' to the right: blocked for patrollers
        (4, 4, Heading.N, (3, 4, Heading.N)),
    ],
)
def test_forward_examples_patroller(r: int, c: int, h: Heading, want: tuple[int, int, Heading]) -> None:
    motion = compile_motion(TINY, PATROLLER_CELLS)
    assert motion.next_pose[motion.pose(r, c, h), Action.FORWARD] == motion.pose(*want)


def test_forward_examples_subject() -> None:
    motion = compile_motion(TINY, SUBJECT_CELLS)
    # the subject may step onto its vantage point and back off it
    assert motion.next_pose[motion.pose(4, 4, Heading.E), Action.FORWARD] == motion.pose(4, 5, Heading.E)
    assert motion.next_pose[motion.pose(4, 5, Heading.N), Action.FORWARD] == motion.pose(3, 5, Heading.N)
    assert motion.next_pose[motion.pose(4, 5, Heading.E), Action.FORWARD] == motion.pose(4, 5, Heading.E)


@pytest.mark.parametrize(
    ("h", "action", "want"),
    [
        (Heading.N, Action.TURN_LEFT, Heading.W),
        (Heading.E, Action.TURN_LEFT, Heading.N),
        (Heading.S, Action.TURN_LEFT, Heading.E),
        (Heading.W, Action.TURN_LEFT, Heading.S),
        (Heading.N, Action.TURN_RIGHT, Heading.E),
        (Heading.W, Action.TURN_RIGHT, Heading.N),
        (Heading.N, Action.TURN_AROUND, Heading.S),
        (Heading.E, Action.TURN_AROUND, Heading.W),
        (Heading.S, Action.STOP, Heading.S),
    ],
)
def test_turn_examples(h: Heading, action: Action, want: Heading) -> None:
    motion = compile_motion(TINY, PATROLLER_CELLS)
    assert motion.next_pose[motion.pose(3, 2, h), action] == motion.pose(3, 2, want)


def test_tables_are_read_only() -> None:
    motion = compile_motion(TINY, PATROLLER_CELLS)
    with pytest.raises(ValueError, match="read-only"):
        motion.next_pose[0, 0] = 1
    with pytest.raises(ValueError, match="read-only"):
        motion.cell_index[0, 0] = 1


# --- action noise ------------------------------------------------------------------------


@pytest.mark.parametrize("success", [0.0, 0.5, 0.67, 0.95, 1.0])
def test_action_noise_structure(success: float) -> None:
    M = action_noise(success)
    assert M.shape == (N_ACTIONS, N_ACTIONS)
    np.testing.assert_allclose(np.diag(M), success)
    off = M[~np.eye(N_ACTIONS, dtype=bool)]
    np.testing.assert_allclose(off, (1 - success) / 4)
    np.testing.assert_allclose(M.sum(axis=1), 1.0)
    assert (M >= 0).all()


def test_action_noise_reliable_stop() -> None:
    M = action_noise(0.95, reliable_stop=True)
    want = np.zeros(N_ACTIONS)
    want[Action.STOP] = 1.0
    np.testing.assert_array_equal(M[Action.STOP], want)
    plain = action_noise(0.95)
    others = [a for a in Action if a != Action.STOP]
    np.testing.assert_allclose(M[others], plain[others])
    np.testing.assert_allclose(M.sum(axis=1), 1.0)


@pytest.mark.parametrize("success", [-0.01, 1.01, 2.0, float("nan"), float("inf")])
def test_action_noise_rejects_bad_success(success: float) -> None:
    with pytest.raises(ValueError, match="success probability"):
        action_noise(success)


# --- transition matrix -------------------------------------------------------------------


@pytest.mark.parametrize(("label", "m", "chars", "motion"), MOTIONS, ids=MOTION_IDS)
def test_transition_rows_are_distributions(label: str, m: GridMap, chars: frozenset[str], motion: Motion) -> None:
    T = motion.transition_matrix(action_noise(SUCCESS))
    assert sp.issparse(T)
    assert T.format == "csr"
    assert T.shape == (motion.n_poses * N_ACTIONS, motion.n_poses)
    assert (T.data >= 0).all()
    np.testing.assert_allclose(np.asarray(T.sum(axis=1)).ravel(), 1.0, atol=1e-12)
    assert np.diff(T.indptr).max() <= N_ACTIONS


@pytest.mark.parametrize(("label", "m", "chars", "motion"), MOTIONS, ids=MOTION_IDS)
def test_transition_matches_noise_times_next_pose(
    label: str, m: GridMap, chars: frozenset[str], motion: Motion
) -> None:
    M = action_noise(SUCCESS)
    T = motion.transition_matrix(M).toarray()
    dense = np.zeros_like(T)
    for p in range(motion.n_poses):
        for a in range(N_ACTIONS):
            for e in range(N_ACTIONS):
                dense[p * N_ACTIONS + a, motion.next_pose[p, e]] += M[a, e]
    np.testing.assert_allclose(T, dense, atol=1e-12)


def test_transition_all_outcomes_distinct() -> None:
    motion = compile_motion(TINY, PATROLLER_CELLS)
    T = motion.transition_matrix(action_noise(SUCCESS))
    p = motion.pose(1, 1, Heading.E)  # free cell ahead
    outcomes = motion.next_pose[p]
    assert len(set(outcomes.tolist())) == N_ACTIONS
    for a in Action:
        row = T[p * N_ACTIONS + a].toarray().ravel()
        assert row[outcomes[a]] == pytest.approx(0.67)
        for e in Action:
            if e != a:
                assert row[outcomes[e]] == pytest.approx(0.0825)
        assert np.count_nonzero(row) == N_ACTIONS
        assert row.sum() == pytest.approx(1.0)


def test_transition_blocked_forward_merges_with_stop() -> None:
    motion = compile_motion(TINY, PATROLLER_CELLS)
    T = motion.transition_matrix(action_noise(SUCCESS))
    p = motion.pose(1, 1, Heading.N)  # facing the outer wall
    assert motion.next_pose[p, Action.FORWARD] == p

    def row(a: Action) -> np.ndarray:
        return T[p * N_ACTIONS + a].toarray().ravel()

    assert row(Action.STOP)[p] == pytest.approx(0.67 + 0.0825)
    assert row(Action.FORWARD)[p] == pytest.approx(0.67 + 0.0825)
    assert row(Action.TURN_LEFT)[p] == pytest.approx(2 * 0.0825)
    assert row(Action.TURN_LEFT)[motion.pose(1, 1, Heading.W)] == pytest.approx(0.67)
    assert row(Action.TURN_AROUND)[motion.pose(1, 1, Heading.S)] == pytest.approx(0.67)
    for a in Action:
        r = row(a)
        assert np.count_nonzero(r) == 4
        assert r.sum() == pytest.approx(1.0)


def test_transition_reliable_stop_row_is_one_hot() -> None:
    motion = compile_motion(TINY, SUBJECT_CELLS)
    T = motion.transition_matrix(action_noise(0.95, reliable_stop=True))
    for p in range(motion.n_poses):
        row = T[p * N_ACTIONS + Action.STOP].toarray().ravel()
        want = np.zeros(motion.n_poses)
        want[p] = 1.0
        np.testing.assert_array_equal(row, want)
    # other actions still fail sometimes
    p = motion.pose(1, 1, Heading.E)
    fwd = T[p * N_ACTIONS + Action.FORWARD].toarray().ravel()
    assert fwd[motion.next_pose[p, Action.FORWARD]] == pytest.approx(0.95)
    assert fwd[p] == pytest.approx(0.0125)


def test_transition_deterministic_when_success_is_one() -> None:
    motion = compile_motion(MAPS["hallway"], PATROLLER_CELLS)
    T = motion.transition_matrix(action_noise(1.0))
    assert T.nnz == motion.n_poses * N_ACTIONS
    cols = T.indices.reshape(motion.n_poses, N_ACTIONS)
    np.testing.assert_array_equal(cols, motion.next_pose)
    np.testing.assert_array_equal(T.data, 1.0)


def test_transition_rejects_bad_noise_shape() -> None:
    motion = compile_motion(TINY, PATROLLER_CELLS)
    with pytest.raises(ValueError, match="shape"):
        motion.transition_matrix(np.eye(4))
