"""mirl-em (mirl_learn.learners.em): the E-step against brute-force enumeration of the generative
story, EM's likelihood trace, its reduction to MaxEnt under full observation, the method."""

from __future__ import annotations

import numpy as np
import pytest

from mirl_env.config import load_config
from mirl_env.model import action_noise
from mirl_env.world import world_model
from mirl_learn.errors import UsageError
from mirl_learn.learners.chains import Block, Chains, smooth
from mirl_learn.learners.dynamics import em_with_noise, estimated_model, noise_step
from mirl_learn.learners.em import EM_L2, _soft_policy, em_fit, screen_starts
from mirl_learn.learners.maxent import maxent_irl
from mirl_learn.learners.mdp import patroller_mdp
from mirl_learn.learners.observations import watch_from_start
from mirl_learn.subject.methods import get_method

# A ring of 4 poses and 3 actions: 0 steps forward, 1 stays, 2 steps back.
RING = np.array([[(p + 1) % 4, p, (p - 1) % 4] for p in range(4)])


def _brute_force(
    next_pose: np.ndarray,
    noise: np.ndarray,
    watched: np.ndarray,
    block: Block,
    pi: np.ndarray,
    cooldown: int,
    jump: float,
) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """The generative story of mirl_learn.learners.em, path by path: (likelihood, counts (P, A) of
    intended actions where the policy acted, pose posterior (T+1, P), free posterior)."""
    P, A = next_pose.shape
    y = block.sightings
    T = len(y) - 1

    def emits(t: int, pose: int) -> bool:
        return pose == y[t] if y[t] >= 0 else not watched[pose]

    def after_macro() -> tuple:
        return ("cool", 0) if cooldown else ("free",)

    def moves(t: int, state: tuple, pose: int):
        """(probability, next state, next pose, intended action or None) of one step."""
        for q in range(P):
            yield jump / P, ("free",), q, None
        keep = 1.0 - jump
        kind = state[0]
        if kind == "free":
            free = 1.0 - sum(block.hazards[r, t, pose] for r in range(len(block.macros)))
            for r, macro in enumerate(block.macros):
                nxt_state = ("macro", r, 1) if len(macro) > 1 else after_macro()
                yield keep * block.hazards[r, t, pose], nxt_state, next_pose[pose, macro[0]], None
            for a in range(A):
                for e in range(A):
                    yield keep * free * pi[pose, a] * noise[a, e], ("free",), next_pose[pose, e], a
        elif kind == "macro":
            _, r, j = state
            macro = block.macros[r]
            nxt_state = ("macro", r, j + 1) if j + 1 < len(macro) else after_macro()
            yield keep, nxt_state, next_pose[pose, macro[j]], None
        else:
            c = state[1]
            nxt_state = ("cool", c + 1) if c + 1 < cooldown else ("free",)
            for a in range(A):
                for e in range(A):
                    yield keep * pi[pose, a] * noise[a, e], nxt_state, next_pose[pose, e], a

    total = 0.0
    counts = np.zeros((P, A))
    pose_post = np.zeros((T + 1, P))
    free_post = np.zeros((T + 1, P))

    def walk(t: int, state: tuple, pose: int, prob: float, path: list) -> None:
        nonlocal total
        if prob == 0.0:
            return
        if t == T:
            total += prob
            for k, (st, ps, act) in enumerate(path):
                pose_post[k, ps] += prob
                if st[0] == "free":
                    free_post[k, ps] += prob
                if act is not None:
                    counts[ps, act] += prob
            return
        for p, nxt_state, nxt_pose, act in moves(t, state, pose):
            if p > 0.0 and emits(t + 1, nxt_pose):
                walk(
                    t + 1, nxt_state, nxt_pose, prob * p, [*path[:-1], (state, pose, act), (nxt_state, nxt_pose, None)]
                )

    for s in range(P):
        if emits(0, s):
            walk(0, ("free",), s, 1.0 / P, [(("free",), s, None)])
    return total, counts / total, pose_post / total, free_post / total


