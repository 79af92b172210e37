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
- ``diverged``: |e| > 300 rpm or a non-finite e from 0.3 s on (the run max's start), or
  a run that stopped on a non-finite or diverged signal (not a trip);
- ``lost_control`` (closed loop only): the true speed more than 0.2 x rated speed from its
  reference for longer than 0.5 s;
- ``tripped``: the inverter's over-current trip ended the run (``error`` holds its text);
- ``recovered`` (closed loop): the estimator reported a loss of track and re-acquired
  (its health said "lost track", docs/design.md §3.7 (R10)): a failure in the maps, the
  recovery is a safety net, not a way to pass;
- ``J`` = mean over steady windows of RMS(e) + 0.1 * run_max (the tuning objective of
  issue 12); 1000 for a case that diverged, tripped, was refused, failed or did not finish
  its run (the tuning's penalty; never an observer's score: see ``status``);
- ``cost_s``: the wall time of the call; ``cpu_s`` its CPU time (this thread), which is
  what a case costs a core whatever else runs on the machine.

``status`` is one of ``ok``, ``lost_control``, ``diverged``, ``tripped`` (an observer
result) or, with ``failed = True`` (no run scored, never an observer result, issue 19):
``refused``, the case's input is bad (a ParameterError: its params or scenario text, or a
plant event that makes an invalid motor, checked before the run by
:func:`imdrive_ros.core.machine.check_plant_events`), ``error`` holding the rule; and
``failed``, the case raised anything else or its worker died twice, ``error`` holding
``<type>: <message>``. A case that raises is such a row, never an exception.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections import OrderedDict
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from imdrive_ros.core.errors import ParameterError
from imdrive_ros.core.machine import check_plant_events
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

if TYPE_CHECKING:
    from imdrive_ros.analysis.score import ObserverRun

# ------------------------------------------------------------------ caches (per process)


class _LRU:
    """A few expensive intermediate results (sensored drive runs, bag inputs) by key."""

    def __init__(self, size: int):
        self.size = size
        self.d: OrderedDict[str, Any] = OrderedDict()

    def get(self, key: str, make: Callable[[], Any]) -> Any:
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


def _closed_loop(p: Params, sc: Scenario, sensored: bool) -> dict[str, Any]:
    """Run the drive; the arrays the scores and a replay need."""
    from imdrive_ros.analysis.inputs import clarke
    from imdrive_ros.core.inverter import CurrentSensor
    from imdrive_ros.core.lockstep import Drive
    from imdrive_ros.sim import simulate

    drive = Drive(p, sensored, CurrentSensor.from_spec(sc.sensor), plant=sc.plant)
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


def _replay(p: Params, name: str, run: dict[str, Any], sc: Scenario) -> ObserverRun:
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


def failed_row(case: Case, error: str, cost_s: float = math.nan, status: str = "failed") -> dict:
    """The row of a case that produced no run: ``status`` ``failed`` (raised, or its
    worker died twice) or ``refused`` (bad input)."""
    row = _base_row(case)
    row.update(status=status, error=error, cost_s=cost_s)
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


def _run(case: Case, row: dict[str, Any]) -> None:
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
        obs_run = run_observer(case.observer, dataclasses.replace(inp, params=p))
        _score(
            row,
            inp.t,
            inp.w_m,
            obs_run.w_m,
            inp.windows,
            w_rated=p.motor.w_m_rated,
            error=obs_run.error,
            tripped=False,
        )
        return
    p = params_of(case.params_text)
    sc = scenario_of(case, p)
    row["scenario_name"] = sc.name
    windows = [(w.name, w.t0, w.t1) for w in sc.windows]
    dp = p if case.kind == "sensorless" else params_of(case.drive_params_text, "drive params")
    T_s = dp.drive.T_s  # the drive's plant: its events make a valid motor, or refused
    check_plant_events(dp.motor, sc.plant_changes(T_s, dp.motor), T_s)
    if case.kind == "sensorless":
        run = _closed_loop(p, sc, sensored=False)
        w_hat, error = run["w_m_hat"], run["error"]
        recovered = run["recovered"]
    else:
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
    except ParameterError as exc:  # bad input: refused, not an observer result
        row.update(failed_row(case, " ".join(str(exc).split()), status="refused"))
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


# A warm-up entry is a complete params text, optionally followed by this comment line and
# the scenario's plant options (JSON): still a params text, and the warm-up runs the plant
# with them, so the kernels of carrier PWM, saturation or the thermal model load too.
_WARM_PLANT = "# imdrive warm-up plant: "


def _plant_json(scenario_text: str) -> str:
    """The scenario's ``plant`` mapping as sorted JSON ("" when it has none)."""
    if "\n  plant:" not in scenario_text:
        return ""
    plant = (yaml.safe_load(scenario_text)["scenario"] or {}).get("plant") or {}
    return json.dumps(plant, sort_keys=True) if plant else ""


def warm_params(cases: Iterable[Case]) -> list[str]:
    """Warm-up entries whose runs call every kernel the cases call: the first of each
    observer (and of each sensored drive estimator) with each plant-option set of the cases;
    defaults for a bag's observer."""
    out: dict[tuple[str, str, str], str] = {}
    for c in cases:
        plant = "" if c.kind == "bags" else _plant_json(c.scenario_text)
        tail = f"\n{_WARM_PLANT}{plant}\n" if plant else ""
        if ("obs", c.observer, plant) not in out:
            out["obs", c.observer, plant] = (
                load_params({"estimator.type": c.observer}).to_yaml()
                if c.kind == "bags"
                else c.params_text + tail
            )
        if c.drive_params_text:
            est = params_of(c.drive_params_text).estimator.type
            out.setdefault(("drive", est, plant), c.drive_params_text + tail)
    return list(out.values())


def warm_kernels(params_texts: Iterable[str]) -> float:
    """Load (on a cold numba cache: compile) every kernel runs with these params call: a
    50-sample drive run sensored, a replay and a sensorless run with each. Returns s."""
    from imdrive_ros.core.registry import ESTIMATORS

    t0 = time.perf_counter()
    for text in params_texts:
        p = params_of(text)
        warm = _WARM
        if _WARM_PLANT in text:  # the plant options (JSON is YAML)
            warm += "  plant: " + text.split(_WARM_PLANT, 1)[1].strip() + "\n"
        sc = parse_scenario(warm, n_rated_rpm=p.motor.n_rated, T_rated=p.motor.T_rated)
        run = _closed_loop(p, sc, sensored=True)
        if not ESTIMATORS[p.estimator.type].needs_speed:
            _replay(p, p.estimator.type, run, sc)
            _closed_loop(p, sc, sensored=False)
    return time.perf_counter() - t0
