"""Harness of the ripple study (docs/asmo_ripple.md): recordings, open-loop replay, closed
loop with any estimator, and the metrics of issue 9. A helper module of the scripts beside
it; run it alone to print the reproduction table of the issue (the shipped law as the
prototype's law 0, the product's ASMO with the fix, the baselines):

    .venv/bin/python docs/evidence/ripple/harness.py        (about 1 min)

Open loop (the way ``imdrive compare`` runs, ``compare.run_observer``): a *sensored* closed-loop
run of the project's simulator whose controller orients on its own current model on the
measured speed (``controller.flux_source = internal``), so the recording does not depend on
the observer under test; its measured currents i_k and the voltage command stamped t_k are
replayed through an estimator: ``correct(i_k)``, ``predict(v_k)``.

Closed loop: the sensorless drive of ``imdrive_ros.sim.simulate`` with the estimator object
in the loop (``Drive`` + ``EstimatorBlock(params, estimator=...)``); :func:`use_estimator`
swaps the estimator that every ``Drive`` builds, so the goal experiments of
``imdrive_ros.analysis.experiments`` (G1 grid, G5) run with a prototype too.

Metrics (issue 9, design note §5.4): e = w_m_hat - w_m in mechanical rpm; per steady
window the signed mean and the RMS of e; the whole-run max |e| from the moment the
estimator's adaptation gate opens.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from imdrive_ros.core import lockstep
from imdrive_ros.core.inverter import CurrentSensor
from imdrive_ros.core.lockstep import Drive, EstimatorBlock
from imdrive_ros.core.observers import make_estimator
from imdrive_ros.core.params import Params, load_params
from imdrive_ros.core.scenario import Scenario, load_scenario, parse_scenario
from imdrive_ros.core.transforms import abc_to_ab
from imdrive_ros.sim import simulate

OUT = Path(__file__).resolve().parent
ROOT = OUT.parents[2]
RPM = 30.0 / math.pi
SEED_MOTOR = ()  # the defaults of config/seed_motor.yaml
MOTOR_2P2 = (ROOT / "config" / "motor_2p2kw.yaml",)
SCENARIO_IDS = ("S1", "S2", "S3", "S4", "S5a", "S5b", "S5c", "S5d", "S5e", "S5f", "S5g", "S6")


def params(*sources) -> Params:
    return load_params(*sources)


# ----------------------------------------------------------------------------- scenarios
def scenario(
    p: Params,
    name: str,
    t_end: float,
    speed_bp,
    load_bp,
    windows=(),
    noise: float = 0.0,
    seed: int = 1,
    units: str = "rpm",
) -> Scenario:
    """In-memory scenario (breakpoints in rpm and N*m, or per unit with ``units='pu'``)."""

    def bps(pts):
        return "[" + ", ".join(f"[{float(t)!r}, {float(v)!r}]" for t, v in pts) + "]"

    win = "".join(
        f"\n    - {{name: {n}, t0: {float(a)!r}, t1: {float(b)!r}}}" for n, a, b in windows
    )
    su, tu = ("pu", "pu") if units == "pu" else ("rpm", "N*m")
    text = (
        f"scenario:\n  name: {name}\n  t_end: {float(t_end)!r}\n"
        f"  units: {{speed: {su}, torque: {tu}}}\n"
        f"  speed_reference: {bps(speed_bp)}\n  load_torque: {bps(load_bp)}\n"
        f"  sensor: {{noise_std: {float(noise)!r}, offset: [0.0, 0.0, 0.0], quantum: 0.0, "
        f"seed: {int(seed)}}}\n"
        f"  windows: {'[]' if not windows else ''}{win}\n"
    )
    m = p.motor
    return parse_scenario(text, n_rated_rpm=m.n_rated, T_rated=m.T_rated, source=f"<{name}>")


def operating_points(p: Params) -> dict[str, Scenario]:
    """The operating points of issue 9's table and goals, in per unit of the motor's rated
    speed and torque (so they run on the 2.2 kW motor as well). 30 rpm = 30/1440 p.u.

    Each: magnetise, speed ramp from 0.3 s, load step, a steady window >= 0.5 s after the
    step. ``30rpm_load`` doubles as the 30 rpm rated-load step (whole-run max).
    """
    n30 = 30.0 / 1440.0
    n300 = 300.0 / 1440.0
    ops = {}
    for tag, noise in (("30rpm_load_noise", 0.05), ("30rpm_load", 0.0)):
        ops[tag] = scenario(
            p,
            tag,
            3.5,
            [(0.0, 0.0), (0.3, 0.0), (0.8, n30)],
            [(0.0, 0.0), (1.5, 0.0), (1.5, 1.0)],
            [("noload", 1.0, 1.5), ("steady", 2.0, 3.5)],
            noise=noise,
            units="pu",
        )
    ops["30rpm_regen"] = scenario(
        p,
        "30rpm_regen",
        3.5,
        [(0.0, 0.0), (0.3, 0.0), (0.8, n30)],
        [(0.0, 0.0), (1.5, 0.0), (1.6, -1.0)],
        [("noload", 1.0, 1.5), ("steady", 2.5, 3.5)],
        units="pu",
    )
    ops["0rpm_load"] = scenario(
        p,
        "0rpm_load",
        2.5,
        [(0.0, 0.0)],
        [(0.0, 0.0), (0.6, 0.0), (0.6, 1.0)],
        [("noload", 0.3, 0.6), ("steady", 1.2, 2.5)],
        units="pu",
    )
    for tag, T in (("300rpm_load", 1.0), ("300rpm_regen", -1.0)):
        ops[tag] = scenario(
            p,
            tag,
            2.5,
            [(0.0, 0.0), (0.3, 0.0), (0.6, n300)],
            [(0.0, 0.0), (1.0, 0.0), (1.0, T)],
            [("noload", 0.7, 1.0), ("steady", 1.5, 2.5)],
            units="pu",
        )
    return ops


SEED_RATED = (1440.0, 7.2)  # rpm, N m: the values the shipped scenario files are written for


def shipped_scenarios(p: Params, ids=SCENARIO_IDS) -> dict[str, Scenario]:
    """The scenario files, scaled to the motor's rated speed and torque (the files give the
    seed motor's rpm and N m; on another motor the same per-unit points are run)."""
    m = p.motor
    ks = m.n_rated / SEED_RATED[0]
    kt = m.T_rated / SEED_RATED[1]
    out = {}
    for s in ids:
        sc = load_scenario(s, n_rated_rpm=m.n_rated, T_rated=m.T_rated)
        if abs(ks - 1.0) > 1e-12 or abs(kt - 1.0) > 1e-12:
            sc = dataclasses.replace(
                sc,
                speed_ref=tuple((t, v * ks) for t, v in sc.speed_ref),
                load_torque=tuple((t, v * kt) for t, v in sc.load_torque),
            )
        out[s] = sc
    return out


