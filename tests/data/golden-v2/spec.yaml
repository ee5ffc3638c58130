# The current world's behaviour pin: both v2 maps, the reacting subject (the default
# planner), every method, observability 0.14 and 1.0, 50 observed steps, three runs a point.
# A change that should not alter behaviour must reproduce every row (tests/test_golden.py).
name: golden-v2
root_seed: 2027
runs_per_point: 3
factors:
  config: [hallway-v2, office-v2]
  method: [clairvoyant, known-policy, maxent, mirl, mirl-interaction, mirl-em, random]
  observability: [0.14, 1.0]
  observe_steps: [50]
