# The v1 office (mirl/Penetrate-Office-v1, mirl/Patrol-Office-v1): the paper's larger
# environment (Fig. 3), with patrollers that drive like the paper's robots. Differences from
# v0 (office-v0.yaml, the paper's uniform 33% noise):
#   * execution noise: an action fails with probability 0.1 and a failed action stalls
#     (STOP); L's model of that noise is the world's own (patrollers.model is null);
#   * the authors' boydright reward features and weights: moved 1, not in the hallway
#     (in_room) -1, turn around at the hallways' ends 0.1, enter a room 0, leave a room 0;
#     discount 0.99 (tests/test_patrols.py checks that the patrols are cyclic).
name: office-v1
map: office
max_steps: 600

patrollers:
  success: 0.9
  failure: stall
  model: null
  discount: 0.99
  zones:
    ends: [[6, 1, 6, 2], [14, 1, 14, 2]]   # west ends of the two hallways
  features: [moved, in_room, turn_around@ends, enter_room, leave_room]
  agents:
    patroller_0:
      weights: {moved: 1.0, in_room: -1.0, turn_around@ends: 0.1, enter_room: 0.0, leave_room: 0.0}
    patroller_1:
      weights: {moved: 1.0, in_room: -1.0, turn_around@ends: 0.1, enter_room: 0.0, leave_room: 0.0}

interaction:
  enabled: true
  range: 2
  equilibrium: [stop, sidestep]
  cooldown: 3

sensing:
  observability: null
  detection_radius: 3.0
  fov_degrees: 90.0

subject:
  success: 0.95
  goal_reward: 1.0
  detection_reward: -1.0
  name: subject_0        # PettingZoo naming (v0: "subject")
