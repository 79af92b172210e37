"""The fair comparison's verdicts on the test set (issue 12, docs/tuning.md): the goals
judged per steady window of every test case, from the shipped configuration of each
observer (its tuned values where they beat its defaults on validation, else its defaults).

Per window, f_e is the median over the observers of the window's stator frequency (the
controller's, ``win_f_e_hz``; the same for every observer in a sensored case). Windows with
0.5 Hz <= |f_e| <= 5 Hz are judged, taking the strictest reading of the goals: against the
best of the *other* observers in each measure separately,

- **rms**: the ASMO's window RMS <= max(1.1·best, best + 0.1 rpm), best = the lowest window
  RMS of the others;
- **run_max**: the ASMO's whole-run max (once per case) <= the lowest of the others';
- **mras**: the ASMO's window RMS at least 5x lower than the MRAS's (a diverged MRAS counts
  as met).

A diverged case has an infinite RMS and run max. Windows with |f_e| < 0.5 Hz under load
(a load axis != 0, or a scenario window named loaded/regen) are the band: reported, not
judged.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from imdrive_ros.core.metrics import J_DIVERGED

ASMO, MRAS = "asmo", "mras"
F_LO, F_HI, F_BAND = 0.5, 5.0, 0.5


def _rms(c: dict, w: int) -> float:
    if c["J"] >= J_DIVERGED:
        return math.inf
    v = c["win_rms"][w] if w < len(c["win_rms"]) else math.nan
    return v if math.isfinite(v) else math.inf


def _run_max(c: dict) -> float:
    return math.inf if c["J"] >= J_DIVERGED or not math.isfinite(c["run_max"]) else c["run_max"]


def _loaded(c: dict, wname: str) -> bool:
    ax = c.get("axes", {})
    for k in ("load_pu", "load_Nm"):
        if k in ax:
            return ax[k] != 0.0
    return any(s in wname for s in ("loaded", "regen"))


def goals(test: dict[str, dict]) -> dict[str, Any]:
    """The verdicts from each observer's test-set score (``scores['...']['test']``)."""
    obs = list(test)
    others = [o for o in obs if o != ASMO]
    cases = {o: test[o]["cases"] for o in obs}
    n = len(cases[ASMO])
    for o in obs:
        if len(cases[o]) != n or [c["label"] for c in cases[o]] != [
            c["label"] for c in cases[ASMO]
        ]:
            raise ValueError(f"{o}: its test cases differ from the ASMO's")
    judged, band = [], []
    for i in range(n):
        a = cases[ASMO][i]
        names = a["win_names"]
        case_max_done = False
        for w, wname in enumerate(names):
            fe = [
                abs(cases[o][i]["win_f_e_hz"][w]) for o in obs if w < len(cases[o][i]["win_f_e_hz"])
            ]
            fe = [x for x in fe if math.isfinite(x)]
            f = float(np.median(fe)) if fe else math.nan
            row = {
                "label": a["label"],
                "axes": a.get("axes", {}),
                "window": wname,
                "f_e_hz": f,
                "rms": {o: _rms(cases[o][i], w) for o in obs},
                "run_max": {o: _run_max(cases[o][i]) for o in obs},
            }
            if math.isfinite(f) and f < F_BAND and _loaded(a, wname):
                band.append(row)
                continue
            if not (math.isfinite(f) and F_LO <= f <= F_HI):
                continue
            best_o = min(others, key=lambda o: row["rms"][o])
            best = row["rms"][best_o]
            ra = row["rms"][ASMO]
            row["best"] = best_o
            row["rms_ok"] = bool(ra <= max(1.1 * best, best + 0.1))
            row["mras_ratio"] = row["rms"][MRAS] / ra if ra > 0 else math.inf
            row["mras_ok"] = bool(row["mras_ratio"] >= 5.0)
            if not case_max_done:
                best_max = min(row["run_max"][o] for o in others)
                row["run_max_ok"] = bool(row["run_max"][ASMO] <= best_max)
                row["best_run_max"] = best_max
                case_max_done = True
            judged.append(row)

    def count(key):
        rows = [r for r in judged if key in r]
        return {"met": sum(r[key] for r in rows), "judged": len(rows)}

    return {
        "judged": judged,
        "band": band,
        "rms": count("rms_ok"),
        "run_max": count("run_max_ok"),
        "mras": count("mras_ok"),
    }


def _f(x: float, fmt: str = ".2f") -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "–"
    return "div." if x == math.inf else format(x, fmt)


def goals_md(g: dict[str, Any], obs: list[str]) -> str:
    """The verdicts as markdown: the counts, every window that misses, the band."""
    out = [
        f"- ASMO steady RMS within 10 % (or 0.1 rpm) of the best other observer's: "
        f"**{g['rms']['met']} of {g['rms']['judged']}** windows",
        f"- ASMO whole-run max no worse than the best other observer's: "
        f"**{g['run_max']['met']} of {g['run_max']['judged']}** cases",
        f"- ASMO steady RMS >= 5x lower than the MRAS's: "
        f"**{g['mras']['met']} of {g['mras']['judged']}** windows",
        "",
        "| case | window | f_e (Hz) | " + " | ".join(f"{o} RMS" for o in obs)
        + " | ASMO run max / best other | verdict |",
        "|---|---|---|" + "---|" * len(obs) + "---|---|",
    ]  # fmt: skip
    for r in g["judged"]:
        miss = [k for k in ("rms_ok", "run_max_ok", "mras_ok") if k in r and not r[k]]
        verdict = "met" if not miss else "misses " + ", ".join(m[:-3] for m in miss)
        rm = (
            f"{_f(r['run_max'][ASMO])} / {_f(r['best_run_max'])}"
            if "run_max_ok" in r
            else "(above)"
        )
        axes = ", ".join(f"{k}={v}" for k, v in r["axes"].items() if k not in ("noise_std", "seed"))
        out.append(
            f"| {r['label']} ({axes}) | {r['window']} | {_f(r['f_e_hz'])} | "
            + " | ".join(_f(r["rms"][o]) for o in obs)
            + f" | {rm} | {verdict} |"
        )
    if g["band"]:
        out += [
            "",
            "The band |f_e| < 0.5 Hz under load (reported, not judged): steady RMS, rpm",
            "",
            "| case | window | f_e (Hz) | " + " | ".join(obs) + " |",
            "|---|---|---|" + "---|" * len(obs),
        ]
        for r in g["band"]:
            axes = ", ".join(
                f"{k}={v}" for k, v in r["axes"].items() if k not in ("noise_std", "seed")
            )
            out.append(
                f"| {r['label']} ({axes}) | {r['window']} | {_f(r['f_e_hz'])} | "
                + " | ".join(_f(r["rms"][o]) for o in obs)
                + " |"
            )
    return "\n".join(out) + "\n"
