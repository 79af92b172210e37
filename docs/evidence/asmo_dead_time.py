"""Issue 20: why the ASMO lost the speed under the inverter's dead time on the realistic map,
and what the dead-time voltage model (R11) does. A thin caller of the package
(docs/asmo_dead_time.md shows the outputs):

    .venv/bin/python docs/evidence/asmo_dead_time.py [--seed N]

The runs are the realistic map's draws with t_d = 2 us (``config/sweeps/realism.yaml``,
Monte Carlo seed 1 by default: the spec's own case texts), run in process with
:func:`imdrive_ros.analysis.stability.closed.simulate_with`, so that one path of the ASMO
can be switched by its constant (set by name in the constant vector): ``before`` = the
ASMO without the model (``dv_dead = 0``) and with m_lp at w_q while the gate is closed
(``mlp_a0 = T_s·w_q``), and one path changed on top of it; ``after`` = the shipped
constants. ``equiv`` runs the same draws with no dead time but the plant's R_s
multiplied by ``RS_EQ`` (the dead time's in-phase fundamental as a resistance), for the
ASMO and the two best baselines. Status per run: tripped, diverged (the sweep's
divergence rule), recovered (a loss-of-track event, R10), else ok; loss of control is not
tested here (the sweep's table has it); ``e_start``: the largest |e| until the ramp starts
(magnetising and holding zero speed, t <= 0.3 s). Writes ``docs/evidence/dead_time/paths.json``.
About 5 min here (two shared cores).
"""

from __future__ import annotations

import dataclasses
import json
import math
import statistics
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import yaml

from imdrive_ros.analysis.stability.closed import simulate_with
from imdrive_ros.analysis.sweep.case import params_of, scenario_of
from imdrive_ros.analysis.sweep.spec import expand, parse_spec
from imdrive_ros.core.metrics import RPM, divergence_time, window_stats
from imdrive_ros.core.observers.asmo import ASMO_CONST, ASMO_STATE, asmo_constants
from imdrive_ros.core.params import load_params

ROOT = Path(__file__).resolve().parents[2]
OUT = Path(__file__).resolve().parent / "dead_time"
SPEC = ROOT / "config" / "sweeps" / "realism.yaml"
_C = asmo_constants(load_params())
# the ASMO before this work: fed the command as if it were the applied voltage, and the DC
# low-pass m_lp (R6) at w_q while the gate is closed
MLP_WQ = {"mlp_a0": float(_C[ASMO_CONST.T_s] * _C[ASMO_CONST.w_q])}
BEFORE = {"dv_dead": 0.0, **MLP_WQ}
VARIANTS = {  # name: constants (one path changed on top of BEFORE), after = shipped
    "before": BEFORE,
    "before, noise estimate frozen at the prior (w_b 350 rad/s)": {**BEFORE, "s2_a": 0.0},
    "before, R_s projection (R2), (R8) off": {**BEFORE, "w_proj": 1e-9},
    "before, flux gain unity": {**BEFORE, "flux_gain": 0.0},
    "before, leak k_l 0.3": {**BEFORE, "k_l": 0.3},
    "the dead-time model (R11) alone": MLP_WQ,
    "m_lp at lambda0 while the gate is closed (R6) alone": {"dv_dead": 0.0},
    "after (shipped: both)": {},
}
# the dead time's fundamental (4/pi)·V_dc·t_d/T_s = 8.15 V, in phase with i_s, over |i_s|
# 5.5 A (no load) ... 7.5 A (rated): 1.1-1.5 ohm, R_s x1.7-2.0; the middle
RS_EQ = 1.8
T_RAMP = 0.3  # s: the map's timeline holds zero speed until here (magnetising from t = 0)
LOST_RPM = 59.0  # the rated slip, the loss-of-track test's speed error (R10)


def draws(seed: int, observers=("asmo",), t_d: float = 2e-6):
    """The map's cases of the given observers at dead time ``t_d`` (the spec's case
    texts)."""
    doc = yaml.safe_load(SPEC.read_text())
    sw = doc["sweep"]
    sw["observers"] = list(observers)
    sw["sampling"]["seed"] = seed
    spec = parse_spec(yaml.safe_dump(doc, sort_keys=False), str(SPEC), SPEC.parent)
    return [c for c in expand(spec) if dict(c.axes)["inverter.t_d"] == t_d]


def equivalent(case):
    """The case with no dead time and the plant's R_s scaled by RS_EQ."""
    p = case.params_text.replace("t_d: 2.0e-06", "t_d: 0.0")
    assert p != case.params_text
    sc = yaml.safe_load(case.scenario_text)
    for ev in sc["scenario"]["plant_events"]:
        if ev["param"] == "R_s":
            ev["scale"] *= RS_EQ
    return dataclasses.replace(case, params_text=p, scenario_text=yaml.safe_dump(sc), key="")


