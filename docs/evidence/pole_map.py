"""Pole map of the ASMO error dynamics over speed and torque for the flux-gain choices.

Run on demand (not a test):  .venv/bin/python docs/evidence/pole_map.py
Writes docs/evidence/pole_map.md and docs/evidence/pole_*.png (see docs/asmo_gain_choice.md).

What is computed (method in asmo_linear.py):
1. the numerical linearisation of the *real discrete* ASMO (the compiled kernels of
   imdrive_ros/core/observers/asmo.py, one sample, gate open) around its equilibrium, with a
   frozen-speed machine in sinusoidal steady state as the reference: operating points
   n = 0..1500 rpm, T_L = -rated..+rated (the four quadrants, by symmetry), |psi_s| = psi_s_nom;
2. the same with the speed law switched off (w_r_hat frozen at the true speed): the poles of
   the flux-error dynamics (12) alone, against the analytic pole of (12);
3. the hand-linearised continuous model (asmo_linear.continuous_model) as a cross-check of 1,
   and for a sweep of the blend weight w_g of the hybrid gain.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import asmo_linear as L  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402

from imdrive_ros.core.observers import asmo as A  # noqa: E402
from imdrive_ros.core.params import load_params  # noqa: E402

GAINS = (
    ("scheduled", 1.0, "(13) scheduled"),
    ("unity", 0.0, "g = 1 (unity)"),
    ("hybrid", 2.0, "hybrid"),
)
UNSTABLE = 0.02  # 1/s: max Re(lambda) above this = unstable (a time constant < 50 s)


def params_retry(overrides=None, tries=20):
    """load_params, retried: other engineers edit the YAML/SPECS pair while this runs."""
    for k in range(tries):
        try:
            return load_params(overrides or {})
        except Exception as exc:  # noqa: BLE001 (ParameterError while the tree is mid-edit)
            if k == tries - 1:
                raise
            print(f"  load_params failed ({exc!s:.80}), retrying in 5 s", flush=True)
            time.sleep(5)


def provenance() -> str:
    """Commit, working-tree state and a hash of the ASMO kernel source the numbers came from."""
    import hashlib
    import subprocess

    root = HERE.parent.parent
    try:
        head = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True, text=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--", "imdrive_ros", "config"],
            cwd=root,
            capture_output=True,
            text=True,
        ).stdout.strip()
    except OSError:
        head, dirty = "?", ""
    h = hashlib.sha1(Path(A.__file__).read_bytes()).hexdigest()[:10]
    return (
        f"Source: commit {head}{' + uncommitted changes' if dirty else ''}; "
        f"asmo.py sha1 {h}; run {time.strftime('%Y-%m-%d %H:%M')}."
    )


def max_re(lam):
    lam = lam[np.isfinite(lam)]
    return float(lam.real.max())


def main():
    t_start = time.perf_counter()
    p = params_retry()
    m = p.motor
    eta = m.eta
    lam0 = p.asmo.lambda0_ratio * eta
    speeds = np.unique(
        np.concatenate(
            [
                np.arange(0.0, 200.0, 10.0),
                np.arange(200.0, 600.0, 25.0),
                np.arange(600.0, 1501.0, 50.0),
            ]
        )
    )
    torques = np.round(np.arange(-7.2, 7.2001, 0.6), 6)
    ops = [[L.operating_point(p, n, T) for T in torques] for n in speeds]

    # 1. discrete linearisation, full observer
    maps = {}
    slow = {}
    for name, code, _ in GAINS:
        d = L.DiscreteASMO(p, sched_code=code)
        M = np.empty((len(speeds), len(torques)))
        sp = []
        for i, n in enumerate(speeds):
            for j, T in enumerate(torques):
                mu, lam, S, res = d.poles(ops[i][j])
                M[i, j] = max_re(lam)
                for z in lam[np.isfinite(lam) & (np.abs(lam) < 150.0)]:
                    sp.append((n, T, z))
        maps[name] = M
        slow[name] = sp
        print(
            f"discrete map {name}: {len(speeds) * len(torques)} points, "
            f"{time.perf_counter() - t_start:.1f} s",
            flush=True,
        )

    # 2. flux-error dynamics alone (speed law off: K_pw = K_iw = K_ix = 0, no feed-forward)
    frozen = {}
    for name, code, _ in GAINS:
        d = L.DiscreteASMO(p, sched_code=code)
        for k in (A.AC.K_pw, A.AC.K_iw, A.AC.K_ix, A.AC.mech_ff, A.AC.k_tau, A.AC.k_taux):
            d.c0[k] = 0.0
        for k in (A.AC.k_tau_hi, A.AC.k_taup):
            if k is not None:
                d.c0[k] = 0.0
        rows = []
        for T in (7.2, -7.2):
            for n in speeds:
                op = L.operating_point(p, n, T)
                mu, lam, S, res = d.poles(op)
                lam = lam[np.isfinite(lam) & (np.abs(lam) < 400.0)]
                # the flux-error pole: the slow complex one closest to the analytic value
                g13 = (lam0 - 1j * op["w_e"]) / (eta - 1j * op["w_r"])
                if name == "unity":
                    wg = 0.0
                elif name == "scheduled":
                    wg = 1.0
                else:
                    wg = L.hybrid_weight(op["w_e"], op["w_sl"], eta, lam0)
                g = 1.0 + wg * (g13 - 1.0)
                ana = -(1j * op["w_e"] + g * (eta - 1j * op["w_r"]))  # synchronous frame
                z = lam[np.argmin(np.abs(lam - ana))] if lam.size else complex("nan")
                rows.append((T, n, ana, z))
        frozen[name] = rows

    # 3. continuous model cross-check on the same grid (slow poles only)
    dev = {}
    for name, _, _ in GAINS:
        worst = 0.0
        for i in range(len(speeds)):
            for j in range(len(torques)):
                Ac, _ = L.continuous_model(p, ops[i][j], name)
                lc = np.linalg.eigvals(Ac)
                lc = lc[np.abs(lc) < 600.0]
                worst = max(worst, abs(lc.real.max() - maps[name][i, j]))
        dev[name] = worst

    # blend sweep (continuous model, validated above): max Re vs w_g at chosen points
    sweep_pts = [
        (30, 7.2),
        (150, 7.2),
        (1440, 7.2),
        (30, -1.0),
        (60, -3.6),
        (150, -3.6),
        (150, -7.2),
        (300, -7.2),
        (600, -7.2),
    ]
    wgs = np.linspace(0.0, 1.0, 41)
    sweep = {}
    for n, T in sweep_pts:
        op = L.operating_point(p, n, T)
        vals = []
        for wg in wgs:
            Ac, _ = L.continuous_model(p, op, "hybrid", wg)
            lc = np.linalg.eigvals(Ac)
            vals.append(lc[np.abs(lc) < 600.0].real.max())
        sweep[(n, T)] = np.array(vals)

    # mechanism: which speed-law path destabilises g = 1 (discrete linearisation)
    mech_pts = ((150, -7.2), (300, -7.2), (600, -7.2), (150, -3.6), (30, 7.2), (0, 7.2))
    mech_cases = (
        ("full observer", ()),
        ("cross channel off (K_ix = 0)", (A.AC.K_ix,)),
        ("mechanical feed-forward off", (A.AC.mech_ff,)),
        ("k_tau = 0", (A.AC.k_tau,)),
    )
    mech = {}
    for name, code, _ in GAINS[:2]:
        for lab, zero in mech_cases:
            d = L.DiscreteASMO(p, sched_code=code)
            for k in zero:
                d.c0[k] = 0.0
            mech[(name, lab)] = [
                max_re(d.poles(L.operating_point(p, n, T))[1]) for n, T in mech_pts
            ]

    # ------------------------------------------------------------------ figures
    fig, axs = plt.subplots(1, 3, figsize=(15, 5.2), sharey=True, constrained_layout=True)
    for ax, (name, _, label) in zip(axs, GAINS):
        M = maps[name]
        im = ax.pcolormesh(
            torques, speeds, np.clip(M, -6, 6), cmap="RdBu_r", vmin=-6, vmax=6, shading="nearest"
        )
        ax.contour(torques, speeds, M, levels=[UNSTABLE], colors="k", linewidths=1.5)
        ax.contourf(torques, speeds, M, levels=[UNSTABLE, 1e9], colors="none", hatches=["///"])
        # power-sign boundary w_e*w_sl = 0 (w_e = 0) in the generating half
        nb = [L.operating_point(p, 0.0, T)["w_sl"] for T in torques]
        ax.plot(
            torques, [-w / m.n_p * 30 / math.pi for w in nb], "g--", lw=1, label="w_e = 0 (f_e = 0)"
        )
        for n, T in ((150, -3.6), (150, -7.2), (300, -3.6), (300, -7.2), (600, -3.6), (600, -7.2)):
            ax.plot(T, n, "kx", ms=7)
        ax.plot(-7.2, 60, "ks", mfc="none", ms=7)
        ax.plot([7.2, 7.2], [30, 0], "ko", mfc="none", ms=6)
        ax.set_title(f"{label}: max Re(lambda)  (unstable: hatched)")
        ax.set_xlabel("T_L = T_e - B w_m  [N m]   (< 0: load drives the shaft)")
        ax.set_ylim(0, 1500)
        ax.axvline(0, color="0.5", lw=0.5)
    axs[0].set_ylabel("speed [rpm]")
    axs[0].legend(loc="upper left", fontsize=8)
    fig.colorbar(im, ax=axs, label="max Re(lambda) [1/s] (clipped at +-6)")
    fig.suptitle(
        "Discrete ASMO linearised around steady operating points (frozen-speed machine "
        "as reference); x = regeneration test points, square = S6, circles = S3/S4"
    )
    fig.savefig(HERE / "pole_stability_map.png", dpi=110)
    plt.close(fig)

    fig, axs = plt.subplots(1, 2, figsize=(13, 4.8), constrained_layout=True)
    colors = {7.2: "C3", 3.6: "C1", 0.0: "C2", -3.6: "C0", -7.2: "C4"}
    styles = {"scheduled": "-", "unity": "--", "hybrid": ":"}
    for ax, sel in zip(axs, ((7.2, 3.6, 0.0), (-3.6, -7.2))):
        for name, _, label in GAINS:
            for T in sel:
                j = int(np.argmin(np.abs(torques - T)))
                ax.plot(
                    speeds,
                    maps[name][:, j],
                    styles[name],
                    color=colors[T],
                    lw=2 if name == "hybrid" else 1.3,
                    label=f"{label}, T_L = {T:+.1f}",
                )
        ax.axhline(0, color="k", lw=0.8)
        ax.set_xlabel("speed [rpm]")
        ax.set_ylabel("max Re(lambda) [1/s]")
        ax.set_ylim(-8, 10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
    axs[0].set_title("motoring / no load")
    axs[1].set_title("load drives the shaft (regeneration above the f_e = 0 line)")
    fig.savefig(HERE / "pole_dominant_vs_speed.png", dpi=110)
    plt.close(fig)

    fig, axs = plt.subplots(
        2, 3, figsize=(15, 8.5), sharex=True, sharey=True, constrained_layout=True
    )
    for col, (name, _, label) in enumerate(GAINS):
        for row, Tsel in enumerate((7.2, -7.2)):
            ax = axs[row, col]
            pts = [(n, z) for (n, T, z) in slow[name] if abs(T - Tsel) < 1e-6]
            sc = ax.scatter(
                [z.real for _, z in pts],
                [z.imag for _, z in pts],
                c=[n for n, _ in pts],
                cmap="viridis",
                s=9,
                vmin=0,
                vmax=1500,
            )
            ax.axvline(0, color="r", lw=0.8)
            ax.set_title(f"{label}, T_L = {Tsel:+.1f} N m")
            ax.set_xlim(-80, 15)
            ax.set_ylim(-60, 60)
            ax.grid(alpha=0.3)
    for ax in axs[-1]:
        ax.set_xlabel("Re(lambda) [1/s]")
    for ax in axs[:, 0]:
        ax.set_ylabel("Im(lambda) [rad/s] (synchronous frame)")
    fig.colorbar(sc, ax=axs, label="speed [rpm]")
    fig.suptitle("Slow poles (|lambda| < 150 1/s) of the linearised discrete ASMO, 0-1500 rpm")
    fig.savefig(HERE / "pole_root_locus.png", dpi=110)
    plt.close(fig)

    fig, axs = plt.subplots(1, 2, figsize=(13, 4.6), constrained_layout=True)
    for name, _, label in GAINS:
        for T, ls in ((7.2, "-"), (-7.2, "--")):
            rows = [r for r in frozen[name] if r[0] == T]
            n = [r[1] for r in rows]
            axs[0].plot(n, [r[2].real for r in rows], ls, label=f"{label}, T_L={T:+.1f} (12)")
            axs[0].plot(n, [r[3].real for r in rows], ".", ms=3, color="k")
            axs[1].plot(n, [r[2].imag for r in rows], ls, label=f"{label}, T_L={T:+.1f} (12)")
            axs[1].plot(n, [r[3].imag for r in rows], ".", ms=3, color="k")
    axs[0].set_ylabel("Re [1/s]")
    axs[1].set_ylabel("Im [rad/s], synchronous frame")
    for ax in axs:
        ax.set_xlabel("speed [rpm]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(
        "Flux-error pole of (12) with the speed frozen: analytic "
        "-(j w_e + g (eta - j w_r)) (lines) vs discrete observer (dots)"
    )
    fig.savefig(HERE / "pole_flux_error_12.png", dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 4.8), constrained_layout=True)
    for (n, T), v in sweep.items():
        ax.plot(wgs, v, label=f"{n} rpm, T_L = {T:+.1f}")
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xlabel("blend weight w_g  (0: g = 1, 1: eq. (13))")
    ax.set_ylabel("max Re(lambda) [1/s]")
    ax.set_ylim(-9, 9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    ax.set_title("g = 1 + w_g (g13 - 1): dominant pole vs blend (continuous model)")
    fig.savefig(HERE / "pole_blend_sweep.png", dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7.5, 5.2), constrained_layout=True)
    ts = np.linspace(-7.2, 7.2, 145)
    ns = np.linspace(0.0, 600.0, 121)
    W = np.array(
        [
            [
                L.hybrid_weight((o := L.operating_point(p, n, T))["w_e"], o["w_sl"], eta, lam0)
                for T in ts
            ]
            for n in ns
        ]
    )
    im = ax.pcolormesh(ts, ns, W, cmap="viridis", vmin=0, vmax=1, shading="nearest")
    cs = ax.contour(ts, ns, W, levels=[0.1, 0.5, 0.9], colors="w", linewidths=1)
    ax.clabel(cs, fmt="%.1f", fontsize=8)
    nb = [L.operating_point(p, 0.0, T)["w_sl"] for T in ts]
    ax.plot(ts, [-w / m.n_p * 30 / math.pi for w in nb], "r--", lw=1, label="f_e = 0")
    ax.set_ylim(0, 600)
    ax.set_xlabel("T_L [N m]")
    ax.set_ylabel("speed [rpm]")
    ax.legend(loc="upper left", fontsize=8)
    fig.colorbar(im, label="w_g  (0: g = 1, 1: eq. (13))")
    ax.set_title("hybrid blend weight w_g at steady operating points (0-600 rpm; w_g -> 1 above)")
    fig.savefig(HERE / "pole_hybrid_weight.png", dpi=110)
    plt.close(fig)

    # ------------------------------------------------------------------ markdown
    lines = [
        "# Pole map of the ASMO error dynamics (generated by pole_map.py)",
        "",
        provenance(),
        "",
        f"Grid: {len(speeds)} speeds 0-1500 rpm x {len(torques)} load torques "
        f"-7.2..+7.2 N m (T_e = T_L + B w_m, |psi_s| = {p.controller.psi_s_nom} Wb); "
        f"unstable = max Re(lambda) > {UNSTABLE} 1/s. "
        f"Runtime {time.perf_counter() - t_start:.0f} s.",
        "",
        "## Unstable operating points (discrete linearisation, full observer)",
        "",
        "| gain | unstable points | speed range of the unstable set [rpm] | "
        "torque range [N m] | worst max Re [1/s] (at) | motoring worst max Re [1/s] |",
        "|---|---|---|---|---|---|",
    ]
    for name, _, label in GAINS:
        M = maps[name]
        bad = np.argwhere(M > UNSTABLE)
        mot = M[:, torques > 0.0]
        i, j = np.unravel_index(np.argmax(M), M.shape)
        if bad.size:
            rng = f"{speeds[bad[:, 0]].min():.0f}-{speeds[bad[:, 0]].max():.0f}"
            trng = f"{torques[bad[:, 1]].min():+.1f}..{torques[bad[:, 1]].max():+.1f}"
        else:
            rng = trng = "none"
        lines.append(
            f"| {label} | {len(bad)} / {M.size} | {rng} | {trng} | "
            f"{M[i, j]:+.2f} ({speeds[i]:.0f} rpm, {torques[j]:+.1f}) | "
            f"{mot.max():+.2f} |"
        )
    lines += [
        "",
        "## Dominant pole max Re(lambda) [1/s] at selected points",
        "",
        "| point | " + " | ".join(lbl for _, _, lbl in GAINS) + " |",
        "|---|" + "---|" * len(GAINS),
    ]
    for n, T in (
        (0, 7.2),
        (30, 7.2),
        (150, 7.2),
        (300, 7.2),
        (1440, 7.2),
        (30, 0.0),
        (300, 0.0),
        (30, -1.2),
        (60, -7.2),
        (150, -3.6),
        (150, -7.2),
        (300, -3.6),
        (300, -7.2),
        (600, -3.6),
        (600, -7.2),
        (1000, -7.2),
        (1450, -7.2),
    ):
        i = int(np.argmin(np.abs(speeds - n)))
        j = int(np.argmin(np.abs(torques - T)))
        lines.append(
            f"| {speeds[i]:.0f} rpm, T_L {torques[j]:+.1f} | "
            + " | ".join(f"{maps[g][i, j]:+.2f}" for g, _, _ in GAINS)
            + " |"
        )
    lines += [
        "",
        "## Mechanism: max Re(lambda) [1/s] with one speed-law path removed",
        "",
        "| gain, variant | " + " | ".join(f"{n} rpm, {T:+.1f}" for n, T in mech_pts) + " |",
        "|---|" + "---|" * len(mech_pts),
    ]
    for (name, lab), vals in mech.items():
        lines.append(
            f"| {dict((g, l) for g, _, l in GAINS)[name]}, {lab} | "
            + " | ".join(f"{v:+.2f}" for v in vals)
            + " |"
        )
    lines += [
        "",
        "## Cross-checks",
        "",
        "Largest |max Re| difference between the hand-linearised continuous model and the "
        "discrete linearisation over the grid (slow modes): "
        + ", ".join(f"{lbl} {dev[g]:.2f} 1/s" for g, _, lbl in GAINS)
        + ".",
        "",
        "Flux-error pole with the speed frozen (analytic (12) vs discrete), largest "
        "distance |analytic - discrete| over speed at T_L = +-7.2 N m: "
        + ", ".join(
            f"{lbl} {max(abs(r[2] - r[3]) for r in frozen[g]):.2f} 1/s" for g, _, lbl in GAINS
        )
        + ".",
        "",
    ]
    (HERE / "pole_map.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    print(f"total {time.perf_counter() - t_start:.1f} s")


if __name__ == "__main__":
    main()
