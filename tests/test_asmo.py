"""The ASMO (design note §3) in closed loop: goals G1, G4, G5 of §5.4, S1/S3, the adaptation
gate, gain validation and the estimates besides speed.

Exact parameters and no noise unless stated; e = w_m_hat - w_m in rpm. Run with ``-s`` to
see the measured numbers. The experiments themselves live in :mod:`imdrive_ros.analysis.experiments`.
Each accuracy test asserts the goal of §5.4 and, where the goal is far looser than what
the ASMO of issue 9 (§3.4, (R1)-(R9)) measures, a regression margin stated beside it
(about 2x the measured value); noise and R_s: tests/test_ripple.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from imdrive_ros.analysis import experiments as X
from imdrive_ros.core.errors import ParameterError
from imdrive_ros.core.params import load_params
from imdrive_ros.core.transforms import abc_to_ab

T_RATED = 7.2


@pytest.fixture(scope="module")
def params():
    return load_params()


@pytest.fixture(scope="module")
def s1(params):
    """S1 sensorless and sensored (shared by the S1 and the estimate tests)."""
    return X.run_scenario(params, "S1", False), X.run_scenario(params, "S1", True)


@pytest.fixture(scope="module")
def s3(params):
    return X.run_scenario(params, "S3", False), X.run_scenario(params, "S3", True)


# ----------------------------------------------------------------------------- G1


def test_g1_steady_error_over_speed_and_load_grid(params):
    """G1: 150-1440 rpm, -rated...rated (motoring and regenerating), sensorless closed loop."""
    grid = X.g1_grid(
        params, speeds=(150, 300, 600, 1000, 1440), loads_pu=(-1, -0.5, 0, 0.5, 1), sensored=False
    )
    print("\nG1 sensorless grid (e = w_m_hat - w_m, steady window):")
    print(
        f"  {'rpm':>6} {'T_L':>6} {'f_e Hz':>7} {'mean':>8} {'max':>7} {'track':>7} "
        f"{'run max':>8} stable"
    )
    for q in grid:
        print(
            f"  {q['speed_rpm']:6.0f} {q['load_Nm']:6.1f} {q['f_e_hz']:7.1f} {q['mean']:8.3f} "
            f"{q['max']:7.3f} {q['tracking_mean']:7.3f} {q['run_max']:8.1f} {q['stable']}"
        )
    worst = max(grid, key=lambda q: abs(q["mean"]) if math.isfinite(q["mean"]) else math.inf)
    print(
        f"  worst |mean|: {worst['mean']:.3f} rpm at {worst['speed_rpm']:g} rpm, "
        f"{worst['load_Nm']:g} N m"
    )
    bad = [
        (q["speed_rpm"], q["load_Nm"], q["mean"], q["stable"], q["error"])
        for q in grid
        if not (q["stable"] and abs(q["mean"]) <= 7.0)
    ]  # G1: <= 0.5 % of rated = 7 rpm
    assert not bad, bad
    # regression margin: 2x the worst measured, -0.25 rpm at 1440 rpm (the shipped law's
    # worst was -1.14 rpm at 150 rpm regenerating)
    assert abs(worst["mean"]) <= 0.5, worst


# ----------------------------------------------------------------------------- G4


def test_g4_s2_max_error(params):
    """G4: S2 (start, 50 % load, reversal 1000 -> -1000 rpm) sensorless."""
    m = X.s2_max_error(params)
    print(
        f"\nG4 S2: max |e| {m['max']:.2f} rpm at t = {m['t_max']:.4f} s, through the reversal "
        f"{m['reversal_max']:.2f} rpm, window means {m['windows']}"
    )
    assert m["error"] is None
    assert m["max"] <= 20.0  # G4: max transient error <= 20 rpm
    assert m["max"] <= 3.0  # regression margin: 2x the 1.5 rpm measured (shipped law 10.5)


# ----------------------------------------------------------------------------- G5

G5_POINTS = [
    (n, t_l, err)
    for n in (300.0, 1000.0)
    for t_l in (0.0, T_RATED, -T_RATED)
    for err in (30.0, -30.0)
]


def test_g5_initial_speed_error_removed_within_50_ms(params):
    """G5: a ±30 rpm error of the estimate (sensored drive in steady state) is removed in
    <= 50 ms where |f_e| >= 5 Hz. Removed = |e| stays <= 3 rpm (= 10 % of 30 rpm)."""
    print("\nG5 (threshold 3 rpm; 10 %: |e - e_before| <= 3 rpm):")
    res = [X.initial_speed_error(params, n, t_l, err) for n, t_l, err in G5_POINTS]
    for q in res:
        print(
            f"  {q['speed_rpm']:6.0f} rpm {q['load_Nm']:5.1f} N m f_e {q['f_e_hz']:5.1f} Hz "
            f"err {q['error_rpm']:+.0f}: e0 {q['e0']:+7.2f}  "
            f"t(|e|<3) {q['t_threshold'] * 1e3:6.1f} ms"
            f"  t(10 %) {q['t_10pct'] * 1e3:6.1f} ms  e_end {q['e_end']:+.2f}"
        )
    # below 5 Hz the projection gain fades by design (G5: report it, not pass/fail)
    low = X.initial_speed_error(params, 150.0, -T_RATED, 30.0)
    print(
        f"  report only: 150 rpm regenerating, f_e {low['f_e_hz']:.1f} Hz: t(|e|<3) "
        f"{low['t_threshold'] * 1e3:.1f} ms (nan = not within {0.25 * 1e3:.0f} ms), "
        f"e_end {low['e_end']:+.2f} rpm"
    )
    for q in res:
        assert q["error"] is None
        assert abs(q["f_e_hz"]) >= 5.0, q  # the point is in G5's range
        assert q["t_threshold"] <= 0.050, q  # G5: removed in <= 50 ms
        assert q["t_10pct"] <= 0.050, q
        # regression margin: 2x the 4.4 ms measured (w_b at the cap, 1250 rad/s; the shipped
        # law took up to 26 ms)
        assert q["t_threshold"] <= 0.009, q


# ----------------------------------------------------------------------------- S1, S3


@pytest.mark.parametrize("sid", ["S1", "S3"])
def test_sensorless_scenario_windows_and_load_step_dip(sid, params, s1, s3):
    """Issue: S1 and S3 sensorless are stable, |mean e| <= 7 rpm in the steady windows,
    and the load-step dip is within 1.3x the sensored run's dip. Regression margins: |mean|
    <= 0.5 rpm (2x the 0.25 measured at 1440 rpm), run max <= 7 rpm (2x the 3.5 / 3.2
    measured; the shipped law 26.9 / 11.0), dip within 5 % of the sensored one (measured
    0.998 / 1.000)."""
    m = X.load_step_ratio(params, sid, results=s1 if sid == "S1" else s3)
    print(f"\n{sid} sensorless: run max |e| {m['run_max']:.2f} rpm")
    for name, w in m["windows"].items():
        print(
            f"  {name}: mean e {w['mean']:+.3f} rpm, max |e| {w['max']:.3f}, tracking mean "
            f"{w['tracking_mean']:+.3f} (max {w['tracking_max']:.2f}) rpm"
        )
    for name, s in m["steps"].items():
        print(
            f"  load step {name}: dip {s['dip_sensorless']:.1f} rpm vs sensored "
            f"{s['dip_sensored']:.1f} rpm (ratio {s['ratio']:.3f}); recovery "
            f"{s['recovery_sensorless']:.3f} s vs {s['recovery_sensored']:.3f} s"
        )
    assert m["error"] == (None, None)
    assert m["stable"]  # finished, |e| and tracking within ±2 % rated
    assert m["windows"] and m["steps"]
    for name, w in m["windows"].items():
        assert abs(w["mean"]) <= 7.0, (name, w)  # G1 level: 7 rpm (issue text)
        assert abs(w["mean"]) <= 0.5, (name, w)  # regression margin
    for name, s in m["steps"].items():
        assert s["ratio"] <= 1.3, (name, s)  # issue: dip <= 1.3x sensored
        assert s["ratio"] <= 1.05, (name, s)  # regression margin
    assert m["run_max"] <= 7.0  # regression margin


# ----------------------------------------------------------------------------- gate


@pytest.mark.parametrize("load", [0.0, T_RATED])
def test_gate_opens_and_tracks_at_0p6_nominal_flux(params, load):
    """§3.6 / issue: a drive magnetised to 0.6 psi_s_nom (controller only; the ASMO keeps
    the nominal gate) still opens the gate and estimates the speed (600 rpm, sensorless)."""
    q = X.low_flux_drive(params, ratio=0.6, speed_rpm=600.0, load_Nm=load)
    print(
        f"\n0.6 psi_s_nom, 600 rpm, {load:g} N m: true |psi_r| {q['psi_r']:.3f} Wb, gate "
        f"{q['gate_level']:.3f} Wb, opened at {q['t_gate_open']:.4f} s, health {q['health']!r}, "
        f"mean e {q['mean']:+.3f} rpm (max {q['max']:.3f}), tracking {q['tracking_mean']:+.3f}"
    )
    assert q["psi_r"] < 0.65 * params.psi_r_nom  # the drive really runs at low flux
    assert q["error"] is None
    assert q["t_gate_open"] < X.T_RELEASE + 0.1  # gate open by the release
    assert q["health"] == "ok"  # issue: health "ok"
    assert q["stable"]
    assert abs(q["mean"]) <= 7.0  # issue: tracks speed, 7 rpm (G1)
    assert abs(q["mean"]) <= 0.1  # regression margin: ~3x the 0.02 / 0.03 measured


def test_gate_that_never_opens_reports_a_fault_and_freezes_the_estimate(params):
    """Issue: flux held far below the gate (psi_s_nom 0.3 of nominal, nominal ASMO), sensorless,
    zero speed command: the gate never opens, health starts with "fault" from 1 s on (not
    before), and w_m_hat stays frozen at its initial value."""
    q = X.low_flux_drive(params, ratio=0.3, speed_rpm=0.0)
    print(
        f"\n0.3 psi_s_nom at standstill: true |psi_r| {q['psi_r']:.3f} Wb, gate "
        f"{q['gate_level']:.3f} Wb, first fault at {q['t_fault']:.4f} s, last health "
        f"{q['health']!r}, w_m_hat span {q['w_hat_span_closed']:.3g} rpm"
    )
    assert q["error"] is None
    assert math.isnan(q["t_gate_open"])  # never opens
    assert q["health"].startswith("fault")  # issue: "fault" after 1 s
    assert 1.0 <= q["t_fault"] <= 1.0 + 2 * params.drive.T_s  # ASMO.FAULT_AFTER = 1 s
    assert q["w_hat_span_closed"] == 0.0  # frozen while closed


@pytest.mark.parametrize("flux_gain", ["scheduled", "unity"])
def test_gate_stays_closed_while_the_rotor_turns_at_0p3_flux(flux_gain):
    """Issue: the same 0.3 psi_s_nom drive, sensored and oriented on the controller's own
    current model, turning at 600 rpm. The true |psi_r| (0.15 Wb) stays far below the gate
    (0.25 Wb), so the gate must not open: the estimate stays frozen and health reports the
    fault (a closed gate is a fault to report, §3.6, not a state to hide). Run with both
    rotor-flux gains: the default (13) and g = 1."""
    p = load_params({"estimator.flux_gain": flux_gain})
    q = X.low_flux_drive(p, ratio=0.3, speed_rpm=600.0, sensored=True, flux_source="internal")
    msg = (
        f"flux_gain {flux_gain}: true |psi_r| {q['psi_r']:.3f} Wb, gate {q['gate_level']:.3f} "
        f"Wb, max |psi_r_hat| {q['psi_r_hat_max']:.3f} Wb, gate opened at "
        f"{q['t_gate_open']:.4f} s, last health {q['health'][:40]!r}, w_m_hat span while "
        f"closed {q['w_hat_span_closed']:.3g} rpm (true speed span {q['w_span_closed']:.0f} "
        f"rpm), window mean e {q['mean']:+.1f} rpm"
    )
    print(f"\n0.3 psi_s_nom at 600 rpm (sensored, internal flux), {msg}")
    assert q["error"] is None
    assert q["w_hat_span_closed"] == 0.0, msg  # frozen while closed
    assert q["psi_r_hat_max"] < q["gate_level"], msg  # the flux estimate stays bounded
    assert math.isnan(q["t_gate_open"]), msg  # the gate never opens
    assert q["health"].startswith("fault"), msg  # issue: "fault" after 1 s


# ----------------------------------------------------------------------------- bad gains


@pytest.mark.parametrize(
    "override, words",
    [
        ({"estimator.K1": -1.0e4}, ["estimator.K1", "> 0"]),
        ({"estimator.K1": 0.0}, ["estimator.K1", "> 0"]),
        ({"estimator.ripple_rpm": float("nan")}, ["estimator.ripple_rpm", "finite"]),
        ({"estimator.i_noise": float("inf")}, ["estimator.i_noise", "finite"]),
        ({"estimator.tau_noise": 0.0}, ["estimator.tau_noise", "> 0"]),
        ({"estimator.Phi": 0.5}, ["estimator.K1", "estimator.Phi", "condition 2"]),  # 2.0 >= 1
        ({"estimator.Phi": 1.0}, ["estimator.K1", "estimator.Phi", "condition 2"]),  # = 1 exactly
        ({"estimator.flux_gain": "fixed"}, ["estimator.flux_gain", "scheduled", "unity"]),
    ],
)
def test_bad_gains_are_refused_with_the_rule_named(override, words):
    """Issue: bad estimator gains raise ParameterError naming the parameter and its rule."""
    with pytest.raises(ParameterError) as exc:
        load_params(override)
    msg = str(exc.value)
    print(f"\n{override}: {msg}")
    for w in words:
        assert w in msg, (w, msg)


def test_condition_2_boundary_accepts_just_below_one():
    p = load_params({"estimator.Phi": 1.0001})  # K1/Phi*T_s = 0.9999 < 1
    assert p.asmo.Phi == 1.0001


# (the kernels against their Python source: tests/test_kernels.py)


# ----------------------------------------------------------------------------- estimates


def test_estimates_besides_speed_in_sensored_s1(s1, params):
    """Issue: exact parameters, sensored S1, steady windows: rotor flux within 1 % / 0.5 deg
    of the true psi_r, T_e_hat within 2 % of rated torque of the true T_e, i_s_hat within
    0.2 A of the measured current (the SMO slides), R_r_hat = nominal R_r (lambda_eta = 0)."""
    r = s1[1]
    assert r.error is None and params.asmo.lambda_eta == 0.0
    psi = r["psi_r_a"] + 1j * r["psi_r_b"]
    psi_hat = r["psi_r_hat_a"] + 1j * r["psi_r_hat_b"]
    i_s = np.array([abc_to_ab(*x) for x in np.column_stack([r["i_a"], r["i_b"], r["i_c"]])])
    i_hat = r["i_s_hat_a"] + 1j * r["i_s_hat_b"]
    e = (r["w_m_hat"] - r["w_m"]) * X.RPM
    fails = []
    for w in r.scenario.windows:
        m = (r.t >= w.t0) & (r.t <= w.t1)
        mag = np.abs(np.abs(psi_hat[m]) / np.abs(psi[m]) - 1.0)
        ang = np.degrees(np.abs(np.angle(psi_hat[m] / psi[m])))
        te = np.abs(r["T_e_hat"][m] - r["T_e"][m])
        di = np.abs(i_hat[m] - i_s[m])
        k = int(np.argmax(ang))
        print(
            f"\nS1 sensored {w.name}: |psi| err max {mag.max() * 100:.3f} %, angle max "
            f"{ang.max():.3f} deg at t = {r.t[m][k]:.4f} s (e there {e[m][k]:+.2f} rpm), T_e err "
            f"max {te.max():.4f} N m, |i_s_hat - i_s| max {di.max():.4f} A, "
            f"R_r_hat {np.unique(r['R_r_hat'][m])}"
        )
        for name, val, bound in (
            ("|psi_r| %", mag.max() * 100, 1.0),  # issue: 1 %
            ("angle deg", ang.max(), 0.5),  # issue: 0.5 deg
            ("T_e N m", te.max(), 0.02 * T_RATED),  # issue: 2 % of rated
            ("i_s A", di.max(), 0.2),
        ):  # issue: 0.2 A
            if not val <= bound:
                fails.append(
                    (
                        w.name,
                        name,
                        round(float(val), 4),
                        bound,
                        f"t {r.t[m][k]:.4f} s, e {e[m][k]:+.2f} rpm at the worst angle",
                    )
                )
        assert np.all(r["R_r_hat"][m] == params.motor.R_r)  # issue: lambda_eta = 0
    assert not fails, fails


# ------------------------------------------------------ issue 20: the leak and the projection


@pytest.mark.parametrize(
    "n_rpm, T_L, R_s",
    [(1440.0, 0.0, 0.9), (300.0, 7.2, 1.1), (1000.0, -7.2, 1.0), (60.0, 3.6, 0.9)],
)
def test_the_leak_of_q_keeps_the_steady_state(params, n_rpm, T_L, R_s):
    """(R3), (R5): the leak of q grows with f_e (w_l = w_q + k_l·|w_e,f|) and its steady
    gain is restored by r = (w_l + jw)/(w_q + jw), so the observer's steady state beside a
    sensored drive (its fixed point, detuned plant) is that of the fixed leak w_q: the
    speed bias within 0.01 rpm, the flux-angle error m within 0.5 %. Without r the leak's
    rotation would move m by arg(jw/(jw + w_l)) (asmo_ripple.md §7: a larger fixed leak
    biased the estimate under load)."""
    from imdrive_ros.analysis.stability import linear as L
    from imdrive_ros.core.observers.asmo import ASMO_CONST

    out = []
    for k_l in (0.0, None):  # before issue 20, shipped
        M = L.ObserverMap(
            params, "asmo", L.operating_point(L.detuned(params, R_s=R_s), n_rpm, T_L), 0.05
        )
        if k_l is not None:
            M.c[ASMO_CONST.k_l] = k_l
        M.fixed_point()
        m = complex(M.X0[M.names.index("m_re")], M.X0[M.names.index("m_im")])
        out.append(((M.w_m_hat - M.op.w_m) * 30.0 / math.pi, m))
    assert M.c[ASMO_CONST.k_l] > 0.0
    (b0, m0), (b1, m1) = out
    print(
        f"\n{n_rpm:g} rpm {T_L:+g} N m R_s x{R_s:g}: bias {b0:.5f} -> {b1:.5f} rpm, m {m0:.3e} -> {m1:.3e}"
    )
    assert abs(b1 - b0) < 0.01
    assert abs(m1 - m0) <= 0.005 * abs(m0) + 1e-9


def test_motoring_factor_is_the_sign_of_the_air_gap_power():
    """The smooth sign of w_e·w_sl shared by the hybrid flux gain and the R_s projection
    (R2): ~1 motoring (either direction), ~0 generating, leaning to 1 at no load."""
    from imdrive_ros.core.observers.asmo import KAPPA_P, motoring_py

    eta = 13.4
    assert motoring_py(30.0, 5.0, eta, KAPPA_P) > 0.999
    assert motoring_py(-30.0, -5.0, eta, KAPPA_P) > 0.999
    assert motoring_py(30.0, -5.0, eta, KAPPA_P) < 1e-3
    assert motoring_py(-30.0, 5.0, eta, KAPPA_P) < 1e-3
    assert motoring_py(0.0, 0.0, eta, KAPPA_P) == pytest.approx(0.5 * (1.0 + math.tanh(1.0)))


# ----------------------------------------------------------------------------- self-recovery

KICK_POINTS = [(n, t_l, s) for n in (750.0, 1440.0) for t_l in (0.0, T_RATED) for s in (0.0, 0.05)]


@pytest.mark.parametrize("n_rpm, T_L, noise", KICK_POINTS)
def test_a_500_rpm_kick_of_the_speed_state_is_detected_and_recovered(params, n_rpm, T_L, noise):
    """Issue 20 part 4 (design §3.7 (R10)): +500 rpm added to the ASMO's speed state in a
    sensorless closed loop at steady state is reported as "lost track" within 50 ms, and
    w_m_hat is back within 10 rpm of the true speed within 0.5 s, without a trip; no
    lost-track event before the kick (measured: detected 0.1-0.2 ms after it, back in 6-9 ms
    without noise and 0.10-0.19 s at 0.05 A)."""
    q = X.speed_state_kick(params, n_rpm, T_L, noise_std=noise)
    print(
        f"\n  {n_rpm:.0f} rpm {T_L:+.1f} N m noise {noise:.2f} A: detect "
        f"{q['t_detect'] * 1e3:.2f} ms, back (10 rpm) {q['t_back'] * 1e3:.1f} ms, after: "
        f"mean {q['e_mean']:+.3f} rms {q['e_rms']:.3f} rpm, events {q['events']}"
    )
    assert q["error"] is None and not q["tripped"], q
    assert q["events_before"] == 0, q
    assert q["events"] >= 1, q
    assert q["t_detect"] <= 0.050, q
    assert q["t_back"] <= 0.5, q
    assert abs(q["e_mean"]) <= 1.0 and q["e_rms"] <= 5.0, q


def test_the_kick_is_the_same_in_the_fused_loop_and_step_by_step(params):
    """The test hook acts on the drive between two runs: the fused loop and the stepwise path
    give the same detection, recovery and errors."""
    a = X.speed_state_kick(params, 750.0, T_RATED, t_observe=0.1)
    b = X.speed_state_kick(params, 750.0, T_RATED, t_observe=0.1, stepwise=True)
    assert a == b


def test_no_lost_track_in_the_sensorless_scenarios(s1, s3):
    """No recovery event (R10) in the nominal S1 and S3 runs."""
    from imdrive_ros.analysis.summary import recoveries

    for r in (s1[0], s3[0]):
        assert recoveries(r) == [], r.health


def test_a_recovery_is_a_warn_and_a_failure_of_the_maps():
    """A lost-track health (R10) is WARN on /estimator/health (whatever the gate), a
    "recovered" status that the sweep's summary does not count as ok, and a RECOVERED in
    compare's status."""
    from imdrive_ros import wire
    from imdrive_ros.analysis.score import (
        ErrorStats,
        GateStats,
        ObserverScore,
        RotorResistanceScore,
    )
    from imdrive_ros.analysis.sweep import case as C
    from imdrive_ros.analysis.sweep.outputs import per_observer
    from imdrive_ros.core.observers.base import LOST, health_text, is_lost_track

    reason = health_text(LOST, 59.0, 1.8, 0.5, 0.45)
    assert is_lost_track(reason) and not is_lost_track(health_text(0.0, 0.0, 0.0, 0.5, 0.45))
    values = {"gate_open": "true"}
    assert wire.health_message(0, True, reason) == wire.cdr_diagnostic_array(
        0, "estimator", wire.DIAG_WARN, reason, values
    )
    assert wire.health_message(0, True, "ok") == wire.cdr_diagnostic_array(
        0, "estimator", wire.DIAG_OK, "ok", values
    )
    t = np.linspace(0.0, 1.0, 1001)
    w = np.full_like(t, 100.0)
    rows = []
    for rec in (False, True):
        row = {"observer": "asmo", "failed": False, "cost_s": 0.0}
        C._score(
            row,
            t,
            w,
            w,
            [("w", 0.5, 1.0)],
            w_rated=150.0,
            error=None,
            tripped=False,
            recovered=rec,
        )
        rows.append(row)
    assert [r["status"] for r in rows] == ["ok", "recovered"]
    s = per_observer(rows, ["asmo"])[0]
    assert (s["ok"], s["recovered"]) == (1, 1)
    score = ObserverScore(
        "asmo",
        "ASMO",
        1,
        0.0,
        None,
        True,
        GateStats(0.0, 1.0),
        ErrorStats(0.0, 0.0, 0.0, 0.0, 1),
        None,
        [],
        None,
        RotorResistanceScore(False),
        recoveries=2,
        t_first_recovery=1.8,
    )
    assert score.status.startswith("RECOVERED 2x")
