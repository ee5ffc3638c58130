# mIRL-EM on the episodes of v2-hallway-low and v2-hallway-learners-low (same root seed,
# config and point), so that the bound, known-policy and the other learners there pair
# with these rows. The reacting subject.
name: v2-hallway-em-low
root_seed: 2026
runs_per_point: 200
factors:
  config: [hallway-v2]
  method: [mirl-em]
  observability: [0.14]
  observe_steps: [50]
method_options:
  # made before mirl-em's screened start: from the MaxEnt fit (samples 0), ridge 0.1, 5 L-BFGS steps an M-step
  mirl-em: {samples: 0, l2: 0.1, m_iter: 5}
