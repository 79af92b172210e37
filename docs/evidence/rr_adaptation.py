"""Rotor-resistance adaptation in closed loop with the flux ripple (docs/asmo_adaptation.md, item 2).

**First round (the ASMO's speed law before issue 9): runs only at commit 72e30cb**
(``git worktree add /tmp/r1 72e30cb``, then run it there); it reads state fields and
parameters the current ASMO no longer has. Kept, not ported, as the record of
docs/asmo_adaptation.md item 2; the current code's evidence is listed in docs/evidence/README.md.

On-demand evidence, not a test. Goal G6 (design note §5.4) on S5a/S5b (plant R_r x1.5 /
x0.5, 300 rpm, rated load from 1.6 s, end 7 s) and S5c/S5d (the same at 30 rpm):

A. without adaptation: the bias in the window 'loaded_bias' against the prediction
   (ΔR_r/R_r)·ω_sl = (scale − 1)·59 rpm (rated slip; also scaled by the measured torque);
B. law (16b) as written (``estimator.eta_law = 16b``), with the note's identification
   window (|f_e| > 2 Hz: eta_w_min = 4π rad/s; torque above 30 %: eta_T_min = 0.3),
   λ_η = 2e3, 5e3, 1e4, ripple 5 / 10 % at 1 / 2 / 3 Hz;
C. the in-phase law (``eta_law = in_phase``: only the part of (L_m i_s − ψ̂_r) along ψ̂_r,
   times Im{z̄_f ψ̂_r}) with a slew limit of η̂ (eta_rate_max = 0.25 p.u./s), window
   |ω̂_e| ≥ 2π·5 rad/s (= ω_n), no torque condition: the ripple grid at λ_η = 2e3, a λ_η
   sweep, the torque window on/off, the 2 Hz window at 30 rpm, R_r x1.5 / x0.5 at 1440 rpm,
   and the price of ripple + adaptation on the nominal S1-S4.

Pass (G6, with adaptation): |e| ≤ 10 rpm over 6.6-7.0 s (5 s after the load); R̂_r/R_r
within 5 % of the truth over the whole of 6.6-7.0 s is reported as "converged". Run: ``.venv/bin/python
docs/evidence/rr_adaptation.py`` (about 3 min). Writes docs/evidence/rr_adaptation_16b.png,
rr_adaptation_in_phase.png.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from imdrive_ros.analysis.summary import run_metrics  # noqa: E402
from imdrive_ros.core.params import load_params  # noqa: E402
from imdrive_ros.core.scenario import load_scenario, parse_scenario  # noqa: E402
from imdrive_ros.sim import simulate  # noqa: E402

OUT = Path(__file__).resolve().parent
RPM = 30.0 / math.pi
RATED_SLIP_RPM = 59.0
SCALE = {"S5a": 1.5, "S5b": 0.5, "S5c": 1.5, "S5d": 0.5, "R1440x1.5": 1.5, "R1440x0.5": 0.5}
NOTE_WINDOW = {"estimator.eta_w_min": 4 * math.pi, "estimator.eta_T_min": 0.3}
RECOMMENDED = {
    "estimator.eta_law": "in_phase",
    "estimator.lambda_eta": 2000.0,
    "estimator.eta_rate_max": 0.25,
    "estimator.eta_w_min": 2 * math.pi * 5.0,
    "estimator.eta_T_min": 0.0,
    "controller.psi_ripple": 0.1,
    "controller.psi_ripple_hz": 2.0,
}


def scenarios(m) -> dict:
    kw = {"n_rated_rpm": m.n_rated, "T_rated": m.T_rated}
    sc = {n: load_scenario(n, **kw) for n in ("S5a", "S5b", "S5c", "S5d", "S1", "S2", "S3", "S4")}
    txt = (Path(__file__).resolve().parents[2] / "config" / "scenarios" / "S5a.yaml").read_text()
    txt = txt.replace("300.0]", "1440.0]").replace("300rpm", "1440rpm")
    sc["R1440x1.5"] = parse_scenario(
        txt.replace("name: S5a", "name: R1440x1p5"), **kw, source="<S5a at 1440 rpm>"
    )
    sc["R1440x0.5"] = parse_scenario(
        txt.replace("name: S5a", "name: R1440x0p5").replace("scale: 1.5", "scale: 0.5"),
        **kw,
        source="<S5b at 1440 rpm>",
    )
    return sc


def adapt_metrics(r, name: str) -> dict:
    t = r.t
    e = (r["w_m_hat"] - r["w_m"]) * RPM
    rr = r["R_r_hat"] / r.params.motor.R_r
    w = (t >= t[-1] - 0.4) if t.size else t > 0
    ok = r.error is None and w.any() and np.isfinite(e[w]).all()
    out = {
        "Rr_end": float(rr[-1]) if rr.size else math.nan,
        "Rr_min": float(rr[t > 0.3].min()),
        "Rr_max": float(rr.max()),
        "e_mean": float(e[w].mean()) if ok else math.nan,
        "e_max": float(np.abs(e[w]).max()) if ok else math.nan,
        "error": r.error,
    }
    target = SCALE.get(name, 1.0)
    out["converged"] = bool(ok and np.all(np.abs(rr[w] / target - 1.0) <= 0.05))
    out["pass"] = ok and out["e_max"] <= 10.0
    return out


def fmt(d: dict) -> str:
    return (
        f"{d['Rr_end']:.2f} [{d['Rr_min']:.2f}, {d['Rr_max']:.2f}] | "
        f"{d['e_mean']:.1f} / {d['e_max']:.1f} | "
        f"{'yes' if d['converged'] else 'no'} | {'pass' if d['pass'] else 'FAIL'}"
    )


def main() -> None:
    base = load_params()
    sc = scenarios(base.motor)
    traces: dict[tuple[str, str], object] = {}

    print("### A. Bias without adaptation (window loaded_bias) vs (ΔR_r/R_r)·rated slip\n")
    print(
        "| scenario | mean e (rpm) | T_e (N m) | prediction (rpm) | prediction x T_e/T_rated (rpm) | "
        "ratio | final state |"
    )
    print("|---|---|---|---|---|---|---|")
    for n in ("S5a", "S5b", "S5c", "S5d"):
        r = simulate(base, sc[n], sensored=False)
        traces[("none", n)] = r
        w = run_metrics(r)["windows"]["loaded_bias"]
        pred = (SCALE[n] - 1.0) * RATED_SLIP_RPM
        pred_t = pred * w["T_e"] / base.motor.T_rated
        fin = run_metrics(r)["windows"]["loaded_adapted"]
        print(
            f"| {n} | {w['estimate_mean_rpm']:.1f} | {w['T_e']:.2f} | {pred:.1f} | {pred_t:.1f} | "
            f"{w['estimate_mean_rpm'] / pred_t:.2f} | e {fin['estimate_mean_rpm']:.1f} rpm, "
            f"speed {fin['speed_rpm']:.1f} rpm at 6.6-7 s |"
        )

    head = (
        "| R̂_r/R_r at 7 s [min, max after 0.3 s] | e mean / max abs, last 0.4 s (rpm) | "
        "converged (5 %, last 0.4 s) | G6 (≤ 10 rpm) |"
    )
    print("\n### B. Law (16b) as written, note's window (|f_e| > 2 Hz, T > 30 %)\n")
    print("| λ_η | ripple | f (Hz) | scenario " + head)
    print("|---|---|---|---|---|---|---|---|")
    n_conv = n_tot = 0
    for lam, rip, f in itertools.product((2e3, 5e3, 1e4), (0.05, 0.1), (1.0, 2.0, 3.0)):
        ov = dict(
            NOTE_WINDOW,
            **{
                "estimator.lambda_eta": lam,
                "controller.psi_ripple": rip,
                "controller.psi_ripple_hz": f,
            },
        )
        names = ("S5a", "S5b") if rip == 0.05 else ("S5a", "S5b", "S5c", "S5d")
        for n in names:
            r = simulate(load_params(ov), sc[n], sensored=False)
            if (lam, rip, f) == (5e3, 0.1, 2.0):
                traces[("16b", n)] = r
            d = adapt_metrics(r, n)
            n_tot += 1
            n_conv += d["converged"]
            print(f"| {lam:g} | {rip:g} | {f:g} | {n} | {fmt(d)} |")
    print(f"\n(16b): converged in {n_conv} of {n_tot} runs")

    print("\n### C. In-phase law + slew limit, window |ω̂_e| ≥ 2π·5 rad/s\n")
    print("| setting | scenario " + head)
    print("|---|---|---|---|---|---|")

    def row(label: str, ov: dict, names, keep: str | None = None) -> None:
        for n in names:
            r = simulate(load_params(ov), sc[n], sensored=False)
            if keep:
                traces[(keep, n)] = r
            print(f"| {label} | {n} | {fmt(adapt_metrics(r, n))} |")

    for rip, f in itertools.product((0.05, 0.1), (1.0, 2.0, 3.0)):
        ov = dict(RECOMMENDED, **{"controller.psi_ripple": rip, "controller.psi_ripple_hz": f})
        keep = "in_phase" if (rip, f) == (0.1, 2.0) else None
        row(f"λ_η 2e3, ripple {rip:g} at {f:g} Hz", ov, ("S5a", "S5b"), keep)
    for lam in (1e3, 5e3, 1e4):
        row(
            f"λ_η {lam:g}, ripple 0.1 at 2 Hz",
            dict(RECOMMENDED, **{"estimator.lambda_eta": lam}),
            ("S5a", "S5b"),
        )
    for rate in (0.0, 0.1, 0.5):
        row(
            f"recommended, slew limit {rate:g} p.u./s (0 = none)",
            dict(RECOMMENDED, **{"estimator.eta_rate_max": rate}),
            ("S5a", "S5b", "S1"),
        )
    row("recommended", RECOMMENDED, ("S1",))
    row(
        "recommended + torque window 30 %",
        dict(RECOMMENDED, **{"estimator.eta_T_min": 0.3}),
        ("S5a", "S5b", "S1"),
    )
    row(
        "recommended, no ripple",
        dict(RECOMMENDED, **{"controller.psi_ripple": 0.0}),
        ("S5a", "S5b"),
    )
    row("recommended", RECOMMENDED, ("S5c", "S5d", "R1440x1.5", "R1440x0.5"), "in_phase")
    for f in (1.0, 2.0):
        row(
            f"recommended but window 2 Hz, λ_η 5e3, ripple at {f:g} Hz",
            dict(
                RECOMMENDED,
                **{
                    "estimator.eta_w_min": 4 * math.pi,
                    "estimator.lambda_eta": 5e3,
                    "controller.psi_ripple_hz": f,
                },
            ),
            ("S5c", "S5d", "S3", "S4"),
        )

    print("\n### Price of ripple + adaptation on the nominal machine (recommended vs defaults)\n")
    print(
        "| scenario | setting | window: mean / max abs(e) (rpm) | load step: dip (rpm) / recovery (s) | "
        "R̂_r/R_r [min, max] |"
    )
    print("|---|---|---|---|---|")
    for n in ("S1", "S2", "S3", "S4"):
        for label, ov in (
            ("defaults", {}),
            (
                "ripple 10 % at 2 Hz only",
                {"controller.psi_ripple": 0.1, "controller.psi_ripple_hz": 2.0},
            ),
            ("recommended", RECOMMENDED),
        ):
            r = simulate(load_params(ov), sc[n], sensored=False)
            m = run_metrics(r)
            wins = "; ".join(
                f"{k} {v['estimate_mean_rpm']:.1f} / {v['estimate_max_rpm']:.1f}"
                for k, v in m["windows"].items()
            )
            steps = "; ".join(
                f"{v['dip_rpm']:.0f} / {v['recovery_s']:.3f}" for v in m["load_steps"].values()
            )
            rr = r["R_r_hat"] / base.motor.R_r
            print(f"| {n} | {label} | {wins} | {steps} | [{rr.min():.2f}, {rr.max():.2f}] |")

    for key, title in (
        ("16b", "law (16b), λ_η = 5e3, ripple 10 % at 2 Hz, note's window"),
        (
            "in_phase",
            "in-phase law, recommended setting (λ_η = 2e3, 0.25 p.u./s, "
            "ripple 10 % at 2 Hz, |f_e| ≥ 5 Hz)",
        ),
    ):
        fig, ax = plt.subplots(2, 1, sharex=True, figsize=(10, 7))
        for n, col in zip(("S5a", "S5b", "S5c", "S5d"), ("C0", "C1", "C2", "C3")):
            for src, ls in ((key, "-"), ("none", ":")):
                r = traces.get((src, n))
                if r is None:
                    continue
                lab = f"{n}" + (" (defaults: no adaptation, no ripple)" if src == "none" else "")
                ax[0].plot(
                    r.t,
                    r["R_r_hat"] / base.motor.R_r,
                    ls,
                    color=col,
                    lw=0.9,
                    label=lab if src != "none" else None,
                )
                ax[1].plot(r.t, (r["w_m_hat"] - r["w_m"]) * RPM, ls, color=col, lw=0.9, label=lab)
        ax[0].axhline(1.5, color="k", lw=0.5, ls="--")
        ax[0].axhline(0.5, color="k", lw=0.5, ls="--")
        ax[0].set_ylabel("R̂_r / R_r,nom")
        ax[1].set_ylim(-120, 120)
        ax[1].set_ylabel("e = w_m_hat - w_m (rpm)")
        ax[1].set_xlabel("time (s)")
        for a in ax:
            a.grid(alpha=0.3)
            a.legend(fontsize=7, ncol=2)
        fig.suptitle(title, fontsize=10)
        fig.tight_layout()
        fig.savefig(OUT / f"rr_adaptation_{key}.png", dpi=100)
        plt.close(fig)
    print("\nwrote docs/evidence/rr_adaptation_16b.png, docs/evidence/rr_adaptation_in_phase.png")


if __name__ == "__main__":
    main()
