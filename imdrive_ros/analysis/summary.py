"""Metrics, text summary and PNG plot of a simulated run (``imdrive simulate``, report).

The speed-error metrics are those of :mod:`imdrive_ros.core.metrics` (design note §5.4):
per steady window the signed mean, RMS and max of e = w_m_hat - w_m, the whole-run max
from ``metrics.SETTLE_S``, divergence, loss of control and the objective J.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from ..core import metrics
from ..core.metrics import RPM, SpeedErrorMetrics
from ..core.observers.base import is_lost_track
from ..results import SimResult
from .plotting import annotate_windows, envelope


def speed_error(r: SimResult) -> SpeedErrorMetrics:
    """§5.4 metrics of e (rpm) of the run over the scenario's windows; a run that stopped
    early (``r.error``) counts as diverged at its last sample."""
    e = (r["w_m_hat"] - r["w_m"]) * RPM
    m = metrics.speed_error_metrics(r.t, e, [(w.name, w.t0, w.t1) for w in r.scenario.windows])
    if r.error is not None and not m.diverged:
        t_stop = float(r.t[-1]) if r.n else 0.0
        m = SpeedErrorMetrics(m.windows, m.run_max_abs, m.settle_s, t_stop, metrics.J_DIVERGED)
    return m


def loss_of_control(r: SimResult) -> float | None:
    """Start (s) of the first loss of control (§5.4, closed loop), None if none."""
    return metrics.loss_of_control_time(r.t, r["w_m"], r["w_m_ref"], r.params.motor.w_m_rated)


def recoveries(r: SimResult) -> list[float]:
    """Times (s) the estimator reported a loss of track (design §3.7 (R10)): each one a
    recovery event, a WARN."""
    return [float(r.t[k]) for k, _, h in r.health if is_lost_track(h) and k < r.n]


def run_metrics(r: SimResult) -> dict:
    """Per steady window and per load step, in rpm / N·m / %; ``run``: the §5.4 run metrics."""
    t = r.t
    w, w_ref = r["w_m"], r["w_m_ref"]
    psi_err = (r["psi_s_abs"] - r["psi_s_ref"]) / r.params.controller.psi_s_nom * 100.0
    se = speed_error(r)
    out: dict[str, dict[str, Any]] = {"windows": {}, "load_steps": {}}
    for win in r.scenario.windows:
        tr = metrics.window_stats(t, (w - w_ref) * RPM, win.t0, win.t1)
        es = se.windows[win.name]
        ps = metrics.window_stats(t, psi_err, win.t0, win.t1)
        m = metrics.window_mask(t, win.t0, win.t1)
        out["windows"][win.name] = {
            "speed_rpm": float(np.mean(w[m]) * RPM) if m.any() else math.nan,
            "T_e": float(np.mean(r["T_e"][m])) if m.any() else math.nan,
            "tracking_mean_rpm": tr.mean,
            "tracking_max_rpm": tr.max_abs,
            "estimate_mean_rpm": es.mean,
            "estimate_rms_rpm": es.rms,
            "estimate_max_rpm": es.max_abs,
            "psi_s_err_max_pct": ps.max_abs,
        }
    band = 0.02 * r.params.motor.w_m_rated
    T_L = r["T_L"]
    for ts in sorted(r.scenario.load_steps):
        # analyse until the load (or the speed reference) changes again
        k0 = int(np.searchsorted(t, ts))
        if k0 >= len(t):  # the run stopped before the step (a trip, a divergence)
            continue
        later = np.flatnonzero((T_L[k0:] != T_L[k0]) | (w_ref[k0:] != w_ref[k0]))
        t_next = float(t[k0 + later[0]]) if later.size else None
        ls = metrics.load_step_response(t, w, w_ref, ts, band, t_next)
        out["load_steps"][f"{ts:g}s"] = {"dip_rpm": ls["dip"] * RPM, "recovery_s": ls["recovery"]}
    out["run"] = {
        "estimate_run_max_rpm": se.run_max_abs,
        "settle_s": se.settle_s,
        "diverged_at_s": se.diverged_at,
        "loss_of_control_at_s": loss_of_control(r),
        "J": se.J,
    }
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
        f"{'est mean':>10}{'est RMS':>9}{'est max':>9}{'|psi_s| err':>13}"
    )
    lines.append(
        f"  {'':<24}{'rpm':>9}{'N m':>8}{'rpm':>12}{'rpm':>11}{'rpm':>10}{'rpm':>9}{'rpm':>9}"
        f"{'max %':>13}"
    )
    for name, w in m["windows"].items():
        lines.append(
            f"  {name:<24}{w['speed_rpm']:9.1f}{w['T_e']:8.2f}"
            f"{w['tracking_mean_rpm']:12.2f}{w['tracking_max_rpm']:11.2f}"
            f"{w['estimate_mean_rpm']:10.2f}{w['estimate_rms_rpm']:9.2f}"
            f"{w['estimate_max_rpm']:9.2f}{w['psi_s_err_max_pct']:13.2f}"
        )
    for name, s in m["load_steps"].items():
        lines.append(
            f"  load step at {name}: dip {s['dip_rpm']:.1f} rpm, recovery to ±2 % "
            f"in {s['recovery_s']:.3f} s"
        )
    run = m["run"]
    state = []
    if run["diverged_at_s"] is not None:
        state.append(f"DIVERGED at {run['diverged_at_s']:.3f} s")
    if run["loss_of_control_at_s"] is not None:
        state.append(f"LOSS OF CONTROL from {run['loss_of_control_at_s']:.3f} s")
    lost = recoveries(r)
    if lost:
        state.append(
            f"RECOVERED {len(lost)}x (estimator lost track at "
            + ", ".join(f"{t:.4f}" for t in lost[:5])
            + (" ..." if len(lost) > 5 else "")
            + " s)"
        )
    lines.append(
        f"  estimate: run max |e| {run['estimate_run_max_rpm']:.2f} rpm (from "
        f"{run['settle_s']:g} s), J {run['J']:.2f} rpm" + ("; " + ", ".join(state) if state else "")
    )
    if bag:
        total = sum((counts or {}).values())
        lines.append(f"  bag: {bag} ({total} messages on {len(counts or {})} topics)")
    return "\n".join(lines)


def plot_run(r: SimResult, png_path: str | os.PathLike[str]) -> None:
    """Speed, speed error (steady mean / RMS per window), torque, flux and dq currents."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = r.t
    se = speed_error(r)
    fig, ax = plt.subplots(5, 1, sharex=True, figsize=(10, 12))

    def line(a, y, *fmt, **kw):  # every peak kept, a few thousand points drawn
        a.plot(*envelope(t, y), *fmt, **kw)

    line(ax[0], r["w_m_ref"] * RPM, "k--", lw=1, label="reference")
    line(ax[0], r["w_m"] * RPM, lw=1.2, label="true w_m")
    line(ax[0], r["w_m_hat"] * RPM, lw=1, label=f"estimate ({r.params.estimator.type})")
    ax[0].set_ylabel("speed (rpm)")
    line(
        ax[1],
        (r["w_m_hat"] - r["w_m"]) * RPM,
        lw=0.8,
        label=f"e = w_m_hat - w_m (run max {se.run_max_abs:.2f} rpm from {se.settle_s:g} s)",
    )
    annotate_windows(ax[1], r.scenario.windows, se.windows)
    fin = np.abs(((r["w_m_hat"] - r["w_m"]) * RPM)[t >= se.settle_s])
    fin = fin[np.isfinite(fin)]
    if fin.size:  # zoom on the steady errors, not the divergences
        lim = 1.3 * max(float(np.percentile(fin, 99.5)), 1.0)
        ax[1].set_ylim(-lim, lim)
    ax[1].set_ylabel("e (rpm)")
    line(ax[2], r["T_e"], lw=1, label="T_e")
    line(ax[2], r["T_ref"], lw=1, alpha=0.7, label="T_e reference")
    line(ax[2], r["T_L"], "k--", lw=1, label="load T_L")
    ax[2].set_ylabel("torque (N m)")
    line(ax[3], r["psi_s_abs"], lw=1, label="|psi_s_hat|")
    line(ax[3], r["psi_s_ref"], "k--", lw=1, label="psi_s reference")
    line(ax[3], np.hypot(r["psi_r_a"], r["psi_r_b"]), lw=1, label="true |psi_r|")
    ax[3].set_ylabel("flux (Wb)")
    line(ax[4], r["i_d"], lw=1, label="i_d (psi_s frame)")
    line(ax[4], r["i_q"], lw=1, label="i_q")
    line(ax[4], np.hypot(r["i_d"], r["i_q"]), lw=0.8, alpha=0.6, label="|i_s|")
    ax[4].axhline(r.params.controller.I_max, color="r", ls=":", lw=1, label="I_max")
    ax[4].set_ylabel("current (A)")
    ax[4].set_xlabel("time (s)")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(loc="best", fontsize=8)
    mode = "sensored" if r.sensored else "sensorless"
    fig.suptitle(f"{r.scenario.name} ({mode}): {r.scenario.description}", fontsize=10)
    # a fixed layout and a fast PNG level: tight_layout measured 0.5 s (it lays out every
    # tick label twice) and the default zlib level 0.3 s of the ~1.3 s this figure took
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.05, top=0.95, hspace=0.12)
    fig.savefig(png_path, dpi=100, pil_kwargs={"compress_level": 1})
    plt.close(fig)
