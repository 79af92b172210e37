"""Adaptive sliding-mode observer (ASMO), docs/design.md §3.

Current SMO with boundary-layer switching (8)-(9), rotor-flux SMO with its own gain K2
(10), the speed law on the flux-angle error with a speed and load-torque observer whose
bandwidth follows the measured sensor noise (§3.4, (R1)-(R9); docs/asmo_ripple.md),
rotor-resistance adaptation (16b) and the adaptation gate (§3.6). Per sample, in the
order of §3.6:

correct (sample k, measured i_k; ``_kernels``-style function :func:`asmo_correct_py`):
    e_i = i_k - i_hat_k,  s = sat(e_i/Phi) per component,  z = K1·s                  (8)
    w_e_hat = w_r_hat(k-1) + eta_hat·L_m·Im{conj(psi_hat)·i_s}/D,  D = max(|psi_hat|², psi_min²)
    sigma_ab² += (T_s/tau_noise)·(|e_i,k - e_i,k-1|²/(2G) - sigma_ab²)                 (R1)
    z_q = z - pi·Re{z·conj(i_s)}/max(|i_s|², (0.1 I_max)²)·i_s,
          pi = 1/[(1 + (w_e,f/w_n)^4)(1 + (T_e,f/(0.2 T_rated))²)]                     (R2)
          times (1 + tanh((sgn(w_e,f)·T_e,f + 0.2 T_rated)/(0.05 T_rated)))/2: off in
          regeneration beyond the false torque of an R_s error (R2'; issue 20 part 3)
    q += T_s·(z_q - w_l·q),  w_l = w_q + k_l·|w_e,f|  (stationary frame: the flux-angle
          error, not its rate; the leak grows with f_e, docs/asmo_robustness.md)      (R3)
    w_b = clamp[(e_tgt/(K_n·sigma_ab/(c·sqrt D)))^(2/3), lambda0, K1/(4 Phi)]          (R4)
    m = LPF_3w_b(j·r·q·conj(psi_hat)/(c·D)),  r = (w_l + j w_e,f)/(w_q + j w_e,f)
          (r restores the steady gain of the leak w_q: m = Dw/(s + gamma) in steady state) (R5)
    m_u = m - fade·LPF_wq(m),  fade = 1/(1 + (w_e,f/w_q)²),  w_e,f = LPF_lambda0(w_e_hat) (R6)
          (the low-pass of m at lambda0 instead of w_q while the gate is closed)
  while the gate is open:
    dw = Re{gamma·m_u},  u = Re m_u,  gamma = j·w_e,f + g·(eta_hat - j·w_r_hat)         (R7)
    (dw, u) blended towards the R_s-free parts across / along i_s with the weight pi    (R8)
    w_r_hat = x + k1·u,   dx/dt = n_p·(T_e_hat - tau_L_hat - B·w_m_hat)/J + k1·dw,
    tau_L_hat = t_I - (J/n_p)·k2·u,   dt_I/dt = -(J/n_p)·k2·dw,   k1 = w_b, k2 = w_b²/3   (R9)
    deta_hat/dt = lambda_eta·Im{conj(z_f)·(L_m·i_s - psi_hat)}·w_e_hat/(D·max(w_e_hat², w_n²)),
                  clamped to [eta_min, eta_max]·eta_nom, z_f = LPF_tau_z(z)            (16b)
    dR_s_hat/dt = lambda_Rs·(w_b/w_b,max)³·tq²/(1 + tq²)·eps_R·phi/(phi² + phi_min²) while
                  |w_e_hat| <= Rs_w_max and lambda_eta = 0, tq = T_e,f/(0.2 T_rated),
                  lambda_Rs = w_q (R12)
    g = (lambda0 - j·w_e_hat)/(eta_hat - j·w_r_hat)  (13), or g = 1 (hybrid: §6)
    nu = LPF_wd(|e_i|²), w_d = K1/(4 Phi): lost track while nu > nu_on·sigma_ab² + e_lost²,
    e_lost = (Phi/K1)·c·|psi_hat|·(rated slip), until nu < nu_off·sigma_ab² + e_lost²/4;
    reported (health LOST), no state changed on it (self-recovery, design §3.7)          (R10)
    vd = Clarke{e·(sgn_b(i_x) - mean sgn_b)}, e = V_dc·t_d/T_s + V_on, on the phases of the
    measured i_{k-delay}: the inverter's dead-time voltage, taken off the command in the
    prediction (nominal inverter data of imdrive.params, as the controller's compensation
    reads them; design §3.6, docs/asmo_dead_time.md)                                    (R11)
predict (Heun/RK2 over [t_k, t_{k+1}) with the voltage stamped t_k less vd, z held):
    di_hat/dt  = -(R_s/sigma L_s)·i_hat + c·[eta_hat·(psi_hat - L_m·i_hat) - j·w_r_hat·psi_hat]
                 + b·v_s + z                                                           (9)
    dpsi_hat/dt = eta_hat·(L_m·i_hat - psi_hat) + j·w_r_hat·psi_hat + (g - 1)·z/c      (10)
    (K2·s = (g - 1)·K1·s/c = (g - 1)·z/c; the observer current i_hat stands for i_s inside
    the period, so the flux sees the current's variation within it, not a held sample.)

(R1)-(R6) run from the first sample (the filters and the noise estimate settle while the
machine magnetises), (R7)-(R9) only while the gate is open. Every constant follows from
the motor data, T_s, K1, Phi, lambda0 and the three design values ``ripple_rpm``,
``i_noise``, ``tau_noise`` (:func:`asmo_constants`, design §3.7):
K_n = sqrt(7/4·T_s), e_tgt = ripple_rpm·n_p·pi/30, G = 1 + (1 + kappa)² + kappa³/(2 - kappa)
with kappa = K1·T_s/Phi, w_q = eta_nom/2, k_l = 0.1 (:data:`K_LEAK`), sigma_ab(0) =
sqrt(2/3)·i_noise.

Options measured against the original design (docs/design.md §6; the evidence is in
docs/asmo_ripple.md, docs/asmo_gain_choice.md and docs/asmo_adaptation.md; defaults in
config/seed_motor.yaml):

* ``flux_gain``: ``scheduled`` = (13); ``unity`` = g = 1; ``hybrid`` (default) =
  g = 1 + w_g·(g13 - 1), w_g = 1 - u_P·u_w, with u_P a smooth sign of the air-gap power
  (w_e·w_sl: 1 motoring, 0 generating) and u_w = 1/(1 + (w_e/lambda0)^4): g = 1 at
  low-frequency motoring (accurate, noise-robust), (13) elsewhere (stable in
  regeneration); K2 is low-passed at lambda0. While the gate is closed K2 = 0.
* ``eta_law``: ``16b`` as written (did not converge in closed loop: keep lambda_eta = 0),
  or ``in_phase`` (only the part of L_m·i_s - psi_hat along psi_hat, excited by the flux
  ripple), with a slew limit ``eta_rate_max`` and the window |w_e_hat| >= eta_w_min.
* ``lambda_Rs``: the on-line R_s estimate at low speed under load (R12, on since issue 20
  part 3: its rate scaled down with the measured noise and to zero at no load; design
  §3.4, docs/asmo_robustness.md §10); R_r may follow it (R13, the study THERMAL_RR, off).
  Both read z_f and its projections, computed only while one of them is on.

Both functions run on real arithmetic so that the numba-compiled kernel and the Python
source give the same bits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .. import _kernels
from .._kernels import im_observer_heun, new_vector, smo_switch
from ..errors import ParameterError
from ..groups import Group, ParamSet, condition_2, nonneg, par, pos
from ..params import Params
from .base import (
    BASE_CONST,
    BASE_STATE,
    ESTIMATE_OUT,
    FAULT,
    LOST,
    ObserverBase,
    advance_theta,
    estimate_out,
    gate_update,
)
from .spec import Dim, Field, ObserverSpec, dim


# State: observer current and flux, z; the noise estimate (R1: the previous innovation
# e_prev and s2 = sigma_ab²); q (R3), m and its low-pass mlp (R5, R6), w_e,f and T_e,f
# (R6, R2); the speed and load-torque observer x, t_I, tau_L (R9), its bandwidth w_b (R4)
# and its direct term d = k1·u of the last correction; eta_hat, w_r_hat, the flux gain K2;
# a_s, the on-line R_s estimate as R_s_hat/(sigma L_s) (the form the prediction uses); z_f,
# the low-pass of z the R_r / R_s options read.
class AsmoState(NamedTuple):
    i_re: int = 0
    i_im: int = 1
    psi_re: int = 2
    psi_im: int = 3
    z_re: int = 4
    z_im: int = 5
    e_prev_re: int = 6
    e_prev_im: int = 7
    s2: int = 8
    q_re: int = 9
    q_im: int = 10
    m_re: int = 11
    m_im: int = 12
    mlp_re: int = 13
    mlp_im: int = 14
    wef: int = 15
    tef: int = 16
    x: int = 17
    t_I: int = 18
    tau_L: int = 19
    w_b: int = 20
    d: int = 21
    eta: int = 22
    w_r: int = 23
    K2_re: int = 24
    K2_im: int = 25
    a_s: int = 26
    zf_re: int = 27
    zf_im: int = 28
    nu: int = 29
    lost: int = 30
    t_lost: int = 31
    n_lost: int = 32
    t_lost0: int = 33


ASMO_STATE = AsmoState()


# Constants (asmo_constants): the rules of §3.7 from the motor data, T_s and the gains.
class AsmoConst(NamedTuple):
    K1: int = 0
    Phi: int = 1
    L_m: int = 2
    k_T: int = 3
    psi_min2: int = 4
    n_p: int = 5
    J: int = 6
    B: int = 7
    mech_ff: int = 8
    T_s: int = 9
    lambda0: int = 10
    flux_gain: int = 11
    cc: int = 12
    b: int = 13
    w_q: int = 14
    k_l: int = 15
    pw_motoring: int = 16
    L_m_kT: int = 17
    wb_min: int = 18
    wb_max: int = 19
    e_tgt: int = 20
    k_n: int = 21
    g_inv: int = 22
    s2_a: int = 23
    wef_a: int = 24
    tef_a: int = 25
    w_proj: int = 26
    tq0: int = 27
    imin2: int = 28
    zf_a: int = 29
    w_n2: int = 30
    lambda_eta: int = 31
    eta_min: int = 32
    eta_max: int = 33
    eta_w_min: int = 34
    eta_T_min: int = 35
    eta_law: int = 36
    eta_eps_max: int = 37
    eta_rate_max: int = 38
    lambda_Rs: int = 39
    Rs_w_max: int = 40
    phi_min2: int = 41
    a_s_min: int = 42
    a_s_max: int = 43
    nu_a: int = 44
    nu_n: int = 45
    nu_on: int = 46
    nu_off: int = 47
    e_lost2: int = 48
    lost_rpm: int = 49
    mlp_a0: int = 50
    wb_max3_inv: int = 51
    eta_per_a_s: int = 52


ASMO_CONST = AsmoConst()


# codes of the flux_gain and eta_law options in the constant vector
UNITY, SCHEDULED, HYBRID = 0.0, 1.0, 2.0
FLUX_GAINS = {"unity": UNITY, "scheduled": SCHEDULED, "hybrid": HYBRID}
ETA_16B, ETA_IN_PHASE = 0.0, 1.0
# the R_s projection's regeneration factor (R2), const pw_motoring: none (before issue 20
# part 3), the smooth sign of the air-gap power (a study), or the torque margin (shipped)
PW_ALWAYS, PW_MOTORING, PW_MARGIN = 0.0, 1.0, 2.0
# growth of the leak of q (R3) with the stator frequency, w_l = w_q + K_LEAK·|w_e,f|: the
# integrator's quality factor w_e/w_l tends to 1/K_LEAK (docs/asmo_robustness.md §3)
K_LEAK = 0.1
# (R10) the loss-of-track test's margin over the noise, in standard deviations of the
# averaged |e_i|² (chi-square with 2 degrees of freedom: its standard deviation is its mean)
LOST_SIGMAS = 6.0
# sharpness of the smooth sign of the air-gap power (motoring): the hybrid flux gain's u_P
# and the motoring factor of the R_s projection (R2)
KAPPA_P = 0.01
# (R13) R_r_hat follows the on-line R_s estimate, R_r_hat/R_r0 = R_s_hat/R_s0 (a motor
# heating evenly), while the R_r law (lambda_eta) is off: a study, not shipped (it halves
# the hot motor's R_r bias but doubles it where R_s and R_r are off apart, the maps' points
# and S5e/S5f; docs/asmo_robustness.md §10)
THERMAL_RR = False


def motoring_py(w_e, w_sl, eta, kappa):
    """A smooth sign of the air-gap power (of w_e·w_sl): 1 motoring, 0 generating,
    u_P = (1 + tanh(w_e·w_sl/(kappa·eta²) + b·sig²/(w_sl² + sig²)))/2 with b = 1,
    sig = 0.2·eta (the bias leans to 1 near no load and fades once |w_sl| >> sig):
    the hybrid flux gain's u_P and the motoring factor of the R_s projection (R2)."""
    sig2 = 0.04 * eta * eta
    return 0.5 * (1.0 + math.tanh(w_e * w_sl / (kappa * eta * eta) + sig2 / (w_sl * w_sl + sig2)))


