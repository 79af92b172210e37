"""Issue 20's saturated-plant goal: S8 (main-flux saturation, docs/design.md §1.1; 1440 rpm,
rated load step), every observer, closed loop (its own speed the feedback) and open loop
(replayed on the currents and voltages of the sensored run, as `imdrive compare` replays a
recording). The error e = w_m_hat - w_m over the whole run from 0.3 s (the issue's rule):
mean, RMS and max |e|; the goal is the ASMO's whole-run RMS <= 1.1 x the best baseline's.
A thin caller of the package:

    .venv/bin/python docs/evidence/asmo_s8.py

Writes ``docs/evidence/robust/s8.json`` and prints the table (docs/asmo_robustness.md §12).
A few seconds here.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from imdrive_ros.analysis.sweep.case import _closed_loop, _replay
from imdrive_ros.core.metrics import RPM
from imdrive_ros.core.params import Params
from imdrive_ros.core.registry import COMPARED
from imdrive_ros.core.scenario import load_run

OUT = Path(__file__).resolve().parent / "robust"
T0 = 0.3  # s: the start of the error


def stats(t: np.ndarray, w_hat: np.ndarray, w_m: np.ndarray) -> dict:
    m = t >= T0
    e = (w_hat[m] - w_m[m]) * RPM
    if not np.isfinite(e).all():
        return {"mean": None, "rms": None, "max": None, "diverged": True}
    return {
        "mean": float(np.mean(e)),
        "rms": float(np.sqrt(np.mean(e * e))),
        "max": float(np.max(np.abs(e))),
        "diverged": bool(np.max(np.abs(e)) > 300.0),
    }


def main() -> None:
    p0, sc = load_run("S8")
    out: dict = {"closed": {}, "open": {}}
    sensored = _closed_loop(p0, sc, sensored=True)  # the recording the replays read
    variants = [(n, n, {}) for n in COMPARED]  # (label, observer, params overlay)
    variants.append(("asmo (13)", "asmo", {"estimator.flux_gain": "scheduled"}))  # §11
    for label, name, overlay in variants:
        p = Params.from_flat({**p0.flat(), "estimator.type": name, **overlay})
        run = _closed_loop(p, sc, sensored=False)
        out["closed"][label] = stats(run["t"], run["w_m_hat"], run["w_m"])
        rep = _replay(p, name, sensored, sc)
        out["open"][label] = stats(sensored["t"], rep.w_m, sensored["w_m"])
    for loop in ("closed", "open"):
        rows = out[loop]
        best = min(
            (r["rms"], n) for n, r in rows.items() if n in COMPARED[1:] and r["rms"] is not None
        )
        a = rows["asmo"]["rms"]
        out[loop]["goal"] = {"best_baseline": best[1], "ratio": a / best[0] if a else None}
        print(f"S8 {loop} loop, e from {T0} s (mean / RMS / max, rpm):")
        for n, r in rows.items():
            if n != "goal":
                print(f"  {n:11s} {r['mean']:+8.2f} / {r['rms']:7.2f} / {r['max']:7.2f}")
        print(f"  ASMO RMS / best baseline's ({best[1]}): {a / best[0]:.2f} (goal <= 1.1)")
    OUT.mkdir(exist_ok=True)
    (OUT / "s8.json").write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    sys.exit(main())
