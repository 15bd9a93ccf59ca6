#!/usr/bin/env bash
# Set up teachbot on a fresh machine with Python 3.11 and pip: a virtualenv in .venv with
# torch 2.13.0 (CPU build) installed first, then teachbot with every extra the tests use
# (ray, server, panel, fetch, video, lerobot, dynamixel, dev; not bench: SB3 is only for one benchmark, whose
# --smoke mode skips it when absent, and not pi: GPIO libraries for a Raspberry Pi, which the tests fake).
# Offscreen MuJoCo rendering needs OSMesa (Debian: libosmesa6); installed when apt is usable.
# The panel's browser tests drive Debian's chromium (packages chromium, chromium-driver) through
# Playwright's Python package; installed when apt is usable (no browser is ever downloaded by pip).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
. .venv/bin/activate
python -m pip install -q --upgrade pip
python -m pip install -q "torch==2.13.0"          # first: the CPU build, never a CUDA one
python -m pip install -q -e ".[dev,ray,server,panel,fetch,video,lerobot,dynamixel]"
if ! ldconfig -p 2>/dev/null | grep -q libOSMesa; then
  if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
    apt-get install -y -q libosmesa6 >/dev/null 2>&1 || (apt-get update -q >/dev/null 2>&1 && apt-get install -y -q libosmesa6 >/dev/null)
  else
    echo "note: libosmesa6 (OSMesa) is missing; install it for offscreen rendering (sudo apt-get install libosmesa6)" >&2
  fi
fi
if [ ! -x /usr/bin/chromium ]; then
  if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
    apt-get install -y -q chromium chromium-driver >/dev/null 2>&1 || (apt-get update -q >/dev/null 2>&1 && apt-get install -y -q chromium chromium-driver >/dev/null)
  else
    echo "note: /usr/bin/chromium is missing; the panel's browser tests skip without it (sudo apt-get install chromium chromium-driver)" >&2
  fi
fi
