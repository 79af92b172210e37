"""Issue 20, parts 1-2: why the ASMO loses the speed at rated speed with R_s x0.9 and noise,
and what the fix does. A thin caller of the package (docs/asmo_robustness.md shows the
outputs):

    .venv/bin/python docs/evidence/asmo_robust.py [PART ...] [--map BEFORE AFTER]

PART is one of ``reproduce``, ``paths``, ``scaling``, ``low``, ``goal`` (default: all). Each part
prints what it measured and writes ``docs/evidence/robust/<part>.json`` (and PNGs).

- the closed sensorless loop is linearised by
  :class:`imdrive_ros.analysis.stability.closed.ClosedLoopMap` (the drive's lock-step
  sample in the frame rotating at w_e; the ASMO's noise estimate frozen at sigma_i);
- the runs are the robustness map's cases (the cases of ``config/sweeps/robustness.yaml``
  restricted to a few axis values, the same scenario text), run in process with
  :func:`imdrive_ros.analysis.stability.closed.simulate_with`, so that one path of the
  observer can be switched off by its constant: ``BEFORE`` = the ASMO before this issue
  (``k_l = 0``: the leak of q fixed at w_q); the shipped constants are the ``after``;
  ``pw_motoring = 1`` weights the R_s projection by the sign of the air-gap power, a
  variant measured in ``low`` and not shipped;
- ``--map BEFORE AFTER``: two sweep folders of the whole map (``imdrive sweep
  config/sweeps/robustness.yaml --out DIR``; BEFORE may hold the ASMO alone), compared
  point by point into ``robust/map.json`` and ``robust/map.md``.

About 2 min here (two shared cores), ``scaling`` the most.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from pathlib import Path

import numpy as np
import yaml

from imdrive_ros.analysis.experiments import _scenario
from imdrive_ros.analysis.stability.closed import ClosedLoopMap, simulate_with
from imdrive_ros.analysis.stability.linear import (
    NotConverged,
    ObserverMap,
    detuned,
    operating_point,
)
from imdrive_ros.analysis.stability.plots import pyplot, save_png
from imdrive_ros.analysis.sweep.case import params_of, scenario_of
from imdrive_ros.analysis.sweep.spec import expand, parse_spec
from imdrive_ros.core.metrics import RPM, divergence_time, window_stats
from imdrive_ros.core.observers.asmo import ASMO_CONST
from imdrive_ros.core.params import load_params
from imdrive_ros.core.scenario import PlantEvent

ROOT = Path(__file__).resolve().parents[2]
OUT = Path(__file__).resolve().parent / "robust"
SPEC = ROOT / "config" / "sweeps" / "robustness.yaml"
BEFORE = {"k_l": 0.0}
AFTER: dict[str, float] = {}
MOTORING = {"pw_motoring": 1.0}  # the R_s projection only while motoring: measured, not shipped
T_RATED = 7.2  # N m, the seed motor (config/seed_motor.yaml)


# ------------------------------------------------------------------ helpers
def cases(observers=("asmo",), set_=None, **axes):
    """The map's cases with some axes restricted (the spec's other axes kept)."""
    doc = yaml.safe_load(SPEC.read_text())
    sw = doc["sweep"]
    sw["observers"] = list(observers)
    for k, v in axes.items():
        sw["axes"][k] = v
    if set_:
        sw["set"] = dict(set_)
    spec = parse_spec(yaml.safe_dump(doc), str(SPEC), SPEC.parent)
    return expand(spec)


def run_case(case, const=None):
    """One case in process: (t, e in rpm, w_m, status, window stats, scenario)."""
    p = params_of(case.params_text)
    sc = scenario_of(case, p)
    r, d = simulate_with(p, sc, const)
    s = r.signals
    with np.errstate(invalid="ignore", over="ignore"):
        e = (s["w_m_hat"] - s["w_m"]) * RPM
    w = sc.windows[0]
    st = window_stats(r.t, e, w.t0, w.t1)
    div = divergence_time(r.t, e) is not None or (r.error is not None and not d.inverter.tripped)
    status = "tripped" if d.inverter.tripped else "diverged" if div else "ok"
    return r.t, e, s, status, st, sc


def osc(t, e, t0, t1):
    """(frequency Hz, amplitude rpm, growth 1/s) of e over [t0, t1): the spectral peak
    (zero-padded Hann) and the slope of log RMS over 20 ms chunks."""
    m = (t >= t0) & (t < t1)
    y = e[m] - e[m].mean()
    n = len(y)
    N = 1 << 18
    f = np.fft.rfftfreq(N, t[1] - t[0])
    X = np.abs(np.fft.rfft(y * np.hanning(n), N))
    sel = (f > 2.0) & (f < 200.0)
    k = int(np.argmax(X * sel))
    c = 200
    tc = [t[m][i * c : (i + 1) * c].mean() for i in range(n // c)]
    rc = [y[i * c : (i + 1) * c].std() for i in range(n // c)]
    g = float(np.polyfit(tc, np.log(rc), 1)[0])
    return float(f[k]), float(2 * X[k] / np.hanning(n).sum()), g


def fe_mode(cm: ClosedLoopMap):
    """(max Re lambda of the modes at the stator frequency, max Re of all, f of that mode)
    of a closed-loop map (the rotation of the whole state excluded). The fixed point from
    the run, failing that continued from the shipped observer's at the same point (where
    the run has already grown away from it)."""
    try:
        cm.fixed_point()
    except NotConverged:
        ref = ClosedLoopMap(cm.params, "asmo", cm.n_rpm, cm.T_L, cm.sigma_i, cm.detune)
        ref.start()
        cm.start_from(ref)
        cm.fixed_point()
    mu, lam, V = cm.poles()
    ok = np.isfinite(lam.real) & ~cm.rotation_mode(V)
    fe = cm.w_e / (2 * math.pi)
    near = ok & (np.abs(np.abs(lam.imag) / (2 * math.pi) - fe) < 0.25 * fe)
    k = int(np.argmax(np.where(near, lam.real, -np.inf)))
    return (
        float(lam[k].real) if near.any() else math.nan,
        float(lam.real[ok].max()),
        float(abs(lam[k].imag) / (2 * math.pi)),
    )


def closed(p, n, T_L, sig, det, const):
    cm = ClosedLoopMap(p, "asmo", n, T_L, sig, det, const)
    cm.start()
    return cm


def dump(name, obj):
    OUT.mkdir(exist_ok=True)
    (OUT / f"{name}.json").write_text(json.dumps(obj, indent=1) + "\n")


# ------------------------------------------------------------------ parts
def reproduce():
    """The map's cases 1000/1440 rpm, no load, sigma_i 0.05 A, R_s x0.9, R_r x1: run
    before/after (mean, RMS of e in the window, run max, oscillation), and the prediction
    of the closed-loop map against the open-loop one beside a sensored drive."""
    p = load_params()
    out = {}
    plt = pyplot()
    fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for n in (1000.0, 1440.0):
        (case,) = cases(
            speed_rpm=[n], load_pu=[0.0], noise_std=[0.05], plant_R_s=[0.9], plant_R_r=[1.0]
        )
        row = {}
        for tag, const in (("before", BEFORE), ("after", AFTER)):
            t, e, s, status, st, sc = run_case(case, const)
            rm = float(np.nanmax(np.abs(e[t >= 0.3])))
            row[tag] = {"status": status, "mean": st.mean, "rms": st.rms, "run_max": rm}
            if tag == "before":
                f, a, g = osc(t, e, 0.85, 1.15)
                row[tag].update(f_osc_hz=f, amp_rpm=a, growth=g)
                fr, _, gr = osc(t, e, 0.45, 0.65)
                row[tag].update(f_ramp_hz=fr, growth_ramp=gr)
            ax[0 if tag == "before" else 1].plot(t, e, lw=0.5, label=f"{n:g} rpm")
        pr = {}
        for tag, const in (("before", BEFORE), ("after", AFTER)):
            cm = closed(p, n, 0.0, 0.05, {"R_s": 0.9}, const)
            re, re_all, f = fe_mode(cm)
            pr[tag] = {
                "re_fe_mode": re,
                "max_re": re_all,
                "f_hz": f,
                "f_e_hz": cm.w_e / (2 * math.pi),
                "bias_rpm": cm.bias_rpm,
            }
        # the same observer open loop beside a sensored drive at the point (docs/stability.md)
        om = ObserverMap(p, "asmo", operating_point(detuned(p, R_s=0.9), n, 0.0), 0.05)
        for k, v in BEFORE.items():
            om.c[getattr(ASMO_CONST, k)] = v
        _, lam = om.poles()
        lam = lam[np.isfinite(lam.real)]
        k = int(np.argmax(lam.real))
        pr["open_loop_before"] = {
            "max_re": float(lam[k].real),
            "f_hz": float(abs(lam[k].imag) / (2 * math.pi)),
        }
        row["predicted"] = pr
        out[f"{n:g}"] = row
        b = row["before"]
        print(
            f"{n:g} rpm: before {b['status']}, e mean {b['mean']:.2f} RMS {b['rms']:.2f} rpm, run max "
            f"{b['run_max']:.0f}; oscillation {b['f_osc_hz']:.1f} Hz growing {b['growth']:+.2f} 1/s "
            f"(during the ramp {b['f_ramp_hz']:.1f} Hz, {b['growth_ramp']:+.2f} 1/s) | closed-loop "
            f"map {pr['before']['re_fe_mode']:+.2f} 1/s at {pr['before']['f_hz']:.1f} Hz (f_e "
            f"{pr['before']['f_e_hz']:.1f}) | open loop {pr['open_loop_before']['max_re']:+.2f} 1/s | "
            f"after: {row['after']['status']}, mean {row['after']['mean']:.2f} RMS {row['after']['rms']:.2f}, "
            f"map {pr['after']['re_fe_mode']:+.2f} 1/s"
        )
    for a, tag in zip(ax, ("before (k_l = 0)", "after (shipped)")):
        a.set_ylabel("e = w_m_hat - w_m (rpm)")
        a.set_title(f"R_s x0.9, sigma_i 0.05 A, no load: {tag}", fontsize=9)
        a.legend(fontsize=8)
        a.grid(alpha=0.3)
    ax[1].set_xlabel("t (s)")
    fig.tight_layout()
    save_png(fig, OUT / "reproduce.png")
    dump("reproduce", out)


PATHS = {  # name: (sigma_i of the frozen noise estimate, params overlay, constants)
    "shipped before": (0.05, {}, BEFORE),
    "w_b at the cap (sigma 0)": (0.0, {}, BEFORE),
    "flux gain unity": (0.05, {"estimator.flux_gain": "unity"}, BEFORE),
    "flux gain scheduled (13)": (0.05, {"estimator.flux_gain": "scheduled"}, BEFORE),
    "R_s projection (R2, R8) off": (0.05, {}, {**BEFORE, "w_proj": 1e-3}),
    "mechanical model off": (0.05, {"estimator.mech_ff": False}, BEFORE),
    "leak x4 (w_q = 2 eta)": (0.05, {}, {**BEFORE, "w_q": 4 * 6.68}),
    "after: leak w_q + 0.1|w_e|": (0.05, {}, AFTER),
}
RUNS = {  # name: (noise axis, params overlay, constants) on the 30 map points
    "shipped before": ([0.05], {}, BEFORE),
    "before, w_b at the cap (i_noise 1e-4, tau_noise 1e6)": (
        [0.05],
        {"estimator.i_noise": 1.0e-4, "estimator.tau_noise": 1.0e6},
        BEFORE,
    ),
    "before, noise-free, w_b frozen at 350 (tau_noise 1e6)": (
        [0.0],
        {"estimator.tau_noise": 1.0e6},
        BEFORE,
    ),
    "before, noise-free (w_b at the cap)": ([0.0], {}, BEFORE),
    "before, flux gain unity": ([0.05], {"estimator.flux_gain": "unity"}, BEFORE),
    "before, R_s projection off (w_n 0.01)": ([0.05], {"estimator.w_n": 0.01}, BEFORE),
    "before, mechanical model off": ([0.05], {"estimator.mech_ff": False}, BEFORE),
    "after (shipped)": ([0.05], {}, AFTER),
}


def paths():
    """Which path: the closed-loop map's stator-frequency mode with one path changed, at
    1000/1200/1440 rpm (no load, R_s x0.9), and the 30 map points (1000/1440 rpm, 5 loads,
    R_r x0.7/1/1.3, R_s x0.9) run with the same switches."""
    p0 = load_params()
    out = {"map": {}, "runs": {}}
    for name, (sig, over, const) in PATHS.items():
        p = load_params(over) if over else p0
        row = []
        for n in (1000.0, 1200.0, 1440.0):
            try:
                re, _, f = fe_mode(closed(p, n, 0.0, sig, {"R_s": 0.9}, const))
            except Exception as exc:  # noqa: BLE001 - no steady state: say so
                re, f = math.nan, math.nan
                print(f"  {name} {n:g} rpm: {exc}")
            row.append({"n_rpm": n, "re": re, "f_hz": f})
        out["map"][name] = row
        print(f"{name:34s}", "  ".join(f"{r['n_rpm']:g}: {r['re']:+6.2f} 1/s" for r in row))
    for name, (noise, over, const) in RUNS.items():
        cs = cases(set_=over, speed_rpm=[1000.0, 1440.0], noise_std=noise, plant_R_s=[0.9])
        res = [run_case(c, const) for c in cs]
        fails = sum(r[3] != "ok" for r in res)
        nom = [
            r[4].rms for c, r in zip(cs, res) if dict(c.axes)["plant_R_r"] == 1.0 and r[3] == "ok"
        ]
        out["runs"][name] = {
            "cases": len(cs),
            "failed": fails,
            "worst_rms_Rr1": max(nom) if nom else None,
        }
        print(
            f"{name:56s} failed {fails:2d} of {len(cs)}; worst steady RMS at R_r x1: {max(nom) if nom else math.nan:.2f} rpm"
        )
    dump("paths", out)


def scaling():
    """Re lambda of the stator-frequency mode over speed and R_s error, before/after, for
    the seed motor and the 2.2 kW motor (the leak's rule must hold for both)."""
    out = {}
    plt = pyplot()
    fig, axs = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ax, (motor, p) in zip(
        axs,
        (("seed", load_params()), ("2.2 kW", load_params(ROOT / "config" / "motor_2p2kw.yaml"))),
    ):
        nr = p.motor.n_rated
        fr = (0.2, 0.4, 0.6, 0.7, 0.85, 1.0)
        out[motor] = {}
        for tag, const, ls in (("before", BEFORE, "-"), ("after", AFTER, "--")):
            for rs in (0.8, 0.9, 1.0, 1.1, 1.2):
                ys = []
                for x in fr:
                    try:
                        ys.append(fe_mode(closed(p, x * nr, 0.0, 0.05, {"R_s": rs}, const))[0])
                    except Exception:  # noqa: BLE001 - no steady state found
                        ys.append(math.nan)
                out[motor][f"{tag} R_s x{rs:g}"] = ys
                ax.plot([x * nr for x in fr], ys, ls, marker="o", ms=3, label=f"{tag}, R_s x{rs:g}")
                print(f"{motor} {tag} R_s x{rs:g}:", " ".join(f"{y:+6.2f}" for y in ys))
        out[motor]["n_rpm"] = [x * nr for x in fr]
        ax.axhline(0, color="k", lw=0.8)
        ax.set_title(f"{motor} motor, no load, sigma_i 0.05 A", fontsize=9)
        ax.set_xlabel("speed reference (rpm)")
        ax.grid(alpha=0.3)
    axs[0].set_ylabel("Re lambda of the f_e mode (1/s), closed loop")
    axs[1].legend(fontsize=6, ncol=2)
    fig.tight_layout()
    save_png(fig, OUT / "scaling.png")
    dump("scaling", out)


def low():
    """The low-speed regenerating band (the nominal map's worst steady RMS with noise, and
    the R_s x1.1 failures at 45-60 rpm, -0.5 pu): closed-loop map and runs, before /
    shipped / with the motoring factor of the projection; and why that factor is not
    shipped: the 30 rpm no-load hold with R_s x0.9 of tests/test_ripple.py (6 s)."""
    p = load_params()
    out = {}
    variants = (("before", BEFORE), ("shipped", AFTER), ("motoring factor", MOTORING))
    for n, tl, rs in (
        (30.0, -0.5, 1.0),
        (60.0, -0.5, 1.0),
        (30.0, -0.5, 1.1),
        (60.0, -0.5, 1.1),
        (45.0, -0.5, 1.1),
    ):
        row = {}
        for tag, const in variants:
            try:
                cm = closed(p, n, tl * T_RATED, 0.05, {"R_s": rs}, const)
                _, re, _ = fe_mode(cm)
                row[tag] = {"max_re": re, "bias_rpm": cm.bias_rpm}
            except Exception as exc:  # noqa: BLE001 - no steady state: say so
                row[tag] = {"max_re": None, "note": str(exc)[:160]}
        (case,) = cases(
            speed_rpm=[n], load_pu=[tl], noise_std=[0.05], plant_R_s=[rs], plant_R_r=[1.0]
        )
        for tag, const in variants:
            _, _, _, status, st, _ = run_case(case, const)
            row[tag].update(status=status, mean=st.mean, rms=st.rms)
        out[f"{n:g} rpm {tl:g} pu R_s x{rs:g}"] = row
        print(
            f"{n:g} rpm {tl:g} pu R_s x{rs:g}:",
            " | ".join(
                f"{k}: max Re {'-' if v.get('max_re') is None else format(v['max_re'], '+.2f')}, "
                f"{v['status']} mean {v['mean']:+.2f} RMS {v['rms']:.2f}"
                for k, v in row.items()
            ),
        )
    # the 30 rpm no-load hold with R_s x0.9 of tests/test_ripple.py (reference ramped over
    # 0.3-0.8 s, 6 s; the map's 10 ms ramp folds it for every variant)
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
        r, _ = simulate_with(p, hold, const)
        e = (r.signals["w_m_hat"] - r.signals["w_m"]) * RPM
        st = window_stats(r.t, e, 5.5, 6.0)
        m = (r.t >= 0.8) & (r.t < 1.0)
        row[tag] = {
            "late_mean": st.mean,
            "late_rms": st.rms,
            "T_e_hat_0.8_1.0": float(r.signals["T_e_hat"][m].mean()),
        }
    out["30 rpm no load R_s x0.9, 6 s"] = row
    print(
        "30 rpm no load R_s x0.9, 5.5-6 s:",
        " | ".join(
            f"{k}: mean {v['late_mean']:+.2f} RMS {v['late_rms']:.2f}, T_e_hat(0.8-1 s) {v['T_e_hat_0.8_1.0']:+.2f} N m"
            for k, v in row.items()
        ),
    )
    dump("low", out)


def goal():
    """The issue's goal: R_r nominal, 1000/1200/1440 rpm, load -1..1 pu, sigma_i 0.05 A,
    R_s x0.9 and x1.1, the map's timeline and window, closed loop: no failure, steady RMS
    <= 1 rpm (1200 rpm is not a map speed: the same case text at that speed)."""
    cs = cases(
        speed_rpm=[1000.0, 1200.0, 1440.0], noise_std=[0.05], plant_R_s=[0.9, 1.1], plant_R_r=[1.0]
    )
    out = []
    for tag, const in (("before", BEFORE), ("after", AFTER)):
        for c in cs:
            _, _, _, status, st, _ = run_case(c, const)
            out.append(
                {"variant": tag, **dict(c.axes), "status": status, "mean": st.mean, "rms": st.rms}
            )
    for tag in ("before", "after"):
        rows = [r for r in out if r["variant"] == tag]
        ok = [r for r in rows if r["status"] == "ok"]
        worst = max(ok, key=lambda r: r["rms"]) if ok else None
        print(
            f"{tag}: failed {len(rows) - len(ok)} of {len(rows)}; worst steady RMS "
            f"{worst['rms']:.2f} rpm (mean {worst['mean']:+.2f}) at {worst['speed_rpm']:g} rpm, "
            f"{worst['load_pu']:+g} pu, R_s x{worst['plant_R_s']:g}"
            if worst
            else f"{tag}: all failed"
        )
    dump("goal", out)


def compare_maps(before: str, after: str):
    import pyarrow.parquet as pq

    def load(d):
        rows = pq.read_table(Path(d) / "table").to_pylist()
        key = ("speed_rpm", "load_pu", "noise_std", "plant_R_s", "plant_R_r")
        return {(r["observer"],) + tuple(r[k] for k in key): r for r in rows}

    b, a = load(before), load(after)
    obs = sorted({k[0] for k in a})
    res = {"failed": {}, "tripped": {}, "worst_nominal_noise_rms": {}}
    for o in obs:
        for tag, t in (("after", a), ("before", b)):
            rows = [r for k, r in t.items() if k[0] == o]
            if not rows:
                continue
            res["failed"].setdefault(o, {})[tag] = sum(r["status"] != "ok" for r in rows)
            res["tripped"].setdefault(o, {})[tag] = sum(r["status"] == "tripped" for r in rows)
            nom = [
                (r["e_rms"], k[1:])
                for k, r in t.items()
                if k[0] == o
                and k[3] == 0.05
                and k[4] == 1.0
                and k[5] == 1.0
                and r["status"] == "ok"
            ]
            res["worst_nominal_noise_rms"].setdefault(o, {})[tag] = max(nom) if nom else None
    fa = {k[1:] for k, r in a.items() if k[0] == "asmo" and r["status"] != "ok"}
    fe = {k[1:] for k, r in a.items() if k[0] == "ekf" and r["status"] != "ok"}
    fb = {k[1:] for k, r in b.items() if k[0] == "asmo" and r["status"] != "ok"}
    res["asmo_fixed"] = sorted(fb - fa)
    res["asmo_new"] = sorted(fa - fb)
    res["asmo_fails_ekf_holds"] = sorted(fa - fe)
    res["ekf_fails_asmo_holds"] = sorted(fe - fa)
    goal = [
        k[1:]
        for k, r in a.items()
        if k[0] == "asmo"
        and k[1] in (1000.0, 1440.0)
        and k[3] == 0.05
        and k[4] != 1.0
        and k[5] == 1.0
    ]
    res["goal_points_after"] = [
        (k, a[("asmo",) + k]["status"], a[("asmo",) + k]["e_mean"], a[("asmo",) + k]["e_rms"])
        for k in sorted(goal)
    ]
    dump("map", res)
    print(
        json.dumps({k: res[k] for k in ("failed", "tripped", "worst_nominal_noise_rms")}, indent=1)
    )
    print(
        "ASMO fixed",
        len(res["asmo_fixed"]),
        "new",
        len(res["asmo_new"]),
        "fails where the EKF holds",
        len(res["asmo_fails_ekf_holds"]),
    )


PARTS = {"reproduce": reproduce, "paths": paths, "scaling": scaling, "low": low, "goal": goal}

if __name__ == "__main__":
    args = sys.argv[1:]
    if "--map" in args:
        i = args.index("--map")
        compare_maps(args[i + 1], args[i + 2])
        del args[i : i + 3]
        if not args:
            sys.exit(0)
    for name in args or PARTS:
        print(f"== {name}")
        PARTS[name]()
