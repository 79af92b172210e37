"""Design-choice evidence "(13) or g = 1?" for the ASMO flux gain (closed loop, our code).

**First round (the ASMO's speed law before issue 9): runs only at commit 72e30cb**
(``git worktree add /tmp/r1 72e30cb``, then run it there); it reads state fields and
parameters the current ASMO no longer has. Kept, not ported, as the record of
docs/asmo_gain_choice.md; the current code's evidence is listed in docs/evidence/README.md.

Run on demand (not a test; ~2-3 min on one core):
    .venv/bin/python docs/evidence/gain_choice.py
Writes docs/evidence/gain_choice.md, gain_choice.json and gc_*.png (used by
docs/asmo_gain_choice.md).

Variants (estimator.flux_gain):
  scheduled      eq. (13), the default
  unity          g = 1 (K2 = 0)
  hybrid         g = 1 at low-frequency motoring, (13) elsewhere, K2 low-passed (asmo.py)
  scheduled_lp   EXPERIMENT, not a parameter choice: (13) with the same first-order low-pass
                 of K2 at lambda0 as the hybrid (a wrapper around the compiled correction),
                 to separate the effect of the blend from that of the low-pass.

Metrics (design note §5.4): e = w_m_hat - w_m in rpm, signed mean and max |e| per steady
window. Diverged ("DIV") = the run stopped with an error, or |e| > 300 rpm anywhere, or a
non-finite estimate. "ctl" = the drive lost control (mean |w_m - w_m_ref| > 50 rpm over the
last window) without the estimate diverging.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from imdrive_ros.core.inverter import CurrentSensor  # noqa: E402
from imdrive_ros.core.lockstep import Drive, lockstep_sample  # noqa: E402
from imdrive_ros.core.metrics import window_stats  # noqa: E402
from imdrive_ros.core.observers import asmo as A  # noqa: E402
from imdrive_ros.core.params import load_params  # noqa: E402
from imdrive_ros.core.scenario import load_scenario, parse_scenario  # noqa: E402
from imdrive_ros.sim import rpm, simulate  # noqa: E402

N_RATED, T_RATED = 1440.0, 7.2
VARIANTS = ("scheduled", "unity", "hybrid", "scheduled_lp")
LABEL = {"scheduled": "(13)", "unity": "g=1", "hybrid": "hybrid", "scheduled_lp": "(13)+LP*"}
DIV_RPM = 300.0
NOTES: list[str] = []


# ------------------------------------------------------------------ drive construction
def _params(gain: str, tries: int = 20):
    """load_params, retried: other engineers edit the YAML/SPECS pair while this runs."""
    for k in range(tries):
        try:
            return load_params({"estimator.flux_gain": gain})
        except Exception as exc:  # noqa: BLE001
            if k == tries - 1:
                raise
            print(f"  load_params failed ({exc!s:.80}), retrying in 5 s", flush=True)
            time.sleep(5)


_PARAMS = {}


def params_for(variant: str):
    gain = "scheduled" if variant == "scheduled_lp" else variant
    if gain not in _PARAMS:
        _PARAMS[gain] = _params(gain)
    return _PARAMS[gain]


def _make_lp_kernel():
    """(13) with K2 low-passed at lambda0: wraps the compiled correction of asmo.py."""
    corr = A.asmo_correct
    S_K2_RE, S_K2_IM, C_TS, C_LAMBDA0 = (
        A.ASMO_STATE.K2_re,
        A.ASMO_STATE.K2_im,
        A.ASMO_CONST.T_s,
        A.ASMO_CONST.lambda0,
    )

    def correct_lp(st, c, i_re, i_im, gate_open):
        k2r = st[S_K2_RE]
        k2i = st[S_K2_IM]
        res = corr(st, c, i_re, i_im, gate_open)
        if gate_open:
            a = min(c[C_TS] * c[C_LAMBDA0], 1.0)
            st[S_K2_RE] = k2r + a * (st[S_K2_RE] - k2r)
            st[S_K2_IM] = k2i + a * (st[S_K2_IM] - k2i)
        return res

    try:
        import numba

        return numba.njit(correct_lp)
    except ImportError:  # pragma: no cover
        return correct_lp


_LP = None


def make_drive(variant: str, sensored: bool, sensor_spec=None) -> tuple:
    global _LP
    p = params_for(variant)
    s = sensor_spec
    sensor = CurrentSensor(s.noise_std, s.offset, s.quantum, s.seed) if s else CurrentSensor()
    d = Drive(p, sensored, sensor)
    est = d.estimator.estimator
    if variant == "hybrid" and est.vectors().c[A.ASMO_CONST.flux_gain] != 2.0:
        note = (
            "ASMO.__init__ does not map flux_gain 'hybrid' to C_SCHED = 2 yet (it runs "
            "as g = 1 without it); the script sets C_SCHED = 2 itself."
        )
        if note not in NOTES:
            NOTES.append(note)
            print("NOTE:", note, flush=True)
        est.vectors().c[A.ASMO_CONST.flux_gain] = 2.0
    if variant == "scheduled_lp":
        if _LP is None:
            _LP = _make_lp_kernel()
        est._correct = _LP
    return p, d


# ------------------------------------------------------------------ scenarios
def scen_text(name, n, TL, *, t_end=2.5, t_load=1.0, noise=0.0, windows=None):
    t_ramp = 0.3 + max(abs(n) / 3000.0, 0.1)
    win = windows or [
        ("noload", round(t_ramp + 0.2, 3), t_load),
        ("loaded", round(t_load + 0.6, 3), t_end),
    ]
    wtxt = "\n".join(f"    - {{name: {w}, t0: {a}, t1: {b}}}" for w, a, b in win)
    return f"""scenario:
  name: {name}
  description: "gain_choice.py: {n} rpm, load ramped to {TL} N*m over {t_load}-{t_load + 0.1} s"
  t_end: {t_end}
  speed_reference: [[0.0, 0.0], [0.3, 0.0], [{t_ramp}, {float(n)}]]
  load_torque: [[0.0, 0.0], [{t_load}, 0.0], [{t_load + 0.1}, {float(TL)}]]
  sensor: {{noise_std: {noise}, offset: [0.0, 0.0, 0.0], quantum: 0.0, seed: 1}}
  windows:
{wtxt}
"""


def scen(name, n, TL, **kw):
    return parse_scenario(
        scen_text(name, n, TL, **kw),
        n_rated_rpm=N_RATED,
        T_rated=T_RATED,
        source=f"gain_choice.py:{name}",
    )


def shipped(name):
    return load_scenario(name, n_rated_rpm=N_RATED, T_rated=T_RATED)


def with_noise(name, sigma=0.05):
    s = shipped(name)
    txt = s.text.replace("noise_std: 0.0,", f"noise_std: {sigma},")
    assert txt != s.text, name
    return parse_scenario(
        txt, n_rated_rpm=N_RATED, T_rated=T_RATED, source=f"{name} with noise {sigma} A"
    )


# ------------------------------------------------------------------ one closed-loop run
TRACES: dict = {}


def run(variant, scenario, sensored=False, keep=None):
    p, d = make_drive(variant, sensored, scenario.sensor)
    r = simulate(p, scenario, sensored, drive=d)
    e = rpm(r["w_m_hat"] - r["w_m"])
    finite = bool(np.all(np.isfinite(e)))
    emax = float(np.nanmax(np.abs(e))) if e.size else math.nan
    complete = r.n == scenario.n_samples(p.drive.T_s)
    div = (r.error is not None) or (not finite) or (emax > DIV_RPM) or not complete
    wins = {}
    for w in scenario.windows:
        st = window_stats(r.t, e, w.t0, w.t1)
        wins[w.name] = (st.mean, st.max_abs)
    last = scenario.windows[-1] if scenario.windows else None
    ctl = False
    if last is not None and not div:
        m = (r.t >= last.t0) & (r.t <= last.t1)
        ctl = bool(np.mean(np.abs(rpm(r["w_m"][m] - r["w_m_ref"][m]))) > 50.0)
    if keep is not None:
        TRACES[keep] = {
            "t": r.t[::10],
            "e": e[::10],
            "w_m": rpm(r["w_m"][::10]),
            "psi": np.hypot(r["psi_r_a"], r["psi_r_b"])[::10],
            "psi_hat": np.hypot(r["psi_r_hat_a"], r["psi_r_hat_b"])[::10],
        }
    return {"div": bool(div), "ctl": ctl, "error": r.error, "emax": emax, "windows": wins}


def fmt(res, win=None):
    if res["div"]:
        return "**DIV**"
    ws = res["windows"]
    keys = [win] if win else list(ws)
    txt = " / ".join(f"{ws[k][0]:+.2f} ({ws[k][1]:.1f})" for k in keys)
    last = list(ws)[-1] if ws else None
    return txt + (" ctl" if res["ctl"] and (win is None or win == last) else "")


# ------------------------------------------------------------------ wrong initial flux
def wrong_flux(variant, n, scale, t_inj=1.2, t_after=1.5):
    """Sensored, no load: psi_hat scaled at t_inj in steady state; time to stay within 1 %."""
    name = f"wf_{n}"
    s = scen(
        name,
        n,
        0.0,
        t_end=t_inj + t_after,
        t_load=t_inj + t_after - 0.1,
        windows=[("w", 0.9, t_inj)],
    )
    p, d = make_drive(variant, True)
    T_s = p.drive.T_s
    N = s.n_samples(T_s)
    w_ref = s.speed_reference_samples(T_s).tolist()
    k_inj = int(round(t_inj / T_s))
    est = d.estimator.estimator
    rel = np.full(N, np.nan)
    ew = np.full(N, np.nan)
    dw = np.full(N, np.nan)
    err = None
    for k in range(N):
        try:
            io = lockstep_sample(d, w_ref[k], 0.0)
        except (ValueError, FloatingPointError) as exc:
            err = str(exc)
            break
        psi = io.plant.psi_r_ab
        rel[k] = abs(io.estimate.psi_r_ab - psi) / abs(psi) if abs(psi) > 0 else np.nan
        ew[k] = rpm(io.estimate.w_m - io.plant.w_m)
        dw[k] = rpm(io.plant.w_m - w_ref[k])
        if k == k_inj:
            ph = complex(
                est.vectors().st[A.ASMO_STATE.psi_re], est.vectors().st[A.ASMO_STATE.psi_im]
            )
            est.set_state(psi_r_ab=scale * ph)
    after = rel[k_inj + 1 :]
    base = float(np.nanmax(rel[int(0.9 / T_s) : k_inj + 1]))
    bad = np.flatnonzero(~(after < 0.01))
    if err is not None or not np.all(np.isfinite(after)):
        t_conv = math.nan
    elif bad.size == 0:
        t_conv = 0.0
    elif bad[-1] == after.size - 1:
        t_conv = math.inf
    else:
        t_conv = (bad[-1] + 1) * T_s
    t = np.arange(N) * T_s
    TRACES[f"wf/{variant}/{n}/{scale}"] = {"t": t[k_inj + 1 :: 5] - t_inj, "rel": after[::5]}
    return {
        "t_conv": t_conv,
        "base": base,
        "ew_max": float(np.nanmax(np.abs(ew[k_inj:]))),
        "dw_max": float(np.nanmax(np.abs(dw[k_inj:]))),
        "error": err,
    }


def fmt_t(x):
    if math.isnan(x):
        return "error"
    if math.isinf(x):
        return "> 1.5 s"
    return f"{x * 1e3:.0f} ms"


# ------------------------------------------------------------------ main
def main():
    t0 = time.perf_counter()
    results: dict = {"A": {}, "B": {}, "C": {}, "D": {}}

    # A. shipped scenarios, sensorless
    A_cases = ["S1", "S2", "S3", "S4", "S6", "S5a", "S5b", "S5c", "S5d", "S5e", "S5f", "S5g"]
    for name in A_cases:
        s = shipped(name)
        results["A"][name] = {
            v: run(v, s, keep=f"A/{name}/{v}" if name in ("S5g", "S6") else None) for v in VARIANTS
        }
        print(f"A {name} done {time.perf_counter() - t0:.0f} s", flush=True)

    # B. regeneration (and motoring counterparts), sensored and sensorless
    B_cases = []
    for n in (150, 300, 600):
        for TL in (-3.6, -7.2):
            B_cases.append((f"regen {n} rpm {TL:+.1f} N m", scen(f"R{n}_{TL}", n, TL)))
    B_cases.append(("regen 30 rpm -1.8 N m", scen("R30_-1.8", 30, -1.8)))
    B_cases.append(
        (
            "regen 30 rpm -3.0 N m, 8 s",
            scen(
                "R30_-3.0_long",
                30,
                -3.0,
                t_end=8.0,
                windows=[("early", 1.7, 3.0), ("late", 7.0, 8.0)],
            ),
        )
    )
    for n in (150, 300, 600, 1440):
        B_cases.append((f"motoring {n} rpm +7.2 N m", scen(f"M{n}", n, 7.2)))
    for label, s in B_cases:
        row = {}
        for sens in (True, False):
            for v in VARIANTS:
                keep = f"B/{label}/{v}/{sens}" if label.startswith("regen 300 rpm -7.2") else None
                row[f"{v}/{'sensored' if sens else 'sensorless'}"] = run(v, s, sens, keep=keep)
        results["B"][label] = row
        print(f"B {label} done {time.perf_counter() - t0:.0f} s", flush=True)

    # C. current noise sigma = 0.05 A, sensorless
    C_cases = [
        ("S1 + noise", with_noise("S1")),
        ("S3 + noise", with_noise("S3")),
        ("S4 + noise", with_noise("S4")),
        ("S5g", shipped("S5g")),
        ("150 rpm rated + noise", scen("M150n", 150, 7.2, noise=0.05)),
        ("300 rpm rated + noise", scen("M300n", 300, 7.2, noise=0.05)),
        ("S6 + noise", with_noise("S6")),
    ]
    for label, s in C_cases:
        results["C"][label] = {v: run(v, s) for v in VARIANTS}
        print(f"C {label} done {time.perf_counter() - t0:.0f} s", flush=True)

    # D. wrong initial rotor flux, sensored, no load
    for n in (1440, 300, 30):
        for scale in (0.7, 1.3):
            results["D"][f"{n} rpm x{scale}"] = {v: wrong_flux(v, n, scale) for v in VARIANTS}
        print(f"D {n} rpm done {time.perf_counter() - t0:.0f} s", flush=True)

    wall = time.perf_counter() - t0
    write_outputs(results, wall, A_cases)
    print(f"total {time.perf_counter() - t0:.0f} s")


def write_outputs(results, wall, A_cases):
    V = VARIANTS
    sys.path.insert(0, str(HERE))
    from pole_map import provenance

    L = [
        "# Flux-gain choice: closed-loop measurements (generated by gain_choice.py)",
        "",
        provenance(),
        "",
        "Cells: signed mean of e = w_m_hat - w_m (max |e|) in rpm per steady window; "
        "**DIV** = diverged (run error, |e| > 300 rpm, or non-finite); ctl = control lost "
        "(true speed > 50 rpm off its reference in the last window). (13)+LP* is an "
        "experiment (eq. (13) with the hybrid's low-pass on K2), not a parameter choice. "
        f"Wall time {wall:.0f} s.",
        "",
    ]
    if NOTES:
        L += ["Notes: " + " ".join(NOTES), ""]
    L += [
        "## A. Shipped scenarios, sensorless (noise-free except S5g)",
        "",
        "| scenario | window | " + " | ".join(LABEL[v] for v in V) + " |",
        "|---|---|" + "---|" * len(V),
    ]
    for name in A_cases:
        row = results["A"][name]
        wnames = list(next(iter(row.values()))["windows"]) or ["-"]
        for w in wnames:
            cells = []
            for v in V:
                r = row[v]
                cells.append("**DIV**" if r["div"] else fmt(r, w) if r["windows"] else "-")
            L.append(f"| {name} | {w} | " + " | ".join(cells) + " |")
    L += [
        "",
        "## B. Regeneration and motoring (load ramped at 1.0-1.1 s; window 'loaded' "
        "1.6-2.5 s, or early/late)",
        "",
        "| case | mode | " + " | ".join(LABEL[v] for v in V) + " |",
        "|---|---|" + "---|" * len(V),
    ]
    for label, row in results["B"].items():
        for mode in ("sensored", "sensorless"):
            cells = []
            for v in V:
                r = row[f"{v}/{mode}"]
                if r["div"]:
                    cells.append("**DIV**")
                else:
                    ws = r["windows"]
                    keys = [k for k in ws if k != "noload"]
                    cells.append(
                        " / ".join(f"{ws[k][0]:+.2f} ({ws[k][1]:.1f})" for k in keys)
                        + (" ctl" if r["ctl"] else "")
                    )
            L.append(f"| {label} | {mode} | " + " | ".join(cells) + " |")
    L += [
        "",
        "## C. Current noise sigma = 0.05 A per phase, sensorless",
        "",
        "| case | windows | " + " | ".join(LABEL[v] for v in V) + " |",
        "|---|---|" + "---|" * len(V),
    ]
    for label, row in results["C"].items():
        wn = " / ".join(next(iter(row.values()))["windows"])
        L.append(f"| {label} | {wn} | " + " | ".join(fmt(row[v]) for v in V) + " |")
    L += [
        "",
        "## D. Wrong initial rotor flux (sensored, no load): time until "
        "|psi_hat - psi|/|psi| stays < 1 %",
        "",
        "Cells: time (largest |w_m_hat - w_m| after the step, rpm). Design pole of (13): "
        "ln(0.3/0.01)/lambda0 = 64 ms.",
        "",
        "| case | " + " | ".join(LABEL[v] for v in V) + " |",
        "|---|" + "---|" * len(V),
    ]
    for label, row in results["D"].items():
        L.append(
            f"| {label} | "
            + " | ".join(f"{fmt_t(row[v]['t_conv'])} ({row[v]['ew_max']:.0f})" for v in V)
            + " |"
        )
    base = max(r["base"] for row in results["D"].values() for r in row.values())
    L += ["", f"Largest steady relative flux error before the step (all cases): {base:.4f}.", ""]
    (HERE / "gain_choice.md").write_text("\n".join(L) + "\n")
    print("\n".join(L))

    def clean(o):
        if isinstance(o, dict):
            return {str(k): clean(v) for k, v in o.items()}
        if isinstance(o, (list, tuple)):
            return [clean(x) for x in o]
        if isinstance(o, float) and not math.isfinite(o):
            return str(o)
        return o

    (HERE / "gain_choice.json").write_text(json.dumps(clean(results), indent=1))
    plots()


def plots():
    colors = {"scheduled": "C0", "unity": "C3", "hybrid": "C2", "scheduled_lp": "C1"}
    # regeneration 300 rpm -7.2 N m, sensored and sensorless
    key = "B/regen 300 rpm -7.2 N m"
    fig, axs = plt.subplots(2, 2, figsize=(13, 7), sharex=True, constrained_layout=True)
    for col, sens in enumerate((True, False)):
        for v in VARIANTS:
            tr = TRACES.get(f"{key}/{v}/{sens}")
            if tr is None:
                continue
            axs[0, col].plot(tr["t"], np.clip(tr["e"], -400, 400), color=colors[v], label=LABEL[v])
            axs[1, col].plot(tr["t"], tr["psi_hat"], color=colors[v], label=f"|psi_hat| {LABEL[v]}")
        tr = TRACES.get(f"{key}/scheduled/{sens}")
        if tr is not None:
            axs[1, col].plot(tr["t"], tr["psi"], "k--", lw=1, label="|psi_r| true ((13) run)")
        axs[0, col].set_title(
            f"300 rpm, T_L -> -7.2 N m at 1.0-1.1 s, {'sensored' if sens else 'sensorless'}"
        )
        axs[0, col].set_ylabel("w_m_hat - w_m [rpm] (clipped +-400)")
        axs[1, col].set_ylabel("rotor flux [Wb]")
        axs[1, col].set_xlabel("t [s]")
        axs[1, col].set_ylim(0, 1.2)
        for ax in axs[:, col]:
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
    fig.savefig(HERE / "gc_regen_300rpm.png", dpi=110)
    plt.close(fig)
    # noise S5g and S6
    fig, axs = plt.subplots(1, 2, figsize=(13, 4.2), constrained_layout=True)
    for ax, name in zip(axs, ("S5g", "S6")):
        for v in VARIANTS:
            tr = TRACES.get(f"A/{name}/{v}")
            if tr is not None:
                e = np.clip(tr["e"], -100, 100)
                if name == "S5g":  # 20 ms moving average (traces kept every 1 ms)
                    e = np.convolve(e, np.ones(20) / 20, mode="same")
                ax.plot(tr["t"], e, color=colors[v], lw=1.0, label=LABEL[v])
        ax.set_title(
            f"{name}: w_m_hat - w_m [rpm] (clipped +-100"
            + ("; 20 ms moving average, sigma = 0.05 A)" if name == "S5g" else ")")
        )
        ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.savefig(HERE / "gc_noise_S5g_S6.png", dpi=110)
    plt.close(fig)
    # wrong initial flux
    fig, axs = plt.subplots(
        2, 3, figsize=(15, 7), sharex=True, sharey=True, constrained_layout=True
    )
    for col, n in enumerate((1440, 300, 30)):
        for row, scale in enumerate((0.7, 1.3)):
            ax = axs[row, col]
            for v in VARIANTS:
                tr = TRACES.get(f"wf/{v}/{n}/{scale}")
                if tr is not None:
                    ax.semilogy(
                        tr["t"], np.maximum(tr["rel"], 1e-5), color=colors[v], label=LABEL[v]
                    )
            ax.axhline(0.01, color="k", lw=0.8, ls="--")
            ax.set_title(f"{n} rpm, psi_hat x {scale} (sensored, no load)")
            ax.grid(alpha=0.3, which="both")
            ax.set_ylim(1e-4, 2)
    for ax in axs[-1]:
        ax.set_xlabel("t after the step [s]")
    for ax in axs[:, 0]:
        ax.set_ylabel("|psi_hat - psi| / |psi|")
    axs[0, 0].legend(fontsize=8)
    fig.savefig(HERE / "gc_wrong_flux.png", dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
