"""Induction machine in the stationary alpha-beta frame (docs/design.md §1, eq. 1-5).

States: stator current ``i_s_ab``, rotor flux ``psi_r_ab`` (T-model), mechanical speed
``w_m`` and rotor angle ``theta_m``:

    di_s/dt  = -a1·i_s + c·(eta - j·w_r)·psi_r + b·v_s                    (1)
    dpsi_r/dt = eta·L_m·i_s - (eta - j·w_r)·psi_r                         (2)
    T_e      = k_T·Im{conj(psi_r)·i_s}                                    (3)
    J·dw_m/dt = T_e - T_L - B·w_m                                         (4)
    psi_s    = (L_m/L_r)·psi_r + sigma·L_s·i_s                            (5)

with b = 1/(sigma L_s), c = L_m/(sigma L_s L_r), a1 = R_s/(sigma L_s) + c·L_m·eta.
The voltage and the load torque are held constant over a period (zero-order hold);
the full nonlinear state (electrical and mechanical) is integrated with classical RK4,
``substeps`` steps per period. Plant parameters may be changed during a run
(:meth:`InductionMachine.apply_changes`) to model drift or detuning against the nominal model.

The scenario's ``plant`` options (:class:`.scenario.PlantSpec`, off by default) make the
plant more real than the nameplate model the controller and the observers keep:

* main-flux saturation (§1.1, eq. S1-S5): the plant integrates the Γ-model fluxes psi_s,
  psi_R with L_s(psi_s) = L_su/(1 + (beta·|psi_s|)^S), explicit in the flux state; the
  T-model outputs (i_s, psi_r = (L_m/L_s)·psi_R) are written into the state's i/psi slots
  after every advance, so the outputs read the same slots either way;
* the thermal model (§1.2, eq. T1-T3): stator and rotor temperature rises heated by their
  copper losses, R_s and R_r following them.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import replace
from typing import Any, NamedTuple

import numpy as np

from ._kernels import clarke, inv_clarke, jit, wrap_angle
from .errors import ABS_TOO_LARGE, INPUT, ParameterError, check_finite
from .inverter import phase_extremes, sgn_band
from .params import InverterParams, MotorParams
from .scenario import PLANT_PARAMS, PlantSpec


# The plant's state and its constants (from the plant's MotorParams; they change with the
# scenario's plant events): the vectors :func:`machine_advance` works on. The state's
# i/psi slots are the T-model outputs; ps/pR are the Γ-model fluxes psi_s, psi_R (the
# integrated state with saturation on, eq. S1-S2), th_s/th_r the temperature rises (K).
class MachineState(NamedTuple):
    i_re: int = 0
    i_im: int = 1
    psi_re: int = 2
    psi_im: int = 3
    w_m: int = 4
    theta_m: int = 5
    ps_re: int = 6
    ps_im: int = 7
    pR_re: int = 8
    pR_im: int = 9
    th_s: int = 10
    th_r: int = 11
    carrier: int = 12
    v_avg_a: int = 13
    v_avg_b: int = 14
    v_avg_c: int = 15


MACHINE_STATE = MachineState()


# carrier: the carrier's half at the period start with double update (0 peak, 1 valley);
# v_avg_*: the period average of the switched phase voltages of the last period (carrier PWM)
# T-model constants (eq. 1-4), then what saturation and the thermal model need besides:
# R_s, R_r, L_m, 1/L_r (a1 and eta at a temperature), 1/L_su, 1/L_sigma, R_R/R_r, L_m/L_s
class MachineConst(NamedTuple):
    eta: int = 0
    n_p: int = 1
    a1: int = 2
    c: int = 3
    etaLm: int = 4
    kT: int = 5
    invJ: int = 6
    B: int = 7
    b: int = 8
    R_s: int = 9
    R_r: int = 10
    L_m: int = 11
    inv_L_r: int = 12
    inv_L_su: int = 13
    inv_L_sig: int = 14
    RR_Rr: int = 15
    Lm_Ls: int = 16


MACHINE_CONST = MachineConst()


# The plant options of the run (scenario ``plant``, not changed by plant events): saturation
# on, S, beta (1/Wb); thermal on, R_th (K/W), tau (s, scaled), alpha (1/K) of stator, rotor
class PlantOptions(NamedTuple):
    sat: int = 0
    S: int = 1
    beta: int = 2
    thermal: int = 3
    Rth_s: int = 4
    Rth_r: int = 5
    tau_s: int = 6
    tau_r: int = 7
    alpha_s: int = 8
    alpha_r: int = 9
    pwm: int = 10
    V_dc: int = 11
    t_d: int = 12
    V_on: int = 13
    i_band: int = 14


PLANT_OPTIONS = PlantOptions()


# pwm: 0 the averaged inverter, 1 carrier PWM with single update, 2 with double update
PWM_MODES = {"single": 1.0, "double": 2.0}


# The plant's ground truth of the options (published only with the option on, docs/design.md
# §7.2): L_s(psi_s) (H), |psi_s| (Wb), the rises theta_s, theta_r (K), R_s, R_r (ohm)
# v_a v_b v_c: the period average of the switched phase voltages over the period that ended
# at the row's sample (carrier PWM; recorded for the period that starts there, sim._truth)
class PlantTruth(NamedTuple):
    L_s: int = 0
    psi_s: int = 1
    theta_s: int = 2
    theta_r: int = 3
    R_s: int = 4
    R_r: int = 5
    v_a: int = 6
    v_b: int = 7
    v_c: int = 8


PLANT_TRUTH = PlantTruth()


TRUTH_SIGNALS = {  # the recorded signal of each truth field, by option
    "saturation": ("L_s_true", "psi_s_true"),
    "thermal": ("theta_s", "theta_r", "R_s_true", "R_r_true"),
    "pwm": ("v_a_switched", "v_b_switched", "v_c_switched"),
}
DIVERGED = 1e6  # |i_s| (A), |psi_r| (Wb) or |w_m| (rad/s) at or above this: the plant diverged
_SAFE2 = (0.99 * DIVERGED) ** 2
ABS_OVERFLOW = 2  # machine_advance: |i_s| or |psi_r| beyond the float range


def rk4_machine_py(i, p, w, th, v, T_L, h, n, eta, n_p, a1, c, etaLm, kT, invJ, B, b):
    """n RK4 steps of length h of eq. (1), (2), (4) and dtheta/dt = w_m, v and T_L held.

    i = i_s_ab, p = psi_r_ab (complex), w = w_m, th = theta_m (unwrapped).
    """
    h2 = 0.5 * h
    h6 = h / 6.0
    bv = b * v
    for _ in range(n):
        q = (eta - n_p * w * 1j) * p
        k1i = c * q + bv - a1 * i
        k1p = etaLm * i - q
        k1w = (kT * (p.real * i.imag - p.imag * i.real) - T_L - B * w) * invJ
        i2 = i + h2 * k1i
        p2 = p + h2 * k1p
        w2 = w + h2 * k1w
        q = (eta - n_p * w2 * 1j) * p2
        k2i = c * q + bv - a1 * i2
        k2p = etaLm * i2 - q
        k2w = (kT * (p2.real * i2.imag - p2.imag * i2.real) - T_L - B * w2) * invJ
        i3 = i + h2 * k2i
        p3 = p + h2 * k2p
        w3 = w + h2 * k2w
        q = (eta - n_p * w3 * 1j) * p3
        k3i = c * q + bv - a1 * i3
        k3p = etaLm * i3 - q
        k3w = (kT * (p3.real * i3.imag - p3.imag * i3.real) - T_L - B * w3) * invJ
        i4 = i + h * k3i
        p4 = p + h * k3p
        w4 = w + h * k3w
        q = (eta - n_p * w4 * 1j) * p4
        k4i = c * q + bv - a1 * i4
        k4p = etaLm * i4 - q
        k4w = (kT * (p4.real * i4.imag - p4.imag * i4.real) - T_L - B * w4) * invJ
        th += h6 * (w + 2.0 * w2 + 2.0 * w3 + w4)
        i += h6 * (k1i + 2.0 * k2i + 2.0 * k3i + k4i)
        p += h6 * (k1p + 2.0 * k2p + 2.0 * k3p + k4p)
        w += h6 * (k1w + 2.0 * k2w + 2.0 * k3w + k4w)
    return i, p, w, th


rk4_machine = jit(rk4_machine_py)


def l_s_inverse_py(ps_re, ps_im, S, beta, inv_L_su):
    """1/L_s(psi_s) = (1 + (beta·|psi_s|)^S)/L_su, eq. (S3); the power S (an integer >= 1)
    by repeated products, so compiled = CPython bit for bit."""
    x = beta * math.sqrt(ps_re * ps_re + ps_im * ps_im)
    xs = x
    for _ in range(int(S) - 1):
        xs *= x
    return (1.0 + xs) * inv_L_su


l_s_inverse = jit(l_s_inverse_py, inline=True)


def gamma_rhs_py(s_re, s_im, r_re, r_im, w, v_re, v_im, T_L, R_s, R_R, S, beta, iLsu, iLsig,
                 n_p, kp, invJ, B):  # fmt: skip
    """The Γ-model right-hand side, eq. (S1)-(S5): (dpsi_s, dpsi_R, dw_m, i_s), real
    arithmetic (kp = (3/2)·n_p)."""
    g = l_s_inverse(s_re, s_im, S, beta, iLsu)
    iR_re = (r_re - s_re) * iLsig
    iR_im = (r_im - s_im) * iLsig
    i_re = s_re * g - iR_re
    i_im = s_im * g - iR_im
    wr = n_p * w
    dw = (kp * (s_re * i_im - s_im * i_re) - T_L - B * w) * invJ
    return (
        v_re - R_s * i_re,
        v_im - R_s * i_im,
        -R_R * iR_re - wr * r_im,
        -R_R * iR_im + wr * r_re,
        dw,
        i_re,
        i_im,
    )


gamma_rhs = jit(gamma_rhs_py, inline=True)


def rk4_gamma_py(s_re, s_im, r_re, r_im, w, th, v_re, v_im, T_L, h, n, R_s, R_R, S, beta,
                 iLsu, iLsig, n_p, kp, invJ, B):  # fmt: skip
    """n RK4 steps of length h of the saturated Γ-model (S1)-(S5) and dtheta/dt = w_m,
    v and T_L held. Returns psi_s, psi_R (re, im), w_m, theta_m (unwrapped) and the
    stator current i_s at the end."""
    h2 = 0.5 * h
    h6 = h / 6.0
    for _ in range(n):
        a1, a2, a3, a4, a5, _i, _j = gamma_rhs(
            s_re,
            s_im,
            r_re,
            r_im,
            w,
            v_re,
            v_im,
            T_L,
            R_s,
            R_R,
            S,
            beta,
            iLsu,
            iLsig,
            n_p,
            kp,
            invJ,
            B,
        )
        b1, b2, b3, b4, b5, _i, _j = gamma_rhs(
            s_re + h2 * a1, s_im + h2 * a2, r_re + h2 * a3, r_im + h2 * a4, w + h2 * a5,
            v_re, v_im, T_L, R_s, R_R, S, beta, iLsu, iLsig, n_p, kp, invJ, B,
        )  # fmt: skip
        w2 = w + h2 * a5
        c1, c2, c3, c4, c5, _i, _j = gamma_rhs(
            s_re + h2 * b1, s_im + h2 * b2, r_re + h2 * b3, r_im + h2 * b4, w + h2 * b5,
            v_re, v_im, T_L, R_s, R_R, S, beta, iLsu, iLsig, n_p, kp, invJ, B,
        )  # fmt: skip
        w3 = w + h2 * b5
        d1, d2, d3, d4, d5, _i, _j = gamma_rhs(
            s_re + h * c1, s_im + h * c2, r_re + h * c3, r_im + h * c4, w + h * c5,
            v_re, v_im, T_L, R_s, R_R, S, beta, iLsu, iLsig, n_p, kp, invJ, B,
        )  # fmt: skip
        w4 = w + h * c5
        th += h6 * (w + 2.0 * w2 + 2.0 * w3 + w4)
        s_re += h6 * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
        s_im += h6 * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
        r_re += h6 * (a3 + 2.0 * b3 + 2.0 * c3 + d3)
        r_im += h6 * (a4 + 2.0 * b4 + 2.0 * c4 + d4)
        w += h6 * (a5 + 2.0 * b5 + 2.0 * c5 + d5)
    _a, _b, _c, _d, _e, i_re, i_im = gamma_rhs(
        s_re, s_im, r_re, r_im, w, 0.0, 0.0, 0.0, R_s, R_R, S, beta, iLsu, iLsig, n_p, kp, invJ, B
    )
    return s_re, s_im, r_re, r_im, w, th, i_re, i_im


rk4_gamma = jit(rk4_gamma_py)


def plant_torque_py(x, pc, po):
    """The plant's air-gap torque from the state: eq. (3), or (S4) with saturation on."""
    if po[PLANT_OPTIONS.sat] != 0.0:
        return (
            1.5
            * pc[MACHINE_CONST.n_p]
            * (
                x[MACHINE_STATE.ps_re] * x[MACHINE_STATE.i_im]
                - x[MACHINE_STATE.ps_im] * x[MACHINE_STATE.i_re]
            )
        )
    return pc[MACHINE_CONST.kT] * (
        x[MACHINE_STATE.psi_re] * x[MACHINE_STATE.i_im]
        - x[MACHINE_STATE.psi_im] * x[MACHINE_STATE.i_re]
    )


