"""Regenerate the robustness map (config/sweeps/robustness.yaml), on demand, not in CI.

    .venv/bin/python scripts/make_robustness_map.py [--out runs/robustness] [--workers N]
                                                    [--scheduler ADDRESS] [--restart]

Runs the shipped spec through the sweep engine into ``--out`` (continuing a sweep already
there: ``--resume``), then copies its ``summary.md`` and the heatmaps of the nominal plant into
``docs/robustness/`` for the README (all 18 sheets stay in ``--out``). 4050 cases of 1.7-2.2 s simulated each (what that costs here: NOTES-sweep.md,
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
    # the repository keeps the summary and the two sheets of the nominal plant (the README
    # shows them, ~0.13 MB each); every sheet stays in --out
    sheets = [n for n in stats["outputs"]["pngs"] if "plant_R_s=1.0_plant_R_r=1.0" in n]
    for name in sheets:
        shutil.copy2(out / name, docs / name)
    text = (out / "summary.md").read_text(encoding="utf-8").replace(f"{ROOT}/", "")
    keep = [
        ln for ln in text.splitlines() if not ln.startswith("![") or any(n in ln for n in sheets)
    ]
    (docs / "summary.md").write_text("\n".join(keep) + "\n", encoding="utf-8")
    print(
        f"{stats['ran']} cases run, {stats['skipped']} from the table; {docs / 'summary.md'} "
        f"and {len(sheets)} of {len(stats['outputs']['pngs'])} heatmaps copied (all in {out})"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
