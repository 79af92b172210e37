"""Every goal of issue 9 / the ripple brief, the shipped law against the fix as ported into
``asmo.py``, on the seed motor and the 2.2 kW motor (docs/asmo_ripple.md §5).

"shipped" is the speed law of the release before the port, which the product no longer
has: the prototype's bit-identical copy (``asmo_proto``, law 0, with its own constants
``SHIPPED_LAW``). "fix" is the product's ASMO (``imdrive_ros.core.observers.asmo``); every
open-loop recording is also replayed through the prototype's law 1, the reference of the
port, and the table says whether the two are bit-identical.

    .venv/bin/python docs/evidence/ripple/goals.py [--motor seed|2p2|both]   (~3 min per motor)

Open loop (harness.record + replay): the operating points of harness.operating_points and
the shipped scenarios S1-S6, S5a-g, each recorded sensored (controller on its own current
model) and replayed through the shipped law, the fix, the Luenberger observer and the EKF.
Closed loop (sensorless, the estimator in the loop): S1-S6, S5a-g; G1 (25 steady points,
150-1440 rpm x -1..1 p.u., timeline of imdrive_ros.analysis.experiments.steady_point), G3 (S4 dip
against the sensored run with the same estimator, recovery), G4 (S2 max), G5 (+-30 rpm
initial error at 300/1000 rpm, 0 and rated load, imdrive_ros.analysis.experiments), G7 (S5e/S5f),
G2 (S5g loaded window). On the 2.2 kW motor the scenarios and points are the same per unit
(speeds x n_rated/1440, torques x T_rated/7.2).

Every figure: signed mean / RMS of e = w_m_hat - w_m (rpm) per window, and the run max
after the gate opens. Writes goals_<motor>.json and goals.md beside this file.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time

import asmo_proto as P
import harness as H
import numpy as np

from imdrive_ros.analysis import experiments as X
from imdrive_ros.core.scenario import PlantEvent

RPM = H.RPM


def makers():
    return {
        "shipped": P.factory(law=0),
        "fix": H.shipped("asmo"),
    }


# ----------------------------------------------------------------------------- open loop
def open_loop(p, log):
    ops = H.operating_points(p)
    scs = H.shipped_scenarios(p)
    mk = {**makers(), "luenberger": H.shipped("luenberger"), "ekf": H.shipped("ekf")}
    out = {}
    for tag, sc in {**ops, **scs}.items():
        rec = H.record(p, sc)
        out[tag] = {n: H.open_loop(m, rec) for n, m in mk.items()}
        port = H.replay(mk["fix"](p), rec)["w_m_hat"]
        proto = H.replay(P.ProtoASMO(p, law=1), rec)["w_m_hat"]
        out[tag]["fix"]["equals_prototype"] = port.tobytes() == proto.tobytes()
        log(
            f"  open loop {tag}: "
            + "  ".join(f"{n} {H.fmt(v, _win(v)[0] or '')}" for n, v in out[tag].items())
        )
    return out


def _win(m, prefer=("steady", "loaded", "regen", "adapted", "bias")):
    for key in prefer:
        for name, w in m["windows"].items():
            if key in name:
                return name, w
    name = next(iter(m["windows"]), None)
    return name, m["windows"].get(name)


# ----------------------------------------------------------------------------- closed loop
def g1(p, make):
    ks = p.motor.n_rated / 1440.0
    pts = []
    for n in (150, 300, 600, 1000, 1440):
        for lpu in (-1.0, -0.5, 0.0, 0.5, 1.0):
            n_rpm, T = n * ks, lpu * p.motor.T_rated
            sc, tl = X._steady_scenario(p, n_rpm, T)
            r = H.closed_loop(make, p, sc)
            t = r.t
            m = (t >= tl["t0"]) & (t <= tl["t1"])
            e = (r["w_m_hat"] - r["w_m"]) * RPM
            tr = (r["w_m"] - r["w_m_ref"]) * RPM
            band = 0.02 * p.motor.n_rated
            ok = r.error is None and m.any() and np.isfinite(e[m]).all()
            pts.append(
                {
                    "speed_rpm": n_rpm,
                    "load_Nm": T,
                    "mean": float(e[m].mean()) if ok else math.nan,
                    "rms": float(np.sqrt(np.mean(e[m] ** 2))) if ok else math.nan,
                    "stable": bool(
                        ok and np.abs(e[m]).max() <= band and np.abs(tr[m]).max() <= band
                    ),
                }
            )
    return pts


def g5(p, make):
    ks = p.motor.n_rated / 1440.0
    out = []
    with H.use_estimator(make):
        for n in (300.0, 1000.0):
            for T in (0.0, p.motor.T_rated):
                for err in (30.0, -30.0):
                    out.append(X.initial_speed_error(p, n * ks, T, err))
    return out


def dip(r, t_step):
    """Largest drop of the true speed below the reference after t_step (rpm) and the
    recovery to within +-2 % of rated speed (s), as imdrive_ros.core.metrics."""
    from imdrive_ros.core.metrics import load_step_response

    ls = load_step_response(r.t, r["w_m"], r["w_m_ref"], t_step, 0.02 * r.params.motor.w_m_rated)
    return ls["dip"] * RPM, ls["recovery"]


def closed_loop(p, name, make, log):
    scs = H.shipped_scenarios(p)
    out = {"scenarios": {}}
    for sid, sc in scs.items():
        r = H.closed_loop(make, p, sc)
        m = H.closed_loop_metrics(r)
        if sc.load_steps:
            rs = H.closed_loop(make, p, sc, sensored=True)
            d, rec = dip(r, sc.load_steps[0])
            ds, recs = dip(rs, sc.load_steps[0])
            m["dip"] = {
                "sensorless": d,
                "sensored": ds,
                "ratio": d / ds if ds else math.nan,
                "recovery": rec,
                "recovery_sensored": recs,
            }
        out["scenarios"][sid] = m
        log(
            f"  closed loop {name} {sid}: {H.fmt(m, _win(m)[0] or '')} max {m['run_max']:.1f}"
            + (" DIVERGED" if m["diverged"] else "")
        )
    out["g1"] = g1(p, make)
    out["g5"] = g5(p, make)
    return out


# ----------------------------------------------------------------------------- R_s
def rs_block(p, log):
    """R_s +-10 % at low speed: (a) frozen-speed fixed points of the linearised observers
    (bias of w_hat and the largest Re of its poles) at 30 rpm no load / rated and 150 rpm
    no load; (b) closed loop, 30 rpm held 6 s at *no* load (the fold S5f escapes by its
    load step at 1.5 s), shipped, fix, the fix without the R_s projection and the fix with
    the on-line R_s estimate (lambda_Rs = 50); (c) S5e/S5f with the last two, S5g (noise)
    and S6 (f_e ~ 0) with the R_s estimate."""
    import linear as L

    from imdrive_ros.core.params import load_params

    ks = p.motor.n_rated / 1440.0
    T_r = p.motor.T_rated
    w_b = P.fix_rules(p)["wb"]
    laws = {
        "shipped": {},
        f"fix (w_b {w_b:.0f})": {"law": 1, "adapt": False},
        "fix (w_b 1250)": {"law": 1, "adapt": False, "w_b": 1250.0},
    }
    fp = []
    for rs in (0.9, 1.1):
        pl = load_params(p.flat(), {"motor.R_s": p.motor.R_s * rs})
        for n, T in ((30.0, 0.05), (30.0, T_r), (150.0, 0.05)):
            op = L.operating_point(pl, n * ks, T)
            row = {"R_s": rs, "n_rpm": n * ks, "T_L": T}
            for name, opt in laws.items():
                M = L.Map(p, op, **opt)
                Xf = M.fixed_point(iters=60)
                lam = np.log(np.linalg.eigvals(M.linearise()[0]).astype(complex)) / p.drive.T_s
                wr = Xf[[f for f, _ in M.fields].index("wr")]
                row[name] = {
                    "bias_rpm": (wr - op["w_r"]) / p.motor.n_p * RPM,
                    "max_re": float(np.max(lam.real)),
                    "converged": M.resid < 1e-6,
                }
            fp.append(row)
            log(
                f"  fixed point R_s x{rs} {n * ks:.0f} rpm {T:.2f} N m: "
                + "  ".join(
                    f"{k} {v['bias_rpm']:+.2f} rpm (max Re {v['max_re']:+.2f}"
                    f"{'' if v['converged'] else ', no fixed point'})"
                    for k, v in row.items()
                    if isinstance(v, dict)
                )
            )
    mk = {
        **makers(),
        "fix without projection": P.factory(law=1, proj=False),
        "fix + R_s estimate (lambda_Rs 50)": with_overlay({"estimator.lambda_Rs": 50.0}),
    }
    cl = {}
    for rs in (0.9, 1.1):
        sc = H.scenario(
            p,
            f"noload_rs{rs}",
            6.0,
            [(0.0, 0.0), (0.3, 0.0), (0.8, 30.0 * ks)],
            [(0.0, 0.0)],
            [("early", 1.0, 1.5), ("late", 5.5, 6.0)],
        )
        sc = dataclasses.replace(
            sc,
            plant_events=(PlantEvent(0.0, "R_s", rs, 0.0),),
        )
        for name, m in mk.items():
            r = H.closed_loop(m, p, sc)
            cl[f"noload 6 s R_s x{rs}: {name}"] = H.closed_loop_metrics(r)
    scs = H.shipped_scenarios(p, ("S5e", "S5f", "S5g", "S6"))
    for sid, sc in scs.items():
        for name in ("fix without projection", "fix + R_s estimate (lambda_Rs 50)"):
            if name == "fix without projection" and sid in ("S5g", "S6"):
                continue
            r = H.closed_loop(mk[name], p, sc)
            cl[f"{sid}: {name}"] = H.closed_loop_metrics(r)
    for k, m in cl.items():
        log(
            f"  {k}: "
            + "; ".join(f"{w} {v['mean']:+.2f}/{v['rms']:.2f}" for w, v in m["windows"].items())
            + f" (max {m['run_max']:.1f}{', DIVERGED' if m['diverged'] else ''})"
        )
    return {"fixed_points": fp, "closed_loop": cl}


def with_overlay(over: dict):
    """Factory of the product's ASMO with parameter overrides (the drive keeps its own)."""
    from imdrive_ros.core.observers.asmo import ASMO
    from imdrive_ros.core.params import load_params

    def make(p):
        return ASMO(load_params(p.flat(), over))

    return make


