#!/usr/bin/env python3
"""Record the sample bags S1-S4 (shortened) through the node network and their golden metrics.

    .venv/bin/python scripts/make_sample_bags.py [--out bags] [--force]

Each bag is a run of ``imdrive launch --single-process --record`` (sensorless, defaults of
config/seed_motor.yaml) on a shortened variant of scenario S1-S4 (built here, written to
a temporary scenario file and so stored in the bag's own ``imdrive.scenario``): the same
events as the full scenario, compressed to 1.5-1.6 s, with the load step inside, so the
four bags stay under 40 MB (~4.4 MB per simulated second). Then ``imdrive compare`` runs
over the four bags (all observers) and ``bags/golden_metrics.json`` keeps

* ``bags``: compare's metrics without the timing fields (deterministic:
  tests/test_compare.py checks them to 1e-9) — the code pinned to its own earlier output;
* ``goal_measurements``: what §5.4 judges that compare does not compute (G3's load-step dip
  of S4short against a sensored offline run of the bag's own scenario and parameters);
* ``content``: a SHA-256 per topic of each bag's content (header stamps, log times, CDR
  payloads, in order) and of its texts, so the metrics are tied to these exact bags.

:data:`BOUNDS` are the goals of design note §5.4 the golden values must meet, each with
its source: this script refuses to write a golden file that breaks one, and
tests/test_sample_bags.py checks them. After a deliberate change of an observer,
``--golden-only`` recomputes only the metrics (the bags stay).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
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

# The §5.4 goals (docs/design.md) the golden values must meet: (bag, observer, value path
# in golden_metrics.json, kind, bound, source). "abs<=": |value| <= bound; "<=": value <=
# bound; "false" / "true": the value is false / true. Only goals whose conditions the bag meets are
# listed: G1 (150-1440 rpm, motoring and regenerating, loads up to rated) on the steady
# windows of S1short and S2short, G4 on S2short, G3 on S4short. S3short (30 rpm) is
# below G1's range and noise-free, so G2 (sigma_i = 0.05 A) does not apply: only its
# stability is bounded. The goals are the ASMO's; for the baselines (no goal of their
# own in §5.4) BASELINE_BOUNDS state what is checked.
_G1 = "G1 (design.md §5.4): steady |mean e| <= 7 rpm from 150 to 1440 rpm, ±rated load"
_G3 = "G3 (design.md §5.4): S4 dip <= 1.2 x the sensored drive's, recovery <= 0.5 s, |mean e| <= 5 rpm"
BOUNDS = [
    ("S1short", "asmo", "windows.noload_1440rpm.mean_rpm", "abs<=", 7.0, _G1),
    ("S1short", "asmo", "windows.loaded_1440rpm.mean_rpm", "abs<=", 7.0, _G1),
    ("S2short", "asmo", "windows.loaded_1000rpm.mean_rpm", "abs<=", 7.0, _G1),
    ("S2short", "asmo", "windows.loaded_regen_m1000rpm.mean_rpm", "abs<=", 7.0, _G1),
    (
        "S2short",
        "asmo",
        "score.run_max_abs_rpm",
        "<=",
        20.0,
        "G4 (design.md §5.4): S2 max |e| <= 20 rpm (from metrics.SETTLE_S = 0.3 s on)",
    ),
    ("S2short", "asmo", "score.diverged", "false", None, "G4: not diverged"),
    ("S3short", "asmo", "score.diverged", "false", None, "§5.4 divergence rule: no loss"),
    ("S4short", None, "goal_measurements.S4short.dip_ratio", "<=", 1.2, _G3),
    ("S4short", None, "goal_measurements.S4short.recovery_s", "<=", 0.5, _G3),
    ("S4short", "asmo", "windows.loaded_0rpm.mean_rpm", "abs<=", 5.0, _G3),
    ("S4short", "asmo", "score.diverged", "false", None, _G3 + ": not diverged"),
]
# The baselines: the G1 bound as a sanity bound on the same windows (every method meets
# it there), and divergence only where §4 says the method is weak (the MRAS at f_e -> 0,
# §4.1: S3short at 30 rpm and S4short at zero speed).
BASELINE_DIVERGED = {("S3short", "mras"), ("S4short", "mras")}
_BG1 = "G1's 7 rpm applied to a baseline as a sanity bound (no §5.4 goal of its own)"
BASELINE_BOUNDS = (
    [
        (bag, obs, path, "abs<=", 7.0, _BG1)
        for bag, _o, path, _k, _b, src in BOUNDS
        if src == _G1
        for obs in ("mras", "luenberger", "ekf", "smo")
    ]
    + [
        (bag, obs, "score.diverged", "false", None, "§4: diverges only where the method is weak")
        for bag in SCENARIOS
        for obs in ("mras", "luenberger", "ekf", "smo")
        if (bag, obs) not in BASELINE_DIVERGED
    ]
    + [
        (bag, obs, "score.diverged", "true", None, "§4.1: the MRAS is weak at f_e -> 0 by method")
        for bag, obs in sorted(BASELINE_DIVERGED)
    ]
)


def golden_value(gold: dict, bag: str, observer: str | None, path: str):
    """The value a bound speaks of: in the observer's metrics, else at ``path`` from the top."""
    node = gold["bags"][bag]["observers"][observer] if observer else gold
    for k in path.split("."):
        node = node[k]
    return node


