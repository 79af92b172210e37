"""Issue 20: the EKF baseline with R_r in its state (ekf.py (E6)) against the plain EKF,
closed loop (docs/asmo_robustness.md §13 shows the outputs). A thin caller of the package:

    .venv/bin/python docs/evidence/ekf_rr.py [RATE ...]
    .venv/bin/python docs/evidence/ekf_rr.py probe

RATE: values of ``estimator.ekf_eta_rate`` (1/s) besides 0 (off); default 0.0005 0.005
0.05 0.5 (the rule's value 0.005, a tenth of it and 10x / 100x it). Runs the hot motor
(config/scenarios/hot_motor.yaml) and G6's S5a / S5b (R_r x1.5 / x0.5 at 300 rpm), each
sensorless with the EKF as the drive's speed; prints e = w_m_hat - w_m per window (mean /
RMS / max |e|, rpm) and R_r_hat / R_r_plant at the end; writes
``docs/evidence/robust/ekf_rr.json``. ``probe``: the probes of §13.1 (rated load at
1.5 s at 300 / 750 / 1440 rpm, plant R_r x0.7-1.5, late window 4.5-5 s; at 300 rpm also
a_noise 10 and the load ramped over 1 s / 3 s, window 5.5-6 s), printed only. Seconds.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from imdrive_ros.core.metrics import RPM, window_stats
from imdrive_ros.core.params import load_params
from imdrive_ros.core.scenario import load_run, parse_scenario
from imdrive_ros.sim import simulate

ROOT = Path(__file__).resolve().parents[2]
OUT = Path(__file__).resolve().parent / "robust" / "ekf_rr.json"
RUNS = {
    "hot_motor": (ROOT / "config" / "scenarios" / "hot_motor.yaml", 1.3),
    "S5a": ("S5a", 1.5),
    "S5b": ("S5b", 0.5),
}


def run(scenario, rr_scale: float, rate: float) -> dict:
    p, sc = load_run(scenario, {"estimator.type": "ekf", "estimator.ekf_eta_rate": rate})
    r = simulate(p, sc, sensored=False)
    s = r.signals
    e = (s["w_m_hat"] - s["w_m"]) * RPM
    row: dict = {"error": r.error, "windows": {}}
    for w in sc.windows:
        ws = window_stats(r.t, e, w.t0, w.t1)
        row["windows"][w.name] = {"mean": ws.mean, "rms": ws.rms, "max": ws.max_abs}
    rr = s["R_r_hat"]
    row["R_r_ratio_end"] = float(rr[-1] / (p.motor.R_r * rr_scale))
    for w in sc.windows:  # R_r_hat / R_r_plant at each window's end
        k = int(np.searchsorted(r.t, w.t1)) - 1
        row["windows"][w.name]["R_r_ratio"] = float(rr[k] / (p.motor.R_r * rr_scale))
    return row


def main(rates: list[float]) -> None:
    out: dict = {}
    for name, (scenario, scale) in RUNS.items():
        for rate in [0.0, *rates]:
            row = run(scenario, scale, rate)
            out[f"{name}/{rate:g}"] = row
            ws = "  ".join(
                f"{k}: {v['mean']:+.2f} / {v['rms']:.2f} / {v['max']:.1f} ({v['R_r_ratio']:.3f})"
                for k, v in row["windows"].items()
            )
            print(f"{name} rate {rate:g}: {ws}  R_r end {row['R_r_ratio_end']:.3f}  {row['error']}")
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(out, indent=1) + "\n")


PROBE = """scenario:
  name: probe
  t_end: {t_end}
  speed_reference: [[0.0, 0.0], [0.3, 0.0], [0.8, {rpm}]]
  load_torque: [[0.0, 0.0], [1.5, 0.0], [{t_full}, 7.2]]
  plant_events: [{{t: 0.0, param: R_r, scale: {scale}, ramp: 0.0}}]
  windows: [{{name: late, t0: {t0}, t1: {t_end}}}]
"""


def probe(rpm, scale, rate, t_ramp=0.0, t_end=5.0, over=None):
    text = PROBE.format(t_end=t_end, rpm=rpm, t_full=1.5 + t_ramp, scale=scale, t0=t_end - 0.5)
    sc = parse_scenario(text, n_rated_rpm=1440.0, T_rated=7.2, source="probe")
    p = load_params({"estimator.type": "ekf", "estimator.ekf_eta_rate": rate, **(over or {})})
    r = simulate(p, sc, sensored=False)
    e = (r["w_m_hat"] - r["w_m"]) * RPM
    ws = window_stats(r.t, e, t_end - 0.5, t_end)
    rr = r["R_r_hat"] / p.motor.R_r
    at = [float(rr[min(int(np.searchsorted(r.t, t)), len(rr) - 1)]) for t in (1.4, 2.0, t_end)]
    at_s = " / ".join(f"{a:.3f}" for a in at)
    print(
        f"{rpm:g} rpm x{scale:g} rate {rate:g} ramp {t_ramp:g} s {over or ''}: "
        f"{ws.mean:+.2f} / {ws.rms:.2f}  R_r_hat/R_r_nom at 1.4 / 2.0 / end: {at_s}"
    )


def probes():
    for rpm in (300.0, 750.0, 1440.0):
        for scale in (1.0, 1.3, 1.5, 0.7):
            for rate in (0.0, 0.005):
                probe(rpm, scale, rate)
    for scale in (1.3, 0.7):
        probe(300.0, scale, 0.005, t_end=6.0, over={"estimator.ekf_a_noise": 10.0})
        for t_ramp in (1.0, 3.0):
            probe(300.0, scale, 0.005, t_ramp=t_ramp, t_end=6.0)


if __name__ == "__main__":
    if sys.argv[1:] == ["probe"]:
        probes()
    else:
        main([float(a) for a in sys.argv[1:]] or [0.0005, 0.005, 0.05, 0.5])
