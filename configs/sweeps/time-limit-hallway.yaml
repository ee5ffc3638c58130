# Does the episode limit explain why success falls with observation time on the hallway?
# The limit counts the observation steps too (as in the paper's physical runs): with 400
# steps, L observing for 200 has 200 left. The same episodes (same root seed and keys as
# paper-hallway) under the shipped limit of 400 and under 800.
name: time-limit-hallway
root_seed: 2014
runs_per_point: 40
factors:
  config: [hallway-v0]   # the paper's noise (v0; named hallway when its tables were made)
  method: [known-policy, random, mirl-interaction]
  observability: [0.43]
  observe_steps: [50, 100, 200]
  max_steps: [400, 800]
subject:
  planner: routes   # measured with the route planner (the default before the reacting subject)
method_options:
  # made before mIRL*'s search had options: the paper's single Nelder-Mead run
  mirl-interaction: {search: paper}