motoring = _kernels.jit(motoring_py, inline=True)


def asmo_correct_py(st, c, i_re, i_im, gate_open):
    """Correction of sample k (module docstring; design §3.4 (R1)-(R9)); mutates ``st``.

    Returns (w_r_hat, T_e_hat, w_e_hat, dw, u, i_hat_re, i_hat_im, psi_re, psi_im, eta_hat):
    dw = Re{gamma·m_u} and u, the speed-error and flux-angle-error signals the observer
    (R9) integrated (0 while the gate is closed).
    """
    ih_re = st[ASMO_STATE.i_re]
    ih_im = st[ASMO_STATE.i_im]
    p_re = st[ASMO_STATE.psi_re]
    p_im = st[ASMO_STATE.psi_im]
    z_re, z_im = smo_switch(i_re, i_im, ih_re, ih_im, c[ASMO_CONST.K1], c[ASMO_CONST.Phi])  # (8)
    st[ASMO_STATE.z_re] = z_re
    st[ASMO_STATE.z_im] = z_im
    eta = st[ASMO_STATE.eta]
    w_r = st[ASMO_STATE.w_r]
    n_p = c[ASMO_CONST.n_p]
    T_s = c[ASMO_CONST.T_s]
    cc = c[ASMO_CONST.cc]
    den = max(p_re * p_re + p_im * p_im, c[ASMO_CONST.psi_min2])
    cross_pi = p_re * i_im - p_im * i_re  # Im{conj(psi_hat) i_s}
    w_e = w_r + eta * c[ASMO_CONST.L_m] * cross_pi / den
    T_e = c[ASMO_CONST.k_T] * cross_pi
    # (R1) sensor-noise level from the first difference of the SMO innovation:
    #      E|e_k - e_k-1|² = 2 G sigma_ab² inside the boundary layer
    e_re = i_re - ih_re
    e_im = i_im - ih_im
    d_re = e_re - st[ASMO_STATE.e_prev_re]
    d_im = e_im - st[ASMO_STATE.e_prev_im]
    st[ASMO_STATE.e_prev_re] = e_re
    st[ASMO_STATE.e_prev_im] = e_im
    st[ASMO_STATE.s2] += c[ASMO_CONST.s2_a] * (
        (d_re * d_re + d_im * d_im) * c[ASMO_CONST.g_inv] - st[ASMO_STATE.s2]
    )
    # (R10) loss of track: nu = LPF_wd(|e_i|²) against what the noise explains,
    #       nu_n·sigma_ab² (E|e_i|² = 4 sigma_ab²/(2 - kappa) inside the boundary layer) with
    #       its fluctuation, plus the innovation e_lost² = (Phi/K1·c·|psi_hat|·dw_lost)² of a
    #       speed error dw_lost = the rated slip (design §3.7); on above nu_on, off below nu_off
    st[ASMO_STATE.nu] += c[ASMO_CONST.nu_a] * ((e_re * e_re + e_im * e_im) - st[ASMO_STATE.nu])
    # (R2) R_s-blind part of z at low f_e and light load: with g = 1 an R_s error adds
    #      -(dR_s/sigma L_s)·i_s to z, so the part of z along i_s is dropped with weight pi
    wef = st[ASMO_STATE.wef]
    r4 = wef / c[ASMO_CONST.w_proj]
    r4 *= r4
    st[ASMO_STATE.tef] += c[ASMO_CONST.tef_a] * (T_e - st[ASMO_STATE.tef])
    tq = st[ASMO_STATE.tef] / c[ASMO_CONST.tq0]
    pw = 1.0 / ((1.0 + r4 * r4) * (1.0 + tq * tq))
    if c[ASMO_CONST.pw_motoring] == PW_MARGIN:
        # (R2') shipped: pi off in regeneration beyond the false torque of an R_s error,
        #       pi *= (1 + tanh((sgn(w_e,f)·T_e,f + tq0)/(tq0/4)))/2, sgn(w) = w/sqrt(w² + w_q²):
        #       the projection that holds the no-load fold stays on at light load, the one
        #       that biases low-speed regeneration goes; the on-line R_s (R12) carries the
        #       R_s error there (docs/asmo_robustness.md §10)
        sg = wef / math.sqrt(wef * wef + c[ASMO_CONST.w_q] * c[ASMO_CONST.w_q])
        pw *= 0.5 * (
            1.0
            + math.tanh((sg * st[ASMO_STATE.tef] + c[ASMO_CONST.tq0]) / (0.25 * c[ASMO_CONST.tq0]))
        )
    elif c[ASMO_CONST.pw_motoring] == PW_MOTORING:
        # a study: pi only while motoring (by the sign of the air-gap power on the
        # low-passed w_e,f and T_e,f). It removes the low-speed regeneration band but lets
        # the no-load R_s -10 % fold happen (the R_s error makes T_e_hat negative there;
        # docs/asmo_robustness.md §6)
        pw *= motoring(wef, eta * c[ASMO_CONST.L_m_kT] * st[ASMO_STATE.tef] / den, eta, KAPPA_P)
    i2 = max(i_re * i_re + i_im * i_im, c[ASMO_CONST.imin2])
    pr = pw * (z_re * i_re + z_im * i_im) / i2
    zq_re = z_re - pr * i_re
    zq_im = z_im - pr * i_im
    # (R3) q: leaky integral of z in the stationary frame, dq/dt = z_q - w_l·q, the leak
    #      w_l = w_q + k_l·|w_e,f| growing with the stator frequency (the stationary-frame
    #      DC of q decays at ~w_l/2); its steady gain jw/(jw + w_l) is restored to the
    #      one of w_q in (R5) by r = (w_l + jw)/(w_q + jw), w = w_e,f (r = 1 at w = 0)
    w_q = c[ASMO_CONST.w_q]
    w_l = w_q + c[ASMO_CONST.k_l] * abs(wef)
    q_re = st[ASMO_STATE.q_re] + T_s * (zq_re - w_l * st[ASMO_STATE.q_re])
    q_im = st[ASMO_STATE.q_im] + T_s * (zq_im - w_l * st[ASMO_STATE.q_im])
    st[ASMO_STATE.q_re] = q_re
    st[ASMO_STATE.q_im] = q_im
    rd = w_q * w_q + wef * wef
    r_re = (w_l * w_q + wef * wef) / rd
    r_im = wef * (w_q - w_l) / rd
    qr_re = q_re * r_re - q_im * r_im
    qr_im = q_re * r_im + q_im * r_re
    # (R4) bandwidth: the largest that keeps the noise ripple at its target,
    #      w_b = (e_tgt/(K_n·sigma_theta))^(2/3), sigma_theta = sigma_ab/(c·|psi_hat|)
    sig_th = math.sqrt(max(st[ASMO_STATE.s2], 1e-30)) / (cc * math.sqrt(den))
    w_b = (c[ASMO_CONST.e_tgt] / (c[ASMO_CONST.k_n] * sig_th)) ** (2.0 / 3.0)
    w_b = min(max(w_b, c[ASMO_CONST.wb_min]), c[ASMO_CONST.wb_max])
    st[ASMO_STATE.w_b] = w_b
    k1 = w_b
    k2 = w_b * w_b / 3.0
    a = 1.0 - math.exp(-3.0 * T_s * w_b)
    # (R5) m = j·q·conj(psi_hat)/(c·|psi_hat|²): the flux-angle error (true minus estimate;
    #      m = Dw/(s + gamma) in steady state), low-passed at 3 w_b
    m_re = st[ASMO_STATE.m_re] + a * (
        -(qr_im * p_re - qr_re * p_im) / (cc * den) - st[ASMO_STATE.m_re]
    )
    m_im = st[ASMO_STATE.m_im] + a * (
        (qr_re * p_re + qr_im * p_im) / (cc * den) - st[ASMO_STATE.m_im]
    )
    st[ASMO_STATE.m_re] = m_re
    st[ASMO_STATE.m_im] = m_im
    # (R6) DC of m faded near f_e = 0 (a steady z is a bias there, not a speed error):
    #      m_u = m - fade·m_lp, m_lp = LPF_wq(m), fade = 1/(1 + (w_e,f/w_q)²), on w_e_hat
    #      low-passed at lambda0 (the raw one closes a one-sample loop with the DC of m)
    #      While the gate is closed there is no speed law: a DC of m at f_e ~ 0 (a voltage
    #      error across i_s while magnetising, e.g. what is left of the dead time) is bias
    #      only, so m_lp follows it at lambda0 (mlp_a0) and the gate opens on m_u ~ 0
    #      instead of releasing e^(-w_q·t) of it through k1·u (docs/asmo_dead_time.md §3b)
    b = T_s * c[ASMO_CONST.w_q] if gate_open else c[ASMO_CONST.mlp_a0]
    st[ASMO_STATE.mlp_re] += b * (m_re - st[ASMO_STATE.mlp_re])
    st[ASMO_STATE.mlp_im] += b * (m_im - st[ASMO_STATE.mlp_im])
    wef += c[ASMO_CONST.wef_a] * (w_e - wef)
    st[ASMO_STATE.wef] = wef
    r2 = wef / c[ASMO_CONST.w_q]
    fade = 1.0 / (1.0 + r2 * r2)
    mu_re = m_re - fade * st[ASMO_STATE.mlp_re]
    mu_im = m_im - fade * st[ASMO_STATE.mlp_im]
    # the R_r / R_s options' regressors (§3.5): z_f and its products with psi_hat,
    # computed only while an option is on
    options = c[ASMO_CONST.lambda_eta] > 0.0 or c[ASMO_CONST.lambda_Rs] > 0.0
    zf_re = 0.0
    zf_im = 0.0
    if options:
        a_f = c[ASMO_CONST.zf_a]
        zf_re = st[ASMO_STATE.zf_re] + a_f * (z_re - st[ASMO_STATE.zf_re])
        zf_im = st[ASMO_STATE.zf_im] + a_f * (z_im - st[ASMO_STATE.zf_im])
        st[ASMO_STATE.zf_re] = zf_re
        st[ASMO_STATE.zf_im] = zf_im
    dw = 0.0
    u = 0.0
    if gate_open:
        # (R7) Dw = Re{(s + gamma)·m}: gamma = alpha + j·beta = j·w_e,f + g·(eta - j·w_r), the
        #      synchronous flux-error pole, g = 1 + c·K2 (the flux gain of the last sample)
        g_re = 1.0 + cc * st[ASMO_STATE.K2_re]
        g_im = cc * st[ASMO_STATE.K2_im]
        al = g_re * eta + g_im * w_r
        be = wef + g_im * eta - g_re * w_r
        dw = al * mu_re - be * mu_im
        u = mu_re
        if pw > 0.0:
            # (R8) with the projection: the high-frequency part along the current direction
            #      iota, the steady part across it (R_s-free), scaled to Dw
            ia = math.sqrt(max(i_re * i_re + i_im * i_im, c[ASMO_CONST.imin2]))
            pa = math.sqrt(den)
            io_r = (i_re * p_re + i_im * p_im) / (ia * pa)
            io_i = (i_im * p_re - i_re * p_im) / (ia * pa)
            h_re = m_re - st[ASMO_STATE.mlp_re]
            h_im = m_im - st[ASMO_STATE.mlp_im]
            u_p = (io_r * h_re + io_i * h_im) / max(io_r, 0.3)
            g2 = al * al + be * be
            dd = -(io_r * be + io_i * al) / g2  # Im{conj(iota)/gamma}
            d0 = 0.1 / math.sqrt(g2)
            u_dc = (
                (io_r * st[ASMO_STATE.mlp_im] - io_i * st[ASMO_STATE.mlp_re])
                * dd
                / (dd * dd + d0 * d0)
            )
            dw = (1.0 - pw) * dw + pw * (al * u_p + (1.0 - fade) * u_dc)
            u = (1.0 - pw) * u + pw * u_p
        # (R9) speed and load-torque observer, all three poles at -w_b:
        #      w_r_hat = x + k1·u,  dx/dt = n_p·(T_e_hat - tau_L_hat - B·w_m_hat)/J + k1·dw,
        #      tau_L_hat = t_I - (J/n_p)·k2·u,  dt_I/dt = -(J/n_p)·k2·dw
        acc = 0.0
        if c[ASMO_CONST.mech_ff] != 0.0:
            acc = n_p * (T_e - st[ASMO_STATE.tau_L] - c[ASMO_CONST.B] * w_r / n_p) / c[ASMO_CONST.J]
        jn = c[ASMO_CONST.J] / n_p
        st[ASMO_STATE.x] += T_s * (k1 * dw + acc)
        st[ASMO_STATE.t_I] -= T_s * k2 * dw * jn
        st[ASMO_STATE.tau_L] = st[ASMO_STATE.t_I] - k2 * u * jn
        st[ASMO_STATE.d] = k1 * u
        if options:
            wn2 = max(w_e * w_e, c[ASMO_CONST.w_n2])
            dot = zf_re * p_re + zf_im * p_im  # Re{conj(z_f) psi_hat}
            crs = zf_re * p_im - zf_im * p_re  # Im{conj(z_f) psi_hat}
            eps_w = dot * w_e / (den * wn2)
            if (
                c[ASMO_CONST.lambda_eta] > 0.0
                and abs(w_e) >= c[ASMO_CONST.eta_w_min]
                and abs(T_e) >= c[ASMO_CONST.eta_T_min]
                and (c[ASMO_CONST.eta_eps_max] <= 0.0 or abs(eps_w) <= c[ASMO_CONST.eta_eps_max])
            ):
                dl_re = c[ASMO_CONST.L_m] * i_re - p_re
                dl_im = c[ASMO_CONST.L_m] * i_im - p_im
                if c[ASMO_CONST.eta_law] == ETA_IN_PHASE:
                    # in_phase: only the part of (L_m i_s - psi_hat) along psi_hat (the
                    # magnetising transient of the flux ripple) times the cross product; the
                    # quadrature (steady-slip) part is confounded with the speed error
                    reg = (dl_re * p_re + dl_im * p_im) / den * crs
                else:
                    reg = zf_re * dl_im - zf_im * dl_re  # Im{conj(z_f)(L_m i_s - psi_hat)}
                if c[ASMO_CONST.eta_rate_max] > 0.0:  # slew limit of eta_hat (1/s²)
                    d_eta = c[ASMO_CONST.lambda_eta] * reg * w_e / (den * wn2)
                    d_eta = min(max(d_eta, -c[ASMO_CONST.eta_rate_max]), c[ASMO_CONST.eta_rate_max])
                    eta += T_s * d_eta
                else:
                    eta += T_s * c[ASMO_CONST.lambda_eta] * reg * w_e / (den * wn2)  # (16b)
                eta = min(max(eta, c[ASMO_CONST.eta_min]), c[ASMO_CONST.eta_max])
                st[ASMO_STATE.eta] = eta
            # (R12) not while the R_r law runs: both null the cross product Im{conj(z_f)·psi_hat}
            # (eps_R for a real gamma), two integrators on one error (measured: G6's adapted
            # RMS 0.09 -> 0.88 rpm with both on)
            if (
                c[ASMO_CONST.lambda_Rs] > 0.0
                and c[ASMO_CONST.lambda_eta] == 0.0
                and abs(w_e) <= c[ASMO_CONST.Rs_w_max]
            ):
                # R_s estimate (docs/asmo_adaptation.md §4, design §6): a stator-resistance
                # error dR_s adds z_R = -(dR_s/(sigma L_s))·h, h = i_s·(1 + j w_e (g - 1)/
                # lambda0)/g, to z in steady state. In steady state the speed law (R5)-(R7)
                # nulls Re{conj(gamma)·conj(z)·psi_hat}; the R_s law nulls the other part,
                # eps_R = Im{conj(gamma)·conj(z_f)·psi_hat}/(D·|gamma|) (for a real gamma, (13),
                # the cross product eps_x), by a normalised gradient:
                # dR_s_hat/dt = lambda_Rs·eps_R·phi/(phi² + phi_min²),
                # phi = Im{conj(gamma)·conj(-h/(sigma L_s))·psi_hat}/(D·|gamma|)
                qs_re = 1.0 - w_e * g_im / c[ASMO_CONST.lambda0]
                qs_im = w_e * (g_re - 1.0) / c[ASMO_CONST.lambda0]
                qi_re = qs_re * i_re - qs_im * i_im
                qi_im = qs_re * i_im + qs_im * i_re
                gg = g_re * g_re + g_im * g_im
                hh_re = (qi_re * g_re + qi_im * g_im) / gg
                hh_im = (qi_im * g_re - qi_re * g_im) / gg
                ga = math.sqrt(al * al + be * be)
                eps_r = (crs * al - dot * be) / (den * ga)
                dot_h = hh_re * p_re + hh_im * p_im
                crs_h = hh_re * p_im - hh_im * p_re
                phi = -c[ASMO_CONST.b] * (crs_h * al - dot_h * be) / (den * ga)
                # (R12) the rate scaled by (w_b/w_b,max)³ ∝ 1/sigma_ab² (R4), so that the
                # estimate's noise variance (∝ rate·sigma_ab²) stays the noise-free one, and
                # weighted by tq²/(1 + tq²), the complement of the light-load factor of (R2):
                # R_s is observable under load (R_s·i_s; at no load only i_d, along psi_hat)
                w_rs = w_b * w_b * w_b * c[ASMO_CONST.wb_max3_inv] * tq * tq / (1.0 + tq * tq)
                d_rs = (
                    w_rs
                    * c[ASMO_CONST.lambda_Rs]
                    * eps_r
                    * phi
                    / (phi * phi + c[ASMO_CONST.phi_min2])
                )
                a_s = st[ASMO_STATE.a_s] + T_s * c[ASMO_CONST.b] * d_rs  # a_s = R_s_hat/(sigma L_s)
                a_s = min(max(a_s, c[ASMO_CONST.a_s_min]), c[ASMO_CONST.a_s_max])
                st[ASMO_STATE.a_s] = a_s
                if c[ASMO_CONST.eta_per_a_s] > 0.0:
                    # (R13) R_r by the thermal coupling: R_r_hat/R_r0 = R_s_hat/R_s0 (a motor
                    # heating evenly; the observer's own R_s estimate, no plant data)
                    st[ASMO_STATE.eta] = c[ASMO_CONST.eta_per_a_s] * a_s
        w_r = st[ASMO_STATE.x] + k1 * u
        st[ASMO_STATE.w_r] = w_r
        # (R10) while the gate is open; the state is reported, the laws run on unchanged
        e_l2 = c[ASMO_CONST.e_lost2] * den
        if st[ASMO_STATE.lost] == 0.0:
            if st[ASMO_STATE.nu] > c[ASMO_CONST.nu_on] * st[ASMO_STATE.s2] + e_l2:
                st[ASMO_STATE.lost] = 1.0
        elif st[ASMO_STATE.nu] < c[ASMO_CONST.nu_off] * st[ASMO_STATE.s2] + 0.25 * e_l2:
            st[ASMO_STATE.lost] = 0.0
    else:
        st[ASMO_STATE.lost] = 0.0
    # K2 = (g - 1)/c of eq. (13), used by the prediction. While the gate is closed w_r_hat
    # is frozen (possibly far from the truth), and a gain scheduled on it can inflate the
    # flux estimate until the gate opens on a false flux (measured: 20 Wb at 600 rpm with
    # a drive held at 0.3 psi_s_nom); so the flux observer runs with g = 1 (K2 = 0) then.
    if not gate_open:
        st[ASMO_STATE.K2_re] = 0.0
        st[ASMO_STATE.K2_im] = 0.0
    elif c[ASMO_CONST.flux_gain] != UNITY:
        # g = (lambda0 - j w_e)/(eta - j w_r) = (lambda0 - j w_e)(eta + j w_r)/(eta² + w_r²)
        d = eta * eta + w_r * w_r
        g_re = (c[ASMO_CONST.lambda0] * eta + w_e * w_r) / d
        g_im = (c[ASMO_CONST.lambda0] * w_r - w_e * eta) / d
        if c[ASMO_CONST.flux_gain] == HYBRID:
            # hybrid (docs/asmo_gain_choice.md): g = 1 + w_g·(g13 - 1), w_g = 1 - u_P·u_w,
            #   u_P = (1 + tanh(w_e·w_sl/(kappa·eta²) + b·sig²/(w_sl² + sig²)))/2
            #         -> 1 motoring, 0 generating (sign of the air-gap power T_e·w_e, i.e.
            #         of w_e·w_sl; the bias b leans to g = 1 near no load and fades once
            #         |w_sl| >> sig), kappa = 0.01, b = 1, sig = 0.2·eta,
            #   u_w = 1/(1 + (w_e/lambda0)^4)   -> 1 at low stator frequency,
            # so g = 1 only at low-frequency motoring and (13) elsewhere. K2 follows its
            # target through a first-order low-pass at lambda0 (a smooth gain, not
            # correlated sample by sample with the current noise in z).
            u_p = motoring(w_e, eta * c[ASMO_CONST.L_m] * cross_pi / den, eta, KAPPA_P)
            r2 = w_e / c[ASMO_CONST.lambda0]
            r2 *= r2
            w_g = 1.0 - u_p / (1.0 + r2 * r2)
            a_g = min(T_s * c[ASMO_CONST.lambda0], 1.0)
            st[ASMO_STATE.K2_re] += a_g * (w_g * (g_re - 1.0) / cc - st[ASMO_STATE.K2_re])
            st[ASMO_STATE.K2_im] += a_g * (w_g * g_im / cc - st[ASMO_STATE.K2_im])
        else:
            st[ASMO_STATE.K2_re] = (g_re - 1.0) / cc
            st[ASMO_STATE.K2_im] = g_im / cc
    return (w_r, T_e, w_e, dw, u, ih_re, ih_im, p_re, p_im, eta)


