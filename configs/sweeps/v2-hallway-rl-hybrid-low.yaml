# The hybrid agent at observability 0.14 (docs/results/rl-v2/obs0.14-hybrid-s1: behaviour
# cloning from known-policy, a start curriculum, PPO with an 8-frame stack, 1.5M steps, and
# L's projected watch from mirl-em's model in its input; the best of 3 training seeds on
# held-out episodes) on the episodes of v2-hallway-low, v2-hallway-em-low and
# v2-hallway-rl-known-low (same root seed, config and point), so that the bound, the IRL
# methods and the plain RL agent pair with these rows. In each trial the agent's mirl-em
# fits the episode's own 50 observed steps.
name: v2-hallway-rl-hybrid-low
root_seed: 2026
runs_per_point: 200
factors:
  config: [hallway-v2]
  method: [rl]
  observability: [0.14]
  observe_steps: [50]
method_options:
  rl: {model: docs/results/rl-v2/obs0.14-hybrid-s1}