plant_torque = jit(plant_torque_py, inline=True)


def plant_resistances_py(x, pc, po):
    """R_s, R_r of the plant at its temperature rises, eq. (T3) (the nameplate's with the
    thermal model off)."""
    if po[PLANT_OPTIONS.thermal] == 0.0:
        return pc[MACHINE_CONST.R_s], pc[MACHINE_CONST.R_r]
    return (
        pc[MACHINE_CONST.R_s] * (1.0 + po[PLANT_OPTIONS.alpha_s] * x[MACHINE_STATE.th_s]),
        pc[MACHINE_CONST.R_r] * (1.0 + po[PLANT_OPTIONS.alpha_r] * x[MACHINE_STATE.th_r]),
    )


plant_resistances = jit(plant_resistances_py, inline=True)


def plant_truth_py(x, pc, po, out, k):
    """Row ``k`` of ``out`` (layout PLANT_TRUTH): the plant's truth at its present state."""
    ps_re = x[MACHINE_STATE.ps_re]
    ps_im = x[MACHINE_STATE.ps_im]
    if po[PLANT_OPTIONS.sat] != 0.0:
        out[k, PLANT_TRUTH.L_s] = 1.0 / l_s_inverse(
            ps_re, ps_im, po[PLANT_OPTIONS.S], po[PLANT_OPTIONS.beta], pc[MACHINE_CONST.inv_L_su]
        )
    else:
        out[k, PLANT_TRUTH.L_s] = 1.0 / pc[MACHINE_CONST.inv_L_su]
    out[k, PLANT_TRUTH.psi_s] = math.sqrt(ps_re * ps_re + ps_im * ps_im)
    out[k, PLANT_TRUTH.theta_s] = x[MACHINE_STATE.th_s]
    out[k, PLANT_TRUTH.theta_r] = x[MACHINE_STATE.th_r]
    R_s, R_r = plant_resistances(x, pc, po)
    out[k, PLANT_TRUTH.R_s] = R_s
    out[k, PLANT_TRUTH.R_r] = R_r
    out[k, PLANT_TRUTH.v_a] = x[MACHINE_STATE.v_avg_a]
    out[k, PLANT_TRUTH.v_b] = x[MACHINE_STATE.v_avg_b]
    out[k, PLANT_TRUTH.v_c] = x[MACHINE_STATE.v_avg_c]


