"""The ASMO's Lyapunov function along a scenario, from the known truth (design §3.3).

§3.3 writes V = ½|e_psi|² + Dw²/(2 lambda_w) + Deta²/(2 lambda_eta) for the ideal law (14).
The speed law of §3.4 is an observer of speed *and* load torque; its ideal error dynamics
(m = Dw/(s + gamma) exactly, so (R7) returns Re{(s + gamma) m} = Dw; the low-pass of m at
3 w_b neglected) are, with Dtau = (n_p/J)·(T_L - tau_L_hat) and dT = (n_p/J)·(T_e - T_e_hat),

    dDw/dt   = -(k1 + B/J)·Dw - Dtau + dT,      dDtau/dt = k2·Dw       (k1 = w_b, k2 = w_b²/3)

so V_w = ½Dw² + Dtau²/(2 k2) has dV_w/dt = -(k1 + B/J)Dw² + Dw·dT, and the flux error
(12), (s + gamma)·e_psi = j g psi_r·Dw, is a stable filter of Dw. Weighting the two as §3.3
does, the form used here is

    V = ½|e_psi|² + (Dw² + Dtau²/k2)/(2 lambda_w),   lambda_w = w_b·eta_nom/psi_r_nom²

(by Young's inequality dV/dt < 0 in that ideal model for lambda_w < 2 w_b Re{gamma}/
(|g|²|psi_r|²), and Re{gamma} >= eta; the verdict's dependence on that choice is shown by
repeating with lambda_w x1/4 and x4). e_psi = psi_r - psi_r_hat, Dw = n_p (w_m - w_m_hat)
(true minus estimate, electrical); the R_r term is dropped unless R_r is adapted (with
lambda_eta = 0 Deta is constant: 0 when the plant is nominal).

The run is the sensorless closed loop of ``imdrive simulate``; the observer states the
signals do not carry (tau_L_hat, w_b) come from replaying the ASMO over the run's measured
currents and the voltages it was given (the same bits: checked, max |w_m_hat difference|
reported). dV/dt is the centred difference of V after a 1 ms moving average.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ...core import metrics
from ...core._kernels import clarke
from ...core.observers import asmo as A
from ...core.params import Params
from ...core.scenario import Scenario

RPM = metrics.RPM  # rad/s -> rpm
SCALES = (1.0, 0.25, 4.0)
REL_GROW = 1.0  # 1/s: "V growing" = d ln V/dt above this


@dataclass
class LyapunovResult:
    scenario: str
    t: np.ndarray
    w_m: np.ndarray
    w_m_hat: np.ndarray
    w_m_ref: np.ndarray
    V_psi: np.ndarray  # ½|e_psi|²
    V_w: np.ndarray  # Dw²/(2 lambda_w)
    V_tau: np.ndarray  # Dtau²/(2 lambda_w k2)
    lambda_w: float
    w_b: float
    k2: float
    gate_t: float
    replay_diff: float  # max |w_m_hat(replay) - w_m_hat(run)|, rad/s
    error: str | None
    stats: dict = field(default_factory=dict)

    def V(self, scale: float = 1.0) -> np.ndarray:
        return self.V_psi + (self.V_w + self.V_tau) / scale


def _smooth(x: np.ndarray, n: int) -> np.ndarray:
    return np.convolve(x, np.ones(n) / n, mode="same")


def _intervals(
    t: np.ndarray, mask: np.ndarray, min_len: float = 0.0, gap: float = 5e-3
) -> list[tuple[float, float]]:
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return []
    out = []
    start = prev = idx[0]
    for k in idx[1:]:
        if t[k] - t[prev] > gap:
            out.append((float(t[start]), float(t[prev])))
            start = k
        prev = k
    out.append((float(t[start]), float(t[prev])))
    return [(a, b) for a, b in out if b - a >= min_len]


def phases(sc: Scenario) -> list[tuple[float, float, str]]:
    """The scenario cut at the breakpoints of its speed reference and load torque, each
    piece labelled by what happens in it."""
    ts = sorted({t for t, _ in sc.speed_ref} | {t for t, _ in sc.load_torque} | {0.0, sc.t_end})
    ts = [t for t in ts if 0.0 <= t <= sc.t_end]

    def val(bps, t):
        tt = [b[0] for b in bps]
        vv = [b[1] for b in bps]
        return float(np.interp(t, tt, vv))

    out = []
    for a, b in zip(ts[:-1], ts[1:]):
        if b - a < 1e-9:
            continue
        eps = 1e-9
        w0, w1 = val(sc.speed_ref, a + eps), val(sc.speed_ref, b - eps)
        T0, T1 = val(sc.load_torque, a + eps), val(sc.load_torque, b - eps)
        if abs(w1 - w0) > 1e-9:
            lab = f"speed {w0 * RPM:.0f} -> {w1 * RPM:.0f} rpm"
        else:
            lab = f"{w0 * RPM:.0f} rpm"
        lab += f", T_L {T0:+.2g}" + (f" -> {T1:+.2g}" if abs(T1 - T0) > 1e-9 else "") + " N m"
        out.append((a, b, lab))
    return out


def lyapunov_run(
    params: Params, sc: Scenario, progress: Callable[[int, int], None] | None = None
) -> LyapunovResult:
    """V(t) and its parts along the sensorless closed-loop run of ``sc`` (module docstring)."""
    from ...sim import simulate
    from ..run import observer_params

    p = observer_params(params, "asmo")
    m = p.motor
    r = simulate(p, sc, sensored=False, progress=progress)
    s = r.signals
    n = len(r.t)
    # replay the ASMO over what it was given: the measured currents, its voltage
    est = A.ASMO(p)
    vs = "v" if p.estimator.voltage_source == "applied" else "v_ref"
    ia, ib, ic = s["i_a"], s["i_b"], s["i_c"]
    va, vb, vc = s[vs + "_a"], s[vs + "_b"], s[vs + "_c"]
    tau = np.empty(n)
    wb = np.empty(n)
    what = np.empty(n)
    st = est.vectors().st
    for k in range(n):
        i_re, i_im = clarke(ia[k], ib[k], ic[k])
        e = est.correct(complex(i_re, i_im))
        v_re, v_im = clarke(va[k], vb[k], vc[k])
        est.predict(complex(v_re, v_im))
        what[k] = e.w_m
        tau[k] = st[A.ASMO_STATE.tau_L]
        wb[k] = st[A.ASMO_STATE.w_b]
    diff = float(np.nanmax(np.abs(what - s["w_m_hat"]))) if n else math.nan
    gate_k = next((k for k, g, _ in r.health if g), n)
    t = r.t
    sel = np.arange(n) >= gate_k
    w_b = float(np.median(wb[sel])) if sel.any() else float(wb[-1])
    k2 = w_b * w_b / 3.0
    lam = w_b * m.eta / p.psi_r_nom**2
    e_psi = (s["psi_r_a"] - s["psi_r_hat_a"]) + 1j * (s["psi_r_b"] - s["psi_r_hat_b"])
    dw = m.n_p * (s["w_m"] - s["w_m_hat"])
    dtau = m.n_p / m.J * (s["T_L"] - tau)
    res = LyapunovResult(
        scenario=sc.name,
        t=t,
        w_m=s["w_m"],
        w_m_hat=s["w_m_hat"],
        w_m_ref=s["w_m_ref"],
        V_psi=0.5 * np.abs(e_psi) ** 2,
        V_w=dw**2 / (2.0 * lam),
        V_tau=np.where(sel, dtau, 0.0) ** 2 / (2.0 * lam * k2),
        lambda_w=lam,
        w_b=w_b,
        k2=k2,
        gate_t=float(t[min(gate_k, n - 1)]) if n else math.nan,
        replay_diff=diff,
        error=r.error,
    )
    res.stats = _stats(res, sc, p.drive.T_s, gate_k)
    return res


def _stats(res: LyapunovResult, sc: Scenario, T_s: float, gate_k: int) -> dict:
    t = res.t
    n_avg = max(1, int(round(1e-3 / T_s)))
    sel = np.arange(len(t)) >= gate_k + n_avg
    out: dict = {
        "form": "V = 1/2 |e_psi|^2 + (Dw^2 + Dtau^2/k2)/(2 lambda_w)",
        "lambda_w": res.lambda_w,
        "w_b": res.w_b,
        "k2": res.k2,
        "gate_open_s": res.gate_t,
        "replay_max_diff_rad_s": res.replay_diff,
        "run_error": res.error,
        "per_scale": {},
    }
    for scale in SCALES:
        V = res.V(scale)
        Vs = _smooth(V, n_avg)
        dV = np.gradient(Vs, T_s)
        d = dV[sel]
        if not d.size:
            continue
        thr = 0.01 * float(np.abs(d).max())
        rel = dV / np.maximum(Vs, 1e-300)
        grow = sel & (rel > REL_GROW)
        rows = []
        for a, b, lab in phases(sc):
            mk = sel & (t >= a) & (t < b)
            if mk.any():
                k0, k1 = np.flatnonzero(mk)[[0, -1]]
                rows.append(
                    {
                        "phase": lab,
                        "t0": a,
                        "t1": b,
                        "frac_growing": float(np.mean(grow[mk])),
                        "V_start": float(V[k0]),
                        "V_max": float(V[mk].max()),
                        "V_end": float(V[k1]),
                    }
                )
        out["per_scale"][f"{scale:g}"] = {
            "frac_dV_pos": float(np.mean(d > 0.0)),
            "frac_dV_pos_significant": float(np.mean(d > thr)),
            "frac_growing": float(np.mean(grow[sel])),
            "intervals_dV_pos_significant": _intervals(t[sel], d > thr),
            "phases": rows,
        }
    return out


def plot(res: LyapunovResult, path: Path) -> Path:
    """Speed, error, V and its parts (log), dV/dt with the intervals where it is > 0."""
    from .plots import pyplot, save_png

    plt = pyplot()
    t = res.t
    T_s = float(t[1] - t[0]) if len(t) > 1 else 1e-4
    n_avg = max(1, int(round(1e-3 / T_s)))
    V = res.V()
    dV = np.gradient(_smooth(V, n_avg), T_s)
    gate = t >= res.gate_t + n_avg * T_s
    thr = 0.01 * (np.abs(dV[gate]).max() if gate.any() else 1.0)
    pos = gate & (dV > thr)
    fig, ax = plt.subplots(4, 1, sharex=True, figsize=(10, 8.5))
    ax[0].plot(t, res.w_m_ref * RPM, "k--", lw=0.8, label="reference")
    ax[0].plot(t, res.w_m * RPM, lw=1.0, label="true w_m")
    ax[0].plot(t, res.w_m_hat * RPM, lw=0.8, label="estimate")
    ax[0].set_ylabel("speed [rpm]")
    ax[1].plot(t, (res.w_m_hat - res.w_m) * RPM, lw=0.8, label="e = w_m_hat - w_m")
    ax[1].set_ylabel("e [rpm]")
    fl = 1e-14
    ax[2].semilogy(t, np.maximum(V, fl), lw=0.9, label="V")
    ax[2].semilogy(t, np.maximum(res.V_psi, fl), lw=0.6, alpha=0.8, label="½|e_ψ|²")
    ax[2].semilogy(t, np.maximum(res.V_w, fl), lw=0.6, alpha=0.8, label="Δω²/(2λ_ω)")
    ax[2].semilogy(t, np.maximum(res.V_tau, fl), lw=0.6, alpha=0.8, label="Δτ²/(2λ_ω k₂)")
    ax[2].set_ylabel("V")
    ax[3].plot(t, dV, lw=0.6, label="dV/dt")
    lim = 3.0 * np.percentile(np.abs(dV[gate]), 99.5) if gate.any() else 1.0
    ax[3].set_ylim(-lim, lim)
    ax[3].set_ylabel("dV/dt")
    ax[3].set_xlabel("time [s]")
    for a in ax:
        a.fill_between(t, 0, 1, where=pos, color="r", alpha=0.2, transform=a.get_xaxis_transform())
        a.axvline(res.gate_t, color="0.5", lw=0.6, ls=":")
        a.grid(alpha=0.3)
        a.legend(loc="best", fontsize=7)
    fig.suptitle(
        f"{res.scenario} sensorless: V = ½|e_ψ|² + (Δω² + Δτ²/k₂)/(2λ_ω), λ_ω = ω_b η/ψ_r,nom² = "
        f"{res.lambda_w:.3g}, ω_b = {res.w_b:.0f} rad/s; red: dV/dt > 1 % of its max",
        fontsize=9,
    )
    fig.tight_layout()
    return save_png(fig, path)