# ----------------------------------------------------------------------------- table
def goal_rows(motor, ol, cl):
    rows = []

    def f(x, fmt="+.2f"):
        return (
            "—" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, fmt)
        )

    def mr(m, win="steady"):
        w = m["windows"].get(win) if m else None
        if m is None or w is None or m.get("diverged") and not math.isfinite(w["mean"]):
            return "diverged"
        return f"{f(w['mean'])} / {f(w['rms'], '.2f')}" + (" (div.)" if m.get("diverged") else "")

    # open loop goals
    rows.append(
        (
            "OL 30 rpm rated load, sigma 0.05 A: |mean| <= 1, RMS <= 1",
            {n: mr(ol["30rpm_load_noise"][n]) for n in ol["30rpm_load_noise"]},
        )
    )
    for tag, label in (
        ("0rpm_load", "0 rpm loaded"),
        ("30rpm_load", "30 rpm loaded"),
        ("30rpm_regen", "30 rpm regenerating"),
        ("300rpm_load", "300 rpm loaded"),
        ("300rpm_regen", "300 rpm regenerating"),
    ):
        rows.append((f"OL noise-free {label}: RMS <= 0.1", {n: mr(ol[tag][n]) for n in ol[tag]}))
    rows.append(
        (
            "OL 30 rpm rated-load step: run max <= 4 rpm",
            {n: f(ol["30rpm_load"][n]["run_max"], ".2f") for n in ol["30rpm_load"]},
        )
    )
    # closed loop goals
    g = {}
    for n, c in cl.items():
        s = c["scenarios"]
        grid = c["g1"]
        worst = max(grid, key=lambda q: abs(q["mean"]) if q["stable"] else math.inf)
        nst = sum(not q["stable"] for q in grid)
        g.setdefault("G1 worst |mean| <= 7 rpm (25 points), RMS there", {})[n] = (
            f"{f(worst['mean'])} / {f(worst['rms'], '.2f')} at {worst['speed_rpm']:.0f} rpm "
            f"{worst['load_Nm']:+.1f} N m" + (f"; {nst} unstable" if nst else "")
        )
        g.setdefault("G2 S5g loaded: |mean| <= 1, RMS <= 1", {})[n] = mr(s["S5g"], "loaded_30rpm")
        d = s["S4"].get("dip", {})
        g.setdefault("G3 S4 dip <= 1.2x sensored, recovery <= 0.5 s; loaded mean/RMS", {})[n] = (
            f"{f(d.get('ratio'), '.2f')}x, {f(d.get('recovery'), '.3f')} s; {mr(s['S4'], 'loaded_0rpm')}"
        )
        g.setdefault("G4 S2 max <= 20 rpm", {})[n] = f(s["S2"]["run_max"], ".1f")
        t5 = [q.get("t_threshold", math.nan) for q in c["g5"]]
        t5 = [t if math.isfinite(t) else math.inf for t in t5]
        g.setdefault("G5 worst time to |e| <= 3 rpm (ms), 8 cases", {})[n] = f(max(t5) * 1e3, ".1f")
        g.setdefault("G7 S5e / S5f stable: loaded mean/RMS, run max", {})[n] = (
            f"{mr(s['S5e'], 'loaded_30rpm')}, max {f(s['S5e']['run_max'], '.0f')}; "
            f"{mr(s['S5f'], 'loaded_30rpm')}, max {f(s['S5f']['run_max'], '.0f')}"
        )
        g.setdefault("S6 regenerating at f_e ~ 0 (reported)", {})[n] = mr(s["S6"], "regen_60rpm")
        g.setdefault("S3 loaded mean/RMS, run max", {})[n] = (
            f"{mr(s['S3'], 'loaded_30rpm')}, max {f(s['S3']['run_max'], '.1f')}"
        )
        g.setdefault("S1 loaded mean/RMS, run max", {})[n] = (
            f"{mr(s['S1'], 'loaded_1440rpm')}, max {f(s['S1']['run_max'], '.1f')}"
        )
    rows += [(k, v) for k, v in g.items()]
    return rows