plant_truth = jit(plant_truth_py, inline=True)


def write_state_py(x, i, p, w, th):
    """Write i_s, psi_r, w_m and theta_m (wrapped) into ``x`` if they stay below
    :data:`DIVERGED`: the status and magnitudes of :func:`machine_advance`."""
    # |x| < DIVERGED as CPython's abs (hypot, 28 ns) decides it, without the hypot where
    # x.real² + x.imag² is clearly below (within 1 %; hypot is within an ulp)
    i2 = i.real * i.real + i.imag * i.imag
    p2 = p.real * p.real + p.imag * p.imag
    safe = _SAFE2
    if not (i2 < safe and p2 < safe and abs(w) < DIVERGED):
        a_i = abs(i)
        a_p = abs(p)
        if (math.isinf(a_i) and math.isfinite(i.real) and math.isfinite(i.imag)) or (
            math.isinf(a_p) and math.isfinite(p.real) and math.isfinite(p.imag)
        ):
            return ABS_OVERFLOW, a_i, a_p, w  # CPython's abs raises OverflowError there
        if not (a_i < DIVERGED and a_p < DIVERGED and abs(w) < DIVERGED):
            return 1, a_i, a_p, w
    x[MACHINE_STATE.i_re] = i.real
    x[MACHINE_STATE.i_im] = i.imag
    x[MACHINE_STATE.psi_re] = p.real
    x[MACHINE_STATE.psi_im] = p.imag
    x[MACHINE_STATE.w_m] = w
    x[MACHINE_STATE.theta_m] = wrap_angle(th)
    return 0, 0.0, 0.0, w


write_state = jit(write_state_py, inline=True)


def machine_advance_py(x, pc, v_re, v_im, T_L, h, n):
    """``n`` RK4 steps of length ``h`` of the state ``x`` (layout MACHINE_STATE) with v and T_L held,
    theta_m wrapped. The state is written only if it stays below :data:`DIVERGED`.

    Returns (status, |i_s|, |psi_r|, w_m): status 0 (state written; the magnitudes 0), 1
    diverged (magnitudes as CPython's abs: libm hypot), :data:`ABS_OVERFLOW` (a magnitude
    beyond the float range: CPython's abs raised OverflowError there).
    """
    i, p, w, th = rk4_machine(
        complex(x[MACHINE_STATE.i_re], x[MACHINE_STATE.i_im]),
        complex(x[MACHINE_STATE.psi_re], x[MACHINE_STATE.psi_im]),
        x[MACHINE_STATE.w_m],
        x[MACHINE_STATE.theta_m],
        complex(v_re, v_im),
        T_L,
        h,
        n,
        pc[MACHINE_CONST.eta],
        pc[MACHINE_CONST.n_p],
        pc[MACHINE_CONST.a1],
        pc[MACHINE_CONST.c],
        pc[MACHINE_CONST.etaLm],
        pc[MACHINE_CONST.kT],
        pc[MACHINE_CONST.invJ],
        pc[MACHINE_CONST.B],
        pc[MACHINE_CONST.b],
    )
    return write_state(x, i, p, w, th)


