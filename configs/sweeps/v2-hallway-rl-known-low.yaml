# The best RL agent cloned from known-policy at observability 0.14
# (docs/results/rl-v2/obs0.14-known-s0: behaviour cloning
# from known-policy, a start curriculum, PPO with an 8-frame stack, 1.5M steps) on the
# episodes of v2-hallway-low, v2-hallway-learners-low and v2-hallway-em-low (same root seed,
# config and point), so that the bound and the IRL methods pair with these rows.
name: v2-hallway-rl-known-low
root_seed: 2026
runs_per_point: 200
factors:
  config: [hallway-v2]
  method: [rl]
  observability: [0.14]
  observe_steps: [50]
method_options:
  rl: {model: docs/results/rl-v2/obs0.14-known-s0}
