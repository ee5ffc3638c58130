name: v1-hallway-em-screen
root_seed: 2026
runs_per_point: 200
factors:
  config:
  - hallway-v1
  method:
  - mirl-em
  observability:
  - 1.0
  observe_steps:
  - 100
  max_steps:
  - null
method_options: {}
subject: {}
