"""No load at low speed (phase 2 of issue 9, docs/asmo_ripple.md §5.2): what the R_s
projection (R2, R8) costs and buys where speed and R_s are confounded.

    .venv/bin/python docs/evidence/ripple/noload.py            (~4 min, seed motor)

(a) Noise: open-loop replay of sensored no-load recordings at 15 ... 150 rpm with
    sigma_i = 0.05 A per phase (windows 1.5-2.5 s and 2.5-4 s after a ramp ending at
    0.8 s), and the same closed loop sensorless at 30 ... 120 rpm.
(b) R_s +-10 %: closed loop sensorless, held 6 s at no load (windows early 1.0-1.5 s, late
    5.5-6 s), 15 ... 90 rpm.

Observers: the fix as ported (the product's ASMO), the shipped law (prototype law 0) and
four prototype variants of the fix that were tried against (a): without the projection
(``proj=False``), the projection weight capped at 0.9 (``pmax=0.9``), the regularisation
of D in (R8) ten times larger (``d0=1.0``), and the projection's current direction taken
from the current low-passed at lambda0 in the psi_hat frame (``idir=1``). Writes
``noload.json``.
"""

from __future__ import annotations

import dataclasses
import time

import asmo_proto as P
import harness as H

from imdrive_ros.core.scenario import PlantEvent


def makers() -> dict:
    return {
        "fix": H.shipped("asmo"),
        "shipped": P.factory(law=0),
        "fix without projection": P.factory(law=1, proj=False),
        "fix, pmax 0.9": P.factory(law=1, pmax=0.9),
        "fix, d0 1.0": P.factory(law=1, d0=1.0),
        "fix, idir": P.factory(law=1, idir=1),
    }


def _fmt(m: dict) -> str:
    return "; ".join(f"{k} {v['mean']:+.2f}/{v['rms']:.2f}" for k, v in m["windows"].items()) + (
        " DIVERGED" if m["diverged"] else ""
    )


def noise(p, log, speeds=(15, 30, 45, 60, 90, 120, 150), closed=(30, 60, 90, 120)) -> dict:
    out: dict = {"open_loop": {}, "closed_loop": {}}
    win = [("a", 1.5, 2.5), ("b", 2.5, 4.0)]
    for n in speeds:
        sc = H.scenario(p, f"noload_{n}", 4.0, [(0, 0), (0.3, 0), (0.8, n)], [(0, 0)], win, 0.05)
        rec = H.record(p, sc)
        for name, make in makers().items():
            m = H.open_loop(make, rec)
            out["open_loop"][f"{n} rpm: {name}"] = m
            log(f"  noise, open loop, {n:>3} rpm, {name:>24}: {_fmt(m)}")
        if n in closed:
            for name in ("fix", "shipped"):
                m = H.closed_loop_metrics(H.closed_loop(makers()[name], p, sc))
                out["closed_loop"][f"{n} rpm: {name}"] = m
                log(f"  noise, closed loop, {n:>3} rpm, {name:>22}: {_fmt(m)}")
    return out


def rs(p, log, speeds=(15, 30, 45, 60, 90)) -> dict:
    out = {}
    for n in speeds:
        for k in (0.9, 1.1):
            sc = H.scenario(
                p, "noload_rs", 6.0, [(0, 0), (0.3, 0), (0.8, n)], [(0, 0)],
                [("early", 1.0, 1.5), ("late", 5.5, 6.0)],
            )  # fmt: skip
            sc = dataclasses.replace(sc, plant_events=(PlantEvent(0.0, "R_s", k, 0.0),))
            for name, make in makers().items():
                m = H.closed_loop_metrics(H.closed_loop(make, p, sc))
                out[f"{n} rpm, R_s x{k}: {name}"] = m
                log(f"  R_s x{k}, closed loop, {n:>3} rpm, {name:>24}: {_fmt(m)}")
    return out


def main() -> None:
    t0 = time.perf_counter()
    p = H.params()
    res = {"noise": noise(p, print), "R_s": rs(p, print)}
    H.write_json("noload.json", {**res, "wall_s": time.perf_counter() - t0})
    print(f"wall {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
