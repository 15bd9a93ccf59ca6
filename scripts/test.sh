#!/usr/bin/env bash
# Run the tests.
#   scripts/test.sh            install everything (scripts/setup.sh), then the whole suite: what CI runs
#   scripts/test.sh --fast     the fast tier, after every change: every test not marked slow or cluster,
#                              the contract tests with 1,000 random/adversarial actions per env instead
#                              of 10,000 (installs only when there is no .venv yet; after changing
#                              dependencies run scripts/setup.sh)
# Both run one pytest worker per core (pytest-xdist, whole test files per worker: TEACHBOT_TEST_WORKERS=1
# for a single process). Any other arguments go to pytest (e.g. scripts/test.sh --fast tests/ddpg -x).
set -euo pipefail
cd "$(dirname "$0")/.."
tier=()
if [ "${1:-}" = "--fast" ]; then
  shift
  tier=(-m "not slow and not cluster")
  export TEACHBOT_SAFETY_ACTIONS="${TEACHBOT_SAFETY_ACTIONS:-1000}"
  [ -x .venv/bin/python ] || bash scripts/setup.sh
else
  bash scripts/setup.sh
fi
. .venv/bin/activate
export MUJOCO_GL=osmesa PYOPENGL_PLATFORM=osmesa
workers=(-n "${TEACHBOT_TEST_WORKERS:-auto}" --dist loadfile)
[ "${TEACHBOT_TEST_WORKERS:-}" = 1 ] && workers=()
python -m pytest -q -p no:cacheprovider --durations=25 "${workers[@]}" "${tier[@]}" "$@"
