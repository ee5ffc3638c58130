name: v2-misspecified-given
root_seed: 2026
runs_per_point: 200
factors:
  config:
  - hallway-v2-misspecified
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
  # made with the kept-best search, the default before the global search
  mirl-interaction: {search: best}
subject:
  dynamics: given
