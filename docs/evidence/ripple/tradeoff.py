"""The bandwidth trade-off behind the ripple: noise RMS against the load-step peak.

    .venv/bin/python docs/evidence/ripple/tradeoff.py      (about 1 min)

Seed motor, 30 rpm, rated-load step at 1.5 s (harness.operating_points):

* every observer's steady RMS on the noisy recording (sigma_i = 0.05 A) against its
  whole-run max on the noise-free recording (the issue's two rows);
* the fix with a *fixed* bandwidth w_b (its adaptation off), swept: the same two numbers,
  and the peak of the load-step transient *under noise* (replay of the noise-free recording
  with white noise added, the error averaged over 4 seeds, then its max);
* the theory of docs/asmo_ripple.md §3.3 for the triple-pole observer:
  RMS = K_n sigma_theta w_b^1.5 (rpm via n_p) and peak = 0.84 T_rated/(J w_b).

Any observer that uses the measured current must sit on or above the curve; the shipped
ASMO sits at its high-bandwidth end (its cross channel is a ~5000 rad/s loop), the
Luenberger observer and the EKF near w_b ~ 350. Writes tradeoff.json/png.
"""

from __future__ import annotations

import time

import matplotlib

matplotlib.use("Agg")
import asmo_proto as P  # noqa: E402
import harness as H  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

W_B = (150.0, 250.0, 350.0, 500.0, 700.0, 1000.0, 1250.0)
SEEDS = 4


def noisy_peak(make, rec, sig_ab):
    """Max over the run (after 1.0 s) of the seed-averaged error with injected noise."""
    rng = np.random.default_rng(3)
    acc = 0.0
    for _ in range(SEEDS):
        d = (rng.standard_normal(rec.t.size) + 1j * rng.standard_normal(rec.t.size)) * sig_ab
        r = H.replay(make(rec.params), rec, d)
        acc = acc + (r["w_m_hat"] - rec.w_m) * H.RPM
    e = acc / SEEDS
    m = rec.t >= 1.0
    return float(np.max(np.abs(e[m])))


def main():
    t0 = time.perf_counter()
    p = H.params()
    ops = H.operating_points(p)
    noisy = H.record(p, ops["30rpm_load_noise"])
    clean = H.record(p, ops["30rpm_load"])
    rules = P.fix_rules(p)
    sig_ab = rules["sigma_ab"]
    res = {"observers": {}, "sweep": [], "rules": rules}
    for name in ("asmo", "luenberger", "ekf", "smo"):
        a = H.open_loop(H.shipped(name), noisy)["windows"]["steady"]["rms"]
        b = H.open_loop(H.shipped(name), clean)["run_max"]
        res["observers"][name] = {"rms_noisy": a, "max_clean": b}
        print(f"{name:<11} noisy RMS {a:6.2f} rpm   noise-free step max {b:6.2f} rpm", flush=True)
    ad = P.factory(law=1)
    res["observers"]["fix (adaptive)"] = {
        "rms_noisy": H.open_loop(ad, noisy)["windows"]["steady"]["rms"],
        "max_clean": H.open_loop(ad, clean)["run_max"],
        "peak_noisy": noisy_peak(ad, clean, sig_ab),
    }
    # the noise estimate (R1) and the bandwidth it sets (R4), over the steady window and
    # through the load step, on the noisy and the noise-free recording
    for tag, rec in (("noisy", noisy), ("noise-free", clean)):
        est = P.ProtoASMO(p, law=1)
        dg = H.replay(est, rec, diag=True)["diag"]
        sig = np.sqrt(dg[:, P.ProtoASMO.DIAG.index("s2")])
        wbs = dg[:, P.ProtoASMO.DIAG.index("wb")]
        m = rec.t >= 0.5
        res["observers"]["fix (adaptive)"][f"sigma_ab_hat_{tag}"] = [
            float(sig[m].min()),
            float(sig[m].max()),
        ]
        res["observers"]["fix (adaptive)"][f"w_b_{tag}"] = [
            float(wbs[m].min()),
            float(wbs[m].max()),
        ]
        print(
            f"fix adaptive, {tag} recording: sigma_ab_hat {sig[m].min():.4f}-{sig[m].max():.4f} A "
            f"(true {sig_ab if tag == 'noisy' else 0.0:.4f}), w_b {wbs[m].min():.0f}-{wbs[m].max():.0f} rad/s",
            flush=True,
        )
    print("fix adapt. ", res["observers"]["fix (adaptive)"], flush=True)
    for wb in W_B:
        mk = P.factory(law=1, w_b=wb)
        q = {
            "w_b": wb,
            "rms_noisy": H.open_loop(mk, noisy)["windows"]["steady"]["rms"],
            "max_clean": H.open_loop(mk, clean)["run_max"],
            "peak_noisy": noisy_peak(mk, clean, sig_ab),
            "rms_theory": rules["k_n"] * rules["sigma_theta"] * wb**1.5 / p.motor.n_p * H.RPM,
            "peak_theory": 0.84 * p.motor.T_rated / (p.motor.J * wb) * H.RPM,
        }
        res["sweep"].append(q)
        print(
            f"fix w_b {wb:6.0f}: noisy RMS {q['rms_noisy']:.2f} (theory {q['rms_theory']:.2f}), "
            f"noise-free max {q['max_clean']:.2f} (theory peak {q['peak_theory']:.2f}), "
            f"peak under noise {q['peak_noisy']:.2f} rpm",
            flush=True,
        )
    fig, ax = plt.subplots(figsize=(8, 6))
    sw = res["sweep"]
    ax.loglog(
        [q["rms_noisy"] for q in sw],
        [q["max_clean"] for q in sw],
        "o-",
        label="fix, fixed w_b (noise-free step)",
    )
    ax.loglog(
        [q["rms_noisy"] for q in sw],
        [q["peak_noisy"] for q in sw],
        "s--",
        label="fix, fixed w_b (step under noise, 4-seed mean)",
    )
    wb = np.geomspace(100, 2000, 50)
    ax.loglog(
        rules["k_n"] * rules["sigma_theta"] * wb**1.5 / p.motor.n_p * H.RPM,
        0.84 * p.motor.T_rated / (p.motor.J * wb) * H.RPM,
        "k:",
        label="theory, triple pole",
    )
    for q in sw:
        ax.annotate(f"{q['w_b']:.0f}", (q["rms_noisy"], q["max_clean"]), fontsize=7)
    for name, v in res["observers"].items():
        ax.loglog(v["rms_noisy"], v["max_clean"], "*", ms=12, label=name)
    ax.axvline(1.0, color="g", lw=0.8)
    ax.axhline(4.0, color="g", lw=0.8)
    ax.set_xlabel("steady RMS of e with sigma_i = 0.05 A (rpm)")
    ax.set_ylabel("30 rpm rated-load step: max |e| (rpm)")
    ax.set_title("bandwidth trade-off (seed motor, open-loop replay); green: the goals", fontsize=9)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(H.OUT / "tradeoff.png", dpi=95)
    H.write_json("tradeoff.json", {**res, "wall_s": time.perf_counter() - t0})
    print(f"wall {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
