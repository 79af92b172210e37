"""Baseline observers of design note §4 (MRAS, Luenberger, EKF, textbook SMO).

Each is run open loop (estimation only) on a sensored closed-loop drive: the drive runs on
the measured speed with the current-model orientation, and the observer is fed offline
with the recorded measured currents and commanded voltages, exactly what ``imdrive
compare`` does with a bag. Bounds (stated once for all four, noise-free, exact
parameters): in the loaded steady window |mean error| <= 1.5 rpm and max |error| <= 5 rpm
(0.1 % / 0.35 % of rated speed), flux magnitude within 3 % and angle within 2 deg of the
true rotor flux, and no error above 100 rpm anywhere after 0.6 s.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from imdrive_ros.analysis.inputs import clarke
from imdrive_ros.core.observers import Estimator, make_estimator
from imdrive_ros.core.params import load_params
from imdrive_ros.core.scenario import parse_scenario
from imdrive_ros.sim import simulate

RPM = 30.0 / math.pi
BASELINES = ("mras", "luenberger", "ekf", "smo")
MEAN_BOUND, MAX_BOUND, RUN_BOUND = 1.5, 5.0, 100.0  # rpm
FLUX_MAG_BOUND, FLUX_ANG_BOUND = 0.03, 2.0  # fraction, deg

SCENARIOS = {
    "1440rpm": """scenario:
  name: rated_1440
  t_end: 2.0
  speed_reference: [[0.0, 0.0], [0.3, 0.0], [0.8, 1440.0]]
  load_torque: [[0.0, 0.0], [1.0, 0.0], [1.0, 7.2]]
  windows: [{name: noload, t0: 0.85, t1: 1.0}, {name: loaded, t0: 1.5, t1: 2.0}]
""",
    "300rpm": """scenario:
  name: loaded_300
  t_end: 1.8
  speed_reference: [[0.0, 0.0], [0.3, 0.0], [0.5, 300.0]]
  load_torque: [[0.0, 0.0], [0.8, 0.0], [0.8, 7.2]]
  windows: [{name: noload, t0: 0.6, t1: 0.8}, {name: loaded, t0: 1.3, t1: 1.8}]
""",
    "regen150": """scenario:
  name: regen_150
  t_end: 1.8
  speed_reference: [[0.0, 0.0], [0.3, 0.0], [0.4, 150.0]]
  load_torque: [[0.0, 0.0], [0.6, 0.0], [0.7, -7.2]]
  windows: [{name: loaded, t0: 1.2, t1: 1.8}]
