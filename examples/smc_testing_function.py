"""The SMC testing function of the seed paper (§IV; seed-extras.md §1): why sliding mode.

Plant G(s) = Y(s)/U(s) = 1/(s² + 5s + 6) (poles −2, −3), in controllable canonical form
with the state x₁ = y, x₂ = ẏ and the disturbance d added at the plant input:

    ẋ₁ = x₂,    ẋ₂ = −6 x₁ − 5 x₂ + u + d,    y = x₁

(d enters where u does, the matching condition that lets SMC reject it completely).
Three runs; the paper states them only qualitatively, so these numbers are ours:

1. state feedback u = −K x, no disturbance: x → 0 asymptotically (never in finite time);
2. the same u = −K x with d(t): the states keep oscillating, x₁ with A·|G_cl(jω)|;
3. sliding-mode control with the same d: s = c x₁ + x₂ reaches 0 in finite time and stays,
   so x₁ decays as e^{−ct} whatever d does; once with sign(s), once with sat(s/φ).

The numbers and why:
- x(0) = [1, 0]: unit output at rest.
- K = [6, 2]: closed loop s² + 7s + 12 = (s + 3)(s + 4), a modest gain with real poles a
  little faster than the plant's; the slowest pole gives the envelope e^{−3t}.
- d(t) = A sin(ωt), A = 0.5, ω = 2π·1 rad/s: under u = −Kx, x₁ oscillates with
  A/|12 − ω² + 7jω| = 9.64e-3 (x₂ with ω times that).
- c = 2 (1/s): on the surface x₁ = x₁(t_r)·e^{−2(t − t_r)}.
- SMC law u = 6 x₁ + (5 − c) x₂ − M·sw(s): the first terms (equivalent control) cancel the
  known plant, leaving ṡ = d − M·sw(s). M = 2 = 4·max|d|, so s·ṡ ≤ −η|s| with
  η = M − A = 1.5 and the reaching time t_r ≤ |s(0)|/η = 2/1.5 = 1.33 s.
- h = 0.2 ms, RK4; the controller is sampled and held over each step (ZOH, as a digital
  controller), d is continuous in the RK4 stages. Not the suggested 1 ms: the sampled
  sign() law keeps s only within the band |s| ≤ (M + A)·h, and at 1 ms that band leaves
  x₁ a residual only ~116x below run 2's; at 0.2 ms ~540x, with a band of 5e-4.
- φ = 1e-3 = 2·(M + A)·h: wider than the sign() band, and h·M/φ = 0.4 < 1, so inside the
  layer the sampled loop s_{k+1} ≈ (1 − hM/φ)·s_k is monotone (no chattering); its gain
  M/φ = 2000 1/s leaves x₁ the residual A/(|jω + M/φ|·|jω + c|) = 3.8e-5.
- T = 10 s; residuals are read over t ≥ 8 s (two periods of d), when the on-surface
  transient x₁(t_r)·e^{−c(t − t_r)} has fallen below 1e-6.

Run: ``python examples/smc_testing_function.py --out DIR`` (writes DIR/smc_testing_function.png
and prints the figures); tests/test_smc_example.py checks each behaviour with numbers.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

A0, A1 = 6.0, 5.0  # G(s) = 1/(s² + A1 s + A0)
X0 = (1.0, 0.0)
K = (6.0, 2.0)
D_AMP, D_OMEGA = 0.5, 2.0 * np.pi
C, M, PHI = 2.0, 2.0, 1e-3
H, T_END, T_STEADY = 2e-4, 10.0, 8.0


def plant(x1, x2, u, d):
    """ẋ of the canonical form: (x₂, −A0 x₁ − A1 x₂ + u + d)."""
    return x2, -A0 * x1 - A1 * x2 + u + d


def disturbance(t, amp=D_AMP, omega=D_OMEGA):
    """d(t) = amp·sin(omega·t), at the plant input."""
    return amp * np.sin(omega * np.asarray(t))


def state_feedback(k=K):
    """u = −k₁ x₁ − k₂ x₂."""
    return lambda x1, x2: -k[0] * x1 - k[1] * x2


def sliding_variable(x, c=C):
    """s = c x₁ + x₂ for a state array of shape (..., 2)."""
    return c * x[..., 0] + x[..., 1]


def sliding_mode(c=C, m=M, phi=0.0):
    """u = A0 x₁ + (A1 − c) x₂ − m·sign(s), or −m·sat(s/phi) if phi > 0 (boundary layer)."""

    def control(x1, x2):
        s = c * x1 + x2
        sw = float((s > 0) - (s < 0)) if phi == 0.0 else min(1.0, max(-1.0, s / phi))
        return A0 * x1 + (A1 - c) * x2 - m * sw

    return control


def simulate(control, dist=None, x0=X0, h=H, t_end=T_END):
    """RK4 of ``plant``; u = control(x_k) held over each step. Returns t, x (n+1, 2), u (n+1)."""
    n = int(round(t_end / h))
    t = np.arange(n + 1) * h
    d = dist(np.arange(2 * n + 1) * (h / 2)) if dist is not None else np.zeros(2 * n + 1)
    d = d.tolist()  # Python floats and lists: the loop runs ~2x faster than on numpy scalars
    x1, x2 = x0
    xs, us = [(x1, x2)], []
    for k in range(n):
        uk = control(x1, x2)
        d0, dm, d1 = d[2 * k], d[2 * k + 1], d[2 * k + 2]
        a1, a2 = plant(x1, x2, uk, d0)
        b1, b2 = plant(x1 + h / 2 * a1, x2 + h / 2 * a2, uk, dm)
        c1, c2 = plant(x1 + h / 2 * b1, x2 + h / 2 * b2, uk, dm)
        e1, e2 = plant(x1 + h * c1, x2 + h * c2, uk, d1)
        x1 += h / 6 * (a1 + 2 * b1 + 2 * c1 + e1)
        x2 += h / 6 * (a2 + 2 * b2 + 2 * c2 + e2)
        xs.append((x1, x2))
        us.append(uk)
    us.append(control(x1, x2))
    return t, np.array(xs), np.array(us)


def run_all():
    """The three runs (SMC twice: sign and boundary layer): {name: (t, x, u)}."""
    return {
        "state feedback": simulate(state_feedback()),
        "state feedback + d": simulate(state_feedback(), disturbance),
        "SMC sign() + d": simulate(sliding_mode(), disturbance),
        "SMC sat(s/phi) + d": simulate(sliding_mode(phi=PHI), disturbance),
    }


def reaching_time(t, s, band):
    """First time with |s| ≤ band (nan if never)."""
    inside = np.flatnonzero(np.abs(s) <= band)
    return float(t[inside[0]]) if inside.size else float("nan")


def settling_time(t, y, tol):
    """First time from which |y| stays below tol (nan if it does not end below)."""
    above = np.flatnonzero(np.abs(y) >= tol)
    if not above.size:
        return float(t[0])
    return float(t[above[-1] + 1]) if above[-1] + 1 < t.size else float("nan")


def amplitude(t, y, t_from=T_STEADY):
    """max |y| over t ≥ t_from (the steady oscillation or residual amplitude)."""
    return float(np.max(np.abs(y[t >= t_from])))


def chattering(t, u, t_from):
    """(reversals of u per second, total variation of u per second) over t ≥ t_from."""
    du = np.diff(u[t >= t_from])
    span = t[-1] - t_from
    reversals = np.count_nonzero(np.sign(du[1:]) * np.sign(du[:-1]) < 0)
    return reversals / span, float(np.sum(np.abs(du))) / span


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=".", help="folder for smc_testing_function.png")
    out = Path(ap.parse_args(argv).out)
    out.mkdir(parents=True, exist_ok=True)
    runs = run_all()

    t, x, _ = runs["state feedback"]
    poles = np.roots([1.0, A1 + K[1], A0 + K[0]])
    t_small = settling_time(t, np.hypot(x[:, 0], x[:, 1]), 1e-3)
    print(f"state feedback (poles {poles}): |x| < 1e-3 from t = {t_small:.3f} s")
    t, x, _ = runs["state feedback + d"]
    a_sf = amplitude(t, x[:, 0])
    print(f"state feedback + d: x1 amplitude {a_sf:.3e}, x2 amplitude {amplitude(t, x[:, 1]):.3e}")
    bands = {"SMC sign() + d": (M + D_AMP) * H, "SMC sat(s/phi) + d": PHI}
    bound = abs(sliding_variable(np.array(X0))) / (M - D_AMP)
    t_r = {}
    for name, band in bands.items():
        t, x, u = runs[name]
        s = sliding_variable(x)
        t_r[name] = reaching_time(t, s, band)
        res = amplitude(t, x[:, 0])
        rev, tv = chattering(t, u, t_r[name])
        print(
            f"{name}: t_reach {t_r[name]:.4f} s (bound {bound:.3f}), "
            f"max|s| after {np.max(np.abs(s[t >= t_r[name]])):.2e} (band {band:.1e}), "
            f"x1 residual {res:.2e} ({a_sf / res:.0f}x below), "
            f"u reversals {rev:.0f}/s, TV(u) {tv:.1f}/s"
        )

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 2, figsize=(12, 7.5), constrained_layout=True)
    for (name, (t, x, _)), ls in zip(runs.items(), ["-", "-", "-", "--"]):
        t, x = t[::5], x[::5]  # 1 ms is fine enough to draw
        ax[0, 0].plot(t, x[:, 0], ls=ls, label=name)
        ax[0, 1].plot(t, x[:, 1], ls=ls, label=name)
        ax[1, 0].semilogy(t, np.abs(x[:, 0]), ls=ls, lw=0.8, label=name)
    for a, title in zip(ax.flat, ["x₁ = y", "x₂ = ẏ", "|x₁| (log)"]):
        a.set(title=title, xlabel="t [s]")
        a.axvline(t_r["SMC sign() + d"], color="grey", ls=":", lw=0.8, label="SMC reaches s = 0")
        a.legend(fontsize=8)
    ax[1, 0].set_ylim(1e-9, 2)
    t0 = 5.125  # d = 0.35 here: sat() follows −d smoothly, sign() switches ±M around it
    for name in bands:
        t, _, u = runs[name]
        w = (t >= t0) & (t <= t0 + 0.01)
        ax[1, 1].step(t[w] * 1e3, u[w], where="post", label=name)
    ax[1, 1].set(title="control u: chattering (10 ms window)", xlabel="t [ms]", ylim=(-2.5, 3.2))
    ax[1, 1].legend(fontsize=8, loc="upper center", ncol=2)
    fig.suptitle("G(s) = 1/(s² + 5s + 6): state feedback vs sliding mode, d = 0.5 sin(2π t)")
    path = out / "smc_testing_function.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(f"wrote {path}")
    return path


if __name__ == "__main__":
    main()
