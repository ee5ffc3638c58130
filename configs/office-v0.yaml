# The v0 office (mirl/Penetrate-Office-v0, mirl/Patrol-Office-v0; docs/environments.md),
# with the paper's uniform 33% noise; the bare name `office` is not this world but office-v2.
# The paper's larger environment (Fig. 3): two hallways joined at the east end, side rooms
# the patrollers may enter but dislike, L in a room on the outer rim, the goal (the
# elevators) at the centre of the inner hallway, beyond the outer hallway and the open
# central room. Weights follow the authors' boydright model: move,
# avoid rooms, turn around only at the hallways' far ends.
name: office-v0
map: office
max_steps: 600

patrollers:
  success: 0.67
  discount: 0.95
  zones:
    ends: [[6, 1, 6, 2], [14, 1, 14, 2]]   # west ends of the two hallways
  features: [moved, turn_around@ends, turn_around@other, enter_room, in_room, leave_room]
  agents:
    patroller_0:
      weights: {moved: 1.0, turn_around@ends: 0.1, turn_around@other: -1.0, enter_room: -1.0, in_room: -1.0, leave_room: 0.0}
    patroller_1:
      weights: {moved: 1.0, turn_around@ends: 0.1, turn_around@other: -1.0, enter_room: -1.0, in_room: -1.0, leave_room: 0.0}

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
