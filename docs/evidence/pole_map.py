"""Pole maps of the observers on the current code: a thin caller of ``imdrive stability``.

Run on demand (not a test; about 5 min on two shared cores):

    .venv/bin/python docs/evidence/pole_map.py [NAME ...]

NAME is one of the runs below (default: all). Each writes ``docs/evidence/stability/NAME/``:
``stability.md`` (the table), ``pole_map*.png``, ``root_locus*.png`` and
``stability.json`` (the grid, not committed: regenerate it). docs/stability.md shows them.
The method is the command's (imdrive_ros/analysis/stability, docs/stability.md); this
script only names the runs. The first round's pole map (the old speed law, flux-gain
choices) was this file at commit 72e30cb; its outputs are docs/evidence/pole_*.png and
pole_map.md (see docs/evidence/README.md).
"""

from __future__ import annotations

import sys
from pathlib import Path

from imdrive_ros.cli import main

HERE = Path(__file__).resolve().parent / "stability"
DETUNE = "Rs=±10%,Rr=±30%"
RUNS = {  # name: the command's options (besides --out)
    "asmo": ["--observer", "asmo", "--detune", DETUNE, "--scenario", "none"],
    "luenberger": ["--observer", "luenberger", "--detune", DETUNE],
    "mras": ["--observer", "mras", "--detune", DETUNE],
    "ekf": ["--observer", "ekf", "--detune", DETUNE],
    "smo": ["--observer", "smo", "--detune", DETUNE],
    # the first round's question: g = 1 (flux_gain: unity) on the current speed law
    "asmo_unity": [
        "--observer",
        "asmo",
        "--params",
        str(HERE / "unity.yaml"),
        "--sigma-i",
        "0",
        "--scenario",
        "none",
    ],  # fmt: skip
    # the known-unstable baseline of tests/test_stability.py: plain Kubota gains
    "luenberger_kubota": ["--observer", "luenberger", "--params", str(HERE / "kubota.yaml")],
}


def run(names: list[str]) -> int:
    for name in names:
        if name not in RUNS:
            print(f"pole_map.py: {name!r} is not one of {', '.join(RUNS)}", file=sys.stderr)
            return 2
    for name in names:
        rc = main(["stability", *RUNS[name], "--out", str(HERE / name)])
        if rc:
            return rc
    return 0


if __name__ == "__main__":
    sys.exit(run(sys.argv[1:] or list(RUNS)))