def asmo_predict_py(st, c, v_re, v_im):
    """Heun/RK2 step of (9)-(10) over one period with v, z, w_r_hat, eta_hat held
    (u = b·v + z, q = K2·z; v the command less the inverter's dead-time voltage (R11),
    which every observer's input gets: base.inverter_voltage); returns the new |psi_hat|."""
    z_re = st[ASMO_STATE.z_re]
    z_im = st[ASMO_STATE.z_im]
    i_re, i_im, p_re, p_im = im_observer_heun(
        st[ASMO_STATE.i_re],
        st[ASMO_STATE.i_im],
        st[ASMO_STATE.psi_re],
        st[ASMO_STATE.psi_im],
        c[ASMO_CONST.b] * v_re + z_re,
        c[ASMO_CONST.b] * v_im + z_im,
        st[ASMO_STATE.K2_re] * z_re - st[ASMO_STATE.K2_im] * z_im,
        st[ASMO_STATE.K2_re] * z_im + st[ASMO_STATE.K2_im] * z_re,
        st[ASMO_STATE.eta],
        st[ASMO_STATE.w_r],
        st[ASMO_STATE.a_s],
        c[ASMO_CONST.cc],
        c[ASMO_CONST.L_m],
        c[ASMO_CONST.T_s],
    )
    st[ASMO_STATE.i_re] = i_re
    st[ASMO_STATE.i_im] = i_im
    st[ASMO_STATE.psi_re] = p_re
    st[ASMO_STATE.psi_im] = p_im
    return math.sqrt(p_re * p_re + p_im * p_im)  # |psi_hat| for the next sample's gate


