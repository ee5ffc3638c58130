name: paper-hallway
root_seed: 2014
runs_per_point: 100
factors:
  config:
  - hallway-v0
  method:
  - known-policy
  - random
  - mirl
  - mirl-interaction
  observability:
  - 0.14
  - 0.29
  - 0.43
  - 0.71
  - 1.0
  observe_steps:
  - 50
  - 100
  - 200
  max_steps:
  - null
method_options:
  # made before mIRL*'s search had options: the paper's single Nelder-Mead run
  mirl: {search: paper}
  mirl-interaction: {search: paper}
subject:
  planner: routes   # made with the route planner, the default before the reacting subject
