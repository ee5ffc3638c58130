# The v0 golden table, a pin of the trial loop's behaviour (tests/golden.py): both maps,
# all four methods, observability 0.29 and 1.0, 60 observed steps.
name: golden
root_seed: 2026
runs_per_point: 8
factors:
  config: [hallway-v0, office-v0]
  method: [known-policy, random, mirl, mirl-interaction]
  observability: [0.29, 1.0]
  observe_steps: [60]
subject:
  planner: routes   # the golden table predates the reacting subject (the default planner since)
method_options:     # the table predates the kept-best search: the paper's one run
  mirl: {search: paper}
  mirl-interaction: {search: paper}