""",
}


@pytest.fixture(scope="module")
def runs():
    p = load_params({"estimator.type": "current_model"})
    out = {}
    for key, text in SCENARIOS.items():
        sc = parse_scenario(text, n_rated_rpm=1440.0, T_rated=7.2, source=key)
        r = simulate(p, sc, sensored=True)
        assert r.error is None, r.error
        out[key] = r
    return out


def offline(kind: str, r, over: dict | None = None):
    """Feed the recorded i_meas and v_ref of ``r`` to observer ``kind``; (w_m_hat, psi_hat)."""
    obs = make_estimator(load_params({"estimator.type": kind, **(over or {})}))
    i_ab = clarke(r["i_a"], r["i_b"], r["i_c"]).tolist()
    v_ab = clarke(r["v_ref_a"], r["v_ref_b"], r["v_ref_c"]).tolist()
    w = np.full(len(i_ab), np.nan)
    psi = np.full(len(i_ab), np.nan, dtype=complex)
    for k, (i, v) in enumerate(zip(i_ab, v_ab)):
        try:
            e = obs.correct(i, math.nan)
            obs.predict(v)
        except ValueError:  # a diverged state (non-finite): keep NaN from here on
            break
        w[k] = e.w_m
        psi[k] = e.psi_r_ab
    return w, psi


def _window(r, name):
    w = next(w for w in r.scenario.windows if w.name == name)
    return (r.t >= w.t0) & (r.t <= w.t1)


@pytest.mark.parametrize("kind", BASELINES)
def test_registered_behind_the_estimator_interface(kind):
    obs = make_estimator(load_params({"estimator.type": kind}))
    assert isinstance(obs, Estimator) and obs.name == kind and not obs.needs_speed
    e = obs.correct(1.0 + 0.5j, math.nan)
    assert e.w_m == 0.0 and not e.gate_open and e.R_r == pytest.approx(1.294)
    obs.predict(10.0 + 0j)


@pytest.mark.parametrize("case", ["1440rpm", "300rpm"])
@pytest.mark.parametrize("kind", BASELINES)
def test_tracks_speed_and_flux_with_rated_load(kind, case, runs):
    r = runs[case]
    w, psi = offline(kind, r)
    err = (w - r["w_m"]) * RPM
    m = _window(r, "loaded")
    assert np.all(np.isfinite(err)), f"{kind} diverged"
    mean, worst = float(err[m].mean()), float(np.abs(err[m]).max())
    assert abs(mean) <= MEAN_BOUND and worst <= MAX_BOUND, (kind, case, mean, worst)
    assert np.abs(err[r.t >= 0.6]).max() <= RUN_BOUND, (kind, case)
    psi_true = r["psi_r_a"][m] + 1j * r["psi_r_b"][m]
    mag = np.abs(np.abs(psi[m]) / np.abs(psi_true) - 1.0).max()
    ang = np.degrees(np.abs(np.angle(psi[m] / psi_true)).max())
    assert mag <= FLUX_MAG_BOUND and ang <= FLUX_ANG_BOUND, (kind, case, mag, ang)


def _error_matrix_poly(g_i, g_psi, w, m):
    """Characteristic polynomial coefficients of the Luenberger error dynamics (complex)."""
    sLs = m.sigma_L_s
    a_s = m.R_s / sLs
    c = m.L_m / (sLs * m.L_r)
    a1 = a_s + c * m.L_m * m.eta
    A = np.array([[-a1 - g_i, c * (m.eta - 1j * w)], [m.eta * m.L_m - g_psi, -(m.eta - 1j * w)]])
    return A, a_s, a1, c


_OBS = {}


def _gains_at(kind_over, w_r):
    """(g_i, g_psi) the Luenberger observer uses at w_r_hat = w_r."""
    from imdrive_ros.core.observers.luenberger import LUENBERGER_STATE

    key = tuple(sorted(kind_over.items()))
    if key not in _OBS:
        p = load_params({"estimator.type": "luenberger", **kind_over})
        _OBS[key] = (make_estimator(p), p.motor)
    obs, motor = _OBS[key]
    obs.vectors().st[LUENBERGER_STATE.w_r] = w_r  # the gate is closed, so the correction keeps it
    obs.correct(0j, math.nan)
    return obs.gains, motor


def test_luenberger_gains_place_poles_and_keep_the_speed_gain_sign():
    m = load_params().motor
    k = load_params().luenberger.k
    # plain Kubota gains: observer poles = k x motor poles at every speed
    for w in (0.0, 60.0, -150.0, 300.0):
        (g_i, g_psi), _ = _gains_at({"estimator.luen_w_lambda": 0.0}, w)
        A, *_ = _error_matrix_poly(g_i, g_psi, w, m)
        M, *_ = _error_matrix_poly(0.0, 0.0, w, m)
        assert np.allclose(
            np.sort_complex(np.linalg.eigvals(A)),
            np.sort_complex(k * np.linalg.eigvals(M)),
            rtol=1e-9,
        )
    # DC gain of the speed law ~ w_e·Im{P(j w_e)}: sign over motoring and regenerating points
    bad_plain, bad_mod = 0, 0
    for w in np.linspace(-300.0, 300.0, 61):
        for w_sl in np.linspace(-25.0, 25.0, 21):
            w_e = w + w_sl
            if abs(w_e) < 1e-6:
                continue
            for over, count in (({"estimator.luen_w_lambda": 0.0}, "plain"), ({}, "mod")):
                (g_i, g_psi), _ = _gains_at(over, w)
                A, *_ = _error_matrix_poly(g_i, g_psi, w, m)
                P = np.linalg.det(1j * w_e * np.eye(2) - A)
                if w_e * P.imag <= 0.0:
                    if count == "plain":
                        bad_plain += 1
                    else:
                        bad_mod += 1
                if count == "mod":
                    assert np.all(np.linalg.eigvals(A).real < -5.0), (w, w_sl)  # stable, margin
    assert bad_plain > 20  # Kubota's known unstable region (low-speed regeneration)
    assert bad_mod == 0  # the rotated gain (L5) removes it everywhere on the grid
    # at standstill the modification is Kubota's gain
    assert np.allclose(_gains_at({}, 0.0)[0], _gains_at({"estimator.luen_w_lambda": 0.0}, 0.0)[0])


def test_luenberger_regeneration_needs_the_gain_modification(runs):
    r = runs["regen150"]
    m = _window(r, "loaded")
    w, _ = offline("luenberger", r)
    err = (w - r["w_m"]) * RPM
    assert np.all(np.isfinite(err)) and np.abs(err[m]).max() <= MAX_BOUND
    w0, _ = offline("luenberger", r, {"estimator.luen_w_lambda": 0.0})
    err0 = (w0 - r["w_m"]) * RPM
    assert not np.all(np.isfinite(err0)) or np.abs(err0[m]).max() > 50.0  # plain Kubota fails


def test_textbook_smo_fails_where_its_dc_gain_says(runs):
    """Cross-product law: DC gain ~ w_e·[(1-g)w_e + g w_sl]: negative in low-speed
    regeneration, and at no load for g > 1. The ASMO's projection law is there to avoid
    exactly this."""
    r = runs["regen150"]
    w, _ = offline("smo", r)
    err = (w - r["w_m"]) * RPM
    m = _window(r, "loaded")
    assert not np.all(np.isfinite(err[m])) or np.abs(err[m].mean()) > 50.0
    r = runs["1440rpm"]
    w, _ = offline("smo", r, {"estimator.smo_g": 2.0})
    err = (w - r["w_m"]) * RPM
    m = _window(r, "noload")
    assert not np.all(np.isfinite(err[m])) or np.abs(err[m]).min() > 100.0


def test_mras_models_agree_when_given_the_true_speed(runs):
    """The two MRAS models (LPI voltage model, high-passed current model) are consistent:
    with the true speed imposed they agree within 0.3 deg and 0.5 % at 300 rpm, loaded."""
    from imdrive_ros.core.observers import mras as M

    r = runs["300rpm"]
    obs = make_estimator(load_params({"estimator.type": "mras"}))
    i_ab = clarke(r["i_a"], r["i_b"], r["i_c"]).tolist()
    v_ab = clarke(r["v_ref_a"], r["v_ref_b"], r["v_ref_c"]).tolist()
    n_p = 2
    ang, mag = [], []
    m = _window(r, "loaded")
    for k, (i, v) in enumerate(zip(i_ab, v_ab)):
        obs.vectors().st[M.MRAS_STATE.w_r] = n_p * r["w_m"][k - 1] if k else 0.0
        M.mras_correct(obs.vectors().st, obs.vectors().c, i.real, i.imag, False)
        obs.predict(v)
        if m[k]:
            s = obs.state
            ang.append(np.angle(s["psi_v"] / s["psi_h"]))
            mag.append(abs(s["psi_v"]) / abs(s["psi_h"]) - 1.0)
    assert np.degrees(np.abs(ang).max()) < 0.3
    assert np.abs(mag).max() < 0.005


EKF_RR_RATE = 0.005  # 1/s: estimator.ekf_eta_rate by its rule (docs/asmo_robustness.md §13)
HOT_ROTOR_1440 = """scenario:
  name: ekf_rr_1440
  t_end: 5.0
  speed_reference: [[0.0, 0.0], [0.3, 0.0], [0.8, 1440.0]]
  load_torque: [[0.0, 0.0], [1.5, 0.0], [1.5, 7.2]]
  plant_events: [{t: 0.0, param: R_r, scale: 1.3, ramp: 0.0}]
  windows: [{name: late, t0: 4.5, t1: 5.0}]