machine_advance = jit(machine_advance_py)


def plant_advance_py(x, pc, po, v_re, v_im, T_L, h, n):
    """:func:`machine_advance` with the plant options ``po``: eq. (1)-(4), or the Γ-model (S1)-(S5) with saturation on (``po``,
    layout PLANT_OPTIONS); with the thermal model on, R_s and R_r at the temperatures of the start of
    the step (T3), then the temperatures over the step (T1)-(T2). The state is written only
    if it stays below :data:`DIVERGED`.

    Returns (status, |i_s|, |psi_r|, w_m): status 0 (state written; the magnitudes 0), 1
    diverged (magnitudes as CPython's abs: libm hypot), :data:`ABS_OVERFLOW` (a magnitude
    beyond the float range: CPython's abs raised OverflowError there).
    """
    sat = po[PLANT_OPTIONS.sat] != 0.0
    thermal = po[PLANT_OPTIONS.thermal] != 0.0
    eta = pc[MACHINE_CONST.eta]
    a1 = pc[MACHINE_CONST.a1]
    etaLm = pc[MACHINE_CONST.etaLm]
    R_s = R_r = P_s = P_r = 0.0
    if thermal:
        R_s, R_r = plant_resistances(x, pc, po)
        # copper losses at the start of the step (T1)
        i2 = (
            x[MACHINE_STATE.i_re] * x[MACHINE_STATE.i_re]
            + x[MACHINE_STATE.i_im] * x[MACHINE_STATE.i_im]
        )
        if sat:
            ir_re = (x[MACHINE_STATE.pR_re] - x[MACHINE_STATE.ps_re]) * pc[MACHINE_CONST.inv_L_sig]
            ir_im = (x[MACHINE_STATE.pR_im] - x[MACHINE_STATE.ps_im]) * pc[MACHINE_CONST.inv_L_sig]
            P_r = 1.5 * R_r * pc[MACHINE_CONST.RR_Rr] * (ir_re * ir_re + ir_im * ir_im)
        else:
            ir_re = (x[MACHINE_STATE.psi_re] - pc[MACHINE_CONST.L_m] * x[MACHINE_STATE.i_re]) * pc[
                MACHINE_CONST.inv_L_r
            ]
            ir_im = (x[MACHINE_STATE.psi_im] - pc[MACHINE_CONST.L_m] * x[MACHINE_STATE.i_im]) * pc[
                MACHINE_CONST.inv_L_r
            ]
            P_r = 1.5 * R_r * (ir_re * ir_re + ir_im * ir_im)
            eta = R_r * pc[MACHINE_CONST.inv_L_r]
            etaLm = eta * pc[MACHINE_CONST.L_m]
            a1 = R_s * pc[MACHINE_CONST.b] + pc[MACHINE_CONST.c] * pc[MACHINE_CONST.L_m] * eta
        P_s = 1.5 * R_s * i2
    s_re = s_im = r_re = r_im = 0.0
    if sat:
        if not thermal:
            R_s = pc[MACHINE_CONST.R_s]
            R_r = pc[MACHINE_CONST.R_r]
        s_re, s_im, r_re, r_im, w, th, i_re, i_im = rk4_gamma(
            x[MACHINE_STATE.ps_re], x[MACHINE_STATE.ps_im], x[MACHINE_STATE.pR_re], x[MACHINE_STATE.pR_im], x[MACHINE_STATE.w_m], x[MACHINE_STATE.theta_m],
            v_re, v_im, T_L, h, n, R_s, R_r * pc[MACHINE_CONST.RR_Rr], po[PLANT_OPTIONS.S], po[PLANT_OPTIONS.beta],
            pc[MACHINE_CONST.inv_L_su], pc[MACHINE_CONST.inv_L_sig], pc[MACHINE_CONST.n_p], 1.5 * pc[MACHINE_CONST.n_p], pc[MACHINE_CONST.invJ],
            pc[MACHINE_CONST.B],
        )  # fmt: skip
        i = complex(i_re, i_im)
        p = complex(r_re * pc[MACHINE_CONST.Lm_Ls], r_im * pc[MACHINE_CONST.Lm_Ls])
    else:
        i, p, w, th = rk4_machine(
            complex(x[MACHINE_STATE.i_re], x[MACHINE_STATE.i_im]),
            complex(x[MACHINE_STATE.psi_re], x[MACHINE_STATE.psi_im]),
            x[MACHINE_STATE.w_m],
            x[MACHINE_STATE.theta_m],
            complex(v_re, v_im),
            T_L,
            h,
            n,
            eta,
            pc[MACHINE_CONST.n_p],
            a1,
            pc[MACHINE_CONST.c],
            etaLm,
            pc[MACHINE_CONST.kT],
            pc[MACHINE_CONST.invJ],
            pc[MACHINE_CONST.B],
            pc[MACHINE_CONST.b],
        )
    status, a_i, a_p, w = write_state(x, i, p, w, th)
    if status:
        return status, a_i, a_p, w
    if sat:
        x[MACHINE_STATE.ps_re] = s_re
        x[MACHINE_STATE.ps_im] = s_im
        x[MACHINE_STATE.pR_re] = r_re
        x[MACHINE_STATE.pR_im] = r_im
    if thermal:
        # the rises over the step with the losses held, exact for constant losses (T2)
        t = h * n
        x[MACHINE_STATE.th_s] += (po[PLANT_OPTIONS.Rth_s] * P_s - x[MACHINE_STATE.th_s]) * (
            1.0 - math.exp(-t / po[PLANT_OPTIONS.tau_s])
        )
        x[MACHINE_STATE.th_r] += (po[PLANT_OPTIONS.Rth_r] * P_r - x[MACHINE_STATE.th_r]) * (
            1.0 - math.exp(-t / po[PLANT_OPTIONS.tau_r])
        )
    return 0, 0.0, 0.0, w


