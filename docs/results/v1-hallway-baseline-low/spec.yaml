name: v1-hallway-baseline-low
root_seed: 2026
runs_per_point: 200
factors:
  config:
  - hallway-v1
  method:
  - clairvoyant
  - known-policy
  - mirl-interaction
  - mirl
  - random
  observability:
  - 0.14
  observe_steps:
  - 50
  max_steps:
  - null
method_options:
  # made before mIRL*'s search had options: the paper's single Nelder-Mead run
  mirl-interaction: {search: paper}
  mirl: {search: paper}
subject:
  planner: routes   # made with the route planner, the default before the reacting subject
