"""Accuracy report of the ASMO over S1-S6 (design note §5.3 table, goals G1-G7 of §5.4).

``imdrive report [--out DIR]`` runs every scenario sensored and sensorless, prints the
table and writes ``report.md``, ``report.json`` and one PNG per scenario into DIR. On
demand, not in CI (about two minutes here).

Metrics (§5.4): e = w_m_hat - w_m in rpm; "mean" is the signed mean over a steady window,
"max" the largest |e|; a load-step dip is the largest drop of the true speed below the
reference after the step, the recovery the time until it stays within ±2 % of rated speed.
A run "diverged" when it stopped on an error or |e| exceeded 300 rpm.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from .core.params import Params, load_params
from .core.scenario import load_scenario
from .sim import SimResult, simulate
from .summary import run_metrics

RPM = 30.0 / math.pi
SCENARIOS = ("S1", "S2", "S3", "S4", "S5a", "S5b", "S5c", "S5d", "S5e", "S5f", "S5g", "S6")
DIVERGED_RPM = 300.0


def _err(r: SimResult) -> np.ndarray:
    return (r["w_m_hat"] - r["w_m"]) * RPM


def diverged(r: SimResult) -> bool:
    e = _err(r)
    return (
        r.error is not None or not np.all(np.isfinite(e)) or float(np.abs(e).max()) > DIVERGED_RPM
    )


def scenario_row(name: str, sensored: SimResult, sensorless: SimResult) -> dict:
    """Numbers of one scenario: per window and per load step, both runs."""
    out = {
        "scenario": name,
        "description": sensorless.scenario.description,
        "diverged": {"sensored": diverged(sensored), "sensorless": diverged(sensorless)},
        "windows": {},
        "load_steps": {},
    }
    ms, ml = run_metrics(sensored), run_metrics(sensorless)
    for w in sensorless.scenario.windows:
        out["windows"][w.name] = {
            "sensorless_mean": ml["windows"][w.name]["estimate_mean_rpm"],
            "sensorless_max": ml["windows"][w.name]["estimate_max_rpm"],
            "sensored_mean": ms["windows"][w.name]["estimate_mean_rpm"],
            "sensored_max": ms["windows"][w.name]["estimate_max_rpm"],
            "tracking_mean": ml["windows"][w.name]["tracking_mean_rpm"],
        }
    for step, d in ml["load_steps"].items():
        ref = ms["load_steps"][step]
        out["load_steps"][step] = {
            "dip": d["dip_rpm"],
            "recovery": d["recovery_s"],
            "dip_sensored": ref["dip_rpm"],
            "recovery_sensored": ref["recovery_s"],
            "dip_ratio": d["dip_rpm"] / ref["dip_rpm"] if ref["dip_rpm"] else math.nan,
        }
    rr = sensorless["R_r_hat"]
    R_r_true = sensorless.params.motor.R_r * _plant_scale(sensorless, "R_r")
    out["R_r_hat_err_pct"] = float((rr[-1] - R_r_true) / R_r_true * 100.0)
    out["max_abs_e"] = float(np.nanmax(np.abs(_err(sensorless)))) if sensorless.n else math.nan
    return out


def _plant_scale(r: SimResult, param: str) -> float:
    s = r.scenario.plant_scale_samples(param, r.params.drive.T_s)
    return 1.0 if s is None else float(s[min(r.n, len(s)) - 1])


def plot_scenario(name: str, sensored: SimResult, sensorless: SimResult, png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(3, 1, sharex=True, figsize=(10, 8))
    r = sensorless
    ax[0].plot(r.t, r["w_m_ref"] * RPM, "k--", lw=1, label="reference")
    ax[0].plot(r.t, r["w_m"] * RPM, lw=1.2, label="true w_m (sensorless drive)")
    ax[0].plot(r.t, r["w_m_hat"] * RPM, lw=1, label="ASMO w_m_hat")
    ax[0].plot(
        sensored.t, sensored["w_m"] * RPM, lw=0.8, alpha=0.6, label="true w_m (sensored drive)"
    )
    ax[0].set_ylabel("speed (rpm)")
    ax[1].plot(r.t, _err(r), lw=1, label="e sensorless")
    ax[1].plot(sensored.t, _err(sensored), lw=0.8, alpha=0.7, label="e sensored (ASMO beside)")
    for w in r.scenario.windows:
        ax[1].axvspan(w.t0, w.t1, color="g", alpha=0.08)
    lim = np.nanpercentile(np.abs(_err(r)), 99.5) if r.n else 1.0
    ax[1].set_ylim(-1.3 * max(lim, 1.0), 1.3 * max(lim, 1.0))
    ax[1].set_ylabel("e = w_m_hat - w_m (rpm)")
    ax[2].plot(r.t, r["T_e"], lw=1, label="T_e")
    ax[2].plot(r.t, r["T_e_hat"], lw=0.8, label="T_e_hat")
    ax[2].plot(r.t, r["T_L"], "k--", lw=1, label="T_L")
    ax[2].set_ylabel("torque (N m)")
    ax[2].set_xlabel("time (s)")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(fontsize=8, loc="best")
    fig.suptitle(f"{name}: {r.scenario.description}", fontsize=9)
    fig.tight_layout()
    fig.savefig(png, dpi=100)
    plt.close(fig)


def goals(rows: dict[str, dict], params: Params, extra: dict) -> list[dict]:
    """G1-G7 of §5.4, each with the measured number and met / not met."""
    g = []
    grid = extra.get("g1_grid")
    if grid:
        worst = max(grid, key=lambda p: abs(p["mean"]) if p["stable"] else math.inf)
        ok = all(p["stable"] and abs(p["mean"]) <= 7.0 for p in grid)
        g.append(
            {
                "goal": "G1",
                "rule": "steady abs(mean e) <= 7 rpm, 150-1440 rpm, loads -rated..rated",
                "measured": f"worst {worst['mean']:+.2f} rpm at {worst['speed_rpm']:g} rpm, "
                f"{worst['load_Nm']:+g} N m ({len(grid)} points)",
                "met": ok,
            }
        )
    s5g = rows.get("S5g")
    if s5g:
        w = [v for k, v in s5g["windows"].items() if "loaded" in k]
        m = w[-1]["sensorless_mean"] if w else math.nan
        ok = not s5g["diverged"]["sensorless"] and abs(m) <= 5.0
        g.append(
            {
                "goal": "G2",
                "rule": "30 rpm rated load, sigma_i = 0.05 A: abs(mean e) <= 5 rpm, no loss of control",
                "measured": "diverged" if s5g["diverged"]["sensorless"] else f"mean {m:+.2f} rpm",
                "met": ok,
            }
        )
    s4 = rows.get("S4")
    if s4 and s4["load_steps"]:
        ls = next(iter(s4["load_steps"].values()))
        w = [v for k, v in s4["windows"].items() if "loaded" in k]
        m = w[-1]["sensorless_mean"] if w else math.nan
        ok = (
            ls["dip_ratio"] <= 1.2
            and ls["recovery"] <= 0.5
            and abs(m) <= 5.0
            and not s4["diverged"]["sensorless"]
        )
        g.append(
            {
                "goal": "G3",
                "rule": "S4 dip <= 1.2 x sensored, recovery <= 0.5 s, abs(mean e) <= 5 rpm",
                "measured": f"dip {ls['dip']:.0f}/{ls['dip_sensored']:.0f} rpm = {ls['dip_ratio']:.2f}x, "
                f"recovery {ls['recovery']:.3f} s, mean {m:+.2f} rpm",
                "met": ok,
            }
        )
    s2 = rows.get("S2")
    if s2:
        g.append(
            {
                "goal": "G4",
                "rule": "S2 max abs(e) <= 20 rpm",
                "measured": f"max {s2['max_abs_e']:.1f} rpm",
                "met": s2["max_abs_e"] <= 20.0,
            }
        )
    g5 = extra.get("g5")
    if g5:

        def t_of(p):
            t = p.get("t_threshold", math.nan)
            return t if math.isfinite(t) else math.inf

        worst = max(g5, key=t_of)
        ok = all(t_of(p) <= 0.05 for p in g5)
        g.append(
            {
                "goal": "G5",
                "rule": "±30 rpm initial error removed (abs(e) <= 3 rpm) in <= 50 ms "
                "at f_e >= 5 Hz",
                "measured": f"worst {t_of(worst) * 1e3:.1f} ms at {worst['speed_rpm']:g} rpm, "
                f"{worst['load_Nm']:+g} N m ({worst['error_rpm']:+g} rpm)",
                "met": ok,
            }
        )
    parts, ok6 = [], True
    for sid, scale in (("S5a", 1.5), ("S5b", 0.5)):
        r = rows.get(sid)
        if not r:
            continue
        w = r["windows"]
        bias = next((v["sensorless_mean"] for k, v in w.items() if "bias" in k), math.nan)
        # the model's slip is R_r_nom/R_r times the true one, so w_hat = w_e - w_sl_model
        # overestimates the speed when the plant's R_r is higher: e = +(dRr/Rr)·w_sl
        pred = (scale - 1.0) * extra["rated_slip_rpm"]
        ok_b = abs(bias - pred) <= 0.2 * abs(pred)
        ident = extra.get("g6_identification", {}).get(sid)
        adapted = ident["adapted_mean"] if ident else math.nan
        ok_a = abs(adapted) <= 10.0 and not (ident or {}).get("diverged", True)
        ok6 &= ok_b and ok_a
        parts.append(
            f"{sid}: bias {bias:+.1f} (pred {pred:+.1f}) rpm; with "
            f"config/rr_identification.yaml {adapted:+.1f} rpm after 5 s, R_r_hat "
            f"{_fmt((ident or {}).get('R_r_ratio', math.nan), '.2f')} x nominal"
        )
    if parts:
        g.append(
            {
                "goal": "G6",
                "rule": "bias = (dRr/Rr) w_sl within 20 % (adaptation off); "
                "abs(e) <= 10 rpm 5 s after the load with adaptation + flux ripple",
                "measured": "; ".join(parts),
                "met": ok6,
            }
        )
    parts, ok7 = [], True
    for sid in ("S5e", "S5f"):
        r = rows.get(sid)
        if r:
            dv = r["diverged"]["sensorless"]
            ok7 &= not dv
            parts.append(
                f"{sid}: " + ("diverged" if dv else f"max abs(e) {r['max_abs_e']:.1f} rpm")
            )
    if parts:
        g.append(
            {
                "goal": "G7",
                "rule": "stable with R_s ±10 % at 30 rpm",
                "measured": "; ".join(parts),
                "met": ok7,
            }
        )
    return g


def _fmt(x: float, f: str = "+.2f") -> str:
    return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, f)


def to_markdown(rows: dict[str, dict], goal_rows: list[dict], params_note: str, wall: float) -> str:
    lines = [
        "# ASMO accuracy report",
        "",
        f"Generated by `imdrive report` ({params_note}); {wall:.0f} s wall. "
        "e = w_m_hat − w_m (rpm); mean is signed, max is |e|; dips in rpm of the true speed "
        "below the reference; recovery to ±2 % of rated speed.",
        "",
        "## Goals (design note §5.4)",
        "",
        "| goal | rule | measured | status |",
        "|---|---|---|---|",
    ]
    for g in goal_rows:
        lines.append(
            f"| {g['goal']} | {g['rule']} | {g['measured']} | "
            f"{'met' if g['met'] else '**not met**'} |"
        )
    lines += [
        "",
        "## Per scenario (§5.3)",
        "",
        "| scenario | window | sensorless mean | max | sensored mean | max |",
        "|---|---|---|---|---|---|",
    ]
    for name, r in rows.items():
        tag = " (diverged)" if r["diverged"]["sensorless"] else ""
        for wname, w in r["windows"].items():
            lines.append(
                f"| {name}{tag} | {wname} | {_fmt(w['sensorless_mean'])} | "
                f"{_fmt(w['sensorless_max'], '.2f')} | {_fmt(w['sensored_mean'])} | "
                f"{_fmt(w['sensored_max'], '.2f')} |"
            )
    lines += [
        "",
        "| scenario | load step | dip sensorless | dip sensored | ratio | recovery sensorless | recovery sensored |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, r in rows.items():
        for step, d in r["load_steps"].items():
            lines.append(
                f"| {name} | {step} | {_fmt(d['dip'], '.1f')} | {_fmt(d['dip_sensored'], '.1f')} | "
                f"{_fmt(d['dip_ratio'], '.2f')} | {_fmt(d['recovery'], '.3f')} s | "
                f"{_fmt(d['recovery_sensored'], '.3f')} s |"
            )
    lines += ["", "| scenario | max abs e (rpm) | R_r_hat error at end (%) |", "|---|---|---|"]
    for name, r in rows.items():
        lines.append(
            f"| {name} | {_fmt(r['max_abs_e'], '.1f')} | {_fmt(r['R_r_hat_err_pct'], '+.1f')} |"
        )
    lines += ["", "## Plots", ""]
    for name in rows:
        lines.append(f"![{name}]({name}.png)")
    return "\n".join(lines) + "\n"


def run_report(
    out_dir: Path, param_sources=(), scenarios=SCENARIOS, log=print, with_goal_runs: bool = True
) -> dict:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    params = load_params(*param_sources)
    t0 = time.perf_counter()
    rows: dict[str, dict] = {}
    for j, sid in enumerate(scenarios):
        sc = load_scenario(sid, n_rated_rpm=params.motor.n_rated, T_rated=params.motor.T_rated)
        log(f"[{j + 1}/{len(scenarios)}] {sid}: sensored and sensorless ({sc.t_end:g} s each)")
        a = simulate(params, sc, sensored=True)
        b = simulate(params, sc, sensored=False)
        rows[sid] = scenario_row(sid, a, b)
        plot_scenario(sid, a, b, out_dir / f"{sid}.png")
    m = params.motor
    extra = {"rated_slip_rpm": _rated_slip_rpm(params)}
    if with_goal_runs:
        from . import experiments

        log("G1 grid (sensorless steady points) ...")
        extra["g1_grid"] = experiments.g1_grid(params, sensored=False)
        log("G6 R_r identification runs (config/rr_identification.yaml) ...")
        extra["g6_identification"] = g6_identification(param_sources)
        log("G5 initial speed errors ...")
        extra["g5"] = [
            experiments.initial_speed_error(params, s, l, e)
            for s in (300.0, 1000.0)
            for l in (0.0, m.T_rated)
            for e in (30.0, -30.0)
        ]
    goal_rows = goals(rows, params, extra)
    wall = time.perf_counter() - t0
    note = (
        "defaults of config/seed_motor.yaml"
        if not param_sources
        else "params " + ", ".join(map(str, param_sources))
    )
    md = to_markdown(rows, goal_rows, note, wall)
    (out_dir / "report.md").write_text(md)
    (out_dir / "report.json").write_text(
        json.dumps({"scenarios": rows, "goals": goal_rows, "extra": extra}, indent=1, default=float)
    )
    return {"rows": rows, "goals": goal_rows, "markdown": md, "extra": extra}


def g6_identification(param_sources=()) -> dict:
    """S5a / S5b sensorless with the identification overlay: error and R_r_hat/R_r at the end."""
    from .core.scenario import default_config_dir

    p = load_params(*param_sources, default_config_dir() / "rr_identification.yaml")
    out = {}
    for sid in ("S5a", "S5b"):
        sc = load_scenario(sid, n_rated_rpm=p.motor.n_rated, T_rated=p.motor.T_rated)
        r = simulate(p, sc, sensored=False)
        win = [w for w in sc.windows if "adapted" in w.name][-1]
        m = (r.t >= win.t0) & (r.t <= win.t1)
        true_rr = p.motor.R_r * _plant_scale(r, "R_r")
        out[sid] = {
            "adapted_mean": float(np.mean(_err(r)[m])) if m.any() else math.nan,
            "R_r_ratio": float(r["R_r_hat"][-1] / true_rr),
            "diverged": diverged(r),
        }
    return out


def _rated_slip_rpm(params: Params) -> float:
    """Mechanical rated slip from the steady state at rated torque and nominal flux:
    w_sl = T_e·R_r/((3/2)·n_p·psi_r²) (electrical), divided by n_p."""
    m = params.motor
    psi_r = params.psi_r_nom
    w_sl = m.T_rated * m.R_r / (1.5 * m.n_p * psi_r**2)
    return w_sl / m.n_p * RPM
