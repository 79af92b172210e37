"""One sweep case = one pure function call: :func:`run_case` (``Case -> row``).

The case's text is turned into the core's objects (``Params`` from the resolved params
YAML, a ``Scenario`` from ``parse_scenario``), run, and scored:

- ``sensorless``: :func:`imdrive_ros.sim.simulate` with ``estimator.type = observer`` in the
  loop (its speed is the feedback);
- ``sensored``: the drive runs on the measured speed with ``drive_estimator`` in the loop
  (its flux orients the controller), and the observer is replayed open loop on that run's
  measured currents and voltages (:func:`imdrive_ros.analysis.run.run_observer`), which is the
  same, bit for bit, as running it beside the drive (tested). The drive run is shared by
  the observers of one case group and kept in a small per-process cache;
- ``bags``: the observer replayed over a recorded bag (:func:`imdrive_ros.analysis.inputs.load_inputs`).

Scores, with e = w_m_hat - w_m in mechanical rpm (design note §5.4):

- per steady window: the signed mean, the RMS and the max |e|; the scalar columns
  ``e_mean``, ``e_rms`` are the means over the windows, ``e_max`` the largest;
- ``run_max``: max |e| from the release of the reference at 0.3 s on (NaN if a value is
  not finite); the definitions of these scores are :mod:`imdrive_ros.core.metrics`;
- ``diverged``: |e| > 300 rpm or a non-finite e after the first 0.5 s, or a run that
  stopped on a non-finite or diverged signal (not a trip);
- ``lost_control`` (closed loop only): the true speed more than 0.2 x rated speed from its
  reference for longer than 0.5 s;
- ``tripped``: the inverter's over-current trip ended the run (``error`` holds its text);
- ``recovered`` (closed loop): the estimator reported a loss of track and re-acquired
  (its health said "lost track", docs/design.md §3.7 (R10)): a failure in the maps, the
  recovery is a safety net, not a way to pass;
- ``J`` = mean over steady windows of RMS(e) + 0.1 * run_max (the tuning objective of
  issue 12); 1000 for a case that diverged, tripped, failed or did not finish its run;
- ``cost_s``: the wall time of the call; ``cpu_s`` its CPU time (this thread), which is
  what a case costs a core whatever else runs on the machine.

A case that raises is a row with ``failed = True`` and the error text, never an exception.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections import OrderedDict
from pathlib import Path

import numpy as np

from imdrive_ros.core.metrics import (
    J_DIVERGED,
    RPM,
    divergence_time,
    loss_of_control_time,
    objective,
    run_max_abs,
    window_stats,
)
from imdrive_ros.core.observers.base import is_lost_track
from imdrive_ros.core.params import Params, load_params, parse_params_text
from imdrive_ros.core.scenario import Scenario, parse_scenario

from .spec import Case

# Columns of every row, in table order; the axis columns go after "observer".
HEAD = ("key", "index", "kind", "observer")
METRICS = (
    "scenario_name",
    "seed",
    "status",
    "failed",
    "error",
    "tripped",
    "diverged",
    "lost_control",
    "recovered",
    "e_mean",
    "e_rms",
    "e_max",
    "run_max",
    "J",
    "f_e_hz",
    "win_names",
    "win_mean",
    "win_rms",
    "win_max",
    "win_f_e_hz",
    "t_end",
    "n_samples",
    "cost_s",
    "cpu_s",
    "version",
    "params_text",
    "scenario_text",
)


# ------------------------------------------------------------------ caches (per process)


class _LRU:
    """A few expensive intermediate results (sensored drive runs, bag inputs) by key."""

    def __init__(self, size: int):
        self.size = size
        self.d: OrderedDict = OrderedDict()

    def get(self, key, make):
        if key in self.d:
            self.d.move_to_end(key)
            return self.d[key]
        v = make()
        self.d[key] = v
        if len(self.d) > self.size:
            self.d.popitem(last=False)
        return v


_DRIVES = _LRU(4)
_BAGS = _LRU(2)


# ------------------------------------------------------------------ runs


def params_of(text: str, source: str = "case params") -> Params:
    """The case's resolved params text (complete) as :class:`Params`."""
    return Params.from_flat(parse_params_text(text, source))


def scenario_of(case: Case, p: Params) -> Scenario:
    return parse_scenario(
        case.scenario_text,
        n_rated_rpm=p.motor.n_rated,
        T_rated=p.motor.T_rated,
        source=f"<case {case.key[:12]}>",
    )


