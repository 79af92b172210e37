"""The ASMO's Lyapunov function V(t) and dV/dt along S1 and S2, on the current code: a thin
caller of ``imdrive stability`` (no grid, only its Lyapunov runs).

Run on demand (not a test; a few seconds):

    .venv/bin/python docs/evidence/lyapunov.py [SCENARIO,...]

Writes ``docs/evidence/stability/lyapunov/``: ``stability.md`` (the tables),
``lyapunov_<scenario>.png``, ``stability.json``. The form of V for the speed law of issue 9
and how dV/dt is taken: imdrive_ros/analysis/stability/lyapunov.py and docs/stability.md.
The first round's version (the old speed law, V = ½|e_psi|² + Dw²/(2 lambda_w)) was this
file at commit 72e30cb; its plots are docs/evidence/lyapunov_S1.png, lyapunov_S2.png.
"""

from __future__ import annotations

import sys
from pathlib import Path

from imdrive_ros.cli import main

OUT = Path(__file__).resolve().parent / "stability" / "lyapunov"

if __name__ == "__main__":
    scenarios = sys.argv[1] if len(sys.argv) > 1 else "S1,S2"
    sys.exit(main(["stability", "--speeds", "none", "--scenario", scenarios, "--out", str(OUT)]))
