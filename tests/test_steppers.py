"""The scalar stepper (PatrolWorld) and the batch stepper (BatchPatrol) are one rule.

Fed the same uniforms from the same poses, they must give identical trajectories, step by
step: poses, executed actions and who runs an interaction macro, on both maps and on a
config whose macros differ in length (and with several profiles in one batch).
"""

from __future__ import annotations

import numpy as np
import pytest

from mirl_env import EnvConfig, PatrolWorld, load_config, world_model
from mirl_env.batch import BatchPatrol
from mirl_env.constants import Action
from mirl_env.interaction import compile_interaction
from mirl_env.model import NoiseSampler, action_noise
from mirl_env.pairstate import PairMachine
from mirl_env.world import WorldModel
from mirl_learn.learners.observations import from_sightings

#: Macros of three different lengths: stop 1 step, sidestep 2, turn_around 3.
UNEVEN = {"stop": ["stop"], "sidestep": ["forward", "forward"], "turn_around": ["turn_around", "forward", "forward"]}


def _uneven(equilibrium: tuple[str, str] = ("stop", "sidestep")) -> EnvConfig:
    return load_config("hallway-v0").with_overrides(interaction__macros=UNEVEN, equilibrium=list(equilibrium))


def _run_both(models: list[WorldModel], profiles: list[tuple[str, str]], *, steps: int, seed: int) -> tuple[int, int]:
    """Step world b (model ``models[b]``) and batch world b side by side; assert equality.

    Returns (steps compared, interaction steps seen)."""
    base = models[0]
    B, N = len(models), len(base.agents)
    rng = np.random.default_rng(seed)
    start = base.patrol_start_poses[rng.integers(0, len(base.patrol_start_poses), size=(B, N))]
    uniforms = rng.random((steps, B, N + 1))
    batch = BatchPatrol(base, B, profiles=profiles)
    batch.profile[:] = [profiles.index(tuple(m.config.interaction.equilibrium)) for m in models]
    batch.poses[:] = start
    worlds = [PatrolWorld(m) for m in models]
    for b, w in enumerate(worlds):
        w.reset(np.random.default_rng(0), patroller_poses=start[b].tolist())
    policy = base.true_policy
    interacting_steps = 0
    for t in range(steps):
        intended = policy[np.arange(N)[None, :], batch.poses]
        executed, interacting = batch.step(intended, uniforms[t, :, :N])
        for b, w in enumerate(worlds):
            r = w.step(None, int(Action.STOP), uniforms=uniforms[t, b].tolist())
            flags = [False] * N
            for inter in r.interactions:
                for i in inter.agents:
                    flags[i] = True
            assert w.patrollers == batch.poses[b].tolist(), f"world {b} step {t}: poses differ"
            assert r.executed == executed[b].tolist(), f"world {b} step {t}: executed actions differ"
            assert flags == interacting[b].tolist(), f"world {b} step {t}: interaction flags differ"
        interacting_steps += int(interacting.any(axis=1).sum())
    return steps * B, interacting_steps


@pytest.mark.parametrize("name", ["hallway-v0", "office-v0"])
def test_scalar_and_batch_steppers_agree(name: str) -> None:
    model = world_model(load_config(name))
    compared, interacting = _run_both([model] * 16, [tuple(model.config.interaction.equilibrium)], steps=650, seed=1)
    assert compared >= 10_000
    assert interacting >= 30, f"only {interacting} interaction steps: the test would not exercise the rule"


def test_steppers_agree_with_macros_of_different_lengths_and_mixed_profiles() -> None:
    profiles = [("stop", "sidestep"), ("turn_around", "sidestep"), ("sidestep", "sidestep")]
    models = [world_model(_uneven(profiles[b % 3])) for b in range(15)]
    assert sorted({m.interaction.length(tuple(m.config.interaction.equilibrium)) for m in models}) == [2, 3]
    compared, interacting = _run_both(models, profiles, steps=700, seed=2)
    assert compared >= 10_000
    assert interacting >= 30


