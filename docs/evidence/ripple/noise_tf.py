"""Where current-sensor noise enters w_hat: predicted (linearised discrete observer) against
measured (noise injected into replayed currents), per path and per input channel.

    .venv/bin/python docs/evidence/ripple/noise_tf.py [--fix]      (about 1-2 min)

For an operating point (default 30 rpm, rated load; also 300 rpm regenerating, -rated):

1. a noise-free sensored recording (harness.record), 6 s, steady window 2.5-6 s;
2. the linearisation of the prototype's one-sample map (linear.Map) at the same point:
   predicted one-sided PSD of w_r_hat and of each of its paths for white isotropic
   current noise of sigma_ab = sqrt(2/3)·0.05 A per alpha-beta component (0.05 A per phase);
   the same with the noise entering only the switching term z, only T_e_hat, only w_e_hat;
3. measured: replays of the recording with white noise added to the currents (4 seeds),
   minus the noise-free replay, Welch PSD of w_r_hat and of each path in the window; and
   positive-sequence sinusoids A·e^{j 2 pi f t} at stationary-frame f = f_e + f_s for a few
   synchronous-frame frequencies f_s, their amplitude in each output by lock-in at f_s;
4. the RMS (rpm, mechanical) of each path, predicted and measured.

Paths of the shipped law (design note §3.4): w_r_hat = K_pw·eps_w [proportional] + x
[integrator: K_iw·eps_w and the mechanical model] + x_c [cross channel]. Which input of x
carries the noise is told by the channels: noise only into T_e_hat (the mechanical model's
torque) against noise only into the switching term z (eps_w, eps_x).
The flux-gain path (K2·z into psi_hat) is not an additive part of w_r_hat; it is measured as
the change when the flux gain is forced to g = 1 (``flux_gain: unity``); at low-speed
motoring the hybrid gain is g = 1 already.

Writes noise_tf_<point>[ _fix].png and noise_tf[_fix].json beside this file.
"""

from __future__ import annotations

import argparse
import math
import time

import matplotlib

matplotlib.use("Agg")
import asmo_proto as P  # noqa: E402
import harness as H  # noqa: E402
import linear as L  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from imdrive_ros.core.params import load_params  # noqa: E402

SIG_PHASE = 0.05
SIG_AB = math.sqrt(2.0 / 3.0) * SIG_PHASE
T0, T1 = 2.5, 6.0
SEEDS = 4
F_SIN = (-20.0, 1.0, 3.0, 10.0, 30.0, 100.0, 300.0, 1000.0)
A_SIN = 0.02
NSEG = 4096
LABELS = {
    0: {
        "wr": "w_r_hat (total)",
        "d_p": "proportional K_pw·eps_w",
        "x": "integrator x (K_iw·eps_w + mech. model)",
        "d_c": "cross channel x_c",
    },
    1: {"wr": "w_r_hat (total)", "d_p": "direct k1·m_r", "x": "observer state x"},
}


def points(p):
    T = p.motor.T_rated
    n30 = 30.0 / 1440.0 * p.motor.n_rated
    n300 = 300.0 / 1440.0 * p.motor.n_rated
    return {
        "30rpm_load": (n30, T),
        "300rpm_regen": (n300, -T),
    }


def recording(p, n_rpm, T_L):
    sc = H.scenario(
        p,
        f"tf_{n_rpm:g}_{T_L:g}",
        T1,
        [(0.0, 0.0), (0.3, 0.0), (0.8, n_rpm)],
        [(0.0, 0.0), (1.2, 0.0), (1.2, T_L)],
        [("steady", T0, T1)],
    )
    return H.record(p, sc)


