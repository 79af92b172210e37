"""The band around f_e = 0 under load (issue 9: reported, not judged; docs/asmo_ripple.md
§5.1): what the ASMO's estimate does where the fundamental model sees no speed.

    .venv/bin/python docs/evidence/ripple/band.py [--motor seed|2p2]      (~1 min)

S6 (60 rpm, rated load driving the shaft: f_e ~ 0 from 1.1 s on) closed loop sensorless,
the shipped law (prototype law 0) and the fix (the product's ASMO), as written and with
what the mechanical model cannot know there:

* ``J +20 %``: the model's J 20 % above the plant's (the plant's J scaled by 1/1.2 from 0 s);
* ``ramp``: the load ramped on slowly inside the band, -1.0 -> -1.2 p.u. over 1.6-3.0 s
  (true f_e from ~0 to ~-0.4 Hz), after the load estimate has been learnt;
* ``both``.

Closed loop the drive moves off f_e = 0 when the estimate errs (the true f_e stays within
+-0.3 Hz, not at 0), so the band is also run open loop, on sensored recordings held *at*
f_e ~ 0 (60 rpm, rated load driving the shaft, from 1.1 s; windows ``hold`` 1.4-1.9 s and
``band`` 2-10 s), noise-free and with sigma_i = 0.05 A:

* ``hold``: speed and load constant for 10 s;
* ``slide``: speed and load ramped together along f_e ~ 0 (60 -> 72 rpm, -1.0 -> -1.2 p.u.
  over 2-6 s), i.e. the load changes where nothing measures it;
* ``slide, J +20 %``: the same with the model's J 20 % above the plant's, and the ramp in
  0.5 s (2-2.5 s), so that the acceleration torque J·dw/dt is as large as the band allows.

Per run: mean / RMS of e per window, the run max, the true f_e, and e(t) in
``band_<motor>.png``. Writes ``band_<motor>.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time

import asmo_proto as P
import harness as H
import numpy as np

from imdrive_ros.core.scenario import PlantEvent

RPM = H.RPM
LABELS = ("S6", "J +20 %", "ramp", "both")


def cases(p) -> dict:
    kt = p.motor.T_rated / 7.2
    base = H.shipped_scenarios(p, ("S6",))["S6"]
    ramp = dataclasses.replace(
        base,
        load_torque=((0.0, 0.0), (1.0, 0.0), (1.1, -7.2 * kt), (1.6, -7.2 * kt), (3.0, -8.64 * kt)),
    )
    j_ev = (PlantEvent(0.0, "J", 1.0 / 1.2, 0.0),)
    return dict(
        zip(
            LABELS,
            (
                base,
                dataclasses.replace(base, plant_events=j_ev),
                ramp,
                dataclasses.replace(ramp, plant_events=j_ev),
            ),
        )
    )


def makers() -> dict:
    return {"shipped": P.factory(law=0), "fix": H.shipped("asmo")}


def true_f_e(r) -> np.ndarray:
    psi = r["psi_r_a"] + 1j * r["psi_r_b"]
    return np.gradient(np.unwrap(np.angle(psi)), r.t) / (2.0 * math.pi)


def run(p, log=print, traces: dict | None = None) -> dict:
    out = {}
    for label, sc in cases(p).items():
        for name, make in makers().items():
            r = H.closed_loop(make, p, sc)
            m = H.closed_loop_metrics(r)
            f_e = true_f_e(r)
            w = (r.t >= 1.6) & (r.t <= 3.0)
            m["f_e_hz"] = [float(f_e[w].min()), float(f_e[w].max())]
            e = (r["w_m_hat"] - r["w_m"]) * RPM
            m["e_end"] = float(e[-1])
            out[f"{label}: {name}"] = m
            if traces is not None:
                traces[(label, name)] = (r.t, e)
            log(
                f"  {label:>8} {name:>8}: "
                + "; ".join(f"{k} {v['mean']:+.2f}/{v['rms']:.2f}" for k, v in m["windows"].items())
                + f" (max {m['run_max']:.1f}, end {m['e_end']:+.2f};"
                f" f_e {m['f_e_hz'][0]:+.2f}..{m['f_e_hz'][1]:+.2f} Hz)"
                + (" DIVERGED" if m["diverged"] else ""),
            )
    return out


def open_loop_cases(p) -> dict:
    kt = p.motor.T_rated / 7.2
    s0 = [(0.0, 0.0), (0.3, 0.0), (0.5, 60.0)]
    l0 = [(0.0, 0.0), (1.0, 0.0), (1.1, -7.2 * kt)]
    j_ev = (PlantEvent(0.0, "J", 1.0 / 1.2, 0.0),)
    win = [("noload", 0.6, 1.0), ("hold", 1.4, 1.9), ("band", 2.0, 10.0)]
    specs = {
        "hold": (s0, l0, ()),
        "slide": (s0 + [(2.0, 60.0), (6.0, 72.0)], l0 + [(2.0, -7.2 * kt), (6.0, -8.64 * kt)], ()),
        "slide, J +20 %": (
            s0 + [(2.0, 60.0), (2.5, 72.0)],
            l0 + [(2.0, -7.2 * kt), (2.5, -8.64 * kt)],
            j_ev,
        ),
    }
    out = {}
    for label, (sp, ld, ev) in specs.items():
        for noise in (0.0, 0.05):
            sc = H.scenario(p, "band", 10.0, sp, ld, win, noise=noise)
            out[f"{label}, sigma {noise:g} A"] = dataclasses.replace(sc, plant_events=ev)
    return out


def run_open_loop(p, log=print, traces: dict | None = None) -> dict:
    out = {}
    for label, sc in open_loop_cases(p).items():
        rec = H.record(p, sc)
        psi = rec.psi_r_ab
        f_e = np.gradient(np.unwrap(np.angle(psi)), rec.t) / (2.0 * math.pi)
        w = rec.t >= 2.0
        for name, make in makers().items():
            r = H.replay(make(p), rec)
            m = H.run_metrics(rec.t, r["w_m_hat"], rec.w_m, r["gate"], rec.windows)
            m["f_e_hz"] = [float(np.percentile(f_e[w], 1)), float(np.percentile(f_e[w], 99))]
            e = (r["w_m_hat"] - rec.w_m) * RPM
            m["e_end"] = float(e[-1])
            out[f"{label}: {name}"] = m
            if traces is not None:
                traces[(label, name)] = (rec.t, e)
            log(
                f"  OL {label:>24} {name:>8}: "
                + "; ".join(f"{k} {v['mean']:+.2f}/{v['rms']:.2f}" for k, v in m["windows"].items())
                + f" (max {m['run_max']:.1f}, end {m['e_end']:+.2f};"
                f" f_e {m['f_e_hz'][0]:+.2f}..{m['f_e_hz'][1]:+.2f} Hz)"
            )
    return out


def plot(traces: dict, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(2, 2, figsize=(12, 7))
    for j, name in enumerate(("shipped", "fix")):
        ax = axs[0, j]
        for label in LABELS:
            t, e = traces[(label, name)]
            ax.plot(t, e, lw=0.8, label=label)
        ax.axvspan(1.6, 3.0, color="0.9", zorder=0)
        ax.set_title(f"closed loop, {name}: S6 variants")
        ax.set_ylim(-25, 25)
        ax = axs[1, j]
        for (label, n), (t, e) in traces.items():
            if n == name and label not in LABELS:
                ax.plot(t, e, lw=0.6, label=label)
        ax.axvspan(2.0, 10.0, color="0.9", zorder=0)
        ax.set_title(f"open loop at f_e ~ 0, {name}")
        ax.set_xlabel("t (s)")
        ax.set_ylim(-25, 25)
    for ax in axs.ravel():
        ax.grid(alpha=0.3)
        ax.set_ylabel("e = w_m_hat - w_m (rpm)")
    axs[0, 1].legend(fontsize=7, loc="upper left")
    axs[1, 1].legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--motor", default="seed", choices=("seed", "2p2"))
    a = ap.parse_args()
    t0 = time.perf_counter()
    p = H.params(*(H.SEED_MOTOR if a.motor == "seed" else H.MOTOR_2P2))
    traces: dict = {}
    res = run(p, traces=traces)
    ol = run_open_loop(p, traces=traces)
    plot(traces, H.OUT / f"band_{a.motor}.png")
    H.write_json(
        f"band_{a.motor}.json",
        {"closed_loop": res, "open_loop": ol, "wall_s": time.perf_counter() - t0},
    )
    print(f"wall {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