def test_an_interaction_lasts_its_profiles_length() -> None:
    cfg = _uneven(("stop", "sidestep"))
    model = world_model(cfg)
    rule = model.interaction
    assert rule.length(("stop", "sidestep")) == 2
    assert rule.length(("turn_around", "sidestep")) == 3
    assert rule.macro_table[rule.strategy_index("stop")].tolist() == [Action.STOP] * 3
    # two patrollers facing each other at distance 2 on the hallway's bottom row
    p, q = np.argwhere(rule.partners.toarray())[0]
    world = PatrolWorld(model)
    world.reset(np.random.default_rng(0), patroller_poses=[int(p), int(q)])
    runs = [bool(world.step(None, int(Action.STOP)).interactions) for _ in range(6)]
    assert runs[:3] == [True, True, False]


def test_noise_sampler_draws_the_noise_distribution() -> None:
    M = action_noise(0.67)
    sampler = NoiseSampler.from_noise(M)
    rng = np.random.default_rng(0)
    intended = np.repeat(np.arange(5), 40_000)
    executed = sampler.sample(intended, rng.random(len(intended)))
    freq = np.zeros((5, 5))
    np.add.at(freq, (intended, executed), 1.0)
    freq /= 40_000
    assert np.abs(freq - M).max() < 0.01
    # the intended action comes first: small uniforms keep it
    assert sampler.sample(np.arange(5), np.zeros(5)).tolist() == list(range(5))
    # an impossible outcome is never drawn, not even at u just below 1
    stop_safe = NoiseSampler.from_noise(action_noise(0.9, reliable_stop=True))
    assert stop_safe.sample([Action.STOP] * 3, [0.0, 0.5, 1 - 1e-12]).tolist() == [Action.STOP] * 3


def test_macros_whose_first_actions_collide_are_refused() -> None:
    from mirl_env.config import ConfigError

    with pytest.raises(ConfigError, match="both start with 'forward'"):
        load_config("hallway-v0").with_overrides(interaction__macros={"stop": ["forward"]})
    with pytest.raises(ConfigError, match="1 to 3 actions"):
        load_config("hallway-v0").with_overrides(interaction__macros={"stop": ["stop"] * 4})
    model = world_model(load_config("hallway-v0"))
    with pytest.raises(ValueError, match="both start with FORWARD"):
        compile_interaction(
            model.grid_map, model.patroller, macros={s: [Action.FORWARD] for s in model.interaction.strategies}
        )


def test_from_sightings_uses_the_observed_profiles_length() -> None:
    """L reads an interaction's length off the profile it saw, not the world's true one."""
    seen_model = world_model(_uneven(("turn_around", "sidestep")).with_overrides(observability=1.0))
    # L's model of the world claims the true profile is (stop, sidestep), 2 steps long
    learner_model = world_model(_uneven(("stop", "sidestep")).with_overrides(observability=1.0))
    rule = seen_model.interaction
    nxt = seen_model.patroller.next_pose

    def free_behind(pose: int) -> bool:  # turning around and two steps forward all move
        a = nxt[pose, Action.TURN_AROUND]
        b = nxt[a, Action.FORWARD]
        return bool(b != a and nxt[b, Action.FORWARD] != b)

    p, q = next((p, q) for p, q in np.argwhere(rule.partners.toarray()) if free_behind(p) and free_behind(q))
    world = PatrolWorld(seen_model)
    world.reset(np.random.default_rng(3), patroller_poses=[int(p), int(q)])
    sightings = [list(world.patrollers)]
    for _ in range(8):
        world.step(None, int(Action.STOP))
        sightings.append(list(world.patrollers))
    obs = from_sightings(learner_model, np.array(sightings).T, learner_model.visible(1.0))
    assert [i.profile for i in obs.interactions] == [("turn_around", "sidestep")]
    marked = [obs.pair_times[n][obs.in_interaction[n]].tolist() for n in range(2)]
    # turn_around's 3 steps are all identifiable moves; they are all marked
    assert marked[0] == [0, 1, 2]