plant_advance = jit(plant_advance_py)


def on_interval_py(d, s, t_d, T, half):
    """[a, b) of the upper switch of a leg with duty ``d`` over one period T, eq. (P1)-(P2):
    ``half`` 0 single update (symmetric carrier of period T, peaks at the period's ends: on
    over [(1 - d)T/2, (1 + d)T/2)), 1 the falling half of a carrier of period 2T (on over
    [(1 - d)T, T)), 2 its rising half (on over [0, dT)); the dead time delays a turn-on by
    s·t_d while the leg's current flows out (s > 0: the lower diode conducts) and a turn-off
    by -s·t_d while it flows in (s < 0), s = sgn(i) linear within ±i_band; the edges are
    kept within [0, T]."""
    if half == 0:
        a = 0.5 * (1.0 - d) * T
        b = 0.5 * (1.0 + d) * T
    elif half == 1:
        a = (1.0 - d) * T
        b = T
    else:
        a = 0.0
        b = d * T
    if s > 0.0 and half != 2:
        a += s * t_d
    if s < 0.0 and half != 1:
        b -= s * t_d
    if a > T:
        a = T
    if b > T:
        b = T
    if b < a:
        b = a
    return a, b


on_interval = jit(on_interval_py, inline=True)


def duty_py(u, V_dc):
    """The duty of a leg with pole reference u (from the DC-link midpoint), within [0, 1]."""
    d = 0.5 + u / V_dc
    if d < 0.0:
        return 0.0
    if d > 1.0:
        return 1.0
    return d


duty = jit(duty_py, inline=True)


def sort6_py(a, b, c, d, e, f):
    """Six numbers in ascending order (a 12-comparator sorting network, Bose-Nelson)."""
    if c < b:
        b, c = c, b
    if c < a:
        a, c = c, a
    if b < a:
        a, b = b, a
    if f < e:
        e, f = f, e
    if f < d:
        d, f = f, d
    if e < d:
        d, e = e, d
    if d < a:
        a, d = d, a
    if e < b:
        b, e = e, b
    if f < c:
        c, f = f, c
    if e < c:
        c, e = e, c
    if d < b:
        b, d = d, b
    if d < c:
        c, d = d, c
    return a, b, c, d, e, f


sort6 = jit(sort6_py, inline=True)


def switched_advance_py(x, pc, po, va, vb, vc, T_L, T, n):
    """One period T of the plant behind a two-level inverter with carrier-comparison PWM
    (docs/design.md §1.3, eq. P1-P3): the duties of the phase-voltage command (min-max
    injection, d = 1/2 + u/V_dc), the switching instants on the carrier (``po[PO.pwm]``:
    single or double update, :func:`on_interval`), the dead time and the device drop by
    the sign of the plant's own phase currents at the period start (linear within
    ±i_band, as the averaged inverter's: the current ripple crosses zero there); the plant integrated over each
    piecewise-constant interval with ``n`` RK4 steps (:func:`plant_advance` with
    saturation or the thermal model on). Writes the period average of the switched phase
    voltages into x[v_avg_*]. Returns :func:`machine_advance`'s (status, |i_s|, |psi_r|,
    w_m)."""
    V_dc = po[PLANT_OPTIONS.V_dc]
    half = 0
    if po[PLANT_OPTIONS.pwm] == 2.0:
        half = 1 if x[MACHINE_STATE.carrier] == 0.0 else 2
        x[MACHINE_STATE.carrier] = 1.0 - x[MACHINE_STATE.carrier]
    # pole references: the min-max injection (as the inverter's), the duties within [0, 1]
    hi, lo = phase_extremes(va, vb, vc)
    v0 = -0.5 * (hi + lo)
    ia, ib, ic = inv_clarke(x[MACHINE_STATE.i_re], x[MACHINE_STATE.i_im])
    band = po[PLANT_OPTIONS.i_band]
    s_a = sgn_band(ia, band)
    s_b = sgn_band(ib, band)
    s_c = sgn_band(ic, band)
    t_d = po[PLANT_OPTIONS.t_d]
    a0, b0 = on_interval(duty(va + v0, V_dc), s_a, t_d, T, half)
    a1, b1 = on_interval(duty(vb + v0, V_dc), s_b, t_d, T, half)
    a2, b2 = on_interval(duty(vc + v0, V_dc), s_c, t_d, T, half)
    # the six edges in time order (a sorting network), between 0 and T
    e0, e1, e2, e3, e4, e5 = sort6(a0, b0, a1, b1, a2, b2)
    real = po[PLANT_OPTIONS.sat] != 0.0 or po[PLANT_OPTIONS.thermal] != 0.0
    half_dc = 0.5 * V_dc
    V_on = po[PLANT_OPTIONS.V_on]
    sum_a = sum_b = sum_c = 0.0
    status, a_i, a_p, w = 0, 0.0, 0.0, x[MACHINE_STATE.w_m]
    t0 = 0.0
    for m in range(7):
        t1 = e0 if m == 0 else (e1 if m == 1 else (e2 if m == 2 else (e3 if m == 3 else (
            e4 if m == 4 else (e5 if m == 5 else T)))))  # fmt: skip
        L = t1 - t0
        if L <= 0.0:
            t0 = t1
            continue
        mid = t0 + 0.5 * L
        t0 = t1
        ua = (half_dc if a0 <= mid < b0 else -half_dc) - s_a * V_on
        ub = (half_dc if a1 <= mid < b1 else -half_dc) - s_b * V_on
        uc = (half_dc if a2 <= mid < b2 else -half_dc) - s_c * V_on
        mean = (ua + ub + uc) / 3.0
        ua -= mean
        ub -= mean
        uc -= mean
        sum_a += ua * L
        sum_b += ub * L
        sum_c += uc * L
        u_re, u_im = clarke(ua, ub, uc)
        if real:
            status, a_i, a_p, w = plant_advance(x, pc, po, u_re, u_im, T_L, L / n, n)
        else:
            status, a_i, a_p, w = machine_advance(x, pc, u_re, u_im, T_L, L / n, n)
        if status:
            return status, a_i, a_p, w
    x[MACHINE_STATE.v_avg_a] = sum_a / T
    x[MACHINE_STATE.v_avg_b] = sum_b / T
    x[MACHINE_STATE.v_avg_c] = sum_c / T
    return status, a_i, a_p, w


