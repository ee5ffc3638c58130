# The v1 hallway (mirl/Penetrate-Hallway-v1, mirl/Patrol-Hallway-v1): the paper's small
# environment (Fig. 5) on the authors' boyd2 geometry, with patrollers that drive like the
# paper's robots. Differences from v0 (hallway-v0.yaml, the paper's uniform 33% noise):
#   * execution noise: an action fails with probability 0.1 and a failed action *stalls*
#     (executes STOP): patrols stay cyclic and are only delayed;
#   * L's model of that noise is the world's own (patrollers.model is null);
#   * the authors' boyd2 reward structure: moving, and turning around in five regions
#     (the corridor, its two corners, and three stretches of the two arms), discount 0.99.
#     boyd2 rewarded any turn in place there, [1, 0, 0, 0, 0.75, 0]; with this world's
#     five actions value iteration then patrols the corridor alone or, under the paper's
#     noise, oscillates in columns 4-5. Counting TURN_AROUND only and penalising it in the
#     corridor and at its corners (-1) gives the authors' intended patrol: a 54-step cycle
#     between columns 4-5 of the two arms (tests/test_patrols.py checks it).
name: hallway-v1
map: hallway
max_steps: 400

patrollers:
  success: 0.9
  failure: stall
  model: null            # L's model of the noise: the world's own
  discount: 0.99
  cells: ".G"
  zones:
    corridor: [[1, 1, 15, 1]]
    corners: [[0, 1], [16, 1]]
    arm_near: [[0, 2, 0, 3], [16, 2, 16, 3]]
    arm_middle: [[0, 4, 0, 5], [16, 4, 16, 5]]
    arm_far: [[0, 6, 0, 8], [16, 6, 16, 8]]
  features:
    [moved, turn_around@corridor, turn_around@corners, turn_around@arm_near, turn_around@arm_middle, turn_around@arm_far]
  agents:
    patroller_0:
      weights: {moved: 1.0, turn_around@corridor: -1.0, turn_around@corners: -1.0, turn_around@arm_near: 0.0, turn_around@arm_middle: 0.75, turn_around@arm_far: 0.0}
    patroller_1:
      weights: {moved: 1.0, turn_around@corridor: -1.0, turn_around@corners: -1.0, turn_around@arm_near: 0.0, turn_around@arm_middle: 0.75, turn_around@arm_far: 0.0}

interaction:
  enabled: true
  range: 2
  equilibrium: [stop, sidestep]   # I stops while J sidesteps past (paper Fig. 2 and 10)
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
