"""The noise-free steady ripple: a lightly damped mode of the speed law, not a limit cycle.

    .venv/bin/python docs/evidence/ripple/ripple_modes.py      (about 1 min)

For each operating point (rated load or rated regenerating torque stepped in at 1.0 s,
then held for 7 s, noise-free, seed motor), shipped ASMO and fix:

* predicted: the slowest poles of the linearised discrete observer (linear.Map) at the
  same point, as frequency f = |Im|/2 pi and decay rate -Re (1/s), damping zeta;
* measured: the open-loop replay of the sensored recording; after the step the error
  e = w_m_hat - w_m (rpm), its dominant frequency (FFT over 1.5-4 s), its envelope decay
  rate (log of the max |e| per 0.25 s block, least squares over the blocks above 1e-3 rpm,
  1.5-8 s), and the RMS over the windows 1.5-2.5 s (the issue's steady window) and 7-8 s.

A limit cycle would keep the last-window RMS up and show no decay; a linear mode decays at
its pole's rate. Writes ripple_modes.json and ripple_modes.png beside this file.
"""

from __future__ import annotations

import math
import time

import matplotlib

matplotlib.use("Agg")
import asmo_proto as P  # noqa: E402
import harness as H  # noqa: E402
import linear as L  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

T_END = 8.0
POINTS = {
    "30rpm_load": (30.0, 1.0),
    "0rpm_load": (0.0, 1.0),
    "300rpm_load": (300.0, 1.0),
    "300rpm_regen": (300.0, -1.0),
    "30rpm_regen": (30.0, -1.0),
}
EST = {
    "shipped": ({}, P.factory(law=0)),
    "fix": ({"law": 1, "adapt": False, "w_b": 1250.0}, P.factory(law=1)),
}


def recording(p, n_rpm, T_pu):
    T = T_pu * p.motor.T_rated
    sc = H.scenario(
        p,
        f"modes_{n_rpm:g}_{T_pu:g}",
        T_END,
        [(0.0, 0.0), (0.3, 0.0), (0.6, n_rpm)],
        [(0.0, 0.0), (1.0, 0.0), (1.0, T)],
        [("early", 1.5, 2.5), ("late", 7.0, 8.0)],
    )
    return H.record(p, sc)


def measured(rec, w_hat):
    e = (w_hat - rec.w_m) * H.RPM
    t = rec.t
    m = (t >= 1.5) & (t <= 4.0)
    x = e[m] - e[m].mean()
    f = np.fft.rfftfreq(x.size, t[1] - t[0])
    X = np.abs(np.fft.rfft(x * np.hanning(x.size)))
    f_dom = float(f[1 + np.argmax(X[1:])])
    blocks = np.arange(1.5, T_END, 0.25)
    env = np.array([np.abs(e[(t >= b) & (t < b + 0.25)]).max() for b in blocks])
    ok = env > 1e-3
    rate = math.nan
    if ok.sum() >= 3:
        rate = float(-np.polyfit(blocks[ok], np.log(env[ok]), 1)[0])
    rms = {}
    for name, a, b in rec.windows:
        w = (t >= a) & (t <= b)
        rms[name] = {"mean": float(e[w].mean()), "rms": float(np.sqrt(np.mean(e[w] ** 2)))}
    return {"f_dom_hz": f_dom, "decay_per_s": rate, "windows": rms}, blocks, env, e


def predicted(p, n_rpm, T_pu, opt):
    op = L.operating_point(p, n_rpm, T_pu * p.motor.T_rated)
    M = L.Map(p, op, **opt)
    M.fixed_point()
    lam = np.log(np.linalg.eigvals(M.linearise()[0]).astype(complex)) / p.drive.T_s
    # the slowest oscillatory pole in the synchronous frame whose frequency is not the
    # stationary-frame DC mode (|Im| = w_e), and the slowest pole overall
    slow = sorted(lam, key=lambda z: -z.real)
    osc = [z for z in slow if z.imag > 1.0]
    z0 = slow[0]
    out = {
        "f_e_hz": op["w_e"] / (2 * math.pi),
        "slowest": [z0.real, z0.imag],
        "slowest_zeta": float(-z0.real / abs(z0)) if abs(z0) > 0 else 1.0,
        "oscillatory": [[z.real, z.imag] for z in osc[:3]],
    }
    return out


def main():
    t0 = time.perf_counter()
    p = H.params()
    res = {}
    fig, ax = plt.subplots(len(POINTS), 2, figsize=(14, 3.0 * len(POINTS)))
    for i, (tag, (n, T)) in enumerate(POINTS.items()):
        rec = recording(p, n, T)
        res[tag] = {}
        for name, (lopt, make) in EST.items():
            r = H.replay(make(p), rec)
            meas, blocks, env, e = measured(rec, r["w_m_hat"])
            pred = predicted(p, n, T, lopt)
            res[tag][name] = {"measured": meas, "predicted": pred}
            a = ax[i, 0]
            a.plot(rec.t, e, lw=0.7, label=name)
            a.set_xlim(0.8, 4.0)
            a.set_title(f"{tag}: e (rpm)", fontsize=9)
            b = ax[i, 1]
            b.semilogy(blocks, env, "o", ms=3, label=f"{name} measured envelope")
            z = pred["slowest"]
            if env[0] > 0:
                b.semilogy(
                    blocks,
                    env[0] * np.exp(z[0] * (blocks - blocks[0])),
                    "-",
                    lw=1,
                    label=f"{name} predicted Re = {z[0]:.2f} 1/s",
                )
            b.set_title(f"{tag}: envelope of |e| per 0.25 s (rpm)", fontsize=9)
            lr = meas["windows"]
            print(
                f"{tag:<13} {name:<8} slowest pole {z[0]:+.2f}{z[1]:+.2f}j 1/s "
                f"(zeta {pred['slowest_zeta']:.2f}, f {abs(z[1]) / 2 / math.pi:.2f} Hz; "
                f"f_e {pred['f_e_hz']:.2f} Hz) | measured f {meas['f_dom_hz']:.2f} Hz, "
                f"decay {meas['decay_per_s']:.2f} 1/s, RMS 1.5-2.5 s "
                f"{lr['early']['rms']:.3f}, 7-8 s {lr['late']['rms']:.4f} rpm",
                flush=True,
            )
        for a in ax[i]:
            a.grid(alpha=0.3, which="both")
            a.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(H.OUT / "ripple_modes.png", dpi=90)
    H.write_json("ripple_modes.json", {"points": res, "wall_s": time.perf_counter() - t0})
    print(f"wall {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