switched_advance = jit(switched_advance_py)


def plant_constants(m: MotorParams) -> np.ndarray:
    """The constant vector (layout MACHINE_CONST) of the plant with parameters ``m``; the Γ-model's
    from the T-model's, eq. (S0): L_su = L_s, L_sigma = L_s·(L_s L_r - L_m²)/L_m²,
    R_R = (L_s/L_m)²·R_r."""
    eta = m.eta
    gam = m.L_s / m.L_m
    L_sig = m.L_s * (m.L_s * m.L_r - m.L_m * m.L_m) / (m.L_m * m.L_m)
    return np.array(
        [eta, m.n_p, m.a1, m.c, eta * m.L_m, m.k_T, 1.0 / m.J, m.B, m.b]
        + [m.R_s, m.R_r, m.L_m, 1.0 / m.L_r, 1.0 / m.L_s, 1.0 / L_sig, gam * gam, 1.0 / gam],
        dtype=np.float64,
    )


def plant_options(plant: PlantSpec | None, inverter: InverterParams | None = None) -> np.ndarray:
    """The option vector (layout PLANT_OPTIONS) of the scenario's ``plant`` spec (None: all off);
    carrier PWM takes V_dc, t_d and V_on from ``inverter``."""
    po = np.zeros(len(PLANT_OPTIONS))
    if plant is not None and plant.pwm is not None:
        if inverter is None:
            raise ParameterError(f"scenario.plant.pwm = {plant.pwm!r}: needs the inverter's data")
        po[PLANT_OPTIONS.pwm] = PWM_MODES[plant.pwm]
        po[PLANT_OPTIONS.V_dc], po[PLANT_OPTIONS.t_d], po[PLANT_OPTIONS.V_on] = (
            inverter.V_dc,
            inverter.t_d,
            inverter.V_on,
        )
        po[PLANT_OPTIONS.i_band] = inverter.i_band
    sat = plant.saturation if plant is not None else None
    th = plant.thermal if plant is not None else None
    if sat is not None:
        po[PLANT_OPTIONS.sat], po[PLANT_OPTIONS.S], po[PLANT_OPTIONS.beta] = 1.0, sat.S, sat.beta
    if th is not None:
        po[PLANT_OPTIONS.thermal] = 1.0
        po[PLANT_OPTIONS.Rth_s], po[PLANT_OPTIONS.Rth_r] = th.R_th_s, th.R_th_r
        po[PLANT_OPTIONS.tau_s], po[PLANT_OPTIONS.tau_r] = (
            th.tau_s * th.tau_scale,
            th.tau_r * th.tau_scale,
        )
        po[PLANT_OPTIONS.alpha_s], po[PLANT_OPTIONS.alpha_r] = th.alpha_s, th.alpha_r
    return po


def changed(par: MotorParams, changes: Iterable[tuple[str, float]]) -> MotorParams:
    """``par`` with the plant parameters ``changes`` ((name, value) pairs of R_s, R_r, L_s,
    L_r, L_m, J, B) applied together, the resulting motor validated once like the motor
    data (ParameterError): the events of one sample are one change of the circuit (an
    L_m moved with L_s and L_r, §1), never checked one parameter at a time."""
    change: dict[str, Any] = {}
    for name, value in changes:
        if name not in PLANT_PARAMS:
            raise ParameterError(f"plant parameter {name!r}: not a changeable machine parameter")
        change[name] = float(value)
    return replace(par, **change)


def plant_motors(
    par: MotorParams, events: dict[int, list[tuple[str, float]]]
) -> tuple[list[int], list[MotorParams], tuple[int, str] | None]:
    """The samples with plant events (``Scenario.plant_changes``), in order, the plant's
    MotorParams after each (:func:`changed` of that sample's events together, as
    :meth:`InductionMachine.apply_changes` leaves it), and (sample, error) of the first
    sample whose motor is refused (the lists stop before it), or None."""
    ks: list[int] = []
    pars: list[MotorParams] = []
    for k in sorted(events):
        try:
            par = changed(par, events[k])
        except ParameterError as exc:
            return ks, pars, (k, str(exc))
        ks.append(k)
        pars.append(par)
    return ks, pars, None


def check_plant_events(
    par: MotorParams, events: dict[int, list[tuple[str, float]]], T_s: float
) -> None:
    """ParameterError naming the first sample whose plant motor :func:`plant_motors`
    refuses: a scenario whose plant events make an invalid motor is bad input, refused
    before the run (``imdrive simulate``, sweep cases)."""
    refused = plant_motors(par, events)[2]
    if refused is not None:
        k, exc = refused
        raise ParameterError(
            f"scenario.plant_events: the plant at sample {k} (t = {k * T_s:.4f} s) is "
            f"refused: {exc}"
        )


def diverged_message(a_i: float, a_p: float, w: float) -> str:
    """The error text of a diverged plant state."""
    return (
        f"plant state diverged (|i_s| = {a_i:.3g} A, |psi_r| = {a_p:.3g} Wb, "
        f"w_m = {w:.3g} rad/s): check parameters and T_s"
    )


def advance_error(status: int, a_i: float, a_p: float, w: float) -> ArithmeticError:
    """What a plant advance that returned ``status`` (not 0) raises: OverflowError where
    CPython's abs overflowed (:data:`ABS_OVERFLOW`), else the diverged state (the
    stepwise plant and the fused loop, :func:`.fused.run_drive`, raise it from here)."""
    if status == ABS_OVERFLOW:
        return OverflowError(ABS_TOO_LARGE)
    return FloatingPointError(diverged_message(a_i, a_p, w))


