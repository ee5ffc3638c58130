# The v1 hallway's first measurement: every method beside the bound, on the same
# episodes, at the two corners of the paper's range: everything visible after 100 observed
# steps, and 2 of 14 cells after 50. The subject is today's route planner (the reacting
# subject is still to come).
name: v1-hallway-baseline
root_seed: 2026
runs_per_point: 200
factors:
  config: [hallway-v1]
  method: [clairvoyant, known-policy, mirl-interaction, mirl, random]
  observability: [1.0]
  observe_steps: [100]
subject:
  planner: routes   # these tables were measured with the route planner
method_options:
  # made before mIRL*'s search had options: the paper's single Nelder-Mead run
  mirl-interaction: {search: paper}
  mirl: {search: paper}
