"""DSFOC controller (design note §2): flux regulation, torque response, limits, anti-windup."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from imdrive_ros.core.dsfoc import DSFOC
from imdrive_ros.core.errors import SignalError
from imdrive_ros.core.inverter import Inverter
from imdrive_ros.core.machine import InductionMachine
from imdrive_ros.core.observers import CurrentModelObserver
from imdrive_ros.core.params import load_params
from imdrive_ros.core.scenario import parse_scenario
from imdrive_ros.core.transforms import ab_to_abc, abc_to_ab
from imdrive_ros.sim import simulate

RPM = 30.0 / math.pi


@pytest.fixture(scope="module")
def params():
    return load_params()


def true_psi_s(r, params):
    """|psi_s| of the plant from the true rotor flux and the (ideal) measured current, eq. (5)."""
    m = params.motor
    i_ab = (
        (2 / 3) * r["i_a"] - (r["i_b"] + r["i_c"]) / 3 + 1j * (r["i_b"] - r["i_c"]) / math.sqrt(3)
    )
    psi_r = r["psi_r_a"] + 1j * r["psi_r_b"]
    return np.abs(m.L_m / m.L_r * psi_r + m.sigma_L_s * i_ab)


@pytest.fixture(scope="module")
def s1_run(params):
    from imdrive_ros.core.scenario import load_scenario

    sc = load_scenario("S1", n_rated_rpm=params.motor.n_rated, T_rated=params.motor.T_rated)
    return simulate(params, sc, sensored=True)


def test_stator_flux_within_1pct_in_steady_state(s1_run, params):
    r = s1_run
    psi = true_psi_s(r, params)
    for w in r.scenario.windows:
        m = (r.t >= w.t0) & (r.t <= w.t1)
        err = np.abs(psi[m] - params.controller.psi_s_nom) / params.controller.psi_s_nom
        assert err.max() < 0.01, (w.name, err.max())


def test_sensored_s1_tracks_speed_and_carries_rated_load(s1_run, params):
    r = s1_run
    for w in r.scenario.windows:
        m = (r.t >= w.t0) & (r.t <= w.t1)
        assert abs(np.mean(r["w_m"][m] - r["w_m_ref"][m])) * RPM < 3.0, w.name
    loaded = [w for w in r.scenario.windows if w.name.startswith("loaded")][0]
    m = (r.t >= loaded.t0) & (r.t <= loaded.t1)
    # steady torque = load + friction
    expect = 7.2 + params.motor.B * np.mean(r["w_m"][m])
    assert np.mean(r["T_e"][m]) == pytest.approx(expect, rel=0.02)


def _torque_loop(params, T_steps, n, w_m0=100.0):
    """Machine at (almost) fixed speed under DSFOC torque control; returns t, T_e, T_ref."""
    m = replace(params.motor, J=1e6)
    T_s = params.drive.T_s
    mach = InductionMachine(m, w_m0=w_m0)
    inv = Inverter(params.inverter, T_s)
    ctl = DSFOC(params)
    obs = CurrentModelObserver(params)
    v_next = (0.0, 0.0, 0.0)
    t, Te, Tr = [], [], []
    for k in range(n):
        i_abc = ab_to_abc(mach.i_s_ab)
        i_ab = abc_to_ab(*i_abc)
        est = obs.correct(i_ab, mach.w_m)
        obs.predict(0j)
        T_ref = T_steps(k * T_s)
        v_ref = ab_to_abc(ctl.step(i_ab, 0.0, mach.w_m, est.psi_r_ab, T_ref=T_ref))
        v = v_next
        v_next = inv.step(v_ref, i_abc)
        t.append(k * T_s)
        Te.append(mach.T_e)
        Tr.append(T_ref)
        mach.step(abc_to_ab(*v), 0.0, T_s)
    return np.array(t), np.array(Te), np.array(Tr)


def test_torque_step_reaches_90pct_within_current_loop_bandwidth(params):
    t_step, T1 = 0.4, 7.2
    t, Te, _ = _torque_loop(params, lambda tt: T1 if tt >= t_step else 0.0, 4600)
    sel = t >= t_step
    hit = np.flatnonzero(Te[sel] >= 0.9 * T1)
    t90 = t[sel][hit[0]] - t_step
    alpha_c = params.controller.alpha_c
    T_s = params.drive.T_s
    # 2.3/alpha_c = 1.83 ms plus the one-sample computation delay and the ZOH (1.5 T_s)
    assert t90 <= 2.3 / alpha_c + 2.0 * T_s, t90
    assert t90 >= 1.0 / alpha_c  # a first-order response, not a jump: the test can fail
    assert Te[sel].max() < 1.1 * T1  # no large overshoot
    assert np.mean(Te[t > t_step + 0.04]) == pytest.approx(T1, rel=0.01)


def test_speed_step_respects_current_and_voltage_limits_with_anti_windup(params):
    text = """scenario:
  name: step
  t_end: 1.4
  speed_reference: [[0.0, 0.0], [0.3, 0.0], [0.3, 1000.0]]
  load_torque: [[0.0, 0.0]]