def _closed_loop(p: Params, sc: Scenario, sensored: bool) -> dict:
    """Run the drive; the arrays the scores and a replay need."""
    from imdrive_ros.analysis.inputs import clarke
    from imdrive_ros.core.inverter import CurrentSensor
    from imdrive_ros.core.lockstep import Drive
    from imdrive_ros.sim import simulate

    drive = Drive(p, sensored, CurrentSensor.from_spec(sc.sensor))
    r = simulate(p, sc, sensored=sensored, drive=drive)
    s = r.signals
    return {
        "t_ns": r.t_ns,
        "t": r.t,
        "w_m": s["w_m"],
        "w_m_ref": s["w_m_ref"],
        "w_m_hat": s["w_m_hat"],
        "w_e_hat": s["w_e_hat"],
        "i_ab": clarke(s["i_a"], s["i_b"], s["i_c"]),
        "v_command": clarke(s["v_ref_a"], s["v_ref_b"], s["v_ref_c"]),
        "v_applied": clarke(s["v_a"], s["v_b"], s["v_c"]),
        "error": r.error,
        "tripped": drive.inverter.tripped,
        "recovered": any(is_lost_track(h) for _, _, h in r.health),
    }


def _replay(p: Params, name: str, run: dict, sc: Scenario) -> dict:
    """Observer ``name`` (params ``p``) open loop on a run's measured currents and voltage."""
    from imdrive_ros.analysis.inputs import BagInputs
    from imdrive_ros.analysis.run import run_observer

    src = p.estimator.voltage_source
    inp = BagInputs(
        path=Path("<sensored run>"),
        name=sc.name,
        params=p,
        t_ns=run["t_ns"],
        t=run["t"],
        i_ab=run["i_ab"],
        v_ab=run[f"v_{src}"],
        voltage_topic=src,
        w_m=run["w_m"],
        psi_abs=None,
        windows=[(w.name, w.t0, w.t1) for w in sc.windows],
        windows_source="scenario",
        R_r_true=None,
    )
    return run_observer(name, inp)


def _base_row(case: Case) -> dict:
    row = {"key": case.key, "index": case.index, "kind": case.kind, "observer": case.observer}
    row.update(case.axes)
    row.update(
        scenario_name=None,
        seed=case.seed,
        status="failed",
        failed=True,
        error=None,
        tripped=False,
        diverged=False,
        lost_control=None,
        recovered=False,
        e_mean=math.nan,
        e_rms=math.nan,
        e_max=math.nan,
        run_max=math.nan,
        J=J_DIVERGED,
        f_e_hz=math.nan,
        win_names=[],
        win_mean=[],
        win_rms=[],
        win_max=[],
        win_f_e_hz=[],
        t_end=math.nan,
        n_samples=0,
        cost_s=math.nan,
        cpu_s=math.nan,
        version=case.version,
        params_text=case.params_text,
        scenario_text=case.scenario_text,
    )
    return row


def failed_row(case: Case, error: str, cost_s: float = math.nan) -> dict:
    """The row of a case that produced no run (raised, or its worker died twice)."""
    row = _base_row(case)
    row.update(error=error, cost_s=cost_s)
    return row


def _score(
    row, t, w_m, w_hat, windows, *, w_ref=None, w_e=None, w_rated, error, tripped, recovered=False
):
    with np.errstate(over="ignore", invalid="ignore"):
        e = (w_hat - w_m) * RPM
    stats = [window_stats(t, e, w0, w1) for _, w0, w1 in windows]
    fe = []
    for _, w0, w1 in windows:
        m = (t >= w0) & (t <= w1)
        fe.append(
            float(np.mean(w_e[m]) / (2 * math.pi)) if w_e is not None and m.any() else math.nan
        )
    run_max = run_max_abs(t, e) if np.isfinite(e).all() else math.nan
    diverged = divergence_time(t, e) is not None or (error is not None and not tripped)
    loc = None if w_ref is None else loss_of_control_time(t, w_m, w_ref, w_rated) is not None
    rms = [s.rms for s in stats]
    bad = diverged or tripped or not stats  # a run stopped on an error counts as diverged
    status = (
        "tripped"
        if tripped
        else "diverged"
        if diverged
        else "lost_control"
        if loc
        else "recovered"
        if recovered
        else "ok"
    )
    row.update(
        status=status,
        failed=False,
        error=error,
        tripped=bool(tripped),
        diverged=bool(diverged),
        lost_control=loc,
        recovered=bool(recovered),
        e_mean=float(np.mean([s.mean for s in stats])) if stats else math.nan,
        e_rms=float(np.mean(rms)) if stats else math.nan,
        e_max=float(np.max([s.max_abs for s in stats])) if stats else math.nan,
        run_max=run_max,
        J=objective(rms, run_max, bad),
        f_e_hz=float(np.mean(fe)) if fe else math.nan,
        win_names=[w[0] for w in windows],
        win_mean=[s.mean for s in stats],
        win_rms=rms,
        win_max=[s.max_abs for s in stats],
        win_f_e_hz=fe,
        t_end=float(t[-1]) if t.size else 0.0,
        n_samples=int(t.size),
    )


