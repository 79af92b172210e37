"""Issue 20: the ASMO against a main inductance L_m that is not the nameplate's, the
realistic map's strongest single cause of its failures (docs/asmo_robustness.md §11).
A thin caller of the package:

    .venv/bin/python docs/evidence/asmo_lm.py

Closed loop sensorless, noise free, the robustness map's steady timeline (ramp at 2880
rpm/s, load ramped in 0.1 s, 0.8 s settling, 0.4 s window), the seed motor with only the
plant's L_m scaled (L_s and L_r with it: the leakages held, as the realistic map draws it).
Per observer variant and L_m scale, a table over speed x load of the window's RMS of
e = w_m_hat - w_m (rpm; DIV: |e| > 300 rpm or non-finite from 0.3 s on, TRIP: the inverter's
over-current trip), then the closed-loop linearisation (``ClosedLoopMap``) at 150 rpm,
-0.55 pu over L_m 1.00-1.07, and a plot of the 150 rpm -0.55 pu L_m x1.07 run. Writes
``docs/evidence/robust/lm.json``, ``lm.md`` and ``lm_trace.png``. About 1 min here.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

from imdrive_ros.analysis.experiments import steady_timeline
from imdrive_ros.analysis.stability.closed import ClosedLoopMap
from imdrive_ros.analysis.stability.plots import pyplot, save_png
from imdrive_ros.core.inverter import CurrentSensor
from imdrive_ros.core.lockstep import Drive
from imdrive_ros.core.metrics import RPM
from imdrive_ros.core.params import Params, load_params
from imdrive_ros.core.scenario import parse_scenario
from imdrive_ros.sim import simulate

ROOT = Path(__file__).resolve().parents[2]
OUT = Path(__file__).resolve().parent / "robust"
SPEEDS = (30, 60, 90, 120, 150, 300)  # rpm
LOADS = (-1.0, -0.7, -0.55, -0.4, -0.25, 0.5, 1.0)  # pu of the rated torque
LM = (1.07, 0.93)
VARIANTS = {  # name: (observer, params overlay)
    "ASMO shipped": ("asmo", {}),
    "ASMO, on-line R_s off (lambda_Rs 0)": ("asmo", {"estimator.lambda_Rs": 0.0}),
    "ASMO, flux gain (13) (scheduled)": ("asmo", {"estimator.flux_gain": "scheduled"}),
    "ASMO, (13) and lambda_Rs 0": (
        "asmo",
        {"estimator.flux_gain": "scheduled", "estimator.lambda_Rs": 0.0},
    ),
    "Luenberger": ("luenberger", {}),
    "EKF": ("ekf", {}),
}


def params(observer: str, overlay: dict) -> Params:
    p = load_params(ROOT / "config" / "seed_motor.yaml")
    return Params.from_flat({**p.flat(), "estimator.type": observer, **overlay})


def scenario(p: Params, n_rpm: float, load_pu: float, lm: float):
    m, tl = p.motor, steady_timeline(n_rpm)
    ls = (m.L_s - m.L_m + lm * m.L_m) / m.L_s  # the leakages held
    lr = (m.L_r - m.L_m + lm * m.L_m) / m.L_r
    events = "".join(
        f"  - {{t: 0.0, param: {k}, scale: {v!r}, ramp: 0.0}}\n"
        for k, v in (("L_m", lm), ("L_s", ls), ("L_r", lr))
    )
    text = (
        "scenario:\n  name: lm\n"
        f"  t_end: {tl['t1']!r}\n  units: {{speed: rpm, torque: pu}}\n"
        f"  speed_reference: [[0.0, 0.0], [0.3, 0.0], [{tl['t_ramp_end']!r}, {n_rpm!r}]]\n"
        f"  load_torque: [[0.0, 0.0], [{tl['t_load0']!r}, 0.0], [{tl['t_load1']!r}, {load_pu!r}]]\n"
        f"  plant_events:\n{events}"
        f"  windows:\n  - {{name: steady, t0: {tl['t0']!r}, t1: {tl['t1']!r}}}\n"
    )
    return parse_scenario(text, n_rated_rpm=m.n_rated, T_rated=m.T_rated, source="lm")


def run(p: Params, n_rpm: float, load_pu: float, lm: float):
    sc = scenario(p, n_rpm, load_pu, lm)
    d = Drive(p, False, CurrentSensor.from_spec(sc.sensor), plant=sc.plant)
    r = simulate(p, sc, sensored=False, drive=d)
    e = (r["w_m_hat"] - r["w_m"]) * RPM
    after = r.t >= 0.3
    w = (r.t >= sc.windows[0].t0) & (r.t <= sc.windows[0].t1)
    if d.inverter.tripped:
        status = "TRIP"
    elif not np.isfinite(e[after]).all() or np.abs(e[after]).max() > 300.0:
        status = "DIV"
    else:
        status = "ok"
    rms = float(np.sqrt(np.mean(e[w] ** 2))) if status == "ok" else math.nan
    mean = float(np.mean(e[w])) if status == "ok" else math.nan
    return status, mean, rms, r


def tables() -> dict:
    out: dict = {}
    for name, (obs, overlay) in VARIANTS.items():
        p = params(obs, overlay)
        for lm in LM:
            grid = [[run(p, n, q, lm)[:3] for q in LOADS] for n in SPEEDS]
            out[f"{name} | L_m x{lm}"] = grid
            fails = sum(s != "ok" for row in grid for s, _, _ in row)
            regen_ok = [
                r for row in grid for (s, _, r), q in zip(row, LOADS) if s == "ok" and q < 0
            ]
            print(
                f"{name:38s} L_m x{lm}: {fails:2d} of {len(SPEEDS) * len(LOADS)} failed; "
                f"regenerating ok: median RMS {np.median(regen_ok):.1f} rpm",
                flush=True,
            )
    return out


def linearisation() -> list[dict]:
    p = params("asmo", {"estimator.flux_gain": "scheduled", "estimator.lambda_Rs": 0.0})
    m, rows = p.motor, []
    for lm in (1.0, 1.02, 1.04, 1.06, 1.07):
        ls = (m.L_s - m.L_m + lm * m.L_m) / m.L_s
        lr = (m.L_r - m.L_m + lm * m.L_m) / m.L_r
        cm = ClosedLoopMap(p, "asmo", 150.0, -0.55 * m.T_rated, sigma_i=0.0,
                           detune={"L_m": lm, "L_s": ls, "L_r": lr})  # fmt: skip
        cm.start()
        cm.fixed_point()
        d = cm.dominant()
        rows.append({"L_m": lm, "re": d["re"], "f_hz": d["f_hz"], "f_e_hz": d["f_e_hz"],
                     "bias_rpm": float(d["bias_rpm"])})  # fmt: skip
        print(f"linearised, (13), lambda_Rs 0, 150 rpm -0.55 pu, L_m x{lm}: {rows[-1]}")
    return rows


def trace() -> None:
    plt = pyplot()
    fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for name in ("ASMO shipped", "ASMO, on-line R_s off (lambda_Rs 0)",
                 "ASMO, (13) and lambda_Rs 0", "Luenberger"):  # fmt: skip
        obs, overlay = VARIANTS[name]
        _, _, _, r = run(params(obs, overlay), 150.0, -0.55, 1.07)
        ax[0].plot(r.t, (r["w_m_hat"] - r["w_m"]) * RPM, lw=0.8, label=name)
        ax[1].plot(r.t, np.hypot(r["psi_r_hat_a"], r["psi_r_hat_b"]), lw=0.8, label=name)
    ax[0].set_ylabel("e = w_m_hat - w_m (rpm)")
    ax[0].set_ylim(-150, 150)
    ax[1].set_ylabel("|psi_r_hat| (Wb)")
    ax[1].set_xlabel("t (s)")
    ax[0].legend(fontsize=7)
    ax[0].set_title("150 rpm, -0.55 pu (regenerating), plant L_m x1.07, noise free")
    save_png(fig, OUT / "lm_trace.png")


def markdown(tab: dict) -> str:
    lines = []
    for key, grid in tab.items():
        lines += [f"**{key}** (window RMS of e, rpm)", "",
                  "| rpm \\ load pu | " + " | ".join(f"{q:+.2f}" for q in LOADS) + " |",
                  "|---:|" + "---:|" * len(LOADS)]  # fmt: skip
        for n, row in zip(SPEEDS, grid):
            cells = [f"{r:.1f}" if s == "ok" else f"**{s}**" for s, _, r in row]
            lines.append(f"| {n} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def main() -> None:
    OUT.mkdir(exist_ok=True)
    tab = tables()
    lin = linearisation()
    trace()
    (OUT / "lm.json").write_text(json.dumps({"speeds": SPEEDS, "loads": LOADS, "tables": tab,
                                             "linearisation": lin}, indent=1) + "\n")  # fmt: skip
    (OUT / "lm.md").write_text("# L_m scans (docs/evidence/asmo_lm.py)\n\n" + markdown(tab))
    print(f"written: {OUT / 'lm.json'}, {OUT / 'lm.md'}, {OUT / 'lm_trace.png'}")


if __name__ == "__main__":
    sys.exit(main())