asmo_correct = _kernels.jit(asmo_correct_py)
asmo_predict = _kernels.jit(asmo_predict_py)


def asmo_correct_block_py(st, c, g, gc, i_re, i_im, w_m_meas, o):
    """The estimator interface's correct (observers/base.py): the gate on the |psi_hat| of
    the last prediction, :func:`asmo_correct`, the estimate; a gate still closed
    ``fault_samples`` after the start is the fault. Returns 0."""
    psi_abs = g[BASE_STATE.psi_gate]
    gate = gate_update(g, gc, psi_abs)
    w_r, T_e, w_e, dw, u, ih_re, ih_im, p_re, p_im, eta = asmo_correct(st, c, i_re, i_im, gate)
    g[BASE_STATE.k] += 1.0
    R_r = gc[BASE_CONST.L_r] * eta
    estimate_out(
        o, g, gc, w_r / gc[BASE_CONST.n_p], T_e, p_re, p_im, ih_re, ih_im, i_re, i_im, R_r, gate
    )
    if not gate and g[BASE_STATE.k] > gc[BASE_CONST.fault_samples]:
        o[ESTIMATE_OUT.health] = FAULT
        o[ESTIMATE_OUT.health_a] = psi_abs
        o[ESTIMATE_OUT.health_b] = g[BASE_STATE.k] * gc[BASE_CONST.T_s]
    elif st[ASMO_STATE.lost] != 0.0:  # (R10): lost track, re-acquiring (the values fixed per event)
        if st[ASMO_STATE.t_lost] < 0.0:  # a new event: its time, and the count of events
            st[ASMO_STATE.t_lost] = (g[BASE_STATE.k] - 1.0) * gc[BASE_CONST.T_s]
            st[ASMO_STATE.n_lost] += 1.0
            if st[ASMO_STATE.n_lost] == 1.0:
                st[ASMO_STATE.t_lost0] = st[ASMO_STATE.t_lost]
        o[ESTIMATE_OUT.health] = LOST
        o[ESTIMATE_OUT.health_a] = c[ASMO_CONST.lost_rpm]
        o[ESTIMATE_OUT.health_b] = st[ASMO_STATE.t_lost]
    else:
        st[ASMO_STATE.t_lost] = -1.0
    o[ESTIMATE_OUT.d0] = w_e
    o[ESTIMATE_OUT.d1] = dw
    o[ESTIMATE_OUT.d2] = u
    return 0


