#!/usr/bin/env bash
# Set up (if needed) and run the whole test suite. Isolated ROS settings; a hard time limit
# so that a hung executor cannot eat CI.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_LOG_DIR="${ROS_LOG_DIR:-$(mktemp -d)/ros_log}"
unset RMW_IMPLEMENTATION
exec timeout -s KILL "${IMDRIVE_TEST_TIMEOUT:-1500}" .venv/bin/python -m pytest -q "$@"
