"""Issue 20, part 3: on-line R_s tracking, the R_s projection's regeneration factor, and
what R_r needs (docs/asmo_robustness.md §10 shows the outputs). A thin caller of the package:

    .venv/bin/python docs/evidence/asmo_tracking.py [PART ...]

PART is ``hot`` (the hot motor scenario, closed loop: before, shipped, the thermal coupling
of R_r to R_s, the flux excitation; with its plot and the excitation's cost) or ``band``
(the low-speed regenerating band and the no-load fold guard); default both. Each part
prints what it measured and writes ``docs/evidence/robust/<part>.json`` (and a PNG).

The variants switch the observer's constants by name in process
(:func:`imdrive_ros.analysis.stability.closed.simulate_with`): ``BEFORE`` is the ASMO at
ad45972 (no on-line R_s, the projection (R2) in regeneration too), ``SHIPPED`` the shipped
constants, ``THERMAL`` the shipped ones with R_r_hat/R_r0 = R_s_hat/R_s0 (R13; measured, not
shipped). About 1 min here.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
from asmo_robust import cases, dump, run_case  # noqa: E402

from imdrive_ros.analysis.experiments import _scenario  # noqa: E402
from imdrive_ros.analysis.stability.closed import simulate_with  # noqa: E402
from imdrive_ros.analysis.stability.plots import pyplot, save_png  # noqa: E402
from imdrive_ros.core.metrics import RPM, window_stats  # noqa: E402
from imdrive_ros.core.observers.asmo import ASMO_CONST  # noqa: E402
from imdrive_ros.core.params import load_params  # noqa: E402
from imdrive_ros.core.scenario import PlantEvent, load_run  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
OUT = Path(__file__).resolve().parent / "robust"
HOT = ROOT / "config" / "scenarios" / "hot_motor.yaml"
BEFORE = {"lambda_Rs": 0.0, "pw_motoring": 0.0}
SHIPPED: dict[str, float] = {}
# R13: eta_hat = (eta_nom/a_s0)·a_s, i.e. R_r_hat/R_r0 = R_s_hat/R_s0
THERMAL = {"eta_per_a_s": None}
EXCITATION = {
    "controller.psi_ripple": 0.1,
    "controller.psi_ripple_hz": 2.0,
    "estimator.lambda_eta": 2000.0,
    "estimator.eta_law": "in_phase",
    "estimator.eta_rate_max": 0.25,
    "estimator.eta_w_min": 2.0 * math.pi * 5.0,
}


def _hot_run(const, overlay=None):
    p, sc = load_run(HOT, overlay) if overlay else load_run(HOT)
    if const is THERMAL:
        const = {"eta_per_a_s": p.motor.eta / p.motor.a_s}
    r, d = simulate_with(p, sc, const)
    s = r.signals
    e = (s["w_m_hat"] - s["w_m"]) * RPM
    st = d.estimator.estimator.state
    row = {"windows": {}}
    for w in sc.windows:
        ws = window_stats(r.t, e, w.t0, w.t1)
        m = (r.t >= w.t0) & (r.t < w.t1)
        i2 = s["i_d"][m] ** 2 + s["i_q"][m] ** 2
        row["windows"][w.name] = {
            "mean": ws.mean,
            "rms": ws.rms,
            "T_e_std": float(np.std(s["T_e"][m])),  # the torque ripple (N m)
            "P_cu": float(1.5 * np.mean(i2) * p.motor.R_s * 1.15),  # stator copper loss (W)
        }
    row["R_s_hat"] = st["R_s"] / p.motor.R_s
    row["R_r_hat"] = st["eta"] / p.motor.eta
    row["run_max"] = float(np.nanmax(np.abs(e)))
    row["diverged"] = r.error is not None
    return r.t, e, row


def hot():
    """The hot motor (plant R_s x1.15, R_r x1.3), closed loop, each variant."""
    out = {}
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(9, 4))
    variants = (
        ("before (ad45972)", BEFORE, None),
        ("shipped", SHIPPED, None),
        ("shipped + thermal R_r (R13)", THERMAL, None),
        ("shipped + excitation (psi_ripple 10 % 2 Hz, in-phase R_r law)", SHIPPED, "exc"),
        ("before + excitation", BEFORE, "exc"),
    )
    tmp = OUT / "_excitation.yaml"
    OUT.mkdir(exist_ok=True)
    ov = {}
    for k, v in EXCITATION.items():
        sect, name = k.split(".")
        ov.setdefault(sect, {})[name] = v
    tmp.write_text(yaml.safe_dump({"/**": {"ros__parameters": ov}}))
    try:
        for tag, const, exc in variants:
            t, e, row = _hot_run(const, str(tmp) if exc else None)
            out[tag] = row
            if not exc:
                ax.plot(t, e, lw=0.8, label=tag)
            print(
                f"{tag}: "
                + "; ".join(
                    f"{k} {v['mean']:+.2f} / {v['rms']:.2f} rpm (T_e std {v['T_e_std']:.3f} N m, "
                    f"P_cu {v['P_cu']:.1f} W)"
                    for k, v in row["windows"].items()
                )
                + f"; R_s_hat {row['R_s_hat']:.3f}, R_r_hat {row['R_r_hat']:.3f} x nominal"
            )
    finally:
        tmp.unlink()
    for t0, t1 in ((3.0, 4.0), (5.5, 6.5)):
        ax.axvspan(t0, t1, color="0.9")
    ax.set_ylim(-40, 40)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("e = w_m_hat - w_m [rpm]")
    ax.set_title("hot motor (plant R_s x1.15, R_r x1.3), 150 rpm, +rated at 1.5 s, -rated at 4 s")
    ax.legend(fontsize=8)
    save_png(fig, OUT / "hot.png")
    dump("hot", out)


def band():
    """The §6 cases of the low-speed regenerating band (sigma_i 0.05 A) and the 30 rpm
    no-load hold with R_s x0.9 (the fold guard of tests/test_ripple.py), before / shipped."""
    p = load_params()
    out = {}
    variants = (("before", BEFORE), ("shipped", SHIPPED), ("motoring factor", {"pw_motoring": 1.0}))
    for n, tl, rs, sig in (
        (30.0, -0.5, 1.0, 0.05),
        (60.0, -0.5, 1.0, 0.05),
        (60.0, -0.5, 1.1, 0.05),
        (45.0, -0.5, 1.1, 0.05),
        (60.0, -1.0, 1.1, 0.0),
        (60.0, -0.5, 0.9, 0.0),
    ):
        (case,) = cases(
            speed_rpm=[n], load_pu=[tl], noise_std=[sig], plant_R_s=[rs], plant_R_r=[1.0]
        )
        row = {}
        for tag, const in variants:
            _, _, _, status, st, _ = run_case(case, const)
            row[tag] = {"status": status, "mean": st.mean, "rms": st.rms}
        key = f"{n:g} rpm {tl:g} pu R_s x{rs:g} sigma_i {sig:g}"
        out[key] = row
        print(
            key
            + ": "
            + " | ".join(
                f"{k}: {v['status']} {v['mean']:+.2f} / {v['rms']:.2f}" for k, v in row.items()
            )
        )
    hold = _scenario(
        p,
        "noload_rs",
        6.0,
        [(0.0, 0.0), (0.3, 0.0), (0.8, 30.0)],
        [(0.0, 0.0)],
        [("late", 5.5, 6.0)],
    )
    hold = dataclasses.replace(hold, plant_events=(PlantEvent(0.0, "R_s", 0.9, 0.0),))
    row = {}
    for tag, const in variants:
        r, d = simulate_with(p, hold, const)
        e = (r.signals["w_m_hat"] - r.signals["w_m"]) * RPM
        st = window_stats(r.t, e, 5.5, 6.0)
        row[tag] = {
            "late_mean": st.mean,
            "late_rms": st.rms,
            "R_s_hat": d.estimator.estimator.state["R_s"] / p.motor.R_s,
        }
    out["30 rpm no load R_s x0.9, 6 s"] = row
    print(
        "30 rpm no load R_s x0.9, 5.5-6 s: "
        + " | ".join(f"{k}: {v['late_mean']:+.2f} / {v['late_rms']:.2f}" for k, v in row.items())
    )
    dump("band", out)


PARTS = {"hot": hot, "band": band}

if __name__ == "__main__":
    assert ASMO_CONST.eta_per_a_s >= 0  # the study constants exist in this code
    for part in sys.argv[1:] or list(PARTS):
        PARTS[part]()
