# The hybrid agent of v2-hallway-rl-hybrid-low with the true model's watch in place of
# mirl-em's (watch_learner: known-policy), on the same episodes: what the learned model's
# errors cost the agent. The agent itself is unchanged (trained with mirl-em's watch).
name: v2-hallway-rl-hybrid-told-low
root_seed: 2026
runs_per_point: 200
factors:
  config: [hallway-v2]
  method: [rl]
  observability: [0.14]
  observe_steps: [50]
method_options:
  rl: {model: docs/results/rl-v2/obs0.14-hybrid-s1, watch_learner: known-policy}
