name: time-limit-hallway
root_seed: 2014
runs_per_point: 40
factors:
  config:
  - hallway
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
method_options: {}
