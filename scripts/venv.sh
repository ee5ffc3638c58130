#!/usr/bin/env bash
# Create or refresh the project's virtual environment in .venv (idempotent: a no-op when
# pyproject.toml has not changed since the last install).
#
# MIRL_EXTRAS names the extras to install: "dev" (the default: everything the tests need,
# torch, stable-baselines3, Ray, Minari, ...) or "core" (mirl alone: what the main job,
# ./scripts/run.sh, needs). A venv with the dev extra serves a core request too.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
venv="$root/.venv"
stamp="$venv/.mirl-installed"
extras=${MIRL_EXTRAS:-dev}
hash=$(sha256sum < "$root/pyproject.toml" | cut -d' ' -f1)
if [[ -x $venv/bin/python && -f $stamp ]]; then
  read -r have_hash have_extras < "$stamp" || true
  if [[ "$have_hash" == "$hash" && ( "$have_extras" == "$extras" || "$have_extras" == dev ) ]]; then
    exit 0
  fi
fi
echo "setting up $venv with mirl[$extras] (the first run takes a few minutes) ..." >&2
python3 -m venv "$venv"
pip=("$venv/bin/python" -m pip install --quiet --disable-pip-version-check)
[[ -d /opt/wheels ]] && pip+=(--find-links /opt/wheels)
if [[ $extras == core ]]; then
  "${pip[@]}" -e "$root" 2>&1 | grep -v "^WARNING: Location" >&2 || true
  "$venv/bin/python" -c "import mirl_env, mirl_learn" || { echo "installing mirl failed" >&2; exit 1; }
else
  # torch first and pinned: an unpinned torch resolves a multi-GB CUDA build on this machine
  "${pip[@]}" "torch==2.13.0" 2>&1 | grep -v "^WARNING: Location" >&2 || true
  "$venv/bin/python" -c "import torch" 2>/dev/null || { echo "torch==2.13.0 did not install" >&2; exit 1; }
  "${pip[@]}" -e "$root[$extras]" 2>&1 | grep -v "^WARNING: Location" >&2 || true
  "$venv/bin/python" -c "import mirl_env, mirl_learn, pytest" || { echo "installing mirl failed" >&2; exit 1; }
fi
echo "$hash $extras" > "$stamp"
