"""Physics tests of the induction-machine plant (design note §1 eq. 1-5, rated point §5.1).

Every expected value is computed here, independently of :mod:`imdrive_ros.core.machine`
(only the raw motor data R_s, R_r, L_s, L_r, L_m, n_p, J, B are taken from the params):

* the T-equivalent circuit with complex (peak) phasors for steady states,
* energy integrals for the power balance of a transient,
* the exact discretisation (matrix exponential) of the electrical equations, which are
  linear for a frozen speed, for the one-period integration error.

Conventions (imdrive_ros.core): peak-valued amplitude-invariant space vectors, so a
balanced 127 V rms phase voltage is the space vector V·e^{jω_e t} with V = 127·√2 and
power / torque carry the factor 3/2.

Voltage sampling (ZOH). The plant holds v_s over each period. A staircase sampled from
V·e^{jω t} at the *midpoint* of each interval, v_k = V_c·e^{jω (k + 1/2) T_s}, has the
fundamental V_c·sinc(ω T_s/2)·e^{jω t} with no phase shift (mean of e^{jω(T_s/2 - τ)} over
the interval). We therefore scale V_c = V / sinc(ω T_s/2), so the fundamental is exactly
the EC's V·e^{jωt}. What remains are the sideband harmonics at ω + m·2π/T_s; their current
(∝ T_s²) sampled at the step ends gives a constant offset of ≈ ω V T_s²/(12 σL_s): 1.4e-4 A
(0.002 % of the rated current) at T_s = 2e-5, 25x more at 1e-4; the speed-held test
checks this prediction too. The 0.1 % steady-state checks on current and torque therefore
run at T_s = 2e-5 (the speed-held one also at 1e-4); speed/slip-only checks (the mechanics
average the ripple out) run at the real T_s = 1e-4.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass, replace

import numpy as np
import pytest

from imdrive_ros.core.errors import ParameterError, SignalError
from imdrive_ros.core.machine import InductionMachine, plant_constants
from imdrive_ros.core.params import MotorParams, load_params

MOTOR: MotorParams = load_params().motor
F_E = 50.0
W_E = 2.0 * math.pi * F_E  # stator frequency, rad/s
V_PEAK = 127.0 * math.sqrt(2.0)  # 220 V line = 127 V rms phase -> peak space vector
S_RATED = 0.04
TS_FINE = 2.0e-5  # for the 0.1 % current/torque checks (see module docstring)
TS_REAL = 1.0e-4  # the drive's sampling period


def w_sync(m: MotorParams, w_e: float = W_E) -> float:
    return w_e / m.n_p


def report(name: str, **values: float) -> None:
    """Print the measured figures (visible with ``pytest -s``)."""
    text = ", ".join(f"{k} = {v:.3g}" for k, v in values.items())
    print(f"\n[{name}] {text}")


# ------------------------------------------------------------------ equivalent circuit


@dataclass(frozen=True)
class ECPoint:
    """Steady state of the T-circuit at slip s for v_s = V·e^{jω_e t} (phasors at t = 0)."""

    s: float
    I_s: complex  # stator current phasor, peak
    I_r: complex  # rotor current phasor (referred), peak; psi_r = L_m I_s + L_r I_r
    psi_r: complex
    T_e: float  # air-gap torque
    w_m: float  # mechanical speed (1 - s)·ω_e/n_p


def ec_point(m: MotorParams, s: float, V: float = V_PEAK, w_e: float = W_E) -> ECPoint:
    """T-circuit: Z = R_s + jω L_ls + (jω L_m ∥ (R_r/s + jω L_lr)), peak phasors.

    Torque from the air-gap power: T = (3/2)·|I_r|²·(R_r/s) / (ω_e/n_p).
    """
    L_ls, L_lr = m.L_s - m.L_m, m.L_r - m.L_m
    Z_m = 1j * w_e * m.L_m
    if s == 0.0:
        I_s = V / (m.R_s + 1j * w_e * L_ls + Z_m)
        I_r, T = 0j, 0.0
    else:
        Z_r = m.R_r / s + 1j * w_e * L_lr
        Z = m.R_s + 1j * w_e * L_ls + Z_m * Z_r / (Z_m + Z_r)
        I_s = V / Z
        I_r = -I_s * Z_m / (Z_m + Z_r)  # current divider; 0 = Z_r I_r + Z_m (I_s + I_r)
        P_ag = 1.5 * abs(I_r) ** 2 * m.R_r / s
        T = P_ag / (w_e / m.n_p)
    return ECPoint(s, I_s, I_r, m.L_m * I_s + m.L_r * I_r, T, (1.0 - s) * w_e / m.n_p)


def ec_slip(m: MotorParams, T_L: float, V: float = V_PEAK, w_e: float = W_E) -> float:
    """Slip where the EC torque balances T_L + B·ω_m (bisection on the stable branch)."""

    def f(s: float) -> float:
        p = ec_point(m, s, V, w_e)
        return p.T_e - m.B * p.w_m - T_L

    lo, hi = 1e-9, 0.2  # the pull-out slip of the seed motor is ~0.29
    assert f(lo) < 0.0 < f(hi)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if f(mid) < 0.0:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-15:
            break
    return 0.5 * (lo + hi)


# ------------------------------------------------------------------ simulation helpers


def machine_at(m: MotorParams, p: ECPoint, substeps: int = 1) -> InductionMachine:
    """A machine placed on the EC steady state p at t = 0."""
    mach = InductionMachine(m, substeps=substeps, w_m0=p.w_m)
    mach.i_s_ab = p.I_s
    mach.psi_r_ab = p.psi_r
    return mach


def zoh_source(V: float, w_e: float, T_s: float):
    """v(k): midpoint-sampled, amplitude-corrected staircase (module docstring)."""
    x = 0.5 * w_e * T_s
    V_c = V * x / math.sin(x)
    return lambda k: V_c * cmath.exp(1j * w_e * (k + 0.5) * T_s)


def run(mach: InductionMachine, v, T_L: float, T_s: float, k0: int, n: int) -> int:
    for k in range(k0, k0 + n):
        mach.step(v(k), T_L, T_s)
    return k0 + n


def slip_of(mach: InductionMachine, w_e: float = W_E) -> float:
    return 1.0 - mach.par.n_p * mach.w_m / w_e


def rel(a: complex, b: complex) -> float:
    return abs(a - b) / abs(b)


# ------------------------------------------------------------------ 0. EC sanity


def test_rated_point_of_the_design_note():
    """The EC of the seed motor reproduces §5.1 (1440 rpm, ~7.2 N·m, 5.3 A rms, pf 0.63)."""
    p = ec_point(MOTOR, S_RATED)
    assert p.w_m * 30.0 / math.pi == pytest.approx(1440.0, rel=1e-12)
    assert p.T_e == pytest.approx(7.2, rel=0.01)
    assert abs(p.I_s) / math.sqrt(2.0) == pytest.approx(5.3, rel=0.01)
    assert math.cos(cmath.phase(p.I_s)) == pytest.approx(0.63, abs=0.01)
    # the EC torque equals the space-vector torque (3/2)·n_p·Im{conj(psi_s)·i_s} of eq. (5)
    psi_s = MOTOR.L_s * p.I_s + MOTOR.L_m * p.I_r
    assert 1.5 * MOTOR.n_p * (psi_s.conjugate() * p.I_s).imag == pytest.approx(p.T_e, rel=1e-12)


def test_output_properties_match_the_flux_equations():
    """T_e, psi_s_ab, i_r_ab against psi_s = L_s i_s + L_m i_r, psi_r = L_m i_s + L_r i_r."""
    m = MOTOR
    mach = InductionMachine(m)
    mach.i_s_ab = 3.1 - 4.7j
    mach.psi_r_ab = -0.21 + 0.43j
    i_r = (mach.psi_r_ab - m.L_m * mach.i_s_ab) / m.L_r
    psi_s = m.L_s * mach.i_s_ab + m.L_m * i_r
    assert rel(mach.i_r_ab, i_r) < 1e-12
    assert rel(mach.psi_s_ab, psi_s) < 1e-12
    T_from_psi_s = 1.5 * m.n_p * (psi_s.conjugate() * mach.i_s_ab).imag
    assert mach.T_e == pytest.approx(T_from_psi_s, rel=1e-12)


# ------------------------------------------------------------------ 1. steady state vs EC


@pytest.mark.parametrize("T_s", [TS_FINE, TS_REAL])
def test_steady_state_speed_held_matches_equivalent_circuit(T_s):
    """(a) speed held at 1440 rpm: steady i_s (complex, so magnitude and phase), psi_r, T_e.

    Starts 30 % off the EC state so the model has to converge to it (slowest electrical
    mode at this speed decays at ~94 1/s; 0.2 s is e^-19). At T_s = 1e-4 the sideband
    offset of the sampled current (module docstring) is ~3.5e-4, still inside 0.1 %.
    """
    m = replace(MOTOR, J=1e9)  # speed held: T_e/J·t ~ 1e-9 rad/s
    p = ec_point(m, S_RATED)
    mach = machine_at(m, p)
    mach.i_s_ab = 0.7 * p.I_s
    mach.psi_r_ab = 1.1 * p.psi_r * cmath.exp(0.2j)
    v = zoh_source(V_PEAK, W_E, T_s)
    k = run(mach, v, 0.0, T_s, 0, int(round(0.2 / T_s)))
    t = k * T_s
    rot = cmath.exp(-1j * W_E * t)  # back to the phasor frame of t = 0
    e_I = rel(mach.i_s_ab * rot, p.I_s)
    e_mag = abs(abs(mach.i_s_ab) - abs(p.I_s)) / abs(p.I_s)
    e_psi = rel(mach.psi_r_ab * rot, p.psi_r)
    e_T = abs(mach.T_e - p.T_e) / p.T_e
    report(
        f"1a speed held, T_s = {T_s:g}",
        i_s_complex_err=e_I,
        i_s_mag_err=e_mag,
        psi_r_err=e_psi,
        torque_err=e_T,
        speed_drift=abs(mach.w_m - p.w_m),
    )
    # the remaining current offset is the ZOH sideband ripple sampled at the step ends,
    # r0 = -j·ω·V·T_s²/(12·σL_s) in the phasor frame (module docstring)
    sigma_L_s = m.L_s - m.L_m**2 / m.L_r
    r0 = -1j * W_E * V_PEAK * T_s**2 / (12.0 * sigma_L_s)
    e_r0 = rel(mach.i_s_ab * rot - p.I_s, r0)
    report("1a ZOH sideband offset", predicted_A=abs(r0), rel_err_of_prediction=e_r0)
    assert e_r0 < 0.05
    assert abs(mach.w_m - p.w_m) < 1e-6
    assert e_mag < 1e-3
    assert e_I < 1e-3
    assert e_psi < 1e-3
    assert e_T < 1e-3


def test_steady_state_loaded_slip_and_torque_match_equivalent_circuit():
    """(b) real J and B, T_L = T_EC(4 %) - B·w_m: settles at the EC slip (bisection incl. B)."""
    m = MOTOR
    p_rated = ec_point(m, S_RATED)
    T_L = p_rated.T_e - m.B * p_rated.w_m
    s_ec = ec_slip(m, T_L)
    assert s_ec == pytest.approx(S_RATED, rel=1e-9)  # the bisection recovers the 4 %
    p_ec = ec_point(m, s_ec)
    # start on the EC state of s = 5 % (electromechanical transient, settled in ~0.3 s)
    mach = machine_at(m, ec_point(m, 0.05))
    T_s = TS_FINE
    v = zoh_source(V_PEAK, W_E, T_s)
    k = run(mach, v, T_L, T_s, 0, int(round(0.5 / T_s)))
    s_meas = slip_of(mach)
    e_s = abs(s_meas - s_ec) / s_ec
    e_T = abs(mach.T_e - p_ec.T_e) / p_ec.T_e
    e_I = abs(abs(mach.i_s_ab) - abs(p_ec.I_s)) / abs(p_ec.I_s)
    report("1b loaded", slip=s_meas, slip_err=e_s, torque_err=e_T, current_err=e_I)
    assert e_s < 1e-3
    assert e_T < 1e-3
    assert e_I < 1e-3
    # and it is a steady state: no drift over another 0.05 s
    w_before = mach.w_m
    run(mach, v, T_L, T_s, k, int(round(0.05 / T_s)))
    assert abs(mach.w_m - w_before) < 1e-5 * w_before


# ------------------------------------------------------------------ 2. no load


def test_no_load_runs_at_synchronous_speed():
    """B = 0, T_L = 0: w_m -> ω_e/n_p (here at the real T_s = 1e-4 with the ZOH staircase)."""
    m = replace(MOTOR, B=0.0)
    mach = machine_at(m, ec_point(m, 0.01))  # 1 % below synchronous speed
    assert abs(mach.w_m / w_sync(m) - 1.0) > 1e-3
    T_s = TS_REAL
    v = zoh_source(V_PEAK, W_E, T_s)
    run(mach, v, 0.0, T_s, 0, int(round(0.6 / T_s)))
    e = abs(mach.w_m / w_sync(m) - 1.0)
    report("2 no load", speed_rel_err=e)
    assert e < 1e-4


# ------------------------------------------------------------------ 3. energy balance


def test_energy_balance_over_a_direct_on_line_start():
    """DOL start at 60 % voltage from rest and zero flux, with a constant load of 1 N·m.

    Electrical: ∫p_in = ∫(3/2)(R_s|i_s|² + R_r|i_r|²) + ∫T_e·w_m + ΔW_mag,
    mechanical: ∫T_e·w_m = Δ(½Jw²) + ∫B·w² + ∫T_L·w.
    The voltage is held per step, so the input energy of a step is (3/2)·Re{v·conj(∫i dt)}.
    All integrals use the trapezoidal rule at T_s = 1e-5: its relative error is about
    (h·|λ|)²/12 ~ 3e-6 for the fastest content (|λ| ~ 600 1/s), far below the 0.1 % bound.
    """
    m = MOTOR
    L_m, L_r, L_s = m.L_m, m.L_r, m.L_s
    R_s, R_r, J, B = m.R_s, m.R_r, m.J, m.B
    k_T = 1.5 * m.n_p * L_m / L_r
    T_L = 1.0
    T_s = 1.0e-5
    h = 0.5 * T_s
    mach = InductionMachine(m, substeps=1, w_m0=0.0)
    V = 0.6 * V_PEAK
    v_of = lambda k: V * cmath.exp(1j * W_E * k * T_s)  # plain sampling; any v works here

    def instant(i, p, w):
        i_r = (p - L_m * i) / L_r
        psi_s = L_s * i + L_m * i_r
        W_mag = 0.75 * ((psi_s * i.conjugate()).real + (p * i_r.conjugate()).real)
        p_cu = 1.5 * (R_s * abs(i) ** 2 + R_r * abs(i_r) ** 2)
        T_e = k_T * (p.real * i.imag - p.imag * i.real)  # eq. (3), own evaluation
        return W_mag, p_cu, T_e * w, B * w * w, T_L * w

    i0, w0 = mach.i_s_ab, mach.w_m
    W0, cu0, pm0, pb0, pl0 = instant(i0, mach.psi_r_ab, w0)
    W_start, w_start = W0, w0
    E_in = E_cu = E_mech = E_B = E_L = 0.0
    theta_sum = theta_int = 0.0  # unwrapped plant angle and ∫w_m dt (trapezoid)
    th_prev = mach.theta_m
    n = int(round(0.4 / T_s))
    for k in range(n):
        v = v_of(k)
        mach.step(v, T_L, T_s)
        i1, p1, w1 = mach.i_s_ab, mach.psi_r_ab, mach.w_m
        assert -math.pi <= mach.theta_m < math.pi
        theta_sum += (mach.theta_m - th_prev + math.pi) % (2.0 * math.pi) - math.pi
        th_prev = mach.theta_m
        theta_int += h * (w0 + w1)
        W1, cu1, pm1, pb1, pl1 = instant(i1, p1, w1)
        E_in += 1.5 * (v * (h * (i0 + i1)).conjugate()).real
        E_cu += h * (cu0 + cu1)
        E_mech += h * (pm0 + pm1)
        E_B += h * (pb0 + pb1)
        E_L += h * (pl0 + pl1)
        i0, w0, W0 = i1, w1, W1
        cu0, pm0, pb0, pl0 = cu1, pm1, pb1, pl1
    dW = W0 - W_start
    dE_kin = 0.5 * J * (w0 * w0 - w_start * w_start)
    res_el = (E_in - (E_cu + E_mech + dW)) / E_in
    res_mech = (E_mech - (dE_kin + E_B + E_L)) / E_mech
    e_theta = abs(theta_sum - theta_int)
    report(
        "3 energy",
        E_in=E_in,
        E_cu=E_cu,
        E_mech=E_mech,
        dW_mag=dW,
        w_end=w0,
        residual_el=res_el,
        residual_mech=res_mech,
        theta=theta_sum,
        theta_err=e_theta,
    )
    # a real transient: accelerated to well over half speed, mechanics a large share
    assert w0 > 0.5 * w_sync(m)
    assert E_mech > 0.1 * E_in
    assert abs(res_el) < 1e-3
    assert abs(res_mech) < 1e-3
    # rotor angle: theta_m integrates w_m (trapezoid error here < 1e-6 rad; Euler on the
    # angle instead of RK4 would be off by ~h/2·Δw = 7e-4 rad)
    assert e_theta < 1e-5


# ------------------------------------------------------------------ 4. integrator


def _copy(m: MotorParams, src: InductionMachine, substeps: int) -> InductionMachine:
    mach = InductionMachine(m, substeps=substeps, w_m0=src.w_m, theta_m0=src.theta_m)
    mach.i_s_ab, mach.psi_r_ab = src.i_s_ab, src.psi_r_ab
    return mach


def _one_period(m, src, substeps, v, T_L, T_s):
    mach = _copy(m, src, substeps)
    mach.step(v, T_L, T_s)
    return mach


def _transient_state(m: MotorParams, T_s: float) -> InductionMachine:
    """Rated EC steady state, then 3 ms after a voltage step (amplitude x1.3, phase +0.5 rad)."""
    mach = machine_at(m, ec_point(m, S_RATED))
    for k in range(30):
        mach.step(1.3 * V_PEAK * cmath.exp(1j * (W_E * k * T_s + 0.5)), 0.0, T_s)
    return mach


def test_rk4_converges_with_order_four():
    """One period at T_s = 1e-4 with substeps 1, 2, 4 vs substeps = 64 (real J, nonlinear)."""
    m = MOTOR
    T_s = TS_REAL
    src = _transient_state(m, T_s)
    v = 1.3 * V_PEAK * cmath.exp(1j * (W_E * 30 * T_s + 0.5))
    T_L = 0.0
    ref = _one_period(m, src, 64, v, T_L, T_s)
    err = {}
    for n in (1, 2, 4):
        out = _one_period(m, src, n, v, T_L, T_s)
        err[n] = (abs(out.i_s_ab - ref.i_s_ab), abs(out.psi_r_ab - ref.psi_r_ab))
    order_i = (math.log2(err[1][0] / err[2][0]), math.log2(err[2][0] / err[4][0]))
    order_p = (math.log2(err[1][1] / err[2][1]), math.log2(err[2][1] / err[4][1]))
    report(
        "4 RK4 order",
        e_i_1=err[1][0],
        e_i_2=err[2][0],
        e_i_4=err[4][0],
        order_i_12=order_i[0],
        order_i_24=order_i[1],
        e_psi_1=err[1][1],
        order_psi_12=order_p[0],
        order_psi_24=order_p[1],
    )
    for q in order_i + order_p:
        assert 3.5 < q < 4.5
    assert err[1][0] < 1e-6  # far below a 0.05 A current-sensor noise


def _expm(A: np.ndarray) -> np.ndarray:
    lam, X = np.linalg.eig(A)
    return X @ np.diag(np.exp(lam)) @ np.linalg.inv(X)


def test_one_period_matches_exact_discretisation_at_frozen_speed():
    """Independent reference: for a frozen speed eq. (1)-(2) are linear, x' = A x + b v with
    a constant (ZOH) v, so x(T) = e^{AT} x0 + A^{-1}(e^{AT} - I)·[b v, 0]. Coefficients are
    built here from the raw R_s, R_r, L_s, L_r, L_m (design note §1 table)."""
    m = replace(MOTOR, J=1e9)
    T_s = TS_REAL
    src = _transient_state(m, T_s)
    w_r = m.n_p * src.w_m
    sLs = m.L_s - m.L_m**2 / m.L_r
    b, c, eta = 1.0 / sLs, m.L_m / (sLs * m.L_r), m.R_r / m.L_r
    a1 = m.R_s / sLs + c * m.L_m * eta
    A = np.array([[-a1, c * (eta - 1j * w_r)], [eta * m.L_m, -(eta - 1j * w_r)]])
    v = 1.3 * V_PEAK * cmath.exp(1j * (W_E * 30 * T_s + 0.5))
    E = _expm(A * T_s)
    x0 = np.array([src.i_s_ab, src.psi_r_ab])
    x1 = E @ x0 + np.linalg.solve(A, (E - np.eye(2)) @ np.array([b * v, 0.0]))
    errs = {}
    for n in (1, 64):
        out = _one_period(m, src, n, v, 0.0, T_s)
        errs[n] = (abs(out.i_s_ab - x1[0]), abs(out.psi_r_ab - x1[1]))
    report(
        "4 exact ZOH",
        e_i_1=errs[1][0],
        e_psi_1=errs[1][1],
        e_i_64=errs[64][0],
        e_psi_64=errs[64][1],
    )
    assert errs[1][0] < 1e-6 and errs[1][1] < 1e-8
    assert errs[64][0] < 1e-11 and errs[64][1] < 1e-12


# ------------------------------------------------------------------ 5. parameter change


def test_rotor_resistance_change_scales_the_slip():
    """set_param('R_r', 1.5 R_r) at a fixed load: slip x1.5 (the EC depends on R_r/s only;
    friction B·w_m shifts the ratio by ~0.1 %, the EC bisection includes it)."""
    m = MOTOR
    T_s = TS_REAL
    p_rated = ec_point(m, S_RATED)
    T_L = p_rated.T_e - m.B * p_rated.w_m
    s1_ec = ec_slip(m, T_L)
    mach = machine_at(m, ec_point(m, s1_ec))
    v = zoh_source(V_PEAK, W_E, T_s)
    k = run(mach, v, T_L, T_s, 0, int(round(0.2 / T_s)))
    s1 = slip_of(mach)

    i_before, p_before, w_before = mach.i_s_ab, mach.psi_r_ab, mach.w_m
    mach.set_param("R_r", 1.5 * m.R_r)
    assert (mach.i_s_ab, mach.psi_r_ab, mach.w_m) == (i_before, p_before, w_before)
    assert mach.par.R_r == 1.5 * m.R_r and mach.nominal.R_r == m.R_r

    run(mach, v, T_L, T_s, k, int(round(0.8 / T_s)))
    s2 = slip_of(mach)
    s2_ec = ec_slip(replace(m, R_r=1.5 * m.R_r), T_L)
    ratio, ratio_ec = s2 / s1, s2_ec / s1_ec
    report(
        "5 R_r x1.5",
        s1=s1,
        s2=s2,
        ratio=ratio,
        ratio_ec=ratio_ec,
        ratio_err_vs_ec=abs(ratio / ratio_ec - 1.0),
        ratio_err_vs_1p5=abs(ratio / 1.5 - 1.0),
        s1_err=abs(s1 / s1_ec - 1.0),
        s2_err=abs(s2 / s2_ec - 1.0),
    )
    assert abs(ratio / ratio_ec - 1.0) < 0.01
    assert abs(ratio / 1.5 - 1.0) < 0.01
    assert abs(s1 / s1_ec - 1.0) < 1e-3
    assert abs(s2 / s2_ec - 1.0) < 1e-3


# ------------------------------------------------------------------ 6. bad input


@pytest.mark.parametrize(
    "v",
    [
        complex(math.nan, 0.0),
        complex(0.0, math.inf),
        complex(-math.inf, 1.0),
        complex(math.nan, math.nan),
    ],
)
def test_non_finite_voltage_raises_signal_error(v):
    mach = machine_at(MOTOR, ec_point(MOTOR, S_RATED))
    state = (mach.i_s_ab, mach.psi_r_ab, mach.w_m, mach.theta_m)
    with pytest.raises(SignalError, match="v_s_ab") as info:
        mach.step(v, 0.0, TS_REAL)
    assert isinstance(info.value, ValueError)
    assert (mach.i_s_ab, mach.psi_r_ab, mach.w_m, mach.theta_m) == state  # untouched


@pytest.mark.parametrize("T_L", [math.nan, math.inf])
def test_non_finite_load_torque_raises_signal_error(T_L):
    mach = InductionMachine(MOTOR)
    with pytest.raises(SignalError, match="T_L"):
        mach.step(100.0 + 0j, T_L, TS_REAL)


@pytest.mark.parametrize("value", [MOTOR.L_s, 1.01 * MOTOR.L_s, 0.2])
def test_magnetising_inductance_not_below_L_s_is_rejected(value):
    mach = InductionMachine(MOTOR)
    with pytest.raises(ParameterError, match="L_m"):
        mach.set_param("L_m", value)
    assert mach.par == MOTOR  # unchanged after the rejected change


@pytest.mark.parametrize("scale", [0.85, 0.9, 1.1])
def test_one_samples_inductance_changes_are_validated_together(scale):
    """L_m scaled with the leakages held (L_s, L_r move with it, the sweep's plant_L_m):
    a valid motor, though applied one at a time (L_s first when it falls, L_m first when
    it rises) it passes through an invalid one (issue 19, item 6)."""
    d = (scale - 1.0) * MOTOR.L_m
    ev = [("L_s", MOTOR.L_s + d), ("L_r", MOTOR.L_r + d), ("L_m", MOTOR.L_m + d)]
    if scale > 1.0:
        ev.reverse()
    one_by_one = InductionMachine(MOTOR)
    with pytest.raises(ParameterError, match="L_m"):
        for name, value in ev:
            one_by_one.set_param(name, value)
    mach = InductionMachine(MOTOR)
    mach.apply_changes(ev)
    m = mach.par
    assert (m.L_s, m.L_r, m.L_m) == (MOTOR.L_s + d, MOTOR.L_r + d, MOTOR.L_m + d)
    assert m.L_s - m.L_m == pytest.approx(MOTOR.L_s - MOTOR.L_m, rel=1e-12)
    assert mach.par.R_s == MOTOR.R_s and mach._pc.tolist() == plant_constants(m).tolist()
    with pytest.raises(ParameterError, match=r"motor\.L_m = .*must be < motor\.L_s"):
        mach.apply_changes([("L_m", m.L_s)])  # the result of the changes, validated once
    assert mach.par == m  # unchanged after the rejected change


@pytest.mark.parametrize("value", [-1.0, 0.0, math.nan])
def test_non_positive_rotor_resistance_is_rejected(value):
    mach = InductionMachine(MOTOR)
    with pytest.raises(ParameterError, match=r"motor\.R_r"):
        mach.set_param("R_r", value)
    assert mach.par == MOTOR


@pytest.mark.parametrize("substeps", [0, -1, 1.5])
def test_bad_substeps_are_rejected(substeps):
    with pytest.raises(ParameterError, match="substeps"):
        InductionMachine(MOTOR, substeps=substeps)


def test_unknown_plant_parameter_is_rejected():
    mach = InductionMachine(MOTOR)
    with pytest.raises(ParameterError, match="n_p"):
        mach.set_param("n_p", 3)
