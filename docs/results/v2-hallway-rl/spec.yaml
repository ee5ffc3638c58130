# The best RL agent at observability 1.0 (docs/results/rl-v2/obs1.0-s2) on the episodes of
# v2-hallway and v2-hallway-learners (same root seed, config and point), so that the bound
# and the IRL methods pair with these rows.
name: v2-hallway-rl
root_seed: 2026
runs_per_point: 200
factors:
  config: [hallway-v2]
  method: [rl]
  observability: [1.0]
  observe_steps: [100]
method_options:
  rl: {model: docs/results/rl-v2/obs1.0-s2}
