# The v2 hallway: L's view moves with it once it leaves S. Every method beside
# the bound on the same 200 episodes (seeds from root_seed and the point, not the method).
# The subject is the reacting one (the default planner).
name: v2-hallway-low
root_seed: 2026
runs_per_point: 200
factors:
  config: [hallway-v2]
  method: [clairvoyant, known-policy, mirl-interaction, mirl, random]
  observability: [0.14]
  observe_steps: [50]
method_options:
  # made before mIRL*'s search had options: the paper's single Nelder-Mead run
  mirl-interaction: {search: paper}
  mirl: {search: paper}
