"""G7: stator-resistance error at 30 rpm, and an on-line R_s estimate (docs/asmo_adaptation.md, item 4).

**First round (the ASMO's speed law before issue 9): runs only at commit 72e30cb**
(``git worktree add /tmp/r1 72e30cb``, then run it there); it reads state fields and
parameters the current ASMO no longer has. Kept, not ported, as the record of
docs/asmo_adaptation.md item 4; the current code's evidence is listed in docs/evidence/README.md.

On-demand evidence, not a test.

1. G7 as it stands: S5e / S5f (plant R_s x1.1 / x0.9, 30 rpm, rated load from 1.5 s),
   sensorless, defaults; S3 (no detuning) for comparison.
2. Check of the derivation behind the R_s law: with a stator-resistance error
   ΔR_s = R_s − R̂_s the steady equivalent control gains (derived from (1), (9)-(13))

       z_R = −(ΔR_s/σL_s)·h,   h = i_s·(1 + jω_e(g − 1)/λ₀)/g,

   whose part along ψ̂_r is absorbed by the speed law (a speed bias), while the part across
   ψ̂_r stays in ε_x = Im{z̄_f ψ̂_r}/|ψ̂_r|². So ε_x ≈ φ·ΔR_s with
   φ = Im{conj(−h/σL_s)·ψ̂_r}/|ψ̂_r|². Measured at steady operating points with a sensored
   drive (the estimator runs beside it, so its errors do not move the operating point):
   ε_x/φ against the true ΔR_s.
3. The estimate ``estimator.lambda_Rs`` > 0: dR̂_s/dt = λ_Rs·ε_x·φ/(φ² + φ_min²) while
   |ω̂_e| ≤ Rs_w_max (2π·5 rad/s), R̂_s within 0.5-1.5 R_s, on S5e, S5f, S3, S4.

Run: ``.venv/bin/python docs/evidence/rs_low_speed.py`` (about 30 s). Writes
docs/evidence/rs_low_speed.png.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from imdrive_ros.analysis.summary import run_metrics  # noqa: E402
from imdrive_ros.core.lockstep import Drive  # noqa: E402
from imdrive_ros.core.observers import asmo as A  # noqa: E402
from imdrive_ros.core.params import load_params  # noqa: E402
from imdrive_ros.core.scenario import load_scenario, parse_scenario  # noqa: E402
from imdrive_ros.sim import simulate  # noqa: E402

OUT = Path(__file__).resolve().parent
RPM = 30.0 / math.pi


def run_recorded(params, scenario, sensored: bool):
    """simulate() with a per-sample record of R̂_s/R_s and eps_x (read from the ASMO)."""
    drive = Drive(params, sensored)
    est = drive.estimator
    asmo = est.estimator
    rec: list[tuple[float, float]] = []
    correct = est.correct
    scale = params.motor.sigma_L_s / params.motor.R_s

    def recording_correct(i_abc, w_m_meas=float("nan")):
        out = correct(i_abc, w_m_meas)
        rec.append((asmo.vectors().st[A.ASMO_STATE.a_s] * scale, asmo.eps_x))
        return out

    est.correct = recording_correct
    r = simulate(params, scenario, sensored=sensored, drive=drive)
    arr = np.array(rec[: r.n]) if rec else np.zeros((0, 2))
    return r, arr, drive


def phi_now(drive) -> float:
    """φ of the R_s law from the ASMO's present state (as in the kernel)."""
    a = drive.estimator.estimator
    c, st = a.vectors().c, a.vectors().st
    p = complex(st[A.ASMO_STATE.psi_re], st[A.ASMO_STATE.psi_im])
    den = max(abs(p) ** 2, c[A.ASMO_CONST.psi_min2])
    i = drive.plant.machine.i_s_ab
    g = 1.0 + c[A.ASMO_CONST.cc] * complex(st[A.ASMO_STATE.K2_re], st[A.ASMO_STATE.K2_im])
    h = i * (1.0 + 1j * a.w_e * (g - 1.0) / c[A.ASMO_CONST.lambda0]) / g
    return float(-c[A.ASMO_CONST.b] * (h.real * p.imag - h.imag * p.real) / den)


