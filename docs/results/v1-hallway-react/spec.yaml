name: v1-hallway-react
root_seed: 2026
runs_per_point: 200
factors:
  config:
  - hallway-v1
  method:
  - clairvoyant
  - known-policy
  - mirl-em
  - mirl-interaction
  - random
  observability:
  - 1.0
  observe_steps:
  - 100
  max_steps:
  - null
method_options:
  # made before mirl-em's screened start: from the MaxEnt fit (samples 0), ridge 0.1, 5 L-BFGS steps an M-step
  mirl-em: {samples: 0, l2: 0.1, m_iter: 5}
  # made with the kept-best search, the default before the global search
  mirl-interaction: {search: best}
subject: {}
