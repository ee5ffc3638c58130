"""The batch projection simulator (mirl_learn.learners.projection) against the real world it mirrors."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2_contingency

import mirl_env
from mirl_env.world import PatrolWorld, WorldModel
from mirl_learn.learners.projection import occupancy, simulate, visit_counts

MODEL = mirl_env.world_model(mirl_env.load_config("hallway-v0"))
PAT = MODEL.patroller
# both on the bottom arm, facing each other 4 cells apart: they meet within a few steps
POSE0 = PAT.pose(16, 4, 1)
POSE1 = PAT.pose(16, 8, 3)


def _world_runs(model: WorldModel, poses: list[int], *, episodes: int, steps: int, seed: int):
    """Poses (E, steps + 1, N) and interaction starts per episode (E,) of the real world."""
    world = PatrolWorld(model)
    rng = np.random.default_rng(seed)
    out = np.zeros((episodes, steps + 1, len(poses)), dtype=np.int64)
    starts = np.zeros(episodes)
    for e in range(episodes):
        world.reset(rng, patroller_poses=poses)
        out[e, 0] = world.patrollers
        for i in range(steps):
            result = world.step(None, 1)
            starts[e] += sum(1 for inter in result.interactions if inter.step == 0)
            out[e, i + 1] = world.patrollers
    return out, starts


def _homogeneity_p(a: np.ndarray, b: np.ndarray, n_cells: int, min_count: int = 15) -> tuple[float, int]:
    """Chi-square test of homogeneity of two samples of cells; rare cells pooled in one bin."""
    ca, cb = np.bincount(a, minlength=n_cells), np.bincount(b, minlength=n_cells)
    total = ca + cb
    keep = total >= min_count
    table = np.array([ca[keep], cb[keep]])
    rest = np.array([ca[~keep].sum(), cb[~keep].sum()])
    if rest.sum() >= min_count:
        table = np.column_stack([table, rest])
    if table.shape[1] < 2:  # all mass on one cell in both samples: identical
        return 1.0, table.shape[1]
    return float(chi2_contingency(table).pvalue), table.shape[1]


def test_projected_occupancy_matches_the_world_statistically() -> None:
    steps = 60
    roll = simulate(
        MODEL,
        MODEL.true_policy,
        steps=steps,
        n_rollouts=4000,
        rng=np.random.default_rng(7),
        starts=[(POSE0, 0), (POSE1, 0)],
        interactions=True,
    )
    assert roll.poses.shape == (4000, steps + 1, 2)
    world_poses, world_starts = _world_runs(MODEL, [POSE0, POSE1], episodes=2000, steps=steps, seed=123)
    assert (roll.poses[:, 0] == [POSE0, POSE1]).all()
    tested = 0
    for t in (1, 3, 5, 10, 20, 30, 45, 60):
        for n in range(2):
            p, bins = _homogeneity_p(roll.poses[:, t, n] >> 2, world_poses[:, t, n] >> 2, PAT.n_cells)
            assert p > 1e-3, f"t={t}, patroller {n}: cell distributions differ (chi-square p={p:.2g}, {bins} bins)"
            tested += bins >= 2
    assert tested >= 12  # the test compared real distributions, not single cells

    # interaction rates: macro starts per rollout / episode
    inter = roll.interacting[:, :, 0]
    begins = inter.copy()
    begins[:, 1:] &= ~inter[:, :-1]
    sim_starts = begins.sum(axis=1).astype(float)
    assert world_starts.mean() > 0.5  # the start poses make interactions frequent
    se = np.sqrt(sim_starts.var(ddof=1) / len(sim_starts) + world_starts.var(ddof=1) / len(world_starts))
    assert abs(sim_starts.mean() - world_starts.mean()) < 4 * se, (sim_starts.mean(), world_starts.mean(), se)
    # both patrollers are in the same interactions
    assert (roll.interacting[:, :, 0] == roll.interacting[:, :, 1]).all()


def test_without_interactions_the_projection_ignores_meetings() -> None:
    roll = simulate(
        MODEL,
        MODEL.true_policy,
        steps=30,
        n_rollouts=200,
        rng=np.random.default_rng(0),
        starts=[(POSE0, 0), (POSE1, 0)],
        interactions=False,
    )
    assert not roll.interacting.any()
    on = simulate(
        MODEL,
        MODEL.true_policy,
        steps=30,
        n_rollouts=200,
        rng=np.random.default_rng(0),
        starts=[(POSE0, 0), (POSE1, 0)],
    )
    assert on.interacting.any()


def test_occupancy_rows_sum_to_one_and_visit_counts_add_up() -> None:
    roll = simulate(
        MODEL,
        MODEL.true_policy,
        steps=25,
        n_rollouts=300,
        rng=np.random.default_rng(1),
        starts=[(POSE0, 0), (POSE1, 10)],  # patroller 1 starts later: inactive before t = 10
    )
    occ = occupancy(roll, PAT.n_poses)
    assert occ.shape == (26, 2, PAT.n_poses)
    assert np.allclose(roll.weights.sum(), 1.0)
    assert (occ >= 0).all()
    assert np.allclose(occ[:, 0].sum(axis=1), 1.0)
    assert np.allclose(occ[:10, 1].sum(axis=1), 0.0)
    assert np.allclose(occ[10:, 1].sum(axis=1), 1.0)
    assert occ[0, 0, POSE0] == pytest.approx(1.0)
    assert occ[10, 1, POSE1] == pytest.approx(1.0)
    assert (roll.poses[:, :10, 1] == -1).all()
    assert (roll.executed[:, :10, 1] == -1).all()
    mu = visit_counts(roll, PAT.n_poses)
    assert mu.shape == (2, PAT.n_poses)
    assert np.allclose(mu.sum(axis=1), [26.0, 16.0])
    assert np.allclose(visit_counts(roll, PAT.n_poses, from_index=20).sum(axis=1), [6.0, 6.0])
    # occupancy is the empirical distribution of the rollouts' poses
    t = 17
    emp = np.bincount(roll.poses[:, t, 0], minlength=PAT.n_poses) / 300
    assert np.allclose(occ[t, 0], emp)


def test_unseen_patroller_starts_uniformly_on_hallway_poses() -> None:
    roll = simulate(MODEL, MODEL.true_policy, steps=3, n_rollouts=2000, rng=np.random.default_rng(2), starts=None)
    first = roll.poses[:, 0].ravel()
    assert np.isin(first, MODEL.patrol_start_poses).all()
    assert len(np.unique(first)) > 0.9 * len(MODEL.patrol_start_poses)


@pytest.mark.parametrize("seed", [0, 3, 6, 9, 10])
def test_conditioning_keeps_patrollers_off_watched_cells(seed: int) -> None:
    f, now = 0.3, 80
    model = mirl_env.world_model(mirl_env.load_config("hallway-v0").with_overrides(observability=f))
    watched = model.visible_patroller_cells(f)
    world = PatrolWorld(model, observability=f)
    world.reset(np.random.default_rng(seed))
    for _ in range(now):
        world.step(None, 1)
    # L's last sightings (None: never seen, uniform start), as the trial projects from them
    starts = [(p, t) if p >= 0 else None for p, t in zip(world.last_seen, world.last_seen_t, strict=True)]
    t0 = min((s[1] for s in starts if s is not None), default=0)
    assert now - t0 >= 10  # some patroller was out of view for a while
    kwargs = {"steps": now - t0 + 20, "n_rollouts": 500, "starts": starts, "t0": t0}
    cond = simulate(
        model, model.true_policy, rng=np.random.default_rng(3), watched_cells=watched, condition_until=now, **kwargs
    )
    assert cond.consistent
    begins = [t0 if s is None else s[1] for s in starts]
    checked = 0
    for n, begin in enumerate(begins):
        for i in range(cond.poses.shape[1]):
            t = cond.t0 + i
            if begin < t <= now:
                poses = cond.poses[:, i, n]
                assert (poses >= 0).all()
                assert not watched[poses >> 2].any(), f"patroller {n} on a watched cell at t={t}"
                checked += 1
    assert checked >= 10
    # without conditioning, the same projection does put patrollers in view in that window
    free = simulate(model, model.true_policy, rng=np.random.default_rng(3), **kwargs)
    n = int(np.argmin(begins))
    window = free.poses[:, begins[n] - t0 + 1 : now - t0 + 1, n]
    assert watched[window >> 2].any()


def test_conditioning_reports_when_no_rollout_is_consistent() -> None:
    everything = np.ones(PAT.n_cells, dtype=bool)
    roll = simulate(
        MODEL,
        MODEL.true_policy,
        steps=5,
        n_rollouts=50,
        rng=np.random.default_rng(0),
        starts=[(POSE0, 0), (POSE1, 0)],
        watched_cells=everything,
        condition_until=5,
    )
    assert roll.consistent is False


def test_simulation_is_deterministic_under_a_seed() -> None:
    def run(seed: int):
        return simulate(
            MODEL,
            MODEL.true_policy,
            steps=30,
            n_rollouts=100,
            rng=np.random.default_rng(seed),
            starts=[(POSE0, 0), None],
            equilibria=[("stop", "sidestep"), ("sidestep", "turn_around")],
            equilibrium_weights=[0.5, 0.5],
        )

    a, b, c = run(11), run(11), run(12)
    assert np.array_equal(a.poses, b.poses)
    assert np.array_equal(a.executed, b.executed)
    assert np.array_equal(a.interacting, b.interacting)
    assert not np.array_equal(a.poses, c.poses)


def test_rollout_equilibria_select_the_macros() -> None:
    # a head-on meeting two cells apart: the interaction starts on the first step
    p0, p1 = PAT.pose(16, 4, 1), PAT.pose(16, 6, 3)
    assert MODEL.interaction.partners[p0, p1]
    roll = simulate(
        MODEL,
        MODEL.true_policy,
        steps=3,
        n_rollouts=2,
        rng=np.random.default_rng(0),
        starts=[(p0, 0), (p1, 0)],
        equilibria=[("stop", "sidestep"), ("turn_around", "sidestep")],
        rollout_equilibria=[0, 1],
    )
    assert roll.interacting.all()
    F, S, TA = 0, 1, 4
    assert roll.executed[0, :, 0].tolist() == [S, S, S]
    assert roll.executed[0, :, 1].tolist() == [F, F, F]
    assert roll.executed[1, :, 0].tolist() == [TA, F, F]
    assert roll.executed[1, :, 1].tolist() == [F, F, F]


@pytest.mark.parametrize(
    "kwargs",
    [
        {"policies": np.zeros((2, 7), dtype=int)},
        {"policies": np.zeros(124, dtype=int)},
        {"steps": -1},
        {"n_rollouts": 0},
        {"starts": [(0, 0)]},
        {"starts": [(0, 0), (0, 3)], "t0": 5},
        {"equilibrium_weights": [1.0, 2.0]},
        {"equilibrium_weights": [-1.0]},
        {"rollout_equilibria": [0, 0, 0]},
        {"rollout_equilibria": [1, 1, 1, 1]},
        {"watched_cells": np.zeros(5, dtype=bool), "condition_until": 3},
    ],
)
def test_bad_arguments_raise_value_error(kwargs: dict) -> None:
    args = {"policies": MODEL.true_policy, "steps": 5, "n_rollouts": 4, "rng": np.random.default_rng(0)}
    args.update(kwargs)
    policies = args.pop("policies")
    with pytest.raises(ValueError):  # noqa: PT011 - the message varies with the argument
        simulate(MODEL, policies, **args)
