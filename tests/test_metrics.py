"""What the two accuracies of mirl_learn.learners.metrics count, on learned models made by hand."""

from __future__ import annotations

import numpy as np
import pytest

from mirl_env.config import EnvConfig
from mirl_env.world import WorldModel, resolve_config, world_model
from mirl_learn.learners.learned import Learned
from mirl_learn.learners.metrics import accuracy_states, behaviour_accuracy, policy_agreement


@pytest.fixture(scope="module")
def model() -> WorldModel:
    return world_model(resolve_config(config="hallway-v2"))


def _learned(model: WorldModel, equilibrium: tuple[str, str] | None) -> Learned:
    """The true policies; the given equilibrium as the only candidate (None: no interactions)."""
    if equilibrium is None:
        return Learned(policies=np.asarray(model.true_policy).copy(), interactions=False)
    return Learned(
        policies=np.asarray(model.true_policy).copy(),
        interactions=True,
        equilibria=[equilibrium],
        equilibrium_weights=np.ones(1),
    )


def test_accuracy_states_counts_poses_and_interaction_states(model: WorldModel) -> None:
    states = accuracy_states(model)
    assert states["poses"] == model.true_policy.shape[1]
    assert states["interaction_states"] == model.interaction.partners.nnz > 0


def test_the_accuracies_differ_by_the_interaction_states(model: WorldModel) -> None:
    """True policies with a wrong equilibrium: policy agreement is 1, and behaviour accuracy
    of the patroller whose strategy is wrong is poses / (poses + interaction states)."""
    P, I = accuracy_states(model).values()
    true = model.config.interaction.equilibrium
    assert true == ("stop", "sidestep")
    right = behaviour_accuracy(model, _learned(model, true))
    assert right == {"patroller_0": 1.0, "patroller_1": 1.0, "joint": 1.0}
    wrong = behaviour_accuracy(model, _learned(model, ("turn_around", "sidestep")))  # its first action is a turn
    assert wrong["patroller_0"] == pytest.approx(P / (P + I))
    assert wrong["patroller_1"] == 1.0
    assert wrong["joint"] == pytest.approx((2 * P + I) / (2 * (P + I)))
    for n in range(2):
        assert policy_agreement(model.true_policy[n], model.true_policy[n]) == 1.0


def test_a_world_without_interactions_has_no_interaction_states() -> None:
    data = resolve_config(config="hallway-v2").model_dump()
    data["interaction"]["enabled"] = False
    data["name"] = "hallway-v2-no-interactions"
    model = world_model(EnvConfig.from_dict(data))
    assert accuracy_states(model)["interaction_states"] == 0
    learned = _learned(model, None)
    learned.policies[0, :10] = (model.true_policy[0, :10] + 1) % 5  # ten wrong actions
    lba = behaviour_accuracy(model, learned)
    assert lba["patroller_0"] == policy_agreement(learned.policies[0], model.true_policy[0]) < 1
    assert lba["patroller_1"] == 1.0
