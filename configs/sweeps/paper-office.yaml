# The paper's large-environment sweep (Sec. 5.1: 400 runs per point).
name: paper-office
root_seed: 2014
runs_per_point: 400
factors:
  config: [office-v0]   # the paper's noise (v0; named office when its tables were made)
  method: [known-policy, random, mirl, mirl-interaction]
  observability: [0.14, 0.29, 0.43, 0.71, 1.0]
  observe_steps: [50, 100, 200]
subject:
  planner: routes   # measured with the route planner (the default before the reacting subject)
method_options:
  # made before mIRL*'s search had options: the paper's single Nelder-Mead run
  mirl: {search: paper}
  mirl-interaction: {search: paper}