@pytest.mark.parametrize("jump", [0.0, 0.05])
def test_the_e_step_matches_brute_force_enumeration(jump: float) -> None:
    rng = np.random.default_rng(0)
    noise = np.array([[0.8, 0.2, 0.0], [0.0, 1.0, 0.0], [0.0, 0.3, 0.7]])
    watched = np.array([True, False, False, True])
    pi = rng.dirichlet(np.ones(3), size=4)
    T = 5
    sightings = np.array([0, -1, -1, 3, -1, 3])
    hazards = rng.uniform(0.0, 0.4, size=(2, T, 4))
    blocks = [
        Block(sightings),  # no interaction
        Block(sightings, ((2, 1),), hazards[:1]),  # one role, a 2-step macro
        Block(sightings, ((0, 0), (1,)), hazards),  # two roles, macros of 2 and 1 steps
    ]
    cooldown = 2
    got = smooth(RING, noise, watched, blocks, [pi] * len(blocks), cooldown=cooldown, jump=jump)
    for blk, sm in zip(blocks, got, strict=True):
        like, counts, pose, free = _brute_force(RING, noise, watched, blk, pi, cooldown if blk.macros else 0, jump)
        assert sm.log_likelihood == pytest.approx(np.log(like), abs=1e-10)
        np.testing.assert_allclose(sm.counts, counts, atol=1e-10)
        np.testing.assert_allclose(sm.pose, pose, atol=1e-10)
        np.testing.assert_allclose(sm.free, free, atol=1e-10)
        assert sm.pose.sum(axis=1) == pytest.approx(np.ones(T + 1))


def test_the_e_step_puts_the_occluded_poses_where_the_sightings_allow() -> None:
    """Forward-only, seen at 0 and at 2 with pose 1 unwatched: the patroller was at 1."""
    forward = np.array([[(p + 1) % 4] * 3 for p in range(4)])
    watched = np.array([True, False, True, True])
    (sm,) = smooth(forward, np.eye(3), watched, [Block(np.array([0, -1, 2]))], [np.full((4, 3), 1 / 3)], jump=0.0)
    np.testing.assert_allclose(sm.pose[1], [0, 1, 0, 0])
    assert sm.counts.sum() == pytest.approx(2.0)


def test_a_record_the_model_cannot_produce_has_zero_likelihood_without_jumps() -> None:
    """From 2 the ring reaches 1, 2 or 3, never 0: impossible without a jump, possible with one."""
    watched = np.ones(4, dtype=bool)
    blk = [Block(np.array([2, 0]))]
    pi = [np.full((4, 3), 1 / 3)]
    with np.errstate(divide="ignore", invalid="ignore"):
        (never,) = smooth(RING, np.eye(3), watched, blk, pi, jump=0.0)
    (rare,) = smooth(RING, np.eye(3), watched, blk, pi, jump=0.01)
    assert never.log_likelihood == -np.inf
    assert rare.log_likelihood == pytest.approx(np.log(0.25 * 0.01 / 4))


def test_smooth_rejects_bad_input() -> None:
    pi = [np.full((4, 3), 1 / 3)]
    noise, watched = np.eye(3), np.ones(4, dtype=bool)
    with pytest.raises(ValueError, match="jump"):
        smooth(RING, noise, watched, [Block(np.array([0, 1]))], pi, jump=1.0)
    with pytest.raises(ValueError, match="hazards have shape"):
        smooth(RING, noise, watched, [Block(np.array([0, 1]), ((0,),), np.zeros((1, 5, 4)))], pi)
    with pytest.raises(ValueError, match="sightings must be poses"):
        smooth(RING, noise, watched, [Block(np.array([0, 7]))], pi)
    with pytest.raises(ValueError, match="at most 1"):
        smooth(RING, noise, watched, [Block(np.array([0, 1]), ((0,),), np.full((1, 1, 4), 1.5))], pi)


@pytest.fixture(scope="module")
def hallway():
    return world_model(load_config("hallway-v1"))


@pytest.mark.parametrize(("observability", "steps", "seed"), [(0.29, 80, 5), (0.14, 50, 2), (1.0, 60, 1)])
def test_em_never_lowers_the_likelihood(hallway, observability: float, steps: int, seed: int) -> None:
    obs = watch_from_start(hallway, observability, steps, seed)
    fit = em_fit(hallway, obs, max_iter=6, tol=0.0)
    assert len(fit.trace) == fit.iterations + 1
    assert np.all(np.diff(fit.trace) >= -1e-8 * max(1.0, abs(fit.trace[0]))), fit.trace
    assert fit.trace[-1] > fit.trace[0]  # and it does move
    learned = fit.learned
    assert learned.policies.shape == hallway.true_policy.shape
    assert learned.equilibrium_weights.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(np.linalg.norm(learned.weights, axis=1), 1.0)


