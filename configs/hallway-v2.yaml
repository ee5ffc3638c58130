# The v2 hallway (mirl/Penetrate-Hallway-v2, mirl/Patrol-Hallway-v2): the v1 hallway
# (hallway-v1.yaml) with one difference, L's view moves with it. On S's cell L sees what it
# saw in v1 (line of sight from S, or the config's degree of observability); once it leaves
# S it sees patrollers on the cells in line of sight from the cell it stands on (in every
# direction, at any range; at observability 1 still every cell), and back on S the vantage
# view again. Everything else (noise, rewards, interactions, detection) is v1's.
extends: hallway-v1
name: hallway-v2
sensing:
  moving_view: true
