name: v1-hallway-rl
root_seed: 2026
runs_per_point: 200
factors:
  config:
  - hallway-v1
  method:
  - rl
  observability:
  - 1.0
  observe_steps:
  - 100
  max_steps:
  - null
method_options:
  rl:
    model: docs/results/rl-v1/obs1.0-known-s1
subject: {}