class MachineVectors(NamedTuple):
    """The float64 vectors the plant's kernels run on (the same arrays, not copies)."""

    x: np.ndarray  # the state (layout :data:`MACHINE_STATE`)
    pc: np.ndarray  # the motor's constants (:data:`MACHINE_CONST`; a plant event sets them)
    po: np.ndarray  # the plant options (:data:`PLANT_OPTIONS`)


class InductionMachine:
    """The plant: integrates eq. (1)-(4) over one sample period per :meth:`step` (with the
    scenario's ``plant`` options: (S1)-(S5), (T1)-(T3), and :meth:`step_abc` behind the
    switching inverter, (P1)-(P3))."""

    def __init__(
        self,
        motor: MotorParams,
        substeps: int = 1,
        w_m0: float = 0.0,
        theta_m0: float = 0.0,
        plant: PlantSpec | None = None,
        inverter: InverterParams | None = None,
    ):
        if int(substeps) != substeps or substeps < 1:
            raise ParameterError(f"drive.plant_substeps = {substeps!r}: must be an integer >= 1")
        self.substeps = int(substeps)
        self.nominal = motor
        self.plant = plant
        self._x = np.zeros(len(MACHINE_STATE))
        self._x[MACHINE_STATE.w_m], self._x[MACHINE_STATE.theta_m] = float(w_m0), float(theta_m0)
        self._po = plant_options(plant, inverter)
        self.pwm = bool(self._po[PLANT_OPTIONS.pwm] != 0.0)  # carrier PWM: step_abc
        self._real = bool(
            self._po[PLANT_OPTIONS.sat] != 0.0 or self._po[PLANT_OPTIONS.thermal] != 0.0
        )
        self.has_truth = self._real or self.pwm  # an option with truth signals is on
        if plant is not None and plant.thermal is not None:  # a hot start (scenario)
            self._x[MACHINE_STATE.th_s] = plant.thermal.theta_s0
            self._x[MACHINE_STATE.th_r] = plant.thermal.theta_r0
        self.set_motor(motor)

    @property
    def saturation(self) -> bool:
        return self._po[PLANT_OPTIONS.sat] != 0.0

    @property
    def thermal(self) -> bool:
        return self._po[PLANT_OPTIONS.thermal] != 0.0

    # ------------------------------------------------------------------ state
    @property
    def state(self) -> np.ndarray:
        """The state vector (layout :data:`MACHINE_STATE`): the array itself, so writing an
        entry changes the machine (analysis/stability/closed.py sets and restores it)."""
        return self._x

    def vectors(self) -> MachineVectors:
        """The vectors its kernels run on (the machine's own arrays; the fused loop's)."""
        return MachineVectors(self._x, self._pc, self._po)

    @property
    def i_s_ab(self) -> complex:
        return complex(self._x[MACHINE_STATE.i_re], self._x[MACHINE_STATE.i_im])

    @i_s_ab.setter
    def i_s_ab(self, v: complex) -> None:
        self._linear_state("i_s_ab")
        self._x[MACHINE_STATE.i_re], self._x[MACHINE_STATE.i_im] = v.real, v.imag

    @property
    def psi_r_ab(self) -> complex:
        return complex(self._x[MACHINE_STATE.psi_re], self._x[MACHINE_STATE.psi_im])

    @psi_r_ab.setter
    def psi_r_ab(self, v: complex) -> None:
        self._linear_state("psi_r_ab")
        self._x[MACHINE_STATE.psi_re], self._x[MACHINE_STATE.psi_im] = v.real, v.imag

    def _linear_state(self, name: str) -> None:
        if self.saturation:
            raise ValueError(
                f"InductionMachine.{name}: with scenario.plant.saturation the plant's state "
                "is the Γ-model fluxes (psi_s, psi_R); i_s and psi_r are outputs"
            )

    @property
    def w_m(self) -> float:
        return float(self._x[MACHINE_STATE.w_m])

    @w_m.setter
    def w_m(self, v: float) -> None:
        self._x[MACHINE_STATE.w_m] = v

    @property
    def theta_m(self) -> float:
        return float(self._x[MACHINE_STATE.theta_m])

    @theta_m.setter
    def theta_m(self, v: float) -> None:
        self._x[MACHINE_STATE.theta_m] = v

    # ------------------------------------------------------------------ parameters
    def set_motor(self, m: MotorParams) -> None:
        """The plant's motor from now on (``m`` validated already: its own rules; the
        states kept, as :meth:`apply_changes`)."""
        self.par = m
        self._pc = plant_constants(m)
        (self._eta, self._np, self._a1, self._c, self._etaLm, self._kT, self._invJ, self._B) = (
            self._pc[: MACHINE_CONST.b].tolist()
        )
        self._b = float(self._pc[MACHINE_CONST.b])

    def set_param(self, name: str, value: float) -> None:
        """Change one plant parameter (R_s, R_r, L_s, L_r, L_m, J, B) from now on
        (:meth:`apply_changes` of that one change)."""
        self.apply_changes([(name, value)])

    def apply_changes(self, changes: Iterable[tuple[str, float]]) -> None:
        """Change plant parameters from now on, all at once (:func:`changed`: one sample's
        plant events, validated together; the plant is unchanged if refused). The states
        (i_s, psi_r) are kept, i.e. a change of an inductance is a change of the circuit,
        not of the stored flux."""
        self.set_motor(changed(self.par, changes))

    def step_abc(self, v_abc: tuple[float, float, float], T_L: float, T_s: float) -> None:
        """With carrier PWM: one period behind the switching inverter whose command is the
        phase voltages ``v_abc`` (:func:`switched_advance`, ``substeps`` RK4 steps per
        switching interval); else :meth:`step` with their Clarke vector."""
        if not self.pwm:
            self.step(complex(*clarke(*v_abc)), T_L, T_s)
            return
        if not math.isfinite(v_abc[0] + v_abc[1] + v_abc[2] + T_L):
            check_finite(INPUT.plant_v_abc, *v_abc)
            check_finite(INPUT.plant_T_L, T_L)
        status, a_i, a_p, w = switched_advance(
            self._x, self._pc, self._po, *v_abc, T_L, T_s, self.substeps
        )
        if status:
            raise advance_error(status, a_i, a_p, w)

    @property
    def v_avg_abc(self) -> tuple[float, float, float]:
        """The period average of the switched phase voltages of the last period (carrier)."""
        return (
            float(self._x[MACHINE_STATE.v_avg_a]),
            float(self._x[MACHINE_STATE.v_avg_b]),
            float(self._x[MACHINE_STATE.v_avg_c]),
        )

    # ------------------------------------------------------------------ outputs
    @property
    def T_e(self) -> float:
        """Air-gap torque, eq. (3) ((S4) with saturation on)."""
        if self._real:
            return float(plant_torque(self._x, self._pc, self._po))
        p, i = self.psi_r_ab, self.i_s_ab
        return self._kT * (p.real * i.imag - p.imag * i.real)

    @property
    def psi_s_ab(self) -> complex:
        """Stator flux, eq. (5) (the Γ-model state with saturation on)."""
        if self.saturation:
            return complex(self._x[MACHINE_STATE.ps_re], self._x[MACHINE_STATE.ps_im])
        m = self.par
        return m.L_m / m.L_r * self.psi_r_ab + m.sigma_L_s * self.i_s_ab

    @property
    def i_r_ab(self) -> complex:
        """Rotor current from psi_r = L_m i_s + L_r i_r (with saturation on the T-model
        rotor current (L_s/L_m)·i_R of the Γ-model's, eq. S0)."""
        m = self.par
        if self.saturation:
            x = self._x
            i_R = complex(
                x[MACHINE_STATE.pR_re] - x[MACHINE_STATE.ps_re],
                x[MACHINE_STATE.pR_im] - x[MACHINE_STATE.ps_im],
            )
            return (
                i_R
                * float(self._pc[MACHINE_CONST.inv_L_sig])
                / float(self._pc[MACHINE_CONST.Lm_Ls])
            )
        return (self.psi_r_ab - m.L_m * self.i_s_ab) / m.L_r

    @property
    def L_s_true(self) -> float:
        """The plant's stator inductance L_s(psi_s), eq. (S3) (L_s with saturation off)."""
        if not self.saturation:
            return self.par.L_s
        x, po = self._x, self._po
        return 1.0 / l_s_inverse(
            x[MACHINE_STATE.ps_re],
            x[MACHINE_STATE.ps_im],
            po[PLANT_OPTIONS.S],
            po[PLANT_OPTIONS.beta],
            self._pc[MACHINE_CONST.inv_L_su],
        )

    def truth(self) -> np.ndarray:
        """The plant's truth now (layout PLANT_TRUTH, :func:`plant_truth`)."""
        out = np.zeros((1, len(PLANT_TRUTH)))
        plant_truth(self._x, self._pc, self._po, out, 0)
        return out[0]

    def truth_signals(self) -> dict[str, int]:
        """{recorded signal name: TR index} of the options on (empty: none)."""
        names = {"saturation": self.saturation, "thermal": self.thermal, "pwm": self.pwm}
        fields = {
            "L_s_true": PLANT_TRUTH.L_s,
            "psi_s_true": PLANT_TRUTH.psi_s,
            "theta_s": PLANT_TRUTH.theta_s,
        }
        fields |= {
            "theta_r": PLANT_TRUTH.theta_r,
            "R_s_true": PLANT_TRUTH.R_s,
            "R_r_true": PLANT_TRUTH.R_r,
        }
        fields |= {
            "v_a_switched": PLANT_TRUTH.v_a,
            "v_b_switched": PLANT_TRUTH.v_b,
            "v_c_switched": PLANT_TRUTH.v_c,
        }
        return {s: fields[s] for opt, on in names.items() if on for s in TRUTH_SIGNALS[opt]}

    @property
    def theta_s(self) -> float:
        """Stator winding temperature rise, K (0 with the thermal model off)."""
        return float(self._x[MACHINE_STATE.th_s])

    @property
    def theta_r(self) -> float:
        """Rotor cage temperature rise, K (0 with the thermal model off)."""
        return float(self._x[MACHINE_STATE.th_r])

    @property
    def R_s_true(self) -> float:
        """The plant's R_s at its temperature, eq. (T3)."""
        return float(plant_resistances(self._x, self._pc, self._po)[0])

    @property
    def R_r_true(self) -> float:
        """The plant's R_r at its temperature, eq. (T3)."""
        return float(plant_resistances(self._x, self._pc, self._po)[1])

    # ------------------------------------------------------------------ dynamics
    def rhs(
        self, i_s: complex, psi_r: complex, w_m: float, v_s_ab: complex, T_L: float
    ) -> tuple[complex, complex, float]:
        """Right-hand side of eq. (1), (2), (4)."""
        k = complex(self._eta, -self._np * w_m) * psi_r
        di = -self._a1 * i_s + self._c * k + self._b * v_s_ab
        dpsi = self._etaLm * i_s - k
        T_e = self._kT * (psi_r.real * i_s.imag - psi_r.imag * i_s.real)
        dw = (T_e - T_L - self._B * w_m) * self._invJ
        return di, dpsi, dw

    def step(self, v_s_ab: complex, T_L: float, T_s: float) -> None:
        """Advance the state by T_s with v_s_ab and T_L held (RK4, ``substeps`` times):
        :func:`machine_advance` (compiled with numba when available, about 10x faster than
        CPython here)."""
        if not math.isfinite(v_s_ab.real + v_s_ab.imag + T_L):
            check_finite(INPUT.plant_v_ab, v_s_ab.real, v_s_ab.imag)
            check_finite(INPUT.plant_T_L, T_L)
        h, n = T_s / self.substeps, self.substeps
        if self._real:
            status, a_i, a_p, w = plant_advance(
                self._x, self._pc, self._po, v_s_ab.real, v_s_ab.imag, T_L, h, n
            )
        else:
            status, a_i, a_p, w = machine_advance(
                self._x, self._pc, v_s_ab.real, v_s_ab.imag, T_L, h, n
            )
        if status:
            raise advance_error(status, a_i, a_p, w)
