"""Text summary and PNG plot of a simulated run."""

from __future__ import annotations

import math

import numpy as np

from .core import metrics
from .sim import SimResult

RPM = metrics.RPM


def run_metrics(r: SimResult) -> dict:
    """Per steady window and per load step, in rpm / N·m / %."""
    t = r.t
    w, w_ref, w_hat = r["w_m"], r["w_m_ref"], r["w_m_hat"]
    psi_err = (r["psi_s_abs"] - r["psi_s_ref"]) / r.params.controller.psi_s_nom * 100.0
    out = {"windows": {}, "load_steps": {}}
    for win in r.scenario.windows:
        tr = metrics.window_stats(t, (w - w_ref) * RPM, win.t0, win.t1)
        es = metrics.window_stats(t, (w_hat - w) * RPM, win.t0, win.t1)
        ps = metrics.window_stats(t, psi_err, win.t0, win.t1)
        m = metrics.window_mask(t, win.t0, win.t1)
        out["windows"][win.name] = {
            "speed_rpm": float(np.mean(w[m]) * RPM) if m.any() else math.nan,
            "T_e": float(np.mean(r["T_e"][m])) if m.any() else math.nan,
            "tracking_mean_rpm": tr["mean"],
            "tracking_max_rpm": tr["max_abs"],
            "estimate_mean_rpm": es["mean"],
            "estimate_max_rpm": es["max_abs"],
            "psi_s_err_max_pct": ps["max_abs"],
        }
    band = 0.02 * r.params.motor.w_m_rated
    T_L = r["T_L"]
    for ts in sorted(r.scenario.load_steps):
        # analyse until the load (or the speed reference) changes again
        k0 = int(np.searchsorted(t, ts))
        later = np.flatnonzero((T_L[k0:] != T_L[k0]) | (w_ref[k0:] != w_ref[k0]))
        t_next = float(t[k0 + later[0]]) if later.size else None
        ls = metrics.load_step_response(t, w, w_ref, ts, band, t_next)
        out["load_steps"][f"{ts:g}s"] = {"dip_rpm": ls["dip"] * RPM, "recovery_s": ls["recovery"]}
    return out


def format_summary(r: SimResult, bag: str | None = None, counts: dict | None = None) -> str:
    m = run_metrics(r)
    mode = "sensored" if r.sensored else "sensorless"
    lines = [
        f"scenario {r.scenario.name} ({mode}, estimator {r.params.estimator.type}): "
        f"{r.n} samples, {r.t[-1]:.3f} s simulated in {r.wall_s:.2f} s wall "
        f"({r.t[-1] / max(r.wall_s, 1e-9):.1f}x real time, "
        f"{r.wall_s / max(r.n, 1) * 1e6:.2f} us/sample)"
    ]
    if r.error:
        lines.append(f"RUN STOPPED EARLY: {r.error}")
    lines.append(
        f"  {'window':<24}{'speed':>9}{'T_e':>8}{'track mean':>12}{'track max':>11}"
        f"{'est mean':>10}{'est max':>9}{'|psi_s| err':>13}"
    )
    lines.append(
        f"  {'':<24}{'rpm':>9}{'N m':>8}{'rpm':>12}{'rpm':>11}{'rpm':>10}{'rpm':>9}{'max %':>13}"
    )
    for name, w in m["windows"].items():
        lines.append(
            f"  {name:<24}{w['speed_rpm']:9.1f}{w['T_e']:8.2f}"
            f"{w['tracking_mean_rpm']:12.2f}{w['tracking_max_rpm']:11.2f}"
            f"{w['estimate_mean_rpm']:10.2f}{w['estimate_max_rpm']:9.2f}"
            f"{w['psi_s_err_max_pct']:13.2f}"
        )
    for name, s in m["load_steps"].items():
        lines.append(
            f"  load step at {name}: dip {s['dip_rpm']:.1f} rpm, recovery to ±2 % "
            f"in {s['recovery_s']:.3f} s"
        )
    if bag:
        total = sum((counts or {}).values())
        lines.append(f"  bag: {bag} ({total} messages on {len(counts or {})} topics)")
    return "\n".join(lines)


def plot_run(r: SimResult, png_path) -> None:
    """Speed, torque, flux and dq currents over time, one PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = r.t
    fig, ax = plt.subplots(4, 1, sharex=True, figsize=(10, 10))
    ax[0].plot(t, r["w_m_ref"] * RPM, "k--", lw=1, label="reference")
    ax[0].plot(t, r["w_m"] * RPM, lw=1.2, label="true w_m")
    ax[0].plot(t, r["w_m_hat"] * RPM, lw=1, label=f"estimate ({r.params.estimator.type})")
    ax[0].set_ylabel("speed (rpm)")
    ax[1].plot(t, r["T_e"], lw=1, label="T_e")
    ax[1].plot(t, r["T_ref"], lw=1, alpha=0.7, label="T_e reference")
    ax[1].plot(t, r["T_L"], "k--", lw=1, label="load T_L")
    ax[1].set_ylabel("torque (N m)")
    ax[2].plot(t, r["psi_s_abs"], lw=1, label="|psi_s_hat|")
    ax[2].plot(t, r["psi_s_ref"], "k--", lw=1, label="psi_s reference")
    ax[2].plot(t, np.hypot(r["psi_r_a"], r["psi_r_b"]), lw=1, label="true |psi_r|")
    ax[2].set_ylabel("flux (Wb)")
    ax[3].plot(t, r["i_d"], lw=1, label="i_d (psi_s frame)")
    ax[3].plot(t, r["i_q"], lw=1, label="i_q")
    ax[3].plot(t, np.hypot(r["i_d"], r["i_q"]), lw=0.8, alpha=0.6, label="|i_s|")
    ax[3].axhline(r.params.controller.I_max, color="r", ls=":", lw=1, label="I_max")
    ax[3].set_ylabel("current (A)")
    ax[3].set_xlabel("time (s)")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(loc="best", fontsize=8)
    mode = "sensored" if r.sensored else "sensorless"
    fig.suptitle(f"{r.scenario.name} ({mode}): {r.scenario.description}", fontsize=10)
    fig.tight_layout()
    fig.savefig(png_path, dpi=110)
    plt.close(fig)
