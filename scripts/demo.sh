#!/usr/bin/env bash
# The main job on a fresh machine: set up, run scenario S1 (sensorless, ASMO) through the
# live ROS 2 node network with the recorder on, then compare the observers (ASMO, MRAS,
# Luenberger, EKF, textbook SMO) on that bag: the table is printed, plots and metrics are
# written beside the bag under runs/. Extra arguments go to `imdrive launch`.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_LOG_DIR="${ROS_LOG_DIR:-$PWD/runs/ros_log}"
unset RMW_IMPLEMENTATION
run="runs/demo_$(date +%Y%m%d_%H%M%S)"
mkdir -p runs
echo "== 1/2: S1 through the node network (one process per node), recorded to $run/bag"
.venv/bin/imdrive launch --scenario S1 --record "$run/bag" "$@"
echo "== 2/2: observers compared on the recorded bag"
.venv/bin/imdrive compare "$run/bag" --out "$run/compare" --progress
echo "bag: $run/bag   metrics and plots: $run/compare"