# ----------------------------------------------------------------------------- recordings
@dataclass
class Recording:
    name: str
    params: Params
    scenario: Scenario
    t: np.ndarray
    i_ab: np.ndarray  # measured (with the sensor's noise), complex
    v_ab: np.ndarray  # voltage command stamped t_k (what the observer integrates over [t_k, t_k+1))
    w_m: np.ndarray  # true mechanical speed, rad/s
    T_L: np.ndarray
    psi_r_ab: np.ndarray  # true rotor flux
    error: str | None

    @property
    def windows(self):
        return [(w.name, w.t0, w.t1) for w in self.scenario.windows]


def record(p: Params, sc: Scenario, name: str | None = None) -> Recording:
    """Sensored run whose controller orients on its own current model (observer-independent)."""
    rp = load_params(p.flat(), {"controller.flux_source": "internal"})
    r = simulate(rp, sc, sensored=True)
    s = r.signals
    i_ab = np.array([abc_to_ab(a, b, c) for a, b, c in zip(s["i_a"], s["i_b"], s["i_c"])])
    v_ab = np.array(
        [abc_to_ab(a, b, c) for a, b, c in zip(s["v_ref_a"], s["v_ref_b"], s["v_ref_c"])]
    )
    return Recording(
        name or sc.name,
        p,
        sc,
        r.t,
        i_ab,
        v_ab,
        s["w_m"].copy(),
        s["T_L"].copy(),
        s["psi_r_a"] + 1j * s["psi_r_b"],
        r.error,
    )


def replay(est, rec: Recording, i_add: np.ndarray | None = None, diag: bool = False) -> dict:
    """Open-loop replay (as ``compare.run_observer``): correct(i_k), predict(v_k).

    ``i_add``: complex alpha-beta perturbation added to the recorded currents (injection).
    ``diag``: also collect ``est.diag()`` per sample (prototype estimators only).
    """
    i = rec.i_ab if i_add is None else rec.i_ab + i_add
    i_list, v_list = i.tolist(), rec.v_ab.tolist()
    n = len(i_list)
    w = np.full(n, np.nan)
    gate = np.zeros(n, bool)
    d = [] if diag else None
    nan = math.nan
    correct, predict = est.correct, est.predict
    err = None
    try:
        for k in range(n):
            e = correct(i_list[k], nan)
            predict(v_list[k])
            w[k] = e.w_m
            gate[k] = e.gate_open
            if diag:
                d.append(est.diag())
    except (ValueError, FloatingPointError, ZeroDivisionError, OverflowError) as exc:
        err = f"stopped at sample {k}: {exc}"
    out = {"w_m_hat": w, "gate": gate, "error": err}
    if diag and d:
        out["diag"] = np.array(d)
    return out