def asmo_predict_block_py(st, c, g, gc, v_re, v_im):
    """:func:`asmo_predict`; keeps |psi_hat| for the next sample's gate."""
    g[BASE_STATE.psi_gate] = asmo_predict(st, c, v_re, v_im)
    advance_theta(g, gc)


asmo_correct_block = _kernels.jit(asmo_correct_block_py)
asmo_predict_block = _kernels.jit(asmo_predict_block_py)


def noise_rules(params: Params) -> dict[str, float]:
    """The rules of the noise-scaled bandwidth (design §3.7, docs/asmo_ripple.md §4.3).

    sigma_ab = sqrt(2/3)·i_noise (per alpha-beta component, amplitude-invariant Clarke),
    sigma_theta = sigma_ab/(c·psi_r_nom) (flux-angle noise per sample), K_n = sqrt(7/4·T_s)
    (e_rms = K_n·sigma_theta·w_b^1.5 for three poles at -w_b), e_tgt = ripple_rpm·n_p·pi/30,
    w_b from the prior sigma_ab within [lambda0, K1/(4 Phi)], kappa = K1·T_s/Phi and
    G = 1 + (1 + kappa)² + kappa³/(2 - kappa) (E|e_k - e_k-1|² = 2·G·sigma_ab²).
    """
    m, e = params.motor, params.asmo
    T_s = params.drive.T_s
    sig_ab = math.sqrt(2.0 / 3.0) * e.i_noise
    sig_th = sig_ab / (m.c * params.psi_r_nom)
    k_n = math.sqrt(7.0 / 4.0 * T_s)
    e_tgt = e.ripple_rpm * m.n_p * math.pi / 30.0
    kappa = e.K1 * T_s / e.Phi
    G = 1.0 + (1.0 + kappa) ** 2 + kappa**3 / (2.0 - kappa)
    wb_min = e.lambda0_ratio * m.eta
    wb_max = e.K1 / (4.0 * e.Phi)
    w_b = min(max((e_tgt / (k_n * sig_th)) ** (2.0 / 3.0), wb_min), wb_max)
    return {
        "sigma_ab": sig_ab,
        "sigma_theta": sig_th,
        "k_n": k_n,
        "e_tgt": e_tgt,
        "G": G,
        "w_b": w_b,
        "wb_min": wb_min,
        "wb_max": wb_max,
        "k1": w_b,
        "k2": w_b * w_b / 3.0,
    }


