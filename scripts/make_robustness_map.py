"""Regenerate the robustness map (config/sweeps/robustness.yaml), on demand, not in CI.

    .venv/bin/python scripts/make_robustness_map.py [--out runs/robustness] [--workers N]
                                                    [--scheduler ADDRESS] [--restart]

Runs the shipped spec through the sweep engine into ``--out`` (continuing a sweep already
there: ``--resume``), then copies its ``summary.md`` and heatmaps into ``docs/robustness/``
for the README. 4050 cases of 1.7-2.2 s simulated each (what that costs here: NOTES-sweep.md,
"Cost"). The script starts a LocalCluster, hence the ``__main__`` guard.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=str(ROOT / "runs" / "robustness"))
    ap.add_argument("--docs", default=str(ROOT / "docs" / "robustness"))
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--scheduler", default=None)
    ap.add_argument("--restart", action="store_true", help="drop the table in --out first")
    a = ap.parse_args()

    from imdrive_ros.analysis.sweep.engine import run_sweep
    from imdrive_ros.analysis.sweep.spec import load_spec
    from imdrive_ros.core.errors import ParameterError

    spec = load_spec(ROOT / "config" / "sweeps" / "robustness.yaml")
    try:
        stats = run_sweep(
            spec,
            a.out,
            workers=a.workers,
            scheduler=a.scheduler,
            resume=not a.restart,
            restart=a.restart,
            progress=True,
        )
    except ParameterError as exc:
        print(f"make_robustness_map: {exc}", file=sys.stderr)
        return 2
    docs = Path(a.docs)
    docs.mkdir(parents=True, exist_ok=True)
    for old in docs.glob("heatmap_*.png"):
        old.unlink()
    out = Path(a.out)
    for name in ["summary.md", *stats["outputs"]["pngs"]]:
        shutil.copy2(out / name, docs / name)
    print(
        f"{stats['ran']} cases run, {stats['skipped']} from the table; "
        f"{docs / 'summary.md'} and {len(stats['outputs']['pngs'])} heatmaps written"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
