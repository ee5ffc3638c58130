# The world's patrollers stall (hallway-v2) but L is told the paper's
# uniform 0.67 noise (hallway-v2-misspecified). dynamics: given. The given and estimated
# sweeps share their episodes (same root seed, config and point).
name: v2-misspecified-given
root_seed: 2026
runs_per_point: 200
factors:
  config: [hallway-v2-misspecified]
  method: [known-policy, mirl-interaction]
  observability: [1.0]
  observe_steps: [100]
subject:
  dynamics: given
method_options:
  # made with the kept-best search, the default before the global search
  mirl-interaction: {search: best}