def asmo_constants(params: Params) -> np.ndarray:
    """The ASMO's constant vector (the rules of §3.7 from the motor data, T_s and the
    parameters) from a validated parameter set (its cross rules are checked when the
    :class:`Params` is made)."""
    m, e = params.motor, params.asmo
    T_s = params.drive.T_s
    psi_r_nom = params.psi_r_nom
    sLs = m.sigma_L_s
    eta_nom = m.eta
    lambda0 = e.lambda0_ratio * eta_nom
    r = noise_rules(params)
    # (R10): the innovation's averaging rate (its corner the bandwidth cap K1/(4 Phi)), the
    # noise's share E|e_i|²/sigma_ab² = 4/(2 - kappa), the rated slip as the lost speed error
    nu_a = 1.0 - math.exp(-T_s * r["wb_max"])
    nu_n = 4.0 / (2.0 - e.K1 * T_s / e.Phi)
    w_lost = eta_nom * m.L_m / m.k_T * m.T_rated / (psi_r_nom * psi_r_nom)
    return new_vector(
        ASMO_CONST,
        K1=e.K1,
        Phi=e.Phi,
        L_m=m.L_m,
        k_T=m.k_T,
        psi_min2=params.flux_floor2(params.asmo.psi_min),
        n_p=m.n_p,
        J=m.J,
        B=m.B,
        mech_ff=1.0 if e.mech_ff else 0.0,
        T_s=T_s,
        lambda0=lambda0,
        flux_gain=FLUX_GAINS[e.flux_gain],
        cc=m.c,
        b=m.b,
        # (R1)-(R9), docs/asmo_ripple.md §4.3
        w_q=eta_nom / 2.0,  # leak of q at f_e = 0, low-pass m_lp and DC fade corner
        k_l=K_LEAK,  # growth of the leak of q with |w_e,f| (R3)
        pw_motoring=PW_MARGIN,  # the R_s projection's regeneration factor (R2'); studies: 0, 1
        L_m_kT=m.L_m / m.k_T,  # w_sl = eta·(L_m/k_T)·T_e/|psi_hat|²
        wb_min=r["wb_min"],
        wb_max=r["wb_max"],
        e_tgt=r["e_tgt"],
        k_n=r["k_n"],
        g_inv=1.0 / (2.0 * r["G"]),
        s2_a=T_s / e.tau_noise,
        wef_a=min(T_s * lambda0, 1.0),
        tef_a=min(T_s * eta_nom, 1.0),
        w_proj=e.w_n,  # corner of the R_s projection (R2)
        tq0=0.2 * m.T_rated,  # light-load scale of the R_s projection (R2)
        imin2=(0.1 * params.controller.I_max) ** 2,  # floor of |i_s|² in (R2), (R8)
        # the R_r / R_s options (§3.5, §6)
        zf_a=1.0 - math.exp(-T_s / e.tau_z),
        w_n2=e.w_n**2,
        lambda_eta=e.lambda_eta,
        eta_min=e.eta_min * eta_nom,
        eta_max=e.eta_max * eta_nom,
        eta_w_min=e.eta_w_min,
        eta_T_min=e.eta_T_min * m.T_rated,
        eta_law=ETA_IN_PHASE if e.eta_law == "in_phase" else ETA_16B,
        eta_eps_max=e.eta_eps_max,
        eta_rate_max=e.eta_rate_max * eta_nom,
        # on-line R_s (the state a_s), clamped to 0.5-1.5 R_s; phi_min = 0.05·I_max/(sigma
        # L_s psi_r_nom) keeps the normalised gradient finite at no load
        lambda_Rs=e.lambda_Rs,
        Rs_w_max=e.Rs_w_max,
        phi_min2=(0.05 * params.controller.I_max / (sLs * psi_r_nom)) ** 2,
        a_s_min=0.5 * m.R_s / sLs,
        a_s_max=1.5 * m.R_s / sLs,
        # (R10) loss of track (design §3.7)
        nu_a=nu_a,
        nu_n=nu_n,
        nu_on=nu_n * (1.0 + LOST_SIGMAS * math.sqrt(nu_a / (2.0 - nu_a))),
        nu_off=nu_n,
        e_lost2=(e.Phi / e.K1 * m.c * w_lost) ** 2,
        lost_rpm=w_lost / m.n_p * 30.0 / math.pi,
        mlp_a0=min(T_s * lambda0, 1.0),  # (R6) rate of m_lp while the gate is closed
        # the on-line R_s's noise scaling (R12) and R_r's thermal coupling to it (R13)
        wb_max3_inv=1.0 / (r["wb_max"] * r["wb_max"] * r["wb_max"]),
        eta_per_a_s=eta_nom / m.a_s if THERMAL_RR else 0.0,
    )


