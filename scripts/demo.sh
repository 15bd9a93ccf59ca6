#!/usr/bin/env bash
# Install everything, then run the main job on the built-in simulated default (no hardware):
# PETS (probabilistic ensemble + CEM model-predictive control) teaches the simulated
# OpenMANIPULATOR-X arm to reach random goals in its whole workspace, then writes a report
# (success, final distances, training time, learning curve, a filmed evaluation episode).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
. .venv/bin/activate
export MUJOCO_GL=osmesa PYOPENGL_PLATFORM=osmesa
teachbot train --config configs/arm-reach-demo.toml --out runs/arm-reach-demo --force "$@"
echo "report: runs/arm-reach-demo/report.md   plots: runs/arm-reach-demo/plots/   video: runs/arm-reach-demo/videos/"