def main() -> None:
    base = load_params()
    m = base.motor
    kw = {"n_rated_rpm": m.n_rated, "T_rated": m.T_rated}
    sc = {n: load_scenario(n, **kw) for n in ("S5e", "S5f", "S3", "S4")}

    print("### 1. G7 with the defaults (sensorless)\n")
    print(
        "| scenario | no-load 30 rpm: mean / max abs(e) (rpm) | loaded: mean / max abs(e) (rpm) | "
        "loaded true speed (rpm) | state |"
    )
    print("|---|---|---|---|---|")
    for n in ("S3", "S5e", "S5f"):
        r = simulate(base, sc[n], sensored=False)
        w = run_metrics(r)["windows"]
        nl, ld = list(w.values())
        e = np.abs(r["w_m_hat"] - r["w_m"]) * RPM
        state = (
            "diverged"
            if e[-1] > 300
            else "outside ±2 % (29 rpm)"
            if ld["estimate_max_rpm"] > 29.0
            else "ok"
        )
        print(
            f"| {n} | {nl['estimate_mean_rpm']:.1f} / {nl['estimate_max_rpm']:.1f} | "
            f"{ld['estimate_mean_rpm']:.1f} / {ld['estimate_max_rpm']:.1f} | {ld['speed_rpm']:.1f} | "
            f"{state} |"
        )

    print("\n### 2. Steady check of z_R: ε_x/φ against ΔR_s (sensored drive, rated load)\n")
    print(
        "| speed (rpm) | R_s plant / nominal | ΔR_s (Ω) | mean e (rpm) | ε_x | φ | ε_x/φ (Ω) | "
        "ε_x/φ ÷ ΔR_s |"
    )
    print("|---|---|---|---|---|---|---|---|")
    s5f = (Path(__file__).resolve().parents[2] / "config" / "scenarios" / "S5f.yaml").read_text()
    for spd in (30.0, 150.0):
        for k in (0.9, 1.0, 1.1):
            txt = (
                s5f.replace("scale: 0.9", f"scale: {k}")
                .replace("30.0]", f"{spd}]")
                .replace("name: S5f", f"name: rs_{spd:g}_{k:g}")
            )
            s = parse_scenario(txt, **kw, source="<R_s steady check>")
            r, rec, drive = run_recorded(base, s, sensored=True)
            w = r.t > 2.5
            e = float(np.mean((r["w_m_hat"] - r["w_m"])[w]) * RPM)
            ex = float(np.mean(rec[w, 1]))
            ph = phi_now(drive)
            dR = m.R_s * (k - 1.0)
            ratio = f"{ex / ph / dR:.2f}" if dR != 0.0 else "-"
            print(
                f"| {spd:g} | {k:g} | {dR:+.3f} | {e:.1f} | {ex:.2f} | {ph:.0f} | {ex / ph:+.4f} | "
                f"{ratio} |"
            )

    print("\n### 3. On-line R_s estimate (sensorless)\n")
    print(
        "| λ_Rs (1/s) | scenario | R̂_s/R_s,nom at end (truth) | loaded: mean / max abs(e) (rpm) | "
        "max abs(e) after 0.3 s (rpm) | state |"
    )
    print("|---|---|---|---|---|---|")
    truth = {"S5e": 1.1, "S5f": 0.9, "S3": 1.0, "S4": 1.0}
    traces = {}
    for lam in (0.0, 2.0, 5.0, 20.0):
        p = load_params({"estimator.lambda_Rs": lam})
        for n in ("S5e", "S5f", "S3", "S4"):
            r, rec, _ = run_recorded(p, sc[n], sensored=False)
            traces[(lam, n)] = (r, rec)
            ld = list(run_metrics(r)["windows"].values())[-1]
            e = np.abs(r["w_m_hat"] - r["w_m"]) * RPM
            emax = float(e[r.t > 0.3].max())
            state = (
                "diverged"
                if e[-1] > 300
                else "outside ±2 % (29 rpm)"
                if ld["estimate_max_rpm"] > 29.0
                else "ok"
            )
            print(
                f"| {lam:g} | {n} | {rec[-1, 0]:.3f} ({truth[n]:g}) | {ld['estimate_mean_rpm']:.1f} / "
                f"{ld['estimate_max_rpm']:.1f} | {emax:.0f} | {state} |"
            )

    fig, ax = plt.subplots(3, 1, sharex=True, figsize=(10, 9))
    for n, col in (("S5e", "C0"), ("S5f", "C1")):
        for lam, ls in ((0.0, ":"), (5.0, "-"), (20.0, "--")):
            r, rec = traces[(lam, n)]
            lab = f"{n}, λ_Rs = {lam:g}"
            ax[0].plot(r.t, (r["w_m_hat"] - r["w_m"]) * RPM, ls, color=col, lw=0.9, label=lab)
            ax[1].plot(r.t, rec[:, 0], ls, color=col, lw=0.9, label=lab)
            ax[2].plot(r.t, r["w_m"] * RPM, ls, color=col, lw=0.9, label=lab)
    ax[0].set_ylim(-200, 200)
    ax[0].set_ylabel("e (rpm)")
    ax[1].axhline(1.1, color="C0", lw=0.5)
    ax[1].axhline(0.9, color="C1", lw=0.5)
    ax[1].set_ylabel("R̂_s / R_s,nom")
    ax[2].set_ylim(-200, 200)
    ax[2].set_ylabel("true speed (rpm)")
    ax[2].set_xlabel("time (s)")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(fontsize=7, ncol=2)
    fig.suptitle("G7: R_s x1.1 (S5e) / x0.9 (S5f) at 30 rpm, rated load at 1.5 s", fontsize=10)
    fig.tight_layout()
    fig.savefig(OUT / "rs_low_speed.png", dpi=100)
    plt.close(fig)
    print("\nwrote docs/evidence/rs_low_speed.png")


if __name__ == "__main__":
    main()
