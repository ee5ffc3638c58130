#!/usr/bin/env bash
# Create or refresh the project's virtual environment in .venv (idempotent: a no-op when
# pyproject.toml has not changed since the last install).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
venv="$root/.venv"
stamp="$venv/.mirl-installed"
want=$( (cat "$root/pyproject.toml"; echo "${MIRL_EXTRAS:-dev}") | sha256sum | cut -d' ' -f1)
if [[ -x $venv/bin/python && -f $stamp && "$(cat "$stamp")" == "$want" ]]; then
  exit 0
fi
echo "setting up $venv (first run takes a few minutes) ..." >&2
python3 -m venv "$venv"
pip=("$venv/bin/python" -m pip install --quiet --disable-pip-version-check)
[[ -d /opt/wheels ]] && pip+=(--find-links /opt/wheels)
# torch first and pinned: an unpinned torch resolves a multi-GB CUDA build on this machine
"${pip[@]}" "torch==2.13.0" 2>&1 | grep -v "^WARNING: Location" >&2 || true
"$venv/bin/python" -c "import torch" 2>/dev/null || { echo "torch==2.13.0 did not install" >&2; exit 1; }
"${pip[@]}" -e "$root[${MIRL_EXTRAS:-dev}]" 2>&1 | grep -v "^WARNING: Location" >&2 || true
"$venv/bin/python" -c "import mirl_env, mirl_learn, pytest" || { echo "installing mirl failed" >&2; exit 1; }
echo "$want" > "$stamp"
