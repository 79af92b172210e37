#!/usr/bin/env bash
# Create .venv (Python 3.12, ROS 2 Jazzy's platform; 3.11 if 3.12 is absent) and install the
# project with everything it needs from PyPI. Idempotent: a second run only checks.
set -euo pipefail
cd "$(dirname "$0")/.."
pick_python() {
  for c in "${IMDRIVE_PYTHON:-}" python3.12 python3.11 "$HOME/.pyenv/versions/3.12.1/bin/python3.12"; do
    [ -n "$c" ] || continue
    if command -v "$c" >/dev/null 2>&1 && "$c" -c 'import sys; assert sys.version_info[:2] in ((3,12),(3,11))' 2>/dev/null; then
      echo "$c"; return 0
    fi
  done
  for d in "$HOME"/.pyenv/versions/3.12.* "$HOME"/.pyenv/versions/3.11.*; do
    [ -x "$d/bin/python3" ] && { echo "$d/bin/python3"; return 0; }
  done
  echo "setup: need Python 3.12 or 3.11 (ROS 2 Jazzy wheels); set IMDRIVE_PYTHON" >&2
  return 1
}
if [ ! -x .venv/bin/python ]; then
  PY=$(pick_python)
  echo "setup: creating .venv with $($PY --version)"
  "$PY" -m venv .venv
fi
stamp=.venv/.imdrive-installed
if [ ! -f "$stamp" ] || [ requirements.txt -nt "$stamp" ] || [ setup.py -nt "$stamp" ]; then
  echo "setup: installing requirements (ROS 2 Jazzy wheels, numpy, numba, rosbags, mcap, ...)"
  .venv/bin/python -m pip install -q --upgrade pip
  .venv/bin/python -m pip install -q -r requirements.txt
  .venv/bin/python -m pip install -q --no-deps -e .
  touch "$stamp"
fi
.venv/bin/python -c "import imdrive_ros, numpy, rosbags, mcap" || { echo "setup: import check failed" >&2; exit 1; }