def markdown(results):
    lines = []
    for motor, (ol, cl, wall, rs) in results.items():
        lines += [
            f"## {motor} ({wall:.0f} s)",
            "",
            "| goal | shipped ASMO | fix | Luenberger | EKF |",
            "|---|---|---|---|---|",
        ]
        for label, vals in goal_rows(motor, ol, cl):
            lines.append(
                f"| {label} | {vals.get('shipped', '')} | {vals.get('fix', '')} | "
                f"{vals.get('luenberger', '')} | {vals.get('ekf', '')} |"
            )
        lines += [
            "",
            "Per scenario, open loop (mean / RMS in the judged window; run max):",
            "",
            "| scenario | window | shipped | fix | Luenberger | EKF |",
            "|---|---|---|---|---|---|",
        ]
        for sid, per in ol.items():
            name, _ = _win(per["fix"])
            cells = []
            for n in ("shipped", "fix", "luenberger", "ekf"):
                m = per[n]
                w = m["windows"].get(name)
                cells.append(
                    "diverged"
                    if w is None or not math.isfinite(w["mean"])
                    else f"{w['mean']:+.2f} / {w['rms']:.2f} ({m['run_max']:.1f})"
                )
            lines.append(f"| {sid} | {name} | " + " | ".join(cells) + " |")
        lines += [
            "",
            "Per scenario, closed loop sensorless (mean / RMS per window; run max):",
            "",
            "| scenario | shipped | fix |",
            "|---|---|---|",
        ]
        for sid in cl["shipped"]["scenarios"]:
            cells = []
            for n in ("shipped", "fix"):
                m = cl[n]["scenarios"][sid]
                ws = "; ".join(
                    f"{k} {v['mean']:+.2f}/{v['rms']:.2f}" if math.isfinite(v["mean"]) else f"{k} —"
                    for k, v in m["windows"].items()
                )
                cells.append(
                    ws + f" (max {m['run_max']:.1f}{', DIVERGED' if m['diverged'] else ''})"
                )
            lines.append(f"| {sid} | " + " | ".join(cells) + " |")
        lines += [
            "",
            "R_s +-10 % at low speed: frozen-speed fixed points (bias rpm, max Re 1/s):",
            "",
            "| R_s | point | "
            + " | ".join(
                k for k in rs["fixed_points"][0] if isinstance(rs["fixed_points"][0][k], dict)
            )
            + " |",
            "|---|---|" + "---|" * sum(isinstance(v, dict) for v in rs["fixed_points"][0].values()),
        ]
        for row in rs["fixed_points"]:
            cells = [
                f"{v['bias_rpm']:+.2f} ({v['max_re']:+.2f}{'' if v['converged'] else ', no fixed point'})"
                for v in row.values()
                if isinstance(v, dict)
            ]
            lines.append(
                f"| x{row['R_s']} | {row['n_rpm']:.0f} rpm, {row['T_L']:.2f} N m | "
                + " | ".join(cells)
                + " |"
            )
        lines += ["", "| closed loop (R_s) | windows mean/RMS (max) |", "|---|---|"]
        for k, m in rs["closed_loop"].items():
            ws = "; ".join(
                f"{w} {v['mean']:+.2f}/{v['rms']:.2f}" if math.isfinite(v["mean"]) else f"{w} —"
                for w, v in m["windows"].items()
            )
            lines.append(
                f"| {k} | {ws} (max {m['run_max']:.1f}{', DIVERGED' if m['diverged'] else ''}) |"
            )
        lines.append("")
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--motor", default="both", choices=("seed", "2p2", "both"))
    a = ap.parse_args()
    motors = {"seed": H.SEED_MOTOR, "2p2": H.MOTOR_2P2}
    sel = motors if a.motor == "both" else {a.motor: motors[a.motor]}
    results = {}
    t_all = time.perf_counter()
    for motor, src in sel.items():
        t0 = time.perf_counter()
        p = H.params(*src)
        print(f"== {motor} motor", flush=True)
        ol = open_loop(p, lambda s: print(s, flush=True))
        cl = {n: closed_loop(p, n, m, lambda s: print(s, flush=True)) for n, m in makers().items()}
        rs = rs_block(p, lambda s: print(s, flush=True))
        wall = time.perf_counter() - t0
        results[motor] = (ol, cl, wall, rs)
        H.write_json(
            f"goals_{motor}.json",
            {
                "open_loop": ol,
                "closed_loop": cl,
                "R_s": rs,
                "wall_s": wall,
                "fix_rules": P.fix_rules(p),
            },
        )
        print(f"   {motor}: {wall:.0f} s", flush=True)
    md = markdown(results)
    if a.motor == "both":
        (H.OUT / "goals.md").write_text(
            "# Goal table of the ripple study (generated by goals.py)\n\n" + md
        )
    print(md)
    print(f"wall {time.perf_counter() - t_all:.0f} s")


if __name__ == "__main__":
    main()