def replay_diag(rec, opt, add=None, channel="all"):
    """Replay with the prototype; outputs per sample: w_r_hat and the paths (rad/s elec)."""
    est = P.ProtoASMO(rec.params, **opt)
    law = int(est._c[P.C.law])
    names = L.OUTPUTS[law]
    idx = [getattr(P.S, n) for n in names]
    i_list = rec.i_ab.tolist()
    v_list = rec.v_ab.tolist()
    add_list = add.tolist() if add is not None else None
    out = np.empty((len(i_list), len(idx)))
    st = est._st
    for k in range(len(i_list)):
        i = i_list[k]
        if add_list is not None:
            d = add_list[k]
            if channel == "all":
                i = i + d
            elif channel == "Z":
                est.add_Z = d
            elif channel == "T":
                est.add_T = d
            elif channel == "W":
                est.add_W = d
        est.correct(i)
        est.predict(v_list[k])
        out[k] = st[idx]
    return out, names


def welch(x, fs):
    """One-sided PSD per Hz (Hann, 50 % overlap) of the columns of x."""
    n = NSEG
    w = np.hanning(n)
    scale = 1.0 / (fs * np.sum(w * w))
    segs = range(0, x.shape[0] - n + 1, n // 2)
    acc = 0.0
    for s in segs:
        X = np.fft.rfft((x[s : s + n] - x[s : s + n].mean(axis=0)) * w[:, None], axis=0)
        acc = acc + np.abs(X) ** 2
    psd = acc / len(segs) * scale
    psd[1:-1] *= 2.0
    return np.fft.rfftfreq(n, 1.0 / fs), psd


def analyse(p, tag, n_rpm, T_L, opt):
    fs = 1.0 / p.drive.T_s
    conv = H.RPM / p.motor.n_p  # rad/s electrical -> rpm mechanical
    rec = recording(p, n_rpm, T_L)
    op = L.operating_point(p, n_rpm, T_L)
    f_e = op["w_e"] / (2 * math.pi)
    M = L.Map(p, op, **opt)
    M.fixed_point()
    lam = np.log(np.linalg.eigvals(M.linearise()[0]).astype(complex)) / p.drive.T_s
    ABCD = {ch: M.jac(channel=ch) for ch in L.CHANNELS}
    f = np.geomspace(0.3, 0.5 * fs, 600)
    Hf = {ch: L.freq_response(*ABCD[ch], f, p.drive.T_s) for ch in L.CHANNELS}
    pred_psd = L.psd_white(Hf["all"], SIG_AB, p.drive.T_s) * conv**2
    pred_rms = {
        ch: (L.rms_white(*ABCD[ch], SIG_AB, p.drive.T_s) * conv).tolist() for ch in L.CHANNELS
    }
    # measured: white noise, difference to the noise-free replay
    base, names = replay_diag(rec, opt)
    m = (rec.t >= T0) & (rec.t <= T1)
    rng = np.random.default_rng(7)
    meas_rms = {}
    psds = []
    for ch in L.CHANNELS:
        diffs = []
        for _ in range(SEEDS if ch == "all" else 1):
            d = (rng.standard_normal(rec.t.size) + 1j * rng.standard_normal(rec.t.size)) * SIG_AB
            y, _ = replay_diag(rec, opt, d, ch)
            diffs.append((y - base)[m] * conv)
        meas_rms[ch] = np.sqrt(np.mean(np.concatenate(diffs) ** 2, axis=0)).tolist()
        if ch == "all":
            for dd in diffs:
                fw, ps = welch(dd, fs)
                psds.append(ps)
    meas_psd = np.mean(psds, axis=0)
    # sinusoids
    t = rec.t
    sin_meas = []
    for fsync in F_SIN:
        d = A_SIN * np.exp(2j * math.pi * (f_e + fsync) * t)
        y, _ = replay_diag(rec, opt, d)
        dy = (y - base)[m]
        ph = np.exp(-2j * math.pi * fsync * t[m])
        amp = 2.0 * np.abs(np.mean(dy * ph[:, None], axis=0)) if fsync != 0 else 0
        sin_meas.append((amp * conv / A_SIN).tolist())
    Hs = L.freq_response(*ABCD["all"], np.array(F_SIN), p.drive.T_s)
    sin_pred = (L.sinusoid_gain(Hs) * conv).tolist()
    # flux-gain path: the same point with g = 1 forced
    unity = None
    if p.estimator.flux_gain != "unity":
        pu = load_params(p.flat(), {"estimator.flux_gain": "unity"})
        Mu = L.Map(pu, op, **opt)
        Mu.fixed_point()
        unity = (L.rms_white(*Mu.linearise(), SIG_AB, p.drive.T_s) * conv).tolist()
    slow = sorted(lam, key=lambda z: -z.real)
    res = {
        "point": tag,
        "n_rpm": n_rpm,
        "T_L": T_L,
        "f_e_hz": f_e,
        "outputs": list(names),
        "fixed_point_residual": M.resid,
        "slowest_poles": [[z.real, z.imag] for z in slow[:6]],
        "predicted_rms_rpm": pred_rms,
        "measured_rms_rpm": meas_rms,
        "predicted_rms_with_g1_rpm": unity,
        "sinusoid_f_sync_hz": list(F_SIN),
        "sinusoid_gain_pred_rpm_per_A": sin_pred,
        "sinusoid_gain_meas_rpm_per_A": sin_meas,
    }
    return res, (f, pred_psd, fw, meas_psd, names)


def chain(p):
    """The brief's back-of-envelope, measured link by link (shipped law, 30 rpm rated load,
    white noise sigma_ab per alpha-beta component): RMS per component of the current error
    e_i, of z = K1 sat(e_i/Phi), of z_f, and of the proportional path K_pw·eps_w (rpm)."""
    n = 30.0 / 1440.0 * p.motor.n_rated
    rec = recording(p, n, p.motor.T_rated)
    m = (rec.t >= T0) & (rec.t <= T1)
    rng = np.random.default_rng(11)
    d = (rng.standard_normal(rec.t.size) + 1j * rng.standard_normal(rec.t.size)) * SIG_AB
    cols = {}
    for tag, add in (("clean", None), ("noisy", d)):
        est = P.ProtoASMO(p)
        st = est._st
        i_list = (rec.i_ab if add is None else rec.i_ab + add).tolist()
        v_list = rec.v_ab.tolist()
        y = np.empty((len(i_list), 4))
        for k in range(len(i_list)):
            ih = complex(st[P.S.i_re], st[P.S.i_im])
            est.correct(i_list[k])
            y[k] = ((i_list[k] - ih).real, st[P.S.z_re], st[P.S.zf_re], st[P.S.d_p])
            est.predict(v_list[k])
        cols[tag] = y
    dy = (cols["noisy"] - cols["clean"])[m]
    rms = np.sqrt(np.mean(dy**2, axis=0))
    out = {
        "sigma_ab": SIG_AB,
        "e_i_rms": rms[0],
        "z_rms": rms[1],
        "z_f_rms": rms[2],
        "proportional_path_rpm": rms[3] / p.motor.n_p * H.RPM,
    }
    print(
        f"chain (shipped, 30 rpm loaded): sigma_ab {SIG_AB:.4f} A -> e_i {rms[0]:.4f} A, "
        f"z {rms[1]:.0f} A/s, z_f {rms[2]:.1f} A/s, K_pw·eps_w {out['proportional_path_rpm']:.2f} rpm"
    )
    return out


def plot(res, curves, law, png):
    f, pp, fw, pm, names = curves
    fig, ax = plt.subplots(1, 2, figsize=(14, 5.5))
    cols = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for j, n in enumerate(names):
        ax[0].loglog(f, pp[:, j], color=cols[j], lw=1.6, label=f"{LABELS[law][n]} predicted")
        ax[0].loglog(fw[1:], pm[1:, j], color=cols[j], lw=0.7, alpha=0.8, ls="--")
    ax[0].plot([], [], "k--", lw=0.7, label="measured (dashed, same colour)")
    ax[0].set_xlabel("frequency of w_hat (Hz)")
    ax[0].set_ylabel("one-sided PSD (rpm²/Hz)")
    ax[0].set_title(
        f"{res['point']}: white current noise 0.05 A/phase; RMS pred/meas "
        f"{res['predicted_rms_rpm']['all'][0]:.2f}/{res['measured_rms_rpm']['all'][0]:.2f} rpm",
        fontsize=9,
    )
    ax[0].set_xlim(0.5, 5000)
    ax[0].legend(fontsize=7)
    ax[0].grid(alpha=0.3, which="both")
    fsy = np.array(res["sinusoid_f_sync_hz"])
    gp = np.array(res["sinusoid_gain_pred_rpm_per_A"])
    gm = np.array(res["sinusoid_gain_meas_rpm_per_A"])
    for j, n in enumerate(names):
        ax[1].semilogy(np.abs(fsy), gp[:, j], "o-", color=cols[j], ms=4, label=LABELS[law][n])
        ax[1].semilogy(np.abs(fsy), gm[:, j], "x", color=cols[j], ms=9)
    ax[1].set_xscale("log")
    ax[1].set_xlabel(
        "|f - f_e| (Hz): sync-frame frequency of the injected phasor (-20 Hz: negative)"
    )
    ax[1].set_ylabel("gain (rpm per A of current phasor)")
    ax[1].set_title("sinusoid injection: o-line predicted, x measured", fontsize=9)
    ax[1].legend(fontsize=7)
    ax[1].grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(png, dpi=95)
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument(
        "--fix", action="store_true", help="the prototype fix instead of the shipped law"
    )
    ap.add_argument("--motor", default="seed", choices=("seed", "2p2"))
    a = ap.parse_args()
    t0 = time.perf_counter()
    p = H.params(*(H.MOTOR_2P2 if a.motor == "2p2" else H.SEED_MOTOR))
    # the fix at the bandwidth its noise estimate settles at for 0.05 A (adaptation frozen
    # there, so that prediction and measurement see the same linear observer)
    opt = {"law": 1, "adapt": False} if a.fix else {}
    suffix = ("_fix" if a.fix else "") + ("_2p2" if a.motor == "2p2" else "")
    out = {}
    for tag, (n, T) in points(p).items():
        res, curves = analyse(p, tag, n, T, opt)
        out[tag] = res
        plot(res, curves, 1 if a.fix else 0, H.OUT / f"noise_tf_{tag}{suffix}.png")
        print(f"\n{tag} (f_e = {res['f_e_hz']:.2f} Hz), outputs {res['outputs']}")
        for ch in L.CHANNELS:
            pr = " ".join(f"{v:6.2f}" for v in res["predicted_rms_rpm"][ch])
            me = " ".join(f"{v:6.2f}" for v in res["measured_rms_rpm"][ch])
            print(f"  noise into {ch:<3}: RMS predicted [{pr}]  measured [{me}] rpm")
        if res["predicted_rms_with_g1_rpm"]:
            print(
                f"  with g = 1 forced, predicted: {np.round(res['predicted_rms_with_g1_rpm'], 2)}"
            )
        print("  slowest poles (1/s):", [f"{r:.2f}{i:+.2f}j" for r, i in res["slowest_poles"][:4]])
        for fs_, gp, gm in zip(
            res["sinusoid_f_sync_hz"],
            res["sinusoid_gain_pred_rpm_per_A"],
            res["sinusoid_gain_meas_rpm_per_A"],
        ):
            print(
                f"  sinusoid {fs_:+7.1f} Hz: w_hat gain pred {gp[0]:8.1f}  meas {gm[0]:8.1f} rpm/A"
            )
        print(f"  [{time.perf_counter() - t0:.0f} s]", flush=True)
    extra = {} if a.fix else {"chain": chain(p)}
    H.write_json(f"noise_tf{suffix}.json", {"sigma_phase": SIG_PHASE, "points": out, **extra})
    print(f"wall {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
