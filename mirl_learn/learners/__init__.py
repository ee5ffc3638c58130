"""The learners and the tabular math they stand on.

* the MDP math: :mod:`.mdp` (tabular MDPs over sparse transitions), :mod:`.solvers`
  (value and policy iteration, soft value iteration, visitation), :mod:`.features`
  (feature expectations, optionally over observed states), :mod:`.games` (normal-form
  games, pure Nash equilibria), :mod:`.sphere` (quasi-random directions for the screens);
* what L saw as learning data: :mod:`.observations`; the patrollers' Monte Carlo
  projection over the batch stepper: :mod:`.projection`;
* the learners, each returning a :class:`~.learned.Learned`: :mod:`.maxent` (maximum causal
  entropy IRL, the reference), :mod:`.mirl` (mIRL* and mIRL*+Interaction, on the objective
  of :mod:`.objective` and the searches of :mod:`.search`), :mod:`.em` (mirl-em: the
  occluded stretches as hidden data, over the chains of :mod:`.chains`), :mod:`.dynamics`
  (the patrollers' transition noise estimated from the sightings), :mod:`.evidence` (how
  well each candidate equilibrium explains the sightings);
* how well a learned model matches the truth: :mod:`.metrics`.
"""
