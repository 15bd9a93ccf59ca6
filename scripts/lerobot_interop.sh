#!/usr/bin/env bash
# The official LeRobot check (docs/real_robots.md, "LeRobotDataset v3.0"): teachbot's record/deploy
# --format lerobot datasets loaded by lerobot's own LeRobotDataset, and a dataset written by
# lerobot's own API read by teachbot. Writes benchmarks/results/lerobot_interop.json.
#
#   scripts/lerobot_interop.sh                  # builds the side venv if absent, then checks
#   scripts/lerobot_interop.sh --fixture        # also replace tests/fixtures/lerobot_official
#
# The side venv (LEROBOT_VENV, default /tmp/lerobot-venv) never touches .venv: lerobot's releases for
# Python 3.11 need torch<2.11 and this project pins torch 2.13.0, so it is Python 3.12 (LEROBOT_PYTHON)
# with lerobot[dataset]==0.7.1 and torch 2.9.1 + torchvision 0.24.1 (a CUDA build, ~7 GB, run on the CPU).
# Needs PyPI; the teachbot side runs in .venv (scripts/setup.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${LEROBOT_VENV:-/tmp/lerobot-venv}
PY312=${LEROBOT_PYTHON:-$(command -v python3.12 || echo /root/.pyenv/versions/3.12.1/bin/python)}
WORK=${LEROBOT_WORK:-$(mktemp -d /tmp/lerobot-interop.XXXXXX)}
OUT=benchmarks/results/lerobot_interop.json
if [ ! -x "$VENV/bin/python" ] || ! "$VENV/bin/python" -c "import lerobot" 2>/dev/null; then
  "$PY312" -m venv "$VENV"
  "$VENV/bin/python" -m pip install -q --upgrade pip
  nice -n 5 "$VENV/bin/python" -m pip install -q "lerobot[dataset]==0.7.1" torch==2.9.1 torchvision==0.24.1 \
    "torchcodec==0.9.*"
fi
# lerobot decodes with torchcodec where it finds FFmpeg's shared libraries (Debian: ffmpeg), else PyAV;
# both are checked when torchcodec can load
if ! ldconfig -p 2>/dev/null | grep -q libavcodec && command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
  apt-get install -y -q ffmpeg >/dev/null 2>&1 || echo "note: no FFmpeg libraries: lerobot decodes with PyAV only" >&2
fi
export MUJOCO_GL=${MUJOCO_GL:-osmesa} PYOPENGL_PLATFORM=${PYOPENGL_PLATFORM:-osmesa}
export HF_HUB_OFFLINE=1 OMP_NUM_THREADS=1 # local folders only; never the Hub
echo "work folder: $WORK"
nice -n 5 .venv/bin/python scripts/lerobot_interop.py make "$WORK"
nice -n 5 "$VENV/bin/python" scripts/lerobot_interop.py check-official "$WORK"
nice -n 5 .venv/bin/python scripts/lerobot_interop.py read-official "$WORK"
.venv/bin/python scripts/lerobot_interop.py report "$WORK" "$OUT"
if [ "${1:-}" = "--fixture" ]; then
  test -f "$WORK/official/meta/info.json"
  mkdir -p tests/fixtures
  rm -rf tests/fixtures/lerobot_official.new
  cp -r "$WORK/official" tests/fixtures/lerobot_official.new
  rm -rf tests/fixtures/lerobot_official.new/images  # lerobot's temporary PNGs, if any are left
  if [ -d tests/fixtures/lerobot_official ]; then mv tests/fixtures/lerobot_official "$WORK/old_fixture"; fi
  mv tests/fixtures/lerobot_official.new tests/fixtures/lerobot_official
  echo "fixture: tests/fixtures/lerobot_official ($(du -sk tests/fixtures/lerobot_official | cut -f1) KB)"
fi