def _run(case: Case, row: dict) -> None:
    if case.kind == "bags":
        from imdrive_ros.analysis.inputs import load_inputs
        from imdrive_ros.analysis.run import run_observer

        inp = _BAGS.get(case.bag_digest, lambda: load_inputs(case.bag))
        over = parse_params_text(case.params_text, "case overlay")
        p = Params.from_flat({**inp.params.flat(), **over})
        row["params_text"] = p.to_yaml()
        row["scenario_name"] = inp.name
        if inp.w_m is None:
            raise ValueError(f"{case.bag}: no /motor/joint_state: no ground truth to score")
        run = run_observer(case.observer, dataclasses.replace(inp, params=p))
        _score(
            row,
            inp.t,
            inp.w_m,
            run.w_m,
            inp.windows,
            w_rated=p.motor.w_m_rated,
            error=run.error,
            tripped=False,
        )
        return
    p = params_of(case.params_text)
    sc = scenario_of(case, p)
    row["scenario_name"] = sc.name
    windows = [(w.name, w.t0, w.t1) for w in sc.windows]
    if case.kind == "sensorless":
        run = _closed_loop(p, sc, sensored=False)
        w_hat, error = run["w_m_hat"], run["error"]
        recovered = run["recovered"]
    else:
        dp = params_of(case.drive_params_text, "drive params")
        run = _DRIVES.get(case.group, lambda: _closed_loop(dp, sc, sensored=True))
        rep = _replay(p, case.observer, run, sc)
        w_hat = rep.w_m
        error = run["error"] if run["error"] is not None else rep.error
        recovered = False
    _score(
        row,
        run["t"],
        run["w_m"],
        w_hat,
        windows,
        w_ref=run["w_m_ref"],
        w_e=run["w_e_hat"],
        w_rated=p.motor.w_m_rated,
        error=error,
        tripped=run["tripped"],
        recovered=recovered,
    )


def run_case(case: Case) -> dict:
    """Run and score one case: a row of the sweep table (see the module docstring)."""
    t0, c0 = time.perf_counter(), time.thread_time()
    row = _base_row(case)
    try:
        _run(case, row)
    except Exception as exc:  # noqa: BLE001 - a case that raises is a row with its error
        row.update(failed_row(case, " ".join(f"{type(exc).__name__}: {exc}".split())))
    row["cost_s"] = time.perf_counter() - t0
    row["cpu_s"] = time.thread_time() - c0
    return row


# ------------------------------------------------------------------ warm-up

_WARM = """\
scenario:
  name: warm
  t_end: 0.005
  speed_reference: [[0.0, 0.0]]
"""


def warm_params(cases) -> list[str]:
    """Complete params texts whose runs call every kernel the cases call: the first of each
    observer (and of each sensored drive estimator); defaults for a bag's observer."""
    out: dict[tuple[str, str], str] = {}
    for c in cases:
        if ("obs", c.observer) not in out:
            out["obs", c.observer] = (
                load_params({"estimator.type": c.observer}).to_yaml()
                if c.kind == "bags"
                else c.params_text
            )
        if c.drive_params_text:
            out.setdefault(
                ("drive", params_of(c.drive_params_text).estimator.type), c.drive_params_text
            )
    return list(out.values())


def warm_kernels(params_texts) -> float:
    """Load (on a cold numba cache: compile) every kernel runs with these params call: a
    50-sample drive run sensored, a replay and a sensorless run with each. Returns s."""
    from imdrive_ros.core.registry import ESTIMATORS

    t0 = time.perf_counter()
    for text in params_texts:
        p = params_of(text)
        sc = parse_scenario(_WARM, n_rated_rpm=p.motor.n_rated, T_rated=p.motor.T_rated)
        run = _closed_loop(p, sc, sensored=True)
        if not ESTIMATORS[p.estimator.type].needs_speed:
            _replay(p, p.estimator.type, run, sc)
            _closed_loop(p, sc, sensored=False)
    return time.perf_counter() - t0
