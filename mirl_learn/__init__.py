"""mirl_learn: MDP math, IRL learners, projection, the subject planner, trials and the CLI."""
