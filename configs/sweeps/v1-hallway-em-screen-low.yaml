# mIRL-EM with its screened start (the default) on the episodes of
# v1-hallway-react-low (same root seed and point), so that its rows pair with that sweep's
# mIRL-EM from the MaxEnt start, known-policy and the clairvoyant bound, and with
# v1-hallway-global-low's mIRL* and mIRL*+Interaction.
name: v1-hallway-em-screen-low
root_seed: 2026
runs_per_point: 200
factors:
  config: [hallway-v1]
  method: [mirl-em]
  observability: [0.14]
  observe_steps: [50]
