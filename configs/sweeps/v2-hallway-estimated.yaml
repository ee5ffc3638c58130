# L estimates the patrollers' noise from its sightings instead of being told it. The same
# episodes as v2-hallway (same root seed, config and point), where L is told the world's
# true noise: what estimating costs when the truth was on offer.
name: v2-hallway-estimated
root_seed: 2026
runs_per_point: 200
factors:
  config: [hallway-v2]
  method: [known-policy, mirl-interaction]
  observability: [1.0]
  observe_steps: [100]
subject:
  dynamics: estimated
method_options:
  # made with the kept-best search, the default before the global search
  mirl-interaction: {search: best}
