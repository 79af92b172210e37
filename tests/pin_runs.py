"""Record, then check, every signal of a set of offline runs bit for bit: the before/after
proof of a change that must not change behaviour (a refactoring of the core).

Record with the code before the change, check with the code after it (same machine: the
bits of exp/sin/cos come from its libm, so the files are not a portable golden record):

    python tests/pin_runs.py record DIR   # before
    python tests/pin_runs.py check DIR    # after: one line per run, exit 1 if any differs
    python tests/pin_runs.py check DIR S1_sensorless S3_sensored   # some runs only

The runs: S1 and S3 sensored and sensorless (the ASMO), regeneration (S2, S6), noise
(S5g), the R_s and R_r adaptations, the internal flux model, the current-model observer,
delay 0 with the applied voltage and dead time, the 2.2 kW motor with field weakening, and
every baseline sensored (S1, S5g, S6) and sensorless (S3); plus the text of
``Params.to_yaml()`` for the seed, both overlays and a modified set.
"""

import json
import sys
from pathlib import Path

import numpy as np

from imdrive_ros.core.params import load_params
from imdrive_ros.core.scenario import load_scenario
from imdrive_ros.sim import simulate

CONFIG = Path(__file__).resolve().parents[1] / "config"

CASES = [
    # (tag, scenario, sensored, overlays)
    ("S1_sensored", "S1", True, []),
    ("S1_sensorless", "S1", False, []),
    ("S3_sensored", "S3", True, []),
    ("S3_sensorless", "S3", False, []),
    ("S2_sensorless", "S2", False, []),  # reversal, regeneration
    ("S6_sensorless", "S6", False, []),  # low-speed regeneration
    ("S5g_sensorless", "S5g", False, []),  # noise
    ("S5e_sensorless_Rs", "S5e", False, [{"estimator.lambda_Rs": 50.0}]),
    (
        "S5e_sensorless_Rs_sched",
        "S5e",
        False,
        [{"estimator.lambda_Rs": 50.0, "estimator.flux_gain": "scheduled"}],
    ),
    ("S5a_rrid", "S5a", False, [CONFIG / "rr_identification.yaml"]),
    ("S5a_16b", "S5a", False, [{"estimator.lambda_eta": 500.0, "estimator.flux_gain": "unity"}]),
    ("S1_internal_flux", "S1", True, [{"controller.flux_source": "internal"}]),
    ("S1_current_model", "S1", True, [{"estimator.type": "current_model"}]),
    (
        "S1_delay0_applied",
        "S1",
        False,
        [
            {
                "controller.delay": 0,
                "estimator.voltage_source": "applied",
                "controller.dead_time_comp": True,
                "inverter.t_d": 2.0e-6,
            }
        ],
    ),
    ("S2_2p2kw_fw", "S2", False, [CONFIG / "motor_2p2kw.yaml"]),
]
for est in ("mras", "luenberger", "ekf", "smo"):
    CASES.append((f"S1_sensored_{est}", "S1", True, [{"estimator.type": est}]))
    CASES.append((f"S5g_sensored_{est}", "S5g", True, [{"estimator.type": est}]))
    CASES.append((f"S6_sensored_{est}", "S6", True, [{"estimator.type": est}]))
    CASES.append((f"S3_sensorless_{est}", "S3", False, [{"estimator.type": est}]))

YAMLS = {
    "seed": [],
    "2p2kw": [CONFIG / "motor_2p2kw.yaml"],
    "rrid": [CONFIG / "rr_identification.yaml"],
    "mod": [
        {
            "estimator.mras_w_c": 10.0,
            "estimator.K1": 9000.0,
            "estimator.luen_k": 1.2,
            "estimator.ekf_a_noise": 1.47,
            "estimator.smo_g": 1.5,
            "controller.delay": 0,
        }
    ],
}


def run(sc, sensored, overlays):
    p = load_params(*overlays)
    s = load_scenario(sc, n_rated_rpm=p.motor.n_rated, T_rated=p.motor.T_rated)
    return simulate(p, s, sensored=sensored)


def main():
    mode, out = sys.argv[1], Path(sys.argv[2])
    out.mkdir(parents=True, exist_ok=True)
    only = sys.argv[3:] or None
    bad = 0
    for tag, text in ((t, load_params(*o).to_yaml()) for t, o in YAMLS.items()):
        f = out / f"yaml_{tag}.txt"
        if mode == "record":
            f.write_text(text)
        elif f.read_text() != text:
            print("YAML DIFFERS", tag)
            bad += 1
    for tag, sc, sensored, overlays in CASES:
        if only and tag not in only:
            continue
        r = run(sc, sensored, overlays)
        meta = {"error": r.error, "health": [list(h) for h in r.health], "n": r.n}
        f = out / f"{tag}.npz"
        if mode == "record":
            np.savez(f, t_ns=r.t_ns, **r.signals)
            (out / f"{tag}.json").write_text(json.dumps(meta))
            print(tag, r.n, r.error, f"{r.wall_s:.2f}s")
        else:
            ref = np.load(f)
            m0 = json.loads((out / f"{tag}.json").read_text())
            mine = {"t_ns": r.t_ns, **r.signals}
            diffs = [k for k in mine if k not in ref.files or ref[k].tobytes() != mine[k].tobytes()]
            diffs += [k for k in ref.files if k not in mine]
            if json.loads(json.dumps(meta)) != m0:
                diffs.append("<meta>")
            print(tag, "OK" if not diffs else f"DIFF {diffs}", f"{r.wall_s:.2f}s")
            bad += bool(diffs)
    print("bad:", bad)
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
