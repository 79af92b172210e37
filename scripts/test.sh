#!/usr/bin/env bash
# Set up (if needed), check lint, format and types (seconds), then run the whole test suite.
# Isolated ROS settings; a hard time limit so that a hung executor cannot eat CI.
# Arguments go to pytest (e.g. a test file); IMDRIVE_SKIP_LINT=1 skips the static checks.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
if [ -z "${IMDRIVE_SKIP_LINT:-}" ] && [ $# -eq 0 ]; then
  echo "== ruff check, ruff format --check, mypy (imdrive_ros)"
  .venv/bin/ruff check --quiet .
  .venv/bin/ruff format --check --quiet .
  .venv/bin/mypy
fi
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_LOG_DIR="${ROS_LOG_DIR:-$(mktemp -d)/ros_log}"
unset RMW_IMPLEMENTATION
exec timeout -s KILL "${IMDRIVE_TEST_TIMEOUT:-1500}" .venv/bin/python -m pytest -q "$@"
