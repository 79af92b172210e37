#!/usr/bin/env bash
# The main job on a fresh machine: set up, then run scenario S1 end to end (sensorless, ASMO), recorded to a
# bag under runs/, with a summary and a PNG plot. Extra arguments go to `imdrive simulate`.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/imdrive simulate --scenario S1 --progress "$@"