def asmo_dynamic_fields(p: Params) -> tuple[list[Field], dict[str, str]]:
    """The state fields the linearised map perturbs (analysis/stability/linear.py), and
    why each other one is left out, for the options of ``p``."""
    e, m = p.asmo, p.motor
    psi, imax, wr = p.psi_r_nom, p.controller.I_max, m.n_p * m.w_m_rated
    options = e.lambda_eta > 0.0 or e.lambda_Rs > 0.0
    f = [Field("i", "vec", imax), Field("psi", "vec", psi), Field("q", "vec", 0.01 * m.c * psi)]
    if options:
        f.append(Field("zf", "vec", e.K1))
    f += [Field("m", "pair", 0.01), Field("mlp", "pair", 0.01)]
    if e.flux_gain != "unity":
        f.append(Field("K2", "pair", 1.0 / m.c))
    f += [Field(n, "real", wr) for n in ("x", "w_r", "wef")]
    f += [Field(n, "real", m.T_rated) for n in ("t_I", "tau_L", "tef")]
    if e.lambda_eta > 0.0:
        f.append(Field("eta", "real", m.eta))
    if e.lambda_Rs > 0.0:
        f.append(Field("a_s", "real", m.a_s))
    left = {
        "z_re": "overwritten by the correction before the prediction reads it",
        "z_im": "overwritten by the correction before the prediction reads it",
        "e_prev_re": "noise estimate frozen (the innovation memory feeds only (R1))",
        "e_prev_im": "noise estimate frozen (the innovation memory feeds only (R1))",
        "s2": "noise estimate frozen at the stated sigma (bandwidth (R4))",
        "w_b": "diagnostic: recomputed from s2 and |psi_hat| every correction",
        "d": "diagnostic: k1·u of the last correction (read only by set_state)",
    }
    for n in ("nu", "lost", "t_lost", "n_lost", "t_lost0"):  # (R10): the health flag only
        left[n] = "diagnostic: the loss-of-track test (R10) feeds the health, never the estimate"
    if not options:
        left["zf_re"] = left["zf_im"] = "R_r / R_s options off: z_f not computed"
    if e.flux_gain == "unity":
        left["K2_re"] = left["K2_im"] = "g = 1: K2 stays 0"
    if e.lambda_eta <= 0.0:
        left["eta"] = "R_r adaptation off: a constant"
    if e.lambda_Rs <= 0.0:
        left["a_s"] = "R_s estimate off: a constant"
    return f, left


def asmo_freeze_noise(st: np.ndarray, c: np.ndarray, sigma_i: float) -> None:
    """The stability maps' noise level (spec hook ``freeze_noise``): the noise estimate of
    (R1) frozen (its averaging rate 0; the innovation memory then feeds nothing and is not
    a state) at sigma_ab² = (2/3)·sigma_i², so that (R4) gives the bandwidth of that noise
    level (sigma_i 0: the noise-free cap K1/(4 Phi))."""
    c[ASMO_CONST.s2_a] = 0.0  # the noise estimate frozen ...
    st[ASMO_STATE.s2] = 2.0 / 3.0 * sigma_i**2  # ... at sigma_ab² = (2/3) sigma_i²


def asmo_speed_bandwidth(st: np.ndarray, c: np.ndarray, psi_abs: float) -> float:
    """w_b of (R4) at the noise level in ``st`` and |psi_hat| = ``psi_abs`` (spec hook
    ``speed_bandwidth``: the stability maps' bandwidth at an operating point)."""
    sig_ab = math.sqrt(max(st[ASMO_STATE.s2], 1e-30))
    psi = max(psi_abs, math.sqrt(c[ASMO_CONST.psi_min2]))
    sig_th = sig_ab / (c[ASMO_CONST.cc] * psi)
    w_b = (c[ASMO_CONST.e_tgt] / (c[ASMO_CONST.k_n] * sig_th)) ** (2.0 / 3.0)
    return min(max(w_b, c[ASMO_CONST.wb_min]), c[ASMO_CONST.wb_max])


def asmo_idle_fields(c: np.ndarray, w_e: float, torque: float) -> dict[str, str]:
    """Why the on-line R_s (R12, the field ``a_s``) does not move at a steady point of
    stator frequency ``w_e`` and torque ``torque`` (spec hook ``idle_fields``; {} if it
    does): off (also by a constant set by name), paused under the R_r law, |w_e| above
    Rs_w_max, or no load (its weight tq²/(1 + tq²) is 0)."""
    if c[ASMO_CONST.lambda_Rs] <= 0.0:
        why = "R_s estimate off: a constant"
    elif c[ASMO_CONST.lambda_eta] > 0.0:
        why = "R_s estimate paused while the R_r law runs (R12): a constant"
    elif abs(w_e) > c[ASMO_CONST.Rs_w_max]:
        why = "R_s estimate idle above Rs_w_max (R12): a constant here"
    elif torque == 0.0:
        why = "R_s estimate idle at no load (R12's load weight is 0): a constant here"
    else:
        return {}
    return {"a_s": why}


def _kappa_to_phi(kappa: float, p: Params) -> float:
    return p.asmo.K1 * p.drive.T_s / kappa


def _phi_to_kappa(p: Params) -> float:
    return p.asmo.K1 * p.drive.T_s / p.asmo.Phi


def asmo_tune_rule(p: Params) -> str | None:
    """The bandwidth floor lambda0 = lambda0_ratio*eta_nom must not exceed the cap
    K1/(4 Phi) (R4: the clamp would be empty)."""
    lam0 = p.asmo.lambda0_ratio * p.motor.eta
    cap = p.asmo.K1 / (4.0 * p.asmo.Phi)
    if not lam0 <= cap:
        return (
            f"ASMO bandwidth clamp (R4): floor lambda0 = lambda0_ratio*eta = {lam0:.4g} 1/s "
            f"exceeds the cap K1/(4 Phi) = {cap:.4g} rad/s"
        )
    return None


# ------------------------------------------------------------------- the parameters


@dataclass(frozen=True)
class AsmoParams(Group):
    """The ASMO (§3, defaults §3.7). The speed law (R1)-(R9) of §3.4 takes every gain from
    the motor data and three design values: ripple_rpm, i_noise, tau_noise. (No other
    observer reads these: the textbook SMO's current SMO and every baseline's flux floor
    are their own parameters.)"""

    prefix = "estimator."
    K1: float = pos("current-SMO switching gain K1, A/s (condition 1: >~3e3)")
    Phi: float = pos("boundary layer Phi, A (condition 2: 0 < K1/Phi*T_s < 1)")
    flux_gain: str = par(
        "rotor-flux SMO gain: scheduled = eq. (13), unity = g = 1, "
        "hybrid = g = 1 at low-frequency motoring blended smoothly "
        "into (13) elsewhere (docs/asmo_gain_choice.md)",
        choices=("scheduled", "unity", "hybrid"),
    )
    lambda0_ratio: float = pos(
        "flux-error pole of eq. (13), lambda0 = ratio * eta_nom; also the floor of the "
        "speed observer's bandwidth w_b (R4)"
    )
    w_n: float = pos(
        "corner of the R_s projection (R2), rad/s (electrical); floor of w_e_hat in the "
        "R_r / R_s regressors (16b)"
    )
    tau_z: float = pos("low-pass of z in the R_r / R_s regressors (z_f, 16b), s")
    mech_ff: bool = par("mechanical model n_p(T_e - tau_L - B w_m)/J in the speed observer (R9)")
    psi_min: float = par(
        "flux floor of the speed law, fraction of the nominal rotor flux", lo=0.05, hi=1.0
    )
    ripple_rpm: float = pos(
        "target RMS of the speed estimate's noise ripple, rpm: sets the bandwidth "
        "w_b = (e_tgt/(K_n sigma_theta))^(2/3) from the measured noise (R4)"
    )
    i_noise: float = pos(
        "current-sensor noise, A rms per phase: prior of the noise estimate sigma_ab (R1)"
    )
    tau_noise: float = pos("averaging time of the noise estimate sigma_ab (R1), s (>= drive.T_s)")
    lambda_eta: float = nonneg("rotor-resistance adaptation gain of (16b), 0 = off")
    eta_min: float = par("lower clamp of eta_hat, fraction of nominal", lo=0.05, hi=1.0)
    eta_max: float = par("upper clamp of eta_hat, fraction of nominal", lo=1.0, hi=20.0)
    # identification window of the R_r law (docs/asmo_adaptation.md)
    eta_w_min: float = nonneg(
        "R_r identification window: adapt eta_hat only while "
        "|w_e_hat| >= eta_w_min, rad/s (0 = always)"
    )
    eta_T_min: float = nonneg(
        "R_r identification window: adapt eta_hat only while "
        "|T_e_hat| >= eta_T_min*motor.T_rated (0 = always)"
    )
    eta_law: str = par(
        "R_r law regressor: 16b = Im{conj(z_f)(L_m i_s - psi_hat)}; "
        "in_phase = only the part of (L_m i_s - psi_hat) along psi_hat "
        "(needs the flux ripple)",
        choices=("16b", "in_phase"),
        after_baselines=True,
    )
    eta_eps_max: float = nonneg(
        "R_r identification window: adapt eta_hat only while "
        "|eps_w| <= eta_eps_max, i.e. no speed-estimate transient "
        "(0 = always)",
        after_baselines=True,
    )
    eta_rate_max: float = nonneg(
        "slew limit of eta_hat in the R_r law, fraction of the "
        "nominal eta per second (0 = no limit)",
        after_baselines=True,
    )
    lambda_Rs: float = nonneg(
        "on-line R_s estimate from the part of z_f the speed law does not null "
        "(eps_R, docs/design.md §6), convergence rate 1/s (0 = off; R_s_hat kept within "
        "0.5-1.5 motor.R_s)",
        after_baselines=True,
    )
    Rs_w_max: float = pos(
        "R_s estimate only while |w_e_hat| <= Rs_w_max, rad/s (electrical)", after_baselines=True
    )

    def check(self, params: ParamSet) -> None:
        """Gain condition 2 of the current SMO, and the noise estimate's averaging time."""
        T_s = params.drive.T_s
        condition_2("estimator.", self.K1, self.Phi, T_s)
        if not self.tau_noise >= T_s:
            raise ParameterError(
                f"estimator.tau_noise = {self.tau_noise!r}: must be >= drive.T_s = {T_s!r} "
                "(the noise estimate (R1) averages over tau_noise/T_s samples)"
            )