@pytest.mark.parametrize("l2", [EM_L2, 0.1])
def test_with_every_step_seen_and_no_noise_em_is_maxent(l2: float) -> None:
    """Every pose seen, noise-free moves: the sightings' likelihood is MaxEnt's on the
    pairs, so its fit (at the same penalty) both wins the start's screen and is EM's end."""
    cfg = load_config("hallway-v1").with_overrides(patrollers__success=1.0, interactions=False)
    model = world_model(cfg)
    obs = watch_from_start(model, 1.0, 60, 3)
    fit = em_fit(model, obs, jump=0.0, max_iter=5, l2=l2)
    assert fit.converged
    assert fit.iterations <= 2
    for n in range(len(model.agents)):
        pairs = obs.policy_pairs(n, without_interactions=False)
        ref = maxent_irl(patroller_mdp(model, n), model.phi, pairs, l2=l2)
        np.testing.assert_allclose(fit.theta[n], ref.weights, atol=1e-4)
        np.testing.assert_array_equal(fit.learned.policies[n], ref.policy)
    assert not fit.learned.interactions
    assert len(fit.learned.equilibria) == 0


def test_a_seen_interaction_is_the_only_candidate(hallway) -> None:
    seed = next(s for s in range(40) if watch_from_start(hallway, 1.0, 120, s).interactions)
    obs = watch_from_start(hallway, 1.0, 120, seed)
    learned = get_method("mirl-em").learn(hallway, obs)
    assert learned.method == "mirl-em"
    assert learned.equilibria == sorted({i.profile for i in obs.interactions})
    assert learned.equilibrium == tuple(hallway.config.interaction.equilibrium)


def test_em_gains_on_its_start_where_l_sees_little(hallway) -> None:
    """At observability 0.29 after 200 steps the occluded stretches carry what MaxEnt on
    the seen pairs misses: on these seeds EM's policies agree with the truth on more poses."""
    gains = []
    for seed in (10, 12):
        obs = watch_from_start(hallway, 0.29, 200, seed)
        em = get_method("mirl-em").learn(hallway, obs)
        start = get_method("maxent").learn(hallway, obs)
        gains.append(
            float((em.policies == hallway.true_policy).mean() - (start.policies == hallway.true_policy).mean())
        )
    assert min(gains) > 0.02, gains


def test_the_forward_pass_alone_gives_the_smoothings_likelihoods(hallway) -> None:
    """``Chains.log_likelihood`` (the start's screen) is ``smooth``'s log p(y), block by
    block, interactions and jumps included."""
    obs = watch_from_start(hallway, 0.29, 60, 4)
    rng = np.random.default_rng(0)
    P, A = hallway.patroller.next_pose.shape
    T = obs.n_steps
    macros = ((1, 1, 0),)
    blocks = [
        Block(obs.sightings[0]),
        Block(obs.sightings[1], macros, np.full((1, T, P), 0.05)),
        Block(obs.sightings[1]),
    ]
    chains = Chains(hallway.patroller.next_pose, hallway.model_noise, obs.observed_states, blocks, cooldown=2)
    pis = [rng.dirichlet(np.ones(A), size=P) for _ in blocks]
    ll = chains.log_likelihood(pis)
    assert ll.shape == (3,)
    np.testing.assert_allclose(ll, [s.log_likelihood for s in chains.smooth(pis)], rtol=1e-12)
    assert ll[1] != pytest.approx(ll[2])  # the interaction's macro is in the chain