def run(case, const=None):
    """One case in process: status, steady mean / RMS (rpm), and the ASMO's noise estimate
    sigma_ab and bandwidth w_b at the end (nan for the baselines)."""
    p = params_of(case.params_text)
    sc = scenario_of(case, p)
    r, d = simulate_with(p, sc, const)
    with np.errstate(invalid="ignore", over="ignore"):
        e = (r.signals["w_m_hat"] - r.signals["w_m"]) * RPM
    w = sc.windows[0]
    st = window_stats(r.t, e, w.t0, w.t1)
    est = d.estimator.estimator
    lost = est.lost_events[0] if hasattr(est, "lost_events") else 0
    div = divergence_time(r.t, e) is not None or (r.error is not None and not d.inverter.tripped)
    status = "tripped" if d.inverter.tripped else "diverged" if div else (
        "recovered" if lost else "ok"
    )  # fmt: skip
    # the start: magnetising and holding zero speed until the ramp (t < T_RAMP), f_e ~ 0
    a = np.abs(e[r.t <= T_RAMP])
    a = a[np.isfinite(a)]
    e_start = float(a.max()) if a.size else math.inf
    sig = w_b = math.nan
    if case.observer == "asmo":
        sig = math.sqrt(max(float(est.vectors().st[ASMO_STATE.s2]), 0.0))
        w_b = float(est.vectors().st[ASMO_STATE.w_b])
    return {
        "status": status,
        "mean": st.mean,
        "rms": st.rms,
        "sigma_ab": sig,
        "w_b": w_b,
        "sigma_i": float(dict(case.axes)["noise_std"]),
        "e_start": e_start,
    }


def summary(res):
    c = Counter(x["status"] for x in res)
    ok = [x for x in res if x["status"] == "ok"]
    ratio = [
        x["sigma_ab"] / (math.sqrt(2.0 / 3.0) * x["sigma_i"])
        for x in res
        if x["sigma_i"] > 0.01 and math.isfinite(x["sigma_ab"])
    ]
    wb = [x["w_b"] for x in res if math.isfinite(x["w_b"])]
    return {
        "n": len(res),
        "failures": len(res) - c["ok"],
        "status": dict(c),
        "ok_rms_median": statistics.median([x["rms"] for x in ok]) if ok else math.nan,
        "sigma_hat_over_sigma_median": statistics.median(ratio) if ratio else math.nan,
        "w_b_median": statistics.median(wb) if wb else math.nan,
        "start_over_lost_rpm": sum(x["e_start"] > LOST_RPM for x in res),
        "start_max_e_median": statistics.median([x["e_start"] for x in res]),
    }


def main(argv):
    seed = int(argv[argv.index("--seed") + 1]) if "--seed" in argv else 1
    OUT.mkdir(exist_ok=True)
    out: dict = {"seed": seed, "variants": {}, "equiv": {}}
    cs = draws(seed)
    print(f"{len(cs)} draws at t_d = 2 us (seed {seed})")
    for name, const in VARIANTS.items():
        res = [run(c, const) for c in cs]
        out["variants"][name] = summary(res)
        if name == "before":
            rec = [x for x in res if x["status"] == "recovered"]
            out["before_recovered"] = {
                "n": len(rec),
                "abs_mean": sorted(round(abs(x["mean"]), 1) for x in rec),
                "rms": sorted(round(x["rms"], 1) for x in rec),
            }
        print(name, out["variants"][name], flush=True)
    for obs in ("asmo", "luenberger", "ekf"):
        cs_o = cs if obs == "asmo" else draws(seed, (obs,))
        res = [run(equivalent(c), BEFORE if obs == "asmo" else None) for c in cs_o]
        res_td = [run(c, BEFORE if obs == "asmo" else None) for c in cs_o] if obs != "asmo" else []
        out["equiv"][obs] = {
            f"t_d = 0, plant R_s x{RS_EQ}": summary(res),
            **({"t_d = 2 us": summary(res_td)} if res_td else {}),
        }
        print(obs, out["equiv"][obs], flush=True)
    for tag, const in (("before", BEFORE), ("after", {})):
        res = [run(c, const) for c in draws(seed, t_d=0.0)]
        out[f"t_d = 0 draws, {tag}"] = summary(res)
        print("t_d = 0", tag, summary(res), flush=True)
    dest = OUT / ("paths.json" if seed == 1 else f"paths_seed{seed}.json")
    dest.write_text(json.dumps(out, indent=1) + "\n")
    print("written", dest)


if __name__ == "__main__":
    main(sys.argv[1:])