"""


def test_ekf_with_rr_in_its_state_moves_rr_toward_a_hot_rotor():
    """(E6), closed loop sensorless, plant R_r x1.3, rated load at 1440 rpm (where the load
    step's transient carries R_r; docs/asmo_robustness.md §13): with R_r in the state the
    estimate ends above 1.15 x nominal (measured 1.21; the plain EKF's stays 1.0) and the
    speed bias of the late window is less than half the plain EKF's (measured +6.6 against
    +18.7 rpm, the rated slip's 0.3 x 59 rpm). Not a tracking proof: §13 shows the estimate
    moving the wrong way at 300-750 rpm and for a cold rotor (x0.7) at 1440 rpm."""
    sc = parse_scenario(HOT_ROTOR_1440, n_rated_rpm=1440.0, T_rated=7.2, source="ekf_rr")
    out = {}
    for rate in (0.0, EKF_RR_RATE):
        p = load_params({"estimator.type": "ekf", "estimator.ekf_eta_rate": rate})
        r = simulate(p, sc, sensored=False)
        assert r.error is None, r.error
        m = _window(r, "late")
        bias = float(((r["w_m_hat"] - r["w_m"]) * RPM)[m].mean())
        out[rate] = (bias, float(r["R_r_hat"][-1] / p.motor.R_r))
    (bias_off, rr_off), (bias_on, rr_on) = out[0.0], out[EKF_RR_RATE]
    assert rr_off == 1.0 and 16.0 < bias_off < 21.0, out
    assert 1.15 < rr_on < 1.4, out
    assert abs(bias_on) < 0.5 * abs(bias_off), out