def run_metrics(t, w_hat, w_true, gate, windows) -> dict:
    """Per window: signed mean and RMS of e (rpm), max |e| there; whole-run max |e| after the
    gate opened (``run_max``); ``diverged`` if non-finite or |e| > 300 rpm."""
    e = (w_hat - w_true) * RPM
    opened = np.flatnonzero(gate)
    k0 = int(opened[0]) if opened.size else len(e)
    after = e[k0:]
    out = {
        "windows": {},
        "run_max": float(np.max(np.abs(after))) if after.size else math.nan,
        "t_gate": float(t[k0]) if k0 < len(t) else math.nan,
    }
    fin = np.isfinite(after).all() if after.size else False
    out["diverged"] = bool(not fin or out["run_max"] > 300.0)
    for name, t0, t1 in windows:
        m = (t >= t0) & (t <= t1)
        x = e[m]
        if x.size == 0 or not np.isfinite(x).all():  # run stopped before or in the window
            out["windows"][name] = {"mean": math.nan, "rms": math.nan, "max": math.nan}
            out["diverged"] = True
            continue
        out["windows"][name] = {
            "mean": float(np.mean(x)),
            "rms": float(np.sqrt(np.mean(x * x))),
            "max": float(np.max(np.abs(x))),
        }
    return out


def open_loop(make, rec: Recording, i_add=None) -> dict:
    """Replay ``make(params)``'s estimator over ``rec`` and score it."""
    r = replay(make(rec.params), rec, i_add)
    m = run_metrics(rec.t, r["w_m_hat"], rec.w_m, r["gate"], rec.windows)
    m["error"] = r["error"]
    return m


# ----------------------------------------------------------------------------- closed loop
@contextlib.contextmanager
def use_estimator(make):
    """While active, every ``Drive`` (simulate, experiments) builds ``make(params)`` instead
    of the ASMO of the core (other estimator types are left alone)."""
    orig = lockstep.make_estimator

    def factory(p):
        return make(p) if p.estimator.type == "asmo" else orig(p)

    lockstep.make_estimator = factory
    try:
        yield
    finally:
        lockstep.make_estimator = orig


def closed_loop(make, p: Params, sc: Scenario, sensored: bool = False):
    """Sensorless (default) run of ``sc`` with ``make(p)`` in the loop; the SimResult."""
    drive = Drive(p, sensored, CurrentSensor.from_spec(sc.sensor))
    drive.estimator = EstimatorBlock(p, estimator=make(p))
    return simulate(p, sc, sensored=sensored, drive=drive)


def gate_mask(r) -> np.ndarray:
    gate = np.zeros(r.n, dtype=bool)
    for (k, g, _), nxt in zip(r.health, r.health[1:] + [(r.n, None, None)]):
        gate[k : nxt[0]] = g
    return gate


def closed_loop_metrics(r) -> dict:
    m = run_metrics(
        r.t,
        r["w_m_hat"],
        r["w_m"],
        gate_mask(r),
        [(w.name, w.t0, w.t1) for w in r.scenario.windows],
    )
    m["error"] = r.error
    if r.error:
        m["diverged"] = True
    return m


def shipped(name: str):
    """Factory of a shipped estimator by type (asmo, luenberger, ekf, smo, mras)."""

    def make(p):
        return make_estimator(load_params(p.flat(), {"estimator.type": name}))

    make.__name__ = name
    return make


# ----------------------------------------------------------------------------- output
def provenance() -> dict:
    def git(*a):
        try:
            return subprocess.run(
                ["git", *a], cwd=ROOT, capture_output=True, text=True, check=True
            ).stdout.strip()
        except Exception:  # noqa: BLE001 - provenance only
            return "?"

    return {"commit": git("rev-parse", "--short", "HEAD"), "dirty": bool(git("status", "-s"))}


def write_json(name: str, data: dict) -> Path:
    path = OUT / name
    path.write_text(json.dumps({"provenance": provenance(), **data}, indent=1, default=float))
    return path


def fmt(m: dict, window: str = "steady") -> str:
    if m.get("diverged") and not math.isfinite(m.get("run_max", math.nan)):
        return "DIV"
    w = m["windows"].get(window)
    s = f"{w['mean']:+.2f}/{w['rms']:.2f}" if w else "-"
    return s + (" DIV" if m.get("diverged") else "")


# ----------------------------------------------------------------------------- main
def main() -> None:
    import asmo_proto

    t0 = time.perf_counter()
    p = params()
    ops = operating_points(p)
    makers = {
        "shipped law": asmo_proto.factory(law=0),  # the ASMO before issue 9 (prototype copy)
        **{n: shipped(n) for n in ("asmo", "luenberger", "ekf", "smo", "mras")},
    }
    res = {}
    print("open-loop replay, defaults: steady window mean/RMS of e (rpm); run max")
    print(f"{'point':<18}" + "".join(f"{n:>22}" for n in makers))
    for tag, sc in ops.items():
        rec = record(p, sc)
        res[tag] = {}
        row = f"{tag:<18}"
        for n, make in makers.items():
            m = open_loop(make, rec)
            res[tag][n] = m
            row += f"{fmt(m):>14} ({m['run_max']:5.1f})"
        print(row, flush=True)
    write_json("reproduce.json", {"open_loop": res, "wall_s": time.perf_counter() - t0})
    print(f"wall {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