"""
    sc = parse_scenario(text, n_rated_rpm=1440.0, T_rated=7.2, source="step")
    r = simulate(params, sc, sensored=True)
    c = params.controller
    i_ref = np.hypot(r["i_d_ref"], r["i_q_ref"])
    assert i_ref.max() <= c.I_max * (1 + 1e-12)
    assert i_ref.max() > 0.99 * c.I_max  # the limit really was reached
    i_act = np.hypot(r["i_d"], r["i_q"])
    assert i_act.max() < 1.15 * c.I_max  # the note measured ~8 % overshoot of I_max
    v = np.abs(abc_to_ab_arr(r["v_ref_a"], r["v_ref_b"], r["v_ref_c"]))
    assert v.max() <= params.inverter.V_max * (1 + 1e-9)
    # anti-windup: the speed settles without a large overshoot after the saturated start
    w = r["w_m"] * RPM
    assert w.max() < 1000.0 * 1.05, w.max()
    assert abs(w[-1] - 1000.0) < 5.0


def test_voltage_limit_binds_and_holds(params):
    """Demand far above what V_dc allows: the command stays on the limit circle."""
    p = load_params({"inverter.V_dc": 150.0})
    text = """scenario:
  name: vlim
  t_end: 1.0
  speed_reference: [[0.0, 0.0], [0.3, 0.0], [0.3, 1440.0]]
"""
    sc = parse_scenario(text, n_rated_rpm=1440.0, T_rated=7.2, source="vlim")
    r = simulate(p, sc, sensored=True)
    v = np.abs(abc_to_ab_arr(r["v_ref_a"], r["v_ref_b"], r["v_ref_c"]))
    assert v.max() <= p.inverter.V_max * (1 + 1e-9)
    assert v.max() > 0.999 * p.inverter.V_max
    assert np.all(np.isfinite(r["w_m"]))
    assert r["w_m"][-1] * RPM < 1440.0  # cannot reach the speed at this DC link, but stays bounded


def abc_to_ab_arr(a, b, c):
    return (2 / 3) * a - (b + c) / 3 + 1j * (b - c) / math.sqrt(3)


def test_non_finite_inputs_are_refused_with_the_signal_named(params):
    ctl = DSFOC(params)
    with pytest.raises(SignalError, match="controller input i_s_ab"):
        ctl.step(complex(math.nan, 0.0), 0.0, 0.0, 0.5 + 0j)
    with pytest.raises(SignalError, match="speed feedback"):
        ctl.step(1 + 0j, 0.0, math.inf, 0.5 + 0j)
    with pytest.raises(SignalError, match="psi_r_hat"):
        ctl.step(1 + 0j, 0.0, 0.0, complex(0.0, math.nan))


# (the kernel against its Python source: tests/test_kernels.py)
