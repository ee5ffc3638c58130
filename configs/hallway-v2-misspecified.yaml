# A study variant of the v2 hallway: the world's patrollers stall (as in hallway-v2), but L
# is told the paper's transition model, the intended action with probability 0.67 and
# otherwise one of the other four. Given that model, its learner, projection and planner
# predict a random walk of robots that in fact drive cyclic patrols; with the subject
# setting `dynamics: estimated` L estimates the model from its sightings instead.
extends: hallway-v2
name: hallway-v2-misspecified
patrollers:
  model: {success: 0.67, failure: uniform}
