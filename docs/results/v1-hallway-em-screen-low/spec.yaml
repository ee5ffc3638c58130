name: v1-hallway-em-screen-low
root_seed: 2026
runs_per_point: 200
factors:
  config:
  - hallway-v1
  method:
  - mirl-em
  observability:
  - 0.14
  observe_steps:
  - 50
  max_steps:
  - null
method_options: {}
subject: {}
