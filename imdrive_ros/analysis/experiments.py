"""Measurement experiments for the goals of design note §5.4 (no ROS, no plotting).

Each function builds its scenario in memory (:func:`~imdrive_ros.core.scenario.parse_scenario`),
runs it with :func:`~imdrive_ros.sim.simulate` and returns a plain dict of measured numbers.
Units: speeds and speed errors in mechanical rpm, times in s, torques in N*m. The error is
e = w_m_hat - w_m (estimate minus true, §5.4; :mod:`imdrive_ros.core.metrics`); "mean" is
its signed mean over a steady window, "rms" its RMS there, "max" the largest |e| there;
"tracking" is w_m - w_m_ref.

Common timeline of a steady operating point (:func:`steady_timeline`):

- 0-0.3 s: magnetisation (the controller holds the torque at zero for 0.25 s; the
  estimator's gate opens at about 0.26 s); speed reference released at 0.3 s;
- speed ramp at ``ramp_rpm_s`` (2880 rpm/s, the rate of S1) to ``speed_rpm``;
- 0.1 s later the load ramps to ``load_Nm`` over ``t_load_ramp`` = 0.1 s (an active load;
  negative = regeneration, the load drives the shaft);
- ``t_settle`` = 0.8 s after the load ramp, a steady window of ``t_window`` = 0.4 s.

Why 0.8 s: after a load change the estimate carries a transient of about
ΔT_L/(J_hat·alpha_w) (≈ 30 rpm for rated load, §3.4) that decays with the load-torque
estimate at ≈ 6.5 1/s, and the speed loop's slow pole sits at alpha_i = alpha_s/4 =
6.25 rad/s; both have a time constant of ≈ 0.16 s, so 0.8 s (5 time constants) leaves a
residual below ~0.5 rpm. Ramping the load instead of stepping it lowers the transient's
peak (≈ 17 instead of 28 rpm at 1440 rpm) but does not shorten the settling (measured).
The 0.4 s window spans the ≈ 0.8 Hz ringing that low-speed regenerating points show.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np

from ..core import metrics
from ..core.lockstep import ControllerBlock, Drive
from ..core.observers.asmo import ASMO
from ..core.params import Params, load_params
from ..core.scenario import Scenario, load_scenario, parse_scenario
from ..sim import SimResult, simulate
from .summary import recoveries, run_metrics

Breakpoints = Sequence[tuple[float, float]]  # (t s, value) of a scenario signal

RPM = metrics.RPM  # rad/s -> rpm
T_RELEASE = metrics.SETTLE_S  # s, speed reference released (design note §5.2)


# ----------------------------------------------------------------------------- helpers


def steady_timeline(
    speed_rpm: float,
    *,
    ramp_rpm_s: float = 2880.0,
    t_load_ramp: float = 0.1,
    t_settle: float = 0.8,
    t_window: float = 0.4,
) -> dict[str, float]:
    """Times (s) of one steady operating point: ramp end, load start/end, window."""
    t_ramp = T_RELEASE + abs(speed_rpm) / ramp_rpm_s
    t_load0 = t_ramp + 0.1
    t_load1 = t_load0 + t_load_ramp
    t0 = t_load1 + t_settle
    return {
        "t_ramp_end": t_ramp,
        "t_load0": t_load0,
        "t_load1": t_load1,
        "t0": t0,
        "t1": t0 + t_window,
    }


def _scenario(
    params: Params,
    name: str,
    t_end: float,
    speed_bp: Breakpoints,
    load_bp: Breakpoints,
    windows: Iterable[tuple[str, float, float]] = (),
) -> Scenario:
    """An in-memory scenario (rpm, N*m breakpoints), parsed and validated like a file."""

    def bps(pts: Breakpoints) -> str:
        return "[" + ", ".join(f"[{float(t)!r}, {float(v)!r}]" for t, v in pts) + "]"

    win = "".join(
        f"\n    - {{name: {n}, t0: {float(a)!r}, t1: {float(b)!r}}}" for n, a, b in windows
    )
    text = (
        f"scenario:\n  name: {name}\n  t_end: {float(t_end)!r}\n"
        f"  units: {{speed: rpm, torque: N*m}}\n"
        f"  speed_reference: {bps(speed_bp)}\n  load_torque: {bps(load_bp)}\n"
        f"  windows: {'[]' if not windows else ''}{win}\n"
    )
    m = params.motor
    return parse_scenario(text, n_rated_rpm=m.n_rated, T_rated=m.T_rated, source=f"<{name}>")


def _steady_scenario(
    params: Params, speed_rpm: float, load_Nm: float, **timing: float
) -> tuple[Scenario, dict[str, float]]:
    tl = steady_timeline(speed_rpm, **timing)
    sc = _scenario(
        params,
        f"steady_{speed_rpm:g}rpm_{load_Nm:g}Nm",
        tl["t1"],
        [(0.0, 0.0), (T_RELEASE, 0.0), (tl["t_ramp_end"], speed_rpm)],
        [(0.0, 0.0), (tl["t_load0"], 0.0), (tl["t_load1"], load_Nm)],
        [("steady", tl["t0"], tl["t1"])],
    )
    return sc, tl


def _asmo(drive: Drive) -> ASMO:
    """The drive's estimator, whose state or gate the experiment uses: the ASMO's."""
    est = drive.estimator.estimator
    if not isinstance(est, ASMO):
        raise ValueError(
            f"estimator.type = {type(est).__name__}: this experiment needs the ASMO "
            "(estimator.type: asmo)"
        )
    return est


def _gate_mask(r: SimResult) -> np.ndarray:
    """Per-sample gate state from the health change list."""
    gate = np.zeros(r.n, dtype=bool)
    for (k, g, _), nxt in zip(r.health, r.health[1:] + [(r.n, None, None)]):
        gate[k : nxt[0]] = g
    return gate


def _steady_metrics(
    r: SimResult, tl: dict[str, float], speed_rpm: float, load_Nm: float
) -> dict[str, Any]:
    t = r.t
    band = 0.02 * r.params.motor.n_rated  # ±2 % of rated speed (§5.4 recovery band)
    out: dict[str, Any] = {
        "speed_rpm": speed_rpm,
        "load_Nm": load_Nm,
        "error": r.error,
        "window": (tl["t0"], tl["t1"]),
        "recoveries": len(recoveries(r)),
    }
    m = (t >= tl["t0"]) & (t <= tl["t1"])
    if r.error is not None or not m.any():
        out.update(
            mean=math.nan,
            rms=math.nan,
            max=math.nan,
            tracking_mean=math.nan,
            tracking_max=math.nan,
            run_max=math.nan,
            f_e_hz=math.nan,
            stable=False,
        )
        return out
    e = (r["w_m_hat"] - r["w_m"]) * RPM
    tr = (r["w_m"] - r["w_m_ref"]) * RPM
    es, ts = metrics.error_stats(e[m]), metrics.error_stats(tr[m])
    out.update(
        mean=es.mean,
        rms=es.rms,
        max=es.max_abs,
        tracking_mean=ts.mean,
        tracking_max=ts.max_abs,
        run_max=metrics.run_max_abs(t, e, T_RELEASE),
        f_e_hz=float(np.mean(r["w_e_hat"][m]) / (2.0 * math.pi)),
        T_e=float(np.mean(r["T_e"][m])),
    )
    out["stable"] = bool(
        np.isfinite(e).all() and out["max"] <= band and out["tracking_max"] <= band
    )
    return out


# ----------------------------------------------------------------------------- G1


def steady_point(
    params: Params,
    speed_rpm: float,
    load_Nm: float,
    sensored: bool = False,
    t_settle: float = 0.8,
    t_window: float = 0.4,
    **timing: float,
) -> dict[str, Any]:
    """G1 (§5.4): steady estimation error at one operating point.

    Timeline in the module docstring (ramp to ``speed_rpm`` after the 0.3 s release, the
    load ramped in 0.1 s after the speed ramp, a window ``t_settle`` after the load). Returns
    ``mean`` (signed mean of e in the window, rpm), ``rms`` (its RMS), ``max`` (max |e|
    there), ``tracking_mean`` / ``tracking_max`` (w_m - w_m_ref), ``run_max`` (max |e| from
    the release on: transients included), ``f_e_hz`` (the controller's w_e_hat over 2 pi in the window), ``T_e``, and
    ``stable``: the run finished and both |e| and |tracking| stayed within ±2 % of rated
    speed (the recovery band of §5.4) over the whole window. ``error`` is the run's error text.
    """
    sc, tl = _steady_scenario(
        params, speed_rpm, load_Nm, t_settle=t_settle, t_window=t_window, **timing
    )
    r = simulate(params, sc, sensored=sensored)
    return _steady_metrics(r, tl, speed_rpm, load_Nm)


def g1_grid(
    params: Params,
    speeds: Iterable[float] = (150, 300, 600, 1000, 1440),
    loads_pu: Iterable[float] = (-1, -0.5, 0, 0.5, 1),
    sensored: bool = False,
    progress: Callable[[int, int], None] | None = None,
    **kw: float,
) -> list[dict[str, Any]]:
    """G1 (§5.4) over a grid: :func:`steady_point` at every speed (rpm) x load (p.u. of
    ``motor.T_rated``; negative = regeneration). Each point is the dict of
    :func:`steady_point` (speed_rpm, load_Nm, mean, rms, max, stable, ...).
    ``progress(k, n)`` is called after each point."""
    T_r = params.motor.T_rated
    grid = [(float(n), float(load) * T_r) for n in speeds for load in loads_pu]
    out = []
    for n, load in grid:
        out.append(steady_point(params, n, load, sensored=sensored, **kw))
        if progress is not None:
            progress(len(out), len(grid))
    return out


# ----------------------------------------------------------------------------- G5


def initial_speed_error(
    params: Params,
    speed_rpm: float,
    load_Nm: float,
    error_rpm: float = 30.0,
    threshold_rpm: float = 3.0,
    t_observe: float = 0.25,
    t_settle: float = 0.8,
) -> dict:
    """G5 (§5.4): time to remove an initial speed-estimate error (≤ 50 ms at |f_e| ≥ 5 Hz).

    A *sensored* drive (the controller runs on the measured speed, so the injected error
    does not move the shaft; the controller does orient on the estimator's flux) settles at
    the operating point (:func:`steady_timeline`; injection at the window start). Then the
    ASMO's speed state is set to the true speed + ``error_rpm`` (``set_state(w_m=...)``;
    the integrator x takes the offset) and the drive runs ``t_observe`` s more.

    Returns ``t_threshold``: time from the injection until |e| stays ≤ ``threshold_rpm``
    (default 3 rpm) to the end of the observation; ``t_10pct``: until |e - e_before| stays
    ≤ 10 % of |error_rpm| (e_before = the mean error over the 0.1 s before the injection);
    both nan if not reached. Also ``e0`` (the first error after the injection), ``peak``
    (max |e| after it), ``e_before``, ``e_end`` (mean over the last 20 ms) and ``f_e_hz``
    (the controller's stator frequency before the injection).
    """
    tl = steady_timeline(speed_rpm, t_settle=t_settle)
    t_inj = tl["t0"]
    sc1 = _scenario(
        params,
        "g5_settle",
        t_inj,
        [(0.0, 0.0), (T_RELEASE, 0.0), (tl["t_ramp_end"], speed_rpm)],
        [(0.0, 0.0), (tl["t_load0"], 0.0), (tl["t_load1"], load_Nm)],
    )
    drive = Drive(params, sensored=True)
    r1 = simulate(params, sc1, sensored=True, drive=drive)
    out = {
        "speed_rpm": speed_rpm,
        "load_Nm": load_Nm,
        "error_rpm": error_rpm,
        "threshold_rpm": threshold_rpm,
        "error": r1.error,
    }
    if r1.error is not None:
        return out
    last = r1.t >= t_inj - 0.1
    e1 = (r1["w_m_hat"] - r1["w_m"]) * RPM
    out["e_before"] = e_before = float(e1[last].mean())
    out["f_e_hz"] = float(np.mean(r1["w_e_hat"][last]) / (2.0 * math.pi))
    asmo = _asmo(drive)
    asmo.set_state(w_m=drive.plant.machine.w_m + error_rpm / RPM)
    sc2 = _scenario(params, "g5_observe", t_observe, [(0.0, speed_rpm)], [(0.0, load_Nm)])
    r2 = simulate(params, sc2, sensored=True, drive=drive)
    out["error"] = r2.error
    out["recoveries"] = len(recoveries(r1)) + len(recoveries(r2))
    if r2.error is not None:
        return out
    e = (r2["w_m_hat"] - r2["w_m"]) * RPM
    t = r2.t

    def settle(bad: np.ndarray) -> float:
        idx = np.flatnonzero(bad)
        if idx.size == 0:
            return 0.0
        return math.nan if idx[-1] == e.size - 1 else float(t[idx[-1] + 1])

    out.update(
        e0=float(e[0]),
        peak=float(np.abs(e).max()),
        e_end=float(e[t >= t[-1] - 0.02].mean()),
        t_threshold=settle(np.abs(e) > threshold_rpm),
        t_10pct=settle(np.abs(e - e_before) > 0.1 * abs(error_rpm)),
    )
    return out


def speed_state_kick(
    params: Params,
    speed_rpm: float,
    load_Nm: float,
    kick_rpm: float = 500.0,
    noise_std: float = 0.0,
    back_rpm: float = 10.0,
    t_observe: float = 1.0,
    stepwise: bool = False,
) -> dict:
    """Self-recovery (issue 20 part 4, design §3.7 (R10)): the *sensorless* drive settles at
    the operating point (:func:`steady_timeline`, current-sensor noise ``noise_std`` A rms,
    seed 1), then ``kick_rpm`` is added to the ASMO's speed state (``set_state(w_m=...)``:
    the test hook, here only) and the drive runs ``t_observe`` s more on the same drive
    (fused loop, or ``stepwise``).

    Returns ``t_detect`` (s from the kick to the first "lost track" health, nan if none),
    ``t_back`` (s until |e| stays <= ``back_rpm``, nan if not), ``e_mean``/``e_rms`` (rpm)
    from then to the end, ``events`` (lost-track events after the kick), ``events_before``
    (before it), ``tripped``, ``error`` and ``peak`` (max |e| after the kick)."""
    from ..core.inverter import CurrentSensor

    tl = steady_timeline(speed_rpm)
    t_kick = tl["t0"]
    sc1 = _scenario(
        params,
        "kick_settle",
        t_kick,
        [(0.0, 0.0), (T_RELEASE, 0.0), (tl["t_ramp_end"], speed_rpm)],
        [(0.0, 0.0), (tl["t_load0"], 0.0), (tl["t_load1"], load_Nm)],
    )
    drive = Drive(params, False, CurrentSensor(noise_std=noise_std, seed=1))
    r1 = simulate(params, sc1, sensored=False, drive=drive, stepwise=stepwise)
    out = {"speed_rpm": speed_rpm, "load_Nm": load_Nm, "kick_rpm": kick_rpm, "error": r1.error}
    out["events_before"] = len(recoveries(r1))
    out["tripped"] = drive.inverter.tripped
    if r1.error is not None:
        return out
    asmo = _asmo(drive)
    w_r = asmo.state["w_r"].real  # a float (the state holds complex fluxes too)
    asmo.set_state(w_m=w_r / params.motor.n_p + kick_rpm / RPM)
    sc2 = _scenario(params, "kick_observe", t_observe, [(0.0, speed_rpm)], [(0.0, load_Nm)])
    r2 = simulate(params, sc2, sensored=False, drive=drive, stepwise=stepwise)
    ev = recoveries(r2)
    e = (r2["w_m_hat"] - r2["w_m"]) * RPM
    bad = np.flatnonzero(~(np.abs(e) <= back_rpm))
    k = 0 if bad.size == 0 else int(bad[-1]) + 1
    after = e[k:]
    out.update(
        error=r2.error,
        tripped=drive.inverter.tripped,
        events=len(ev),
        t_detect=ev[0] if ev else math.nan,
        t_back=float(r2.t[k]) if k < e.size else math.nan,
        e_mean=float(after.mean()) if after.size else math.nan,
        e_rms=float(np.sqrt(np.mean(after * after))) if after.size else math.nan,
        peak=float(np.abs(e).max()),
    )
    return out


# ----------------------------------------------------------------------------- scenarios


def run_scenario(params: Params, scenario_id: str, sensored: bool) -> SimResult:
    """One scenario file of config/scenarios (by id) at the motor's rated values."""
    m = params.motor
    sc = load_scenario(scenario_id, n_rated_rpm=m.n_rated, T_rated=m.T_rated)
    return simulate(params, sc, sensored=sensored)


def s2_max_error(params: Params, result: SimResult | None = None) -> dict:
    """G4 (§5.4, ≤ 20 rpm): largest |e| of sensorless S2 (start, 50 % load step, reversal
    1000 -> -1000 rpm through zero speed). Returns ``max`` over the whole run, ``t_max`` (s),
    ``reversal_max`` over 1.5-2.8 s, ``windows`` (the mean e per steady window of S2) and
    ``error``. ``result``: an existing sensorless S2 run to measure instead of running one."""
    r = result if result is not None else run_scenario(params, "S2", sensored=False)
    e = np.abs(r["w_m_hat"] - r["w_m"]) * RPM
    k = int(np.argmax(e))
    rev = (r.t >= 1.5) & (r.t <= 2.8)
    m = run_metrics(r)
    return {
        "max": float(e[k]),
        "t_max": float(r.t[k]),
        "reversal_max": float(e[rev].max()),
        "windows": {n: w["estimate_mean_rpm"] for n, w in m["windows"].items()},
        "error": r.error,
    }


def load_step_ratio(
    params: Params, scenario_id: str, results: tuple[SimResult, SimResult] | None = None
) -> dict:
    """G3 (§5.4, S4: dip ≤ 1.2x sensored) and the issue's 1.3x for S1/S3: the load-step dip
    of the sensorless run over the sensored run's dip (both with the same controller and the
    default estimator; metrics of :func:`imdrive_ros.analysis.summary.run_metrics`).

    Returns ``steps``: per load step {dip_sensorless, dip_sensored (rpm), ratio,
    recovery_sensorless, recovery_sensored (s)}; ``windows``: per steady window of the
    sensorless run {mean, rms, max (e, rpm), tracking_mean, tracking_max}; ``run_max`` (max |e|
    of the sensorless run), ``error`` (sensorless, sensored), and ``stable``: both runs
    finished and, in every window of the sensorless run, |e| and |tracking| stayed within
    ±2 % of rated speed. ``results``: existing (sensorless, sensored) runs of the scenario
    to measure instead of running them.
    """
    rl, rs = (
        results
        if results is not None
        else (run_scenario(params, scenario_id, False), run_scenario(params, scenario_id, True))
    )
    ml, ms = run_metrics(rl), run_metrics(rs)
    steps = {}
    for name, sl in ml["load_steps"].items():
        ss = ms["load_steps"][name]
        steps[name] = {
            "dip_sensorless": sl["dip_rpm"],
            "dip_sensored": ss["dip_rpm"],
            "ratio": sl["dip_rpm"] / ss["dip_rpm"] if ss["dip_rpm"] > 0 else math.nan,
            "recovery_sensorless": sl["recovery_s"],
            "recovery_sensored": ss["recovery_s"],
        }
    windows = {
        n: {
            "mean": w["estimate_mean_rpm"],
            "rms": w["estimate_rms_rpm"],
            "max": w["estimate_max_rpm"],
            "tracking_mean": w["tracking_mean_rpm"],
            "tracking_max": w["tracking_max_rpm"],
        }
        for n, w in ml["windows"].items()
    }
    e = np.abs(rl["w_m_hat"] - rl["w_m"]) * RPM
    band = 0.02 * params.motor.n_rated
    stable = (
        rl.error is None
        and rs.error is None
        and bool(np.isfinite(e).all())
        and all(w["max"] <= band and w["tracking_max"] <= band for w in windows.values())
    )
    return {
        "steps": steps,
        "windows": windows,
        "run_max": float(e.max()) if e.size else math.nan,
        "error": (rl.error, rs.error),
        "stable": stable,
    }


# ----------------------------------------------------------------------------- gate


def low_flux_drive(
    params: Params,
    ratio: float = 0.6,
    speed_rpm: float = 600.0,
    load_Nm: float = 0.0,
    sensored: bool = False,
    flux_source: str | None = None,
    t_settle: float = 0.8,
    t_window: float = 0.4,
) -> dict:
    """The adaptation gate (§3.6): a drive magnetised below the estimator's nominal flux.

    ``Params.psi_r_nom`` follows ``controller.psi_s_nom``, so lowering that parameter would
    lower the ASMO's gate with it and test nothing. Here the drive is built from the nominal
    ``params`` (plant and ASMO, gate at ``psi_gate·psi_r_nom`` of the nominal flux) and its
    controller is then replaced by one whose ``psi_s_nom`` is ``ratio`` times nominal (and,
    if given, ``controller.flux_source``; ``internal`` lets the controller orient on its own
    current model so that the drive runs even when the ASMO's gate never opens). The point
    of :func:`steady_timeline` is then run.

    Returns the :func:`steady_point` numbers plus ``gate_level`` (Wb), ``psi_r`` (true
    |psi_r| in the window, Wb), ``psi_r_hat_max`` (largest |psi_r_hat| of the run, Wb),
    ``t_gate_open`` (first sample with the gate open, s; nan if never), ``health`` (the
    last health string), ``t_fault`` (first "fault..." health, s; nan if none),
    ``w_hat_span_closed`` (max - min of w_m_hat while the gate was closed, rpm: 0 =
    frozen) and ``w_span_closed`` (the same for the true speed).
    """
    low = load_params(
        params.flat(),
        {
            "controller.psi_s_nom": ratio * params.controller.psi_s_nom,
            **({"controller.flux_source": flux_source} if flux_source else {}),
        },
    )
    drive = Drive(params, sensored)
    drive.controller = ControllerBlock(low)
    sc, tl = _steady_scenario(params, speed_rpm, load_Nm, t_settle=t_settle, t_window=t_window)
    r = simulate(params, sc, sensored=sensored, drive=drive)
    out = _steady_metrics(r, tl, speed_rpm, load_Nm)
    gate = _gate_mask(r)
    m = (r.t >= tl["t0"]) & (r.t <= tl["t1"])
    opened = np.flatnonzero(gate)
    faults = [k for k, _, h in r.health if h.startswith("fault")]
    closed = ~gate
    psi_abs = np.hypot(r["psi_r_a"][m], r["psi_r_b"][m])
    out.update(
        ratio=ratio,
        gate_level=_asmo(drive).gate.on_level,
        psi_r=float(psi_abs.mean()) if m.any() else math.nan,
        psi_r_hat_max=float(np.hypot(r["psi_r_hat_a"], r["psi_r_hat_b"]).max()),
        t_gate_open=float(r.t[opened[0]]) if opened.size else math.nan,
        health=r.health[-1][2] if r.health else "",
        t_fault=float(r.t[faults[0]]) if faults else math.nan,
        w_hat_span_closed=float(np.ptp(r["w_m_hat"][closed]) * RPM if closed.any() else 0.0),
        w_span_closed=float(np.ptp(r["w_m"][closed]) * RPM if closed.any() else 0.0),
    )
    return out
