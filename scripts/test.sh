#!/usr/bin/env bash
# Install everything, then run the whole test suite (what CI runs).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
. .venv/bin/activate
export MUJOCO_GL=osmesa PYOPENGL_PLATFORM=osmesa
python -m pytest -q -p no:cacheprovider --durations=25 "$@"
