name: v2-hallway-routes
root_seed: 2026
runs_per_point: 200
factors:
  config:
  - hallway-v2
  method:
  - known-policy
  - mirl-interaction
  observability:
  - 1.0
  observe_steps:
  - 100
  max_steps:
  - null
method_options:
  # made before mIRL*'s search had options: the paper's single Nelder-Mead run
  mirl-interaction: {search: paper}
subject:
  planner: routes
