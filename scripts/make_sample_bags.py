#!/usr/bin/env python3
"""Record the sample bags S1-S4 (shortened) through the node network and their golden metrics.

    .venv/bin/python scripts/make_sample_bags.py [--out bags] [--force]

Each bag is a run of ``imdrive launch --single-process --record`` (sensorless, defaults of
config/seed_motor.yaml) on a shortened variant of scenario S1-S4 (built here, written to
a temporary scenario file and so stored in the bag's own ``imdrive.scenario``): the same
events as the full scenario, compressed to 1.5-1.6 s, with the load step inside, so the
four bags stay under 40 MB (~4.4 MB per simulated second). Then ``imdrive compare`` runs
over the four bags (all observers) and ``bags/golden_metrics.json`` keeps its metrics
without the timing fields (deterministic: tests/test_replay.py checks them to 1e-9).
After a deliberate change of an observer, ``--golden-only`` recomputes only the metrics.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = {
    "S1short": """scenario:
  name: S1short
  description: "S1 shortened: 0 -> 1440 rpm over 0.3-0.8 s; rated load (7.2 N*m) step at 1.1 s; end 1.5 s"
  t_end: 1.5
  units: {speed: rpm, torque: N*m}
  speed_reference: [[0.0, 0.0], [0.3, 0.0], [0.8, 1440.0]]
  load_torque: [[0.0, 0.0], [1.1, 0.0], [1.1, 7.2]]
  plant_events: []
  sensor: {noise_std: 0.0, offset: [0.0, 0.0, 0.0], quantum: 0.0, seed: 1}
  windows:
    - {name: noload_1440rpm, t0: 0.95, t1: 1.1}
    - {name: loaded_1440rpm, t0: 1.3, t1: 1.5}
  load_steps: [1.1]
""",
    "S2short": """scenario:
  name: S2short
  description: "S2 shortened: 0 -> 1000 rpm over 0.3-0.6 s; 50 % load (3.6 N*m) step at 0.7 s; reversal 1000 -> -1000 rpm over 0.9-1.3 s; end 1.6 s"
  t_end: 1.6
  units: {speed: rpm, torque: N*m}
  speed_reference: [[0.0, 0.0], [0.3, 0.0], [0.6, 1000.0], [0.9, 1000.0], [1.3, -1000.0]]
  load_torque: [[0.0, 0.0], [0.7, 0.0], [0.7, 3.6]]
  plant_events: []
  sensor: {noise_std: 0.0, offset: [0.0, 0.0, 0.0], quantum: 0.0, seed: 1}
  windows:
    - {name: loaded_1000rpm, t0: 0.8, t1: 0.9}
    - {name: loaded_regen_m1000rpm, t0: 1.45, t1: 1.6}
  load_steps: [0.7]
""",
    "S3short": """scenario:
  name: S3short
  description: "S3 shortened: 0 -> 30 rpm over 0.3-0.4 s; rated load (7.2 N*m) step at 1.0 s; end 1.6 s"
  t_end: 1.6
  units: {speed: rpm, torque: N*m}
  speed_reference: [[0.0, 0.0], [0.3, 0.0], [0.4, 30.0]]
  load_torque: [[0.0, 0.0], [1.0, 0.0], [1.0, 7.2]]
  plant_events: []
  sensor: {noise_std: 0.0, offset: [0.0, 0.0, 0.0], quantum: 0.0, seed: 1}
  windows:
    - {name: noload_30rpm, t0: 0.7, t1: 1.0}
    - {name: loaded_30rpm, t0: 1.3, t1: 1.6}
  load_steps: [1.0]
""",
    "S4short": """scenario:
  name: S4short
  description: "S4 shortened: zero speed command; rated load (7.2 N*m) step at 0.6 s; end 1.5 s"
  t_end: 1.5
  units: {speed: rpm, torque: N*m}
  speed_reference: [[0.0, 0.0]]
  load_torque: [[0.0, 0.0], [0.6, 0.0], [0.6, 7.2]]
  plant_events: []
  sensor: {noise_std: 0.0, offset: [0.0, 0.0, 0.0], quantum: 0.0, seed: 1}
  windows:
    - {name: noload_0rpm, t0: 0.3, t1: 0.6}
    - {name: loaded_0rpm, t0: 1.0, t1: 1.5}
  load_steps: [0.6]
""",
}
TIMING = ("compute_s", "us_per_sample", "samples_per_s")


def golden(results: dict) -> dict:
    """compare's results without what varies between runs (timing, paths, plots)."""
    out = {"observers": results["observers"], "bags": {}}
    for bag in results["bags"]:
        b = {k: v for k, v in bag.items() if k not in ("path", "plot", "observers")}
        b["observers"] = {
            name: {k: v for k, v in m.items() if k not in TIMING}
            for name, m in bag["observers"].items()
        }
        out["bags"][bag["name"]] = b
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(REPO / "bags"))
    ap.add_argument("--force", action="store_true", help="replace existing bags")
    ap.add_argument(
        "--golden-only",
        action="store_true",
        help="keep the bags, only recompute "
        "golden_metrics.json (after a deliberate change of an observer)",
    )
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    imdrive = [sys.executable, "-m", "imdrive_ros.cli"]
    with tempfile.TemporaryDirectory() as tmp:
        for name, text in ({} if args.golden_only else SCENARIOS).items():
            bag = out / name
            if bag.exists():
                if not args.force:
                    print(f"{bag} exists (use --force)", file=sys.stderr)
                    return 2
                shutil.rmtree(bag)
            sc = Path(tmp) / f"{name}.yaml"
            sc.write_text(text)
            env = dict(
                os.environ,
                ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                ROS_LOG_DIR=str(Path(tmp) / "ros_log"),
            )
            cmd = [
                *imdrive,
                "launch",
                "--scenario",
                str(sc),
                "--single-process",
                "--record",
                str(bag),
            ]
            print("$ " + " ".join(cmd), file=sys.stderr, flush=True)
            r = subprocess.run(cmd, env=env, timeout=600)
            if r.returncode:
                print(f"{name}: imdrive launch exited {r.returncode}", file=sys.stderr)
                return 1
        from imdrive_ros.analysis.compare import compare

        done = compare(
            [out / n for n in SCENARIOS],
            Path(tmp) / "cmp",
            log=lambda s: print(s, file=sys.stderr, flush=True),
        )
        if done.failed:
            return 1  # compare logged which bag and why
        res = json.loads((Path(tmp) / "cmp" / "metrics.json").read_text())
    (out / "golden_metrics.json").write_text(
        json.dumps(golden(res), indent=1, sort_keys=True, allow_nan=False) + "\n"
    )
    size = sum(f.stat().st_size for n in SCENARIOS for f in (out / n).rglob("*") if f.is_file())
    print(f"written {len(SCENARIOS)} bags ({size / 1e6:.1f} MB) and {out / 'golden_metrics.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
