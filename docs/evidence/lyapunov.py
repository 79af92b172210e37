"""Lyapunov view of the ASMO along S1 and S2 (docs/asmo_adaptation.md, item 3).

On-demand evidence, not a test. In simulation the truth is known, so the candidate of
design note §3.3 can be evaluated along a closed-loop (sensorless) run:

    V(t) = ½|e_ψ|² + Δω²/(2 λ_ω)          (Δη = 0: R_r is not adapted, the term is dropped)

with e_ψ = ψ_r − ψ̂_r (Wb), Δω = ω_r − ω̂_r = n_p (w_m − w_m_hat) (electrical rad/s).

λ_ω consistent with the implemented law: in the sliding regime z ≈ −j c ω_e e_ψ / g (§3.3),
so for |ω̂_e| ≥ ω_n the integral path of §3.4 is

    dx/dt ⊃ K_iω ε_ω = K_iω c / (|g|² |ψ̂_r|²) · Re{ē_ψ g j ψ̂_r}

i.e. law (14) with λ_ω = K_iω c / (|g|² |ψ̂_r|²). The script uses the constant value at the
nominal flux and g = 1 (its limit at speed; |g|² = 1.0-1.1 above 600 rpm), and repeats the
count with λ_ω ×1/4 and ×4 to show how much the verdict depends on that choice.

dV/dt is the centred difference of V after a 1 ms moving average (V itself is smooth; the
average only removes the 10 kHz quantisation of the difference). Reported: the fraction of
time with dV/dt > 0 after the gate opens, the same counting only |dV/dt| above 1 % of its
run maximum ("significant"), the positive and negative parts of ∫dV/dt, and the intervals
where dV/dt > 0 is significant. Run: ``.venv/bin/python docs/evidence/lyapunov.py``
(about 2 s of simulation). Writes docs/evidence/lyapunov_S1.png and lyapunov_S2.png.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from imdrive_ros.core.params import load_params  # noqa: E402
from imdrive_ros.core.scenario import load_scenario  # noqa: E402
from imdrive_ros.sim import simulate  # noqa: E402

OUT = Path(__file__).resolve().parent
RPM = 30.0 / math.pi


def lambda_w(params) -> float:
    m, e = params.motor, params.asmo
    c = m.L_m / (m.sigma_L_s * m.L_r)
    K_iw = e.lambda0_ratio * m.eta * e.alpha_w / c
    return K_iw * c / params.psi_r_nom**2


def smooth(x: np.ndarray, n: int) -> np.ndarray:
    k = np.ones(n) / n
    return np.convolve(x, k, mode="same")


def intervals(t: np.ndarray, mask: np.ndarray, min_len: float = 2e-3) -> list[tuple[float, float]]:
    """Contiguous stretches of ``mask`` (merged across gaps < 5 ms), longer than min_len."""
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return []
    out = []
    start = prev = idx[0]
    for k in idx[1:]:
        if t[k] - t[prev] > 5e-3:
            out.append((t[start], t[prev]))
            start = k
        prev = k
    out.append((t[start], t[prev]))
    return [(a, b) for a, b in out if b - a >= min_len]


def analyse(name: str, params) -> dict:
    m = params.motor
    sc = load_scenario(name, n_rated_rpm=m.n_rated, T_rated=m.T_rated)
    r = simulate(params, sc, sensored=False)
    t = r.t
    e_psi = (r["psi_r_a"] - r["psi_r_hat_a"]) + 1j * (r["psi_r_b"] - r["psi_r_hat_b"])
    dw = m.n_p * (r["w_m"] - r["w_m_hat"])
    gate_k = next((k for k, g, _ in r.health if g), len(t))
    lam = lambda_w(params)
    dt = params.drive.T_s
    n_avg = max(1, int(round(1e-3 / dt)))
    res = {"name": name, "lambda_w": lam, "t": t, "r": r, "gate_t": t[min(gate_k, len(t) - 1)]}
    for scale in (1.0, 0.25, 4.0):
        V = 0.5 * np.abs(e_psi) ** 2 + dw**2 / (2.0 * lam * scale)
        dV = np.gradient(smooth(V, n_avg), dt)
        sel = np.arange(len(t)) >= gate_k + n_avg
        d = dV[sel]
        thr = 0.01 * np.abs(d).max()
        rel = dV / np.maximum(smooth(V, n_avg), 1e-300)  # d ln V / dt, 1/s
        grow = sel & (rel > REL_GROW)
        res[scale] = {
            "V": V,
            "dV": dV,
            "rel": rel,
            "sel": sel,
            "grow": grow,
            "frac_pos": float(np.mean(d > 0.0)),
            "frac_pos_sig": float(np.mean(d > thr)),
            "frac_grow": float(np.mean(grow[sel])),
            "thr": thr,
            "pos_intervals": intervals(t[sel], d > thr),
            "phases": phase_table(t, V, grow, sel, name),
        }
    return res


REL_GROW = 1.0  # 1/s: "V growing" = d ln V/dt above this (scale-free, unlike a level threshold)


def phases_of(name: str) -> list[tuple[float, float, str]]:
    if name == "S1":
        return [
            (0.26, 0.3, "gate open, standstill"),
            (0.3, 0.8, "acceleration 0->1440 rpm"),
            (0.8, 1.5, "1440 rpm, no load"),
            (1.5, 2.5, "load step on / loaded"),
            (2.5, 3.01, "load removed"),
        ]
    return [
        (0.26, 0.3, "gate open, standstill"),
        (0.3, 0.8, "acceleration 0->1000 rpm"),
        (0.8, 1.0, "1000 rpm, no load"),
        (1.0, 1.5, "50 % load step / loaded"),
        (1.5, 2.5, "reversal 1000->-1000 rpm"),
        (2.5, 3.51, "after the reversal"),
    ]


def phase_table(t, V, grow, sel, name) -> list[dict]:
    rows = []
    for a, b, lab in phases_of(name):
        m = sel & (t >= a) & (t < b)
        if not m.any():
            continue
        k0, k1 = np.flatnonzero(m)[[0, -1]]
        rows.append(
            {
                "phase": lab,
                "t0": a,
                "t1": b,
                "frac_grow": float(np.mean(grow[m])),
                "V_start": float(V[k0]),
                "V_max": float(V[m].max()),
                "V_end": float(V[k1]),
            }
        )
    return rows


def where(t0: float, t1: float, name: str) -> str:
    """Label of the operating phase of an interval (scenario timelines of §5.2)."""
    tm = 0.5 * (t0 + t1)
    for a, b, lab in phases_of(name):
        if a <= tm < b:
            return lab
    return "start-up"


def plot(res: dict) -> Path:
    t, r = res["t"], res["r"]
    d = res[1.0]
    fig, ax = plt.subplots(4, 1, sharex=True, figsize=(11, 10))
    ax[0].plot(t, r["w_m_ref"] * RPM, "k--", lw=0.8, label="reference")
    ax[0].plot(t, r["w_m"] * RPM, lw=1.0, label="true w_m")
    ax[0].plot(t, r["w_m_hat"] * RPM, lw=0.8, label="estimate")
    ax[0].set_ylabel("speed (rpm)")
    ax[1].plot(t, (r["w_m_hat"] - r["w_m"]) * RPM, lw=0.8, label="e = w_m_hat - w_m")
    ax[1].set_ylabel("e (rpm)")
    ax[2].semilogy(t, np.maximum(d["V"], 1e-12), lw=0.8, label="V")
    ax[2].semilogy(
        t,
        np.maximum(
            0.5
            * np.abs((r["psi_r_a"] - r["psi_r_hat_a"]) + 1j * (r["psi_r_b"] - r["psi_r_hat_b"]))
            ** 2,
            1e-12,
        ),
        lw=0.6,
        alpha=0.7,
        label="½|e_ψ|²",
    )
    ax[2].set_ylabel("V")
    ax[3].plot(t, d["dV"], lw=0.6, label="dV/dt")
    pos = d["sel"] & (d["dV"] > d["thr"])
    ax[3].fill_between(
        t,
        0,
        1,
        where=pos,
        color="r",
        alpha=0.3,
        transform=ax[3].get_xaxis_transform(),
        label="dV/dt > 1 % of its max",
    )
    for a in ax[:3]:
        a.fill_between(
            t, 0, 1, where=d["grow"], color="orange", alpha=0.15, transform=a.get_xaxis_transform()
        )
        a.fill_between(t, 0, 1, where=pos, color="r", alpha=0.2, transform=a.get_xaxis_transform())
    ax[2].plot([], [], color="orange", alpha=0.4, lw=6, label=f"d ln V/dt > {REL_GROW:g}/s")
    lim = 3.0 * np.percentile(np.abs(d["dV"][d["sel"]]), 99.5)
    ax[3].set_ylim(-lim, lim)
    ax[3].set_ylabel("dV/dt")
    ax[3].set_xlabel("time (s)")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(loc="best", fontsize=8)
    fig.suptitle(
        f"{res['name']} sensorless: V = ½|e_ψ|² + Δω²/(2λ_ω), "
        f"λ_ω = {res['lambda_w']:.3g}; orange: V growing (d ln V/dt > {REL_GROW:g}/s), "
        "red: dV/dt > 1 % of its max",
        fontsize=10,
    )
    fig.tight_layout()
    path = OUT / f"lyapunov_{res['name']}.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def main() -> None:
    params = load_params()
    print(
        "| run | λ_ω scale | dV/dt > 0 (all samples) | dV/dt > 1 % of max | "
        f"d ln V/dt > {REL_GROW:g}/s |"
    )
    print("|---|---|---|---|---|")
    results = []
    for name in ("S1", "S2"):
        res = analyse(name, params)
        results.append(res)
        for scale in (1.0, 0.25, 4.0):
            d = res[scale]
            print(
                f"| {name} | {scale:g} | {d['frac_pos']:.1%} | {d['frac_pos_sig']:.1%} | "
                f"{d['frac_grow']:.1%} |"
            )
        print(f"  -> {plot(res).relative_to(OUT.parent.parent)}")
    print(
        f"\nper phase (λ_ω scale 1): share of the phase with d ln V/dt > {REL_GROW:g}/s, V at "
        "start / max / end"
    )
    print("| run | phase | V growing | V start | V max | V end |")
    print("|---|---|---|---|---|---|")
    for res in results:
        for row in res[1.0]["phases"]:
            print(
                f"| {res['name']} | {row['phase']} ({row['t0']:g}-{row['t1']:g} s) | "
                f"{row['frac_grow']:.0%} | {row['V_start']:.2g} | {row['V_max']:.2g} | "
                f"{row['V_end']:.2g} |"
            )
    for res in results:
        print(
            f"\n{res['name']}: λ_ω = {res['lambda_w']:.4g}, gate open at {res['gate_t']:.3f} s; "
            "intervals with dV/dt > 1 % of its max (λ_ω scale 1):"
        )
        for a, b in res[1.0]["pos_intervals"]:
            print(f"    {a:.4f}-{b:.4f} s  ({where(a, b, res['name'])})")


if __name__ == "__main__":
    main()
