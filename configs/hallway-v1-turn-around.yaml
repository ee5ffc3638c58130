# The v1 hallway with an equilibrium that displaces the patrollers: at an interaction the
# first patroller turns around and walks back two cells while the second sidesteps past
# (Table 1's (TA, SS)). On cyclic patrols the turn shifts the first patroller's phase for the
# rest of the episode, so interactions leave a trace in what L sees afterwards.
extends: hallway-v1
name: hallway-v1-turn-around
interaction:
  equilibrium: [turn_around, sidestep]