def broken_bounds(gold: dict, bounds=None) -> list[str]:
    """Each bound of ``bounds`` (default BOUNDS + BASELINE_BOUNDS) ``gold`` breaks, as a line."""
    out = []
    for bag, obs, path, kind, bound, src in bounds or BOUNDS + BASELINE_BOUNDS:
        v = golden_value(gold, bag, obs, path)
        ok = (
            v is (kind == "true")
            if kind in ("false", "true")
            else isinstance(v, (int, float))
            and math.isfinite(v)
            and (abs(v) if kind == "abs<=" else v) <= bound
        )
        if not ok:
            out.append(f"{bag} {obs or ''} {path} = {v!r}: breaks {kind} {bound} ({src})")
    return out


def content_hashes(bag: Path) -> dict:
    """SHA-256 per topic of (header stamps, log times, CDR payloads) in order, and of the texts."""
    from imdrive_ros.bag import read_bag

    names = list(read_bag(bag).topics)
    data = read_bag(bag, raw=names)
    topics = {}
    for name, td in sorted(data.topics.items()):
        h = hashlib.sha256()
        h.update(td.t_ns.astype("<i8").tobytes())
        h.update(td.log_ns.astype("<i8").tobytes())
        for r in td.raw:
            h.update(len(r).to_bytes(4, "little"))
            h.update(r)
        topics[name] = {"type": td.msgtype, "count": td.count, "sha256": h.hexdigest()}
    texts = {
        k: hashlib.sha256(v.encode()).hexdigest() if v is not None else None
        for k, v in (("imdrive.params", data.params_text), ("imdrive.scenario", data.scenario_text))
    }
    return {"texts": texts, "topics": topics}


def goal_measurements(bag: Path) -> dict:
    """G3 on a bag with a load step: the true speed's dip below its reference after the
    step and the recovery (core.metrics.load_step_response, band ±2 % of rated speed, until
    the load or the reference changes again), against the same of a sensored offline run
    (sim.simulate) of the bag's own scenario and parameters."""
    import numpy as np

    from imdrive_ros import topics as T
    from imdrive_ros.analysis.inputs import bag_params
    from imdrive_ros.analysis.summary import run_metrics
    from imdrive_ros.bag import read_bag
    from imdrive_ros.core import metrics
    from imdrive_ros.core.scenario import parse_scenario
    from imdrive_ros.sim import simulate

    data = read_bag(bag, topics=[T.MOTOR_JOINT_STATE, T.SPEED_REFERENCE, T.LOAD_TORQUE])
    params = bag_params(data.params_text, (), [])
    sc = parse_scenario(
        data.scenario_text,
        n_rated_rpm=params.motor.n_rated,
        T_rated=params.motor.T_rated,
        source=f"{bag} imdrive.scenario",
    )
    (ts,) = sc.load_steps
    js, ref, tl = (data.topics[t] for t in (T.MOTOR_JOINT_STATE, T.SPEED_REFERENCE, T.LOAD_TORQUE))
    assert np.array_equal(js.t_ns, ref.t_ns) and np.array_equal(js.t_ns, tl.t_ns)
    t = (js.t_ns - js.t_ns[0]) * 1e-9
    w, w_ref, T_L = js.fields["velocity"], ref.fields["velocity"], tl.fields["torque_z"]
    k0 = int(np.searchsorted(t, ts))
    later = np.flatnonzero((T_L[k0:] != T_L[k0]) | (w_ref[k0:] != w_ref[k0]))
    t_next = float(t[k0 + later[0]]) if later.size else None
    band = 0.02 * params.motor.w_m_rated
    ls = metrics.load_step_response(t, w, w_ref, ts, band, t_next)
    sensored = simulate(params, sc, sensored=True)
    ref_ls = run_metrics(sensored)["load_steps"][f"{ts:g}s"]
    dip = ls["dip"] * metrics.RPM
    return {
        "load_step_s": ts,
        "dip_rpm": dip,
        "recovery_s": ls["recovery"],
        "dip_sensored_rpm": ref_ls["dip_rpm"],
        "recovery_sensored_s": ref_ls["recovery_s"],
        "dip_ratio": dip / ref_ls["dip_rpm"],
        "source": "the bag's /motor/joint_state and /drive/speed_reference; sensored: "
        "sim.simulate(sensored=True) of the bag's imdrive.params and imdrive.scenario",
    }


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
    gold = golden(res)
    gold["goal_measurements"] = {"S4short": goal_measurements(out / "S4short")}
    gold["content"] = {n: content_hashes(out / n) for n in SCENARIOS}
    gold = json.loads(json.dumps(gold))  # as the file will read back
    broken = broken_bounds(gold)
    if broken:
        for b in broken:
            print(f"golden metrics break a goal: {b}", file=sys.stderr)
        print("golden_metrics.json not written", file=sys.stderr)
        return 1
    (out / "golden_metrics.json").write_text(
        json.dumps(gold, indent=1, sort_keys=True, allow_nan=False) + "\n"
    )
    size = sum(f.stat().st_size for n in SCENARIOS for f in (out / n).rglob("*") if f.is_file())
    print(f"written {len(SCENARIOS)} bags ({size / 1e6:.1f} MB) and {out / 'golden_metrics.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
