#!/usr/bin/env bash
# The main job: one episode on the hallway map, a printed summary, a log and an animated GIF
# in runs/demo/. Arguments go to `mirl demo` (try --ascii, --config office, --seed 3).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
"$root/scripts/venv.sh"
cd "$root"
exec .venv/bin/mirl demo "$@"
