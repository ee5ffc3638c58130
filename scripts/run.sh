#!/usr/bin/env bash
# The main job: one penetration trial (L observes, learns with mIRL*+Interaction, plans, goes)
# on the v1 hallway: a summary (with the clairvoyant bound of the same episode),
# runs/penetrate/episode.jsonl and episode.gif. Arguments go to `mirl penetrate` (try
# --method known-policy, --config office-v1, --observability 0.3, --seed 2).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
"$root/scripts/venv.sh"
cd "$root"
exec .venv/bin/mirl penetrate "$@"
