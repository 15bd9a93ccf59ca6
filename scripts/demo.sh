#!/usr/bin/env bash
# Install everything, then run the main job on the built-in simulated default (no hardware):
# DDPG + HER teaches the simulated OpenMANIPULATOR-X arm to reach, then writes a report and plots.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
. .venv/bin/activate
export MUJOCO_GL=osmesa PYOPENGL_PLATFORM=osmesa
teachbot train --config configs/arm-reach-ddpg.toml --out runs/arm-reach-demo --force "$@"
echo "report: runs/arm-reach-demo/report.md   plots: runs/arm-reach-demo/plots/"
