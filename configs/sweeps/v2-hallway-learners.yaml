# The v2 hallway's learners with the kept-best search and features counted alike, with
# MaxEnt alone beside them: what each step of the learner adds. The same episodes as
# v2-hallway (same root seed, config and point), so the bound and known-policy there
# pair with these rows. The reacting subject.
name: v2-hallway-learners
root_seed: 2026
runs_per_point: 200
factors:
  config: [hallway-v2]
  method: [maxent, mirl, mirl-interaction]
  observability: [1.0]
  observe_steps: [100]
method_options:
  # made with the kept-best search, the default before the global search
  mirl: {search: best}
  mirl-interaction: {search: best}
