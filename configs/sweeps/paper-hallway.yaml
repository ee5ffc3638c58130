# The paper's small-environment sweep (Bogert & Doshi 2014, Sec. 5.1: 200 runs per point).
# Observability levels are the authors' 2, 4, 6, 10 and 14 fourteenths; observation times
# span the paper's range (one step is about 2 s of robot time).
name: paper-hallway
root_seed: 2014
runs_per_point: 200
factors:
  config: [hallway-v0]   # the paper's noise (v0; named hallway when its tables were made)
  method: [known-policy, random, mirl, mirl-interaction]
  observability: [0.14, 0.29, 0.43, 0.71, 1.0]
  observe_steps: [50, 100, 200]
subject:
  planner: routes   # measured with the route planner (the default before the reacting subject)
method_options:
  # made before mIRL*'s search had options: the paper's single Nelder-Mead run
  mirl: {search: paper}
  mirl-interaction: {search: paper}
