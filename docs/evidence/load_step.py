"""Load-step transient of the ASMO's mechanical feed-forward (docs/asmo_adaptation.md, item 1).

**First round (the ASMO's speed law before issue 9): runs only at commit 72e30cb**
(``git worktree add /tmp/r1 72e30cb``, then run it there); it reads state fields and
parameters the current ASMO no longer has. Kept, not ported, as the record of
docs/asmo_adaptation.md item 1; the current code's evidence is listed in docs/evidence/README.md.

On-demand evidence, not a test. Design note §3.4: an unmeasured load step ΔT_L enters the
speed law's mechanical model as a torque imbalance, so ω̂ takes a transient of about
ΔT_L/(Ĵ·α_ω) that decays with the load-torque estimate τ̂_L (k_τ = 5: ≈ 6.5 1/s).

Compared here (sensorless closed loop unless stated; e = w_m_hat - w_m in rpm):

- ``baseline``: the defaults (k_τ = 5 everywhere);
- ``k_tau sched``: k_τ,eff = k_τ + (k_tau_hi - k_τ)·f(|ω̂_e|), k_tau_hi = 80, f a smoothstep
  from 0 at w_tau_lo = 2π·5 rad/s (= ω_n, where the projection gain is full) to 1 at
  w_tau_hi = 2π·10 rad/s; below ω_n the gain stays 5 (bound ≈ 41 there, §3.4);
- ``recommended``: the same plus a proportional load-torque term k_taup·f·ε_ω (k_taup = 1)
  in the feed-forward, i.e. τ̂_L,total = τ̂_L − k_taup·f·ε_ω.

Measured per case: max |e| in the 0.3 s after the load step, RMS of e over 1 s after it, the
dip and the recovery (±2 % of rated) against two sensored runs: A with the same estimator
settings (the controller still orients on the ASMO flux, so A moves with the settings) and
B with the controller's own current-model flux on the measured speed (ASMO out of the loop), S2 (reversal) max |e|, S6 (regeneration at 60 rpm) max |e|, S1 with 0.05 A current
noise (loaded-window mean and std of e), the G5 initial-error removal time (3 rpm
threshold) at 150/300/1440 rpm with rated load, and the worst mean error of the G1 grid
(150-1440 rpm x -1..1 p.u.). Also the linearised loop (§3.4) for the same gains.
Run: ``.venv/bin/python docs/evidence/load_step.py`` (about 1-2 min). Writes
docs/evidence/load_step_S1.png, load_step_low.png.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from imdrive_ros.analysis.experiments import g1_grid, initial_speed_error  # noqa: E402
from imdrive_ros.analysis.summary import run_metrics  # noqa: E402
from imdrive_ros.core.params import load_params  # noqa: E402
from imdrive_ros.core.scenario import load_scenario, parse_scenario  # noqa: E402
from imdrive_ros.sim import simulate  # noqa: E402

OUT = Path(__file__).resolve().parent
RPM = 30.0 / math.pi
W5, W10 = 2 * math.pi * 5.0, 2 * math.pi * 10.0
CONFIGS = {
    "baseline": {},
    "k_tau sched": {
        "estimator.k_tau_hi": 80.0,
        "estimator.w_tau_lo": W5,
        "estimator.w_tau_hi": W10,
    },
    "recommended": {
        "estimator.k_tau_hi": 80.0,
        "estimator.k_taup": 1.0,
        "estimator.w_tau_lo": W5,
        "estimator.w_tau_hi": W10,
    },
}


def scenarios(m) -> dict:
    kw = {"n_rated_rpm": m.n_rated, "T_rated": m.T_rated}
    sc = {n: load_scenario(n, **kw) for n in ("S1", "S2", "S3", "S4", "S6")}
    s1 = (Path(__file__).resolve().parents[2] / "config" / "scenarios" / "S1.yaml").read_text()
    sc["S1@300"] = parse_scenario(
        s1.replace("1440.0]", "300.0]")
        .replace("name: S1", "name: S1at300")
        .replace("1440rpm", "300rpm"),
        **kw,
        source="<S1 at 300 rpm>",
    )
    sc["S1+noise"] = parse_scenario(
        s1.replace("noise_std: 0.0", "noise_std: 0.05").replace("name: S1", "name: S1noise"),
        **kw,
        source="<S1 noise>",
    )
    return sc


def step_metrics(r, r_sens=None) -> dict:
    t = r.t
    e = (r["w_m_hat"] - r["w_m"]) * RPM
    out = {"error": r.error}
    if r.scenario.load_steps:
        ts = sorted(r.scenario.load_steps)[0]
        w3 = (t >= ts) & (t < ts + 0.3)
        w10 = (t >= ts) & (t < ts + 1.0)
        ls = run_metrics(r)["load_steps"][f"{ts:g}s"]
        out.update(
            max03=float(np.abs(e[w3]).max()),
            rms1=float(np.sqrt(np.mean(e[w10] ** 2))),
            dip=ls["dip_rpm"],
            rec=ls["recovery_s"],
        )
        if r_sens is not None:
            lss = run_metrics(r_sens)["load_steps"][f"{ts:g}s"]
            out.update(
                dip_s=lss["dip_rpm"], rec_s=lss["recovery_s"], ratio=ls["dip_rpm"] / lss["dip_rpm"]
            )
    out["max_run"] = float(np.abs(e[t >= 0.3]).max())
    return out


def linear_model(k_tau: float, k_taup: float, params) -> dict:
    """Disturbance response of the linearised loop of §3.4 (|ω̂_e| ≥ ω_n, (13) scheduling).

    ε ≈ c/(s+λ₀)·Δω; dΔω/dt = −(p/J)(T_L − τ̂_L,tot) − (K_pω dε/dt + K_iω ε);
    dτ̂_L/dt = −k_τ ε; τ̂_L,tot = τ̂_L − k_taup ε. Characteristic polynomial
    s³ + (λ₀+α_ω)s² + (λ₀α_ω + p c k_taup/J)s + p c k_τ/J.
    """
    m, e = params.motor, params.asmo
    c = m.L_m / (m.sigma_L_s * m.L_r)
    lam0 = e.lambda0_ratio * m.eta
    Kp = e.alpha_w / c
    Ki = lam0 * Kp
    p, J, TL, dt = m.n_p, m.J, m.T_rated, 1e-5
    D = eps = th = 0.0
    out = np.empty(int(1.0 / dt))
    for k in range(out.size):
        ed = -lam0 * eps + c * D
        Dd = -(p / J) * (TL - (th - k_taup * eps)) - (Kp * ed + Ki * eps)
        D += dt * Dd
        eps += dt * ed
        th += dt * (-k_tau * eps)
        out[k] = D / p * RPM
    poly = [1.0, lam0 + e.alpha_w, lam0 * e.alpha_w + p * c * k_taup / J, p * c * k_tau / J]
    return {
        "peak": float(np.abs(out).max()),
        "rms1": float(np.sqrt(np.mean(out**2))),
        "roots": np.roots(poly),
    }


def main() -> None:
    base = load_params()
    sc = scenarios(base.motor)
    res: dict[str, dict] = {}
    runs: dict[tuple[str, str], object] = {}
    # independent sensored reference: measured speed and the controller's own current-model
    # flux (the ASMO is not in the loop), the same for every estimator setting
    p_int = load_params({"controller.flux_source": "internal"})
    ref = {
        n: run_metrics(simulate(p_int, sc[n], sensored=True))["load_steps"]
        for n in ("S1", "S3", "S4", "S1@300")
    }
    for cname, ov in CONFIGS.items():
        p = load_params(ov)
        res[cname] = {}
        for n in ("S1", "S3", "S4", "S1@300"):
            rl = simulate(p, sc[n], sensored=False)
            rs = simulate(p, sc[n], sensored=True)
            runs[(cname, n)] = rl
            res[cname][n] = step_metrics(rl, rs)
        for n in ("S2", "S6", "S1+noise"):
            r = simulate(p, sc[n], sensored=False)
            runs[(cname, n)] = r
            res[cname][n] = step_metrics(r)
        r = runs[(cname, "S1+noise")]
        e = (r["w_m_hat"] - r["w_m"]) * RPM
        w = (r.t >= 2.1) & (r.t <= 2.5)
        res[cname]["noise"] = (float(e[w].mean()), float(e[w].std()))
        res[cname]["G5"] = {
            n: initial_speed_error(p, n, p.motor.T_rated)["t_threshold"]
            for n in (150.0, 300.0, 1440.0)
        }
        g = g1_grid(p)
        res[cname]["G1"] = (max(abs(x["mean"]) for x in g), sum(not x["stable"] for x in g), len(g))

    print(
        "### Load step: estimation-error transient and dip (sensorless vs sensored, same settings)\n"
    )
    print(
        "Sensored A: measured speed, orientation on the ASMO flux (same estimator settings). "
        "Sensored B: measured speed, the controller's own current-model flux (ASMO not in the "
        "loop; one reference for all settings).\n"
    )
    print(
        "| case | scenario | max abs(e) 0-0.3 s after step (rpm) | RMS e 0-1 s (rpm) | "
        "dip sensorless / sensored A / sensored B (rpm) | ratio to A / B | "
        "recovery sensorless / A / B (s) |"
    )
    print("|---|---|---|---|---|---|---|")
    for cname in CONFIGS:
        for n in ("S1", "S1@300", "S3", "S4"):
            d = res[cname][n]
            b = next(iter(ref[n].values()))
            print(
                f"| {cname} | {n} | {d['max03']:.1f} | {d['rms1']:.2f} | {d['dip']:.1f} / "
                f"{d['dip_s']:.1f} / {b['dip_rpm']:.1f} | {d['ratio']:.2f} / "
                f"{d['dip'] / b['dip_rpm']:.2f} | {d['rec']:.3f} / {d['rec_s']:.3f} / "
                f"{b['recovery_s']:.3f} |"
            )
    print("\n### Side effects\n")
    print(
        "| case | S2 max abs(e) (rpm) | S6 max abs(e) (rpm) | S1+noise loaded mean / std of e (rpm) | "
        "G5 t(3 rpm) 150 / 300 / 1440 rpm (ms) | G1 worst abs(mean) (rpm), unstable points |"
    )
    print("|---|---|---|---|---|---|")
    for cname in CONFIGS:
        d = res[cname]
        g5 = " / ".join(f"{1e3 * v:.0f}" for v in d["G5"].values())
        print(
            f"| {cname} | {d['S2']['max_run']:.1f} | {d['S6']['max_run']:.1f} | "
            f"{d['noise'][0]:.2f} / {d['noise'][1]:.2f} | {g5} | {d['G1'][0]:.2f}, "
            f"{d['G1'][1]}/{d['G1'][2]} |"
        )
    print("\n### Linearised loop (|ω̂_e| ≥ ω_n), rated load step, feed-forward Ĵ = J\n")
    print("| k_τ | k_taup | peak abs(e) (rpm) | RMS 0-1 s (rpm) | closed-loop roots (1/s) |")
    print("|---|---|---|---|---|")
    for kt, kp in ((5, 0), (20, 0), (50, 0), (80, 0), (130, 0), (80, 1), (80, 2), (80, 5)):
        lm = linear_model(kt, kp, base)
        roots = ", ".join(
            f"{z.real:.0f}{z.imag:+.0f}j" if abs(z.imag) > 0.5 else f"{z.real:.0f}"
            for z in lm["roots"]
        )
        print(f"| {kt} | {kp} | {lm['peak']:.1f} | {lm['rms1']:.2f} | {roots} |")

    # plots
    fig, ax = plt.subplots(2, 1, sharex=True, figsize=(10, 7))
    for cname in CONFIGS:
        r = runs[(cname, "S1")]
        ax[0].plot(r.t, r["w_m"] * RPM, lw=1, label=f"true w_m, {cname}")
        ax[1].plot(r.t, (r["w_m_hat"] - r["w_m"]) * RPM, lw=1, label=cname)
    ax[0].plot(r.t, r["w_m_ref"] * RPM, "k--", lw=0.8, label="reference")
    ax[0].set_xlim(1.3, 3.0)
    ax[0].set_ylim(1250, 1600)
    ax[0].set_ylabel("speed (rpm)")
    ax[1].set_ylabel("e = w_m_hat - w_m (rpm)")
    ax[1].set_xlabel("time (s)")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.suptitle("S1 sensorless: load step 1.5 s, removal 2.5 s")
    fig.tight_layout()
    fig.savefig(OUT / "load_step_S1.png", dpi=100)
    plt.close(fig)
    fig, ax = plt.subplots(3, 1, figsize=(10, 9))
    for a, (n, t0, t1) in zip(ax, (("S1@300", 1.3, 3.0), ("S3", 1.3, 3.0), ("S4", 0.4, 2.0))):
        for cname in CONFIGS:
            r = runs[(cname, n)]
            a.plot(r.t, (r["w_m_hat"] - r["w_m"]) * RPM, lw=1, label=cname)
        a.set_xlim(t0, t1)
        a.set_ylabel(f"{n}: e (rpm)")
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    ax[-1].set_xlabel("time (s)")
    fig.suptitle("Estimation error at the load step: 300 rpm, S3 (30 rpm), S4 (0 rpm)")
    fig.tight_layout()
    fig.savefig(OUT / "load_step_low.png", dpi=100)
    plt.close(fig)
    print("\nwrote docs/evidence/load_step_S1.png, docs/evidence/load_step_low.png")


if __name__ == "__main__":
    main()