def _advance_cases() -> list[tuple[str, BatchPatrol, np.ndarray]]:
    """(name, batch, policies): batches stepped a while, so that some worlds are mid-macro or
    cooling down when :meth:`BatchPatrol.advance` takes over, and some patrollers inactive."""
    rng = np.random.default_rng(7)
    cases = []
    for name in ("hallway", "office", "hallway-v2"):
        model = world_model(load_config(name))
        cases.append((name, BatchPatrol(model, 64, sampler=model.model_sampler), model.true_policy))
    uneven = world_model(_uneven())
    profiles = [("stop", "sidestep"), ("turn_around", "sidestep"), ("sidestep", "sidestep")]
    mixed = BatchPatrol(uneven, 96, profiles=profiles)
    mixed.profile[:] = rng.integers(0, len(profiles), size=96)
    cases.append(("uneven-mixed", mixed, uneven.true_policy))
    cases.append(("no-interactions", BatchPatrol(uneven, 32, interactions=False), uneven.true_policy))
    exact = NoiseSampler.from_noise(action_noise(1.0))
    cases.append(("noiseless", BatchPatrol(uneven, 32, sampler=exact), uneven.true_policy))
    three = uneven.true_policy[[0, 1, 0]]
    cases.append(("three-patrollers", BatchPatrol(uneven, 48, n_patrollers=3), three))
    for _, batch, pi in cases:
        model = batch.model
        N = batch.n_patrollers
        batch.poses[:] = model.patrol_start_poses[
            rng.integers(0, len(model.patrol_start_poses), size=batch.poses.shape)
        ]
        for _ in range(int(rng.integers(5, 40))):
            batch.step(pi[np.arange(N)[None, :], batch.poses], rng.random(batch.poses.shape))
        batch.poses[rng.random(batch.n_worlds) < 0.1, N - 1] = -1  # a patroller not yet placed
        inactive = (batch.poses < 0).any(axis=1)
        batch.macro_step[inactive] = -1
        batch.partner[inactive] = -1
        batch.cooldown[inactive] = 0
    return cases


@pytest.mark.parametrize("case", range(7))
def test_advance_is_the_step_repeated(case: int) -> None:
    """Many steps at once (:meth:`BatchPatrol.advance`) give :meth:`step`'s poses, step by
    step, and leave every world in the same state, from mid-macro and cooling starts."""
    name, batch, pi = _advance_cases()[case]
    B, N = batch.poses.shape
    if N == 2:  # the two-patroller machine takes these (not the step-by-step fallback)
        rule = batch.model.interaction
        machine = PairMachine(
            rule,
            rule.profile_indices(batch.profiles),
            rule.profile_lengths(batch.profiles),
            batch.model.patroller.next_pose,
        )
        assert machine.states(batch, interacts=batch.interacts) is not None, name
    if name not in ("no-interactions", "noiseless"):  # (noiseless patrols need not meet)
        assert (batch.macro_step >= 0).any(), f"{name}: no world starts mid-macro"
    u = np.random.default_rng(case).random((120, B, N))
    fast, slow = batch.copy(), batch.copy()
    traj = fast.advance(pi, u)
    assert traj.shape == (B, 121, N)
    interacting = 0
    for i in range(120):
        assert (traj[:, i] == slow.poses).all(), f"{name}: poses differ at step {i}"
        _, inter = slow.step(pi[np.arange(N)[None, :], np.maximum(slow.poses, 0)], u[i])
        interacting += int(inter.sum())
    assert (traj[:, 120] == slow.poses).all()
    for field in BatchPatrol._STATE:
        assert (getattr(fast, field) == getattr(slow, field)).all(), f"{name}: {field} differs after the run"
    if name not in ("no-interactions", "noiseless"):
        assert interacting > 0, f"{name}: no interaction to exercise the rule"


def test_advance_checks_its_arguments() -> None:
    model = world_model(load_config("hallway"))
    batch = BatchPatrol(model, 4)
    with pytest.raises(ValueError, match="policies have shape"):
        batch.advance(model.true_policy[:1], np.zeros((3, 4, 2)))
    with pytest.raises(ValueError, match="uniforms have shape"):
        batch.advance(model.true_policy, np.zeros((3, 5, 2)))