@pytest.mark.parametrize(("observability", "steps", "seed"), [(0.14, 200, 2), (0.29, 50, 7)])
def test_the_screened_start_explains_the_sightings_at_least_as_well(hallway, observability, steps, seed) -> None:
    obs = watch_from_start(hallway, observability, steps, seed)
    mdps = [patroller_mdp(hallway, n) for n in range(2)]
    start = np.array(
        [
            maxent_irl(mdps[n], hallway.phi, obs.policy_pairs(n, without_interactions=True), l2=EM_L2).weights
            for n in range(2)
        ]
    )
    kw = {"l2": EM_L2, "jump": 1e-4}
    chosen = screen_starts(hallway, obs, mdps, start, samples=32, seed=0, **kw)
    again = screen_starts(hallway, obs, mdps, start, samples=32, seed=0, **kw)
    np.testing.assert_array_equal(chosen, again)  # deterministic under its seed
    blocks = [Block(obs.sightings[n]) for n in range(2)]
    chains = Chains(hallway.patroller.next_pose, hallway.model_noise, obs.observed_states, blocks)

    def score(theta):
        ll = chains.log_likelihood([_soft_policy(mdps[n], hallway.phi, theta[n]) for n in range(2)])
        return ll - 0.5 * EM_L2 * (theta**2).sum(axis=1)

    assert np.all(score(chosen) >= score(start))
    assert np.any(score(chosen) > score(start) + 1.0)  # here the screen does find better starts
    np.testing.assert_array_equal(screen_starts(hallway, obs, mdps, start, samples=0, seed=0, **kw), start)


def test_the_screen_lifts_em_where_l_sees_little(hallway) -> None:
    """At observability 0.14 after 200 steps EM from the MaxEnt fit stalls on a lower peak
    than EM from the screened start on these (tuning) seeds: higher likelihood, and
    policies that agree with the truth on more poses."""
    for seed in (2, 12):
        obs = watch_from_start(hallway, 0.14, 200, seed)
        plain, screened = em_fit(hallway, obs, samples=0), em_fit(hallway, obs)
        assert screened.trace[-1] > plain.trace[-1] + 1.0, (seed, plain.trace[-1], screened.trace[-1])
        gain = (screened.learned.policies == hallway.true_policy).mean() - (
            plain.learned.policies == hallway.true_policy
        ).mean()
        assert gain > 0.02, (seed, gain)


def test_mirl_em_checks_its_screen_options(hallway) -> None:
    with pytest.raises(UsageError, match="samples"):
        get_method("mirl-em", samples=-1)
    with pytest.raises(ValueError, match="samples"):
        em_fit(hallway, watch_from_start(hallway, 1.0, 5, 0), samples=-1)


@pytest.mark.parametrize(("success", "failure"), [(0.9, "stall"), (0.67, "uniform"), (0.75, "stall")])
def test_the_noise_step_recovers_the_noise_of_expected_moves(success: float, failure: str) -> None:
    intended = np.array([40.0, 25.0, 25.0, 5.0, 30.0])  # how often each action was intended
    moves = intended[:, None] * action_noise(success, failure=failure)
    assert noise_step(moves) == (pytest.approx(success), failure)
    assert noise_step(moves, failures=("uniform",))[1] == "uniform"
    with pytest.raises(ValueError, match="no failure model"):
        noise_step(moves, failures=())


def test_em_re_estimates_a_wrong_noise_model_from_the_sightings() -> None:
    """L told the paper's uniform 0.67 about robots that stall at 0.9 (the misspecified
    hallway): with ``noise: em`` EM ends with a stalling model near 0.9, the sightings are
    likelier under it than under the told one and at least as likely as under the
    consecutive sightings' estimate alone, and the fit's model is that one; with the noise
    given it keeps 0.67."""
    model = world_model(load_config("hallway-v2-misspecified"))
    assert model.model_noise[0, 0] == pytest.approx(0.67)
    for seed in (0, 1):
        obs = watch_from_start(model, 0.43, 200, seed)
        given, em = em_fit(model, obs), em_with_noise(model, obs)
        assert given.learned.noise is None
        assert given.model is model
        assert em.learned.noise is not None
        success, failure = em.learned.noise
        assert failure == "stall"
        assert abs(success - 0.9) <= 0.06, em.learned.noise
        np.testing.assert_allclose(em.model.model_noise, action_noise(success, failure="stall"))
        assert em.log_likelihood > given.log_likelihood + 10.0
        assert em.log_likelihood >= em_fit(estimated_model(model, obs)[0], obs).log_likelihood
        assert any("re-estimated the patrollers' noise" in n for n in em.learned.notes)
    with pytest.raises(ValueError, match="rounds"):
        em_with_noise(model, obs, rounds=-1)
    with pytest.raises(UsageError, match="noise must be one of"):
        get_method("mirl-em", noise="learned")
