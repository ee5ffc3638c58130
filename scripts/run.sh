#!/usr/bin/env bash
# The main job: one penetration trial (L observes, learns with mIRL*+Interaction, plans, goes)
# on the v2 hallway, the current world (docs/environments.md): a summary (with the
# clairvoyant bound of the same episode), runs/penetrate/episode.jsonl and episode.gif. Arguments go to `mirl penetrate` (try
# --method known-policy, --config office-v2, --observability 0.3, --seed 2). It sets up
# .venv with mirl alone (no torch, Ray or Minari: those are the tests' and the RL
# baselines'); a .venv that ./scripts/test.sh made already serves.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
MIRL_EXTRAS=${MIRL_EXTRAS:-core} "$root/scripts/venv.sh"
cd "$root"
exec .venv/bin/mirl penetrate "$@"
