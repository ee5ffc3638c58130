name: time-limit-hallway
root_seed: 2014
runs_per_point: 40
factors:
  config:
  - hallway-v0
  method:
  - known-policy
  - random
  - mirl-interaction
  observability:
  - 0.43
  observe_steps:
  - 50
  - 100
  - 200
  max_steps:
  - 400
  - 800
method_options:
  # made before mIRL*'s search had options: the paper's single Nelder-Mead run
  mirl-interaction: {search: paper}
subject:
  planner: routes   # made with the route planner, the default before the reacting subject