SPEC = ObserverSpec(
    name="asmo",
    label="ASMO (§3)",
    needs_speed=False,
    compared=True,
    cls="ASMO",
    state_layout=ASMO_STATE,
    const_layout=ASMO_CONST,
    correct_block=asmo_correct_block,
    predict_block=asmo_predict_block,
    dynamic_fields=asmo_dynamic_fields,
    tune=(
        Dim(
            "kappa",
            "estimator.Phi",
            0.1,
            0.9,
            True,
            "K1*T_s/Phi, the current SMO's gain per sample inside the layer (condition 2: < 1)",
            _kappa_to_phi,
            _phi_to_kappa,
        ),
        dim("lambda0_ratio", 1.0, 16.0, "flux-error pole of (13) and bandwidth floor, x eta"),
        dim("ripple_rpm", 0.1, 5.0, "target RMS of the noise ripple (R4), rpm"),
        dim("i_noise", 0.01, 0.25, "prior of the noise estimate (R1), A rms per phase"),
        dim("tau_noise", 0.01, 1.0, "averaging time of the noise estimate (R1), s"),
        dim(
            "w_n",
            2.0 * math.pi * 1.0,
            2.0 * math.pi * 20.0,
            "corner of the R_s projection (R2), rad/s",
        ),
    ),
    tune_rule=asmo_tune_rule,
    freeze_noise=asmo_freeze_noise,
    noise_prior=lambda p: p.asmo.i_noise,  # (R1)'s prior
    estimates_R_r=lambda p: p.asmo.lambda_eta > 0.0,  # the R_r law (16b) on
    speed_bandwidth=asmo_speed_bandwidth,
    idle_fields=asmo_idle_fields,
    params=AsmoParams,
)


class ASMO(ObserverBase, spec=SPEC):
    """The adaptive sliding-mode observer behind the estimator interface (sensorless)."""

    FAULT_AFTER = 1.0  # s: a gate still closed this long after the start is reported as a fault

    def __init__(self, params: Params):
        m = params.motor
        T_s = params.drive.T_s
        super().__init__(params)
        self._c = asmo_constants(params)
        z = 0.0
        self._st = new_vector(
            ASMO_STATE,
            i_re=z,
            i_im=z,
            psi_re=z,
            psi_im=z,
            z_re=z,
            z_im=z,
            e_prev_re=z,
            e_prev_im=z,
            s2=noise_rules(params)["sigma_ab"] ** 2,  # the prior of (R1)
            q_re=z,
            q_im=z,
            m_re=z,
            m_im=z,
            mlp_re=z,
            mlp_im=z,
            wef=z,
            tef=z,
            x=z,
            t_I=z,
            tau_L=z,
            w_b=z,
            d=z,
            eta=m.eta,
            w_r=z,
            K2_re=z,
            K2_im=z,
            a_s=m.a_s,
            zf_re=z,
            zf_im=z,
            nu=z,
            lost=z,
            t_lost=-1.0,
            n_lost=z,
            t_lost0=-1.0,
        )
        self._gc[BASE_CONST.fault_samples] = int(round(self.FAULT_AFTER / T_s))

    # diagnostics of the last correction: w_e_hat, and the speed-error and flux-angle-error
    # signals of (R7)-(R8) that (R9) integrated
    w_e = property(lambda self: float(self._o[ESTIMATE_OUT.d0]))
    dw = property(lambda self: float(self._o[ESTIMATE_OUT.d1]))
    u = property(lambda self: float(self._o[ESTIMATE_OUT.d2]))

    def set_params(self, params: Params) -> None:
        """New gains while running (at a sample boundary: between ``predict`` and the next
        ``correct``): the constant vector is rebuilt from ``params``, the gate takes the new
        levels and hold; every state (currents, flux, speed, the observer's integrators,
        the noise estimate, eta_hat, the gate's open/count, the on-line R_s estimate) is
        kept. ``motor`` and ``drive`` must not change (the states are in their units)."""
        const = asmo_constants(params)
        st = self._st  # the R_s estimate within the new clamps
        st[ASMO_STATE.a_s] = min(
            max(st[ASMO_STATE.a_s], const[ASMO_CONST.a_s_min]), const[ASMO_CONST.a_s_max]
        )
        e = params.estimator
        self.gate.set_levels(
            params.psi_r_nom, e.psi_gate, e.gate_hysteresis, e.gate_hold, params.drive.T_s
        )
        self._c = const

    @property
    def lost_events(self) -> tuple[int, float]:
        """The lost-track events (R10) since the start and the time of the first (s, from
        the first sample; nan if none)."""
        n = int(self._st[ASMO_STATE.n_lost])
        return n, float(self._st[ASMO_STATE.t_lost0]) if n else math.nan

    # state views for tests and analysis
    @property
    def state(self) -> dict[str, float | complex]:
        st = self._st
        return {
            "i_hat": complex(st[ASMO_STATE.i_re], st[ASMO_STATE.i_im]),
            "psi_hat": complex(st[ASMO_STATE.psi_re], st[ASMO_STATE.psi_im]),
            "x": float(st[ASMO_STATE.x]),
            "tau_L": float(st[ASMO_STATE.tau_L]),
            "w_b": float(st[ASMO_STATE.w_b]),
            "sigma_ab": math.sqrt(max(float(st[ASMO_STATE.s2]), 0.0)),
            "m": complex(st[ASMO_STATE.m_re], st[ASMO_STATE.m_im]),
            "eta": float(st[ASMO_STATE.eta]),
            "w_r": float(st[ASMO_STATE.w_r]),
            "K2": complex(st[ASMO_STATE.K2_re], st[ASMO_STATE.K2_im]),
            "R_s": float(st[ASMO_STATE.a_s]) * self.sLs,
        }

    def set_state(
        self,
        *,
        psi_r_ab: complex | None = None,
        i_s_ab: complex | None = None,
        w_m: float | None = None,
    ) -> None:
        """Initialise states (tests: wrong initial flux, initial speed error)."""
        st = self._st
        if psi_r_ab is not None:
            st[ASMO_STATE.psi_re], st[ASMO_STATE.psi_im] = psi_r_ab.real, psi_r_ab.imag
            self._g[BASE_STATE.psi_gate] = abs(psi_r_ab)
        if i_s_ab is not None:
            st[ASMO_STATE.i_re], st[ASMO_STATE.i_im] = i_s_ab.real, i_s_ab.imag
        if w_m is not None:
            w_r = w_m * self.n_p
            st[ASMO_STATE.w_r] = w_r
            st[ASMO_STATE.x] = w_r - st[ASMO_STATE.d]  # (R9): w_r_hat = x + k1·u
            self._w_m = w_m
