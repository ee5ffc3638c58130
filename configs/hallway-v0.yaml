# The v0 hallway (mirl/Penetrate-Hallway-v0, mirl/Patrol-Hallway-v0; docs/environments.md):
# the paper's small environment (Bogert & Doshi 2014, Fig. 5) with the paper's uniform 33%
# noise, on the boyd2 geometry of the authors' code: a 17 x 9 corridor shaped like "[", L in
# a side room looking out through a door (about 10% of the patrolled cells in sight), goals
# at the two ends of the patrol. The bare name `hallway` is not this world but hallway-v2.
name: hallway-v0
map: hallway
max_steps: 400

patrollers:
  success: 0.67          # paper Sec. 4: any action fails with probability 0.33
  discount: 0.95
  cells: ".G"            # patrollers keep to the hallway (boyd2's 31 cells, 124 states)
  zones:
    ends: [[0, 7, 0, 8], [16, 7, 16, 8]]   # far ends of the two arms
  features: [moved, turn_around@ends, turn_around@other]
  agents:
    patroller_0:
      weights: {moved: 1.0, turn_around@ends: 0.1, turn_around@other: -1.0}
    patroller_1:
      weights: {moved: 1.0, turn_around@ends: 0.1, turn_around@other: -1.0}

interaction:
  enabled: true
  range: 2
  equilibrium: [stop, sidestep]   # I stops while J sidesteps past (paper Fig. 2 and 10)
  cooldown: 3

sensing:
  observability: null    # null: line of sight from S; or a fraction of patrolled cells
  detection_radius: 3.0  # "roughly within 3 cells of any patroller that faces it"
  fov_degrees: 90.0
  moving_view: false     # true (the v2 worlds): once L leaves S, it sees by line of sight from its own cell

subject:
  success: 0.95
  goal_reward: 1.0
  detection_reward: -1.0
