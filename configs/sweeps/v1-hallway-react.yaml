# The v1 hallway at observability 1.0 after 100 steps, with today's default subject (the
# reacting planner) and every learner, on the episodes of v1-hallway-baseline (same root
# seed and point; that sweep predates the reacting subject, so its rows are of the route
# planner). The RL baselines on v1 pair with these rows (configs/sweeps/v1-hallway-rl.yaml).
name: v1-hallway-react
root_seed: 2026
runs_per_point: 200
factors:
  config: [hallway-v1]
  method: [clairvoyant, known-policy, mirl-em, mirl-interaction, random]
  observability: [1.0]
  observe_steps: [100]
method_options:
  # made before mirl-em's screened start: from the MaxEnt fit (samples 0), ridge 0.1, 5 L-BFGS steps an M-step
  mirl-em: {samples: 0, l2: 0.1, m_iter: 5}
  # made with the kept-best search, the default before the global search
  mirl-interaction: {search: best}
