# A study variant of the v1 hallway: the world's patrollers stall (as in hallway-v1), but L
# assumes the paper's transition model, the intended action with probability 0.67 and
# otherwise one of the other four. Its learner, projection and planner then predict a random
# walk of robots that in fact drive cyclic patrols.
extends: hallway-v1
name: hallway-v1-misspecified
patrollers:
  model: {success: 0.67, failure: uniform}
