# The best RL agent on the v1 hallway at observability 1.0 (docs/results/rl-v1/obs1.0-known-s1:
# behaviour cloning from known-policy, a start curriculum, PPO with an 8-frame stack, 1.5M
# steps; the best of 3 training seeds on held-out episodes) on the episodes of
# v1-hallway-react and v1-hallway-baseline (same root seed, config and point).
name: v1-hallway-rl
root_seed: 2026
runs_per_point: 200
factors:
  config: [hallway-v1]
  method: [rl]
  observability: [1.0]
  observe_steps: [100]
method_options:
  rl: {model: docs/results/rl-v1/obs1.0-known-s1}
