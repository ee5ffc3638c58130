name: v2-hallway-learners-low
root_seed: 2026
runs_per_point: 200
factors:
  config:
  - hallway-v2
  method:
  - maxent
  - mirl
  - mirl-interaction
  observability:
  - 0.14
  observe_steps:
  - 50
  max_steps:
  - null
method_options:
  # made with the kept-best search, the default before the global search
  mirl: {search: best}
  mirl-interaction: {search: best}
subject: {}
