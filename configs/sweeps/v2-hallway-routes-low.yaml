# The v2 hallway: L's view moves with it once it leaves S. Every method beside
# the bound on the same 200 episodes (seeds from root_seed and the point, not the method).
# The route planner on the same episodes as v2-hallway-low: what reacting adds.
name: v2-hallway-routes-low
root_seed: 2026
runs_per_point: 200
factors:
  config: [hallway-v2]
  method: [known-policy, mirl-interaction]
  observability: [0.14]
  observe_steps: [50]
subject:
  planner: routes
method_options:
  # made before mIRL*'s search had options: the paper's single Nelder-Mead run
  mirl-interaction: {search: paper}
