# The paper's two learners with the global search (the default) on the episodes of
# v1-hallway-react-low (same root seed and point), so that their rows pair with that
# sweep's kept-best mIRL*+Interaction, mIRL-EM, known-policy and the clairvoyant bound.
name: v1-hallway-global-low
root_seed: 2026
runs_per_point: 200
factors:
  config: [hallway-v1]
  method: [mirl, mirl-interaction]
  observability: [0.14]
  observe_steps: [50]
