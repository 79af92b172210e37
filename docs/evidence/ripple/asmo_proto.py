"""Prototype copies of the ASMO kernels for the ripple study (docs/asmo_ripple.md).

Not the project's ASMO: a copy of ``imdrive_ros/core/observers/asmo.py`` (correct/predict,
R_s and R_r estimation left out: both are off by default) with

* ``law = 0`` -- the speed law shipped before issue 9 (the original design note's §3.4),
  arithmetic as in asmo.py of that release (its replay was bit-identical; its own
  constants, no longer parameters of the product, are ``SHIPPED_LAW``), plus diagnostics: the output
  w_r_hat = K_pw·eps_w + x + x_c is split into its paths (proportional K_pw·eps_w, integral
  part of x from K_iw·eps_w, mechanical part of x, cross channel x_c);
* ``law = 1`` -- the fix of docs/asmo_ripple.md §4, equations (R1)-(R9): the speed law on
  the flux-angle error m measured from the stationary-frame (leaky) integral of z, a
  mechanical observer of speed and load torque with all three poles at the bandwidth w_b
  (gains from w_b alone), w_b set from the sensor noise measured on the SMO innovation,
  the DC of m faded near f_e = 0, and the part of z along i_s removed at low f_e and light
  load (R_s-blind); the K2 block (hybrid flux gain) and the prediction are unchanged. It is
  the reference of the port into asmo.py (``check_port``: bit-identical on every replay).
  The options ``idir``, ``pmax``, ``d0`` are variants tried in phase 2 against the no-load
  excursions of docs/asmo_ripple.md §5.2 (not adopted; the defaults are the fix);

and separate current inputs for the three uses of the measured current in the correction
(switching term z; T_e_hat in the mechanical model; w_e_hat, i.e. the slip in the gain
schedules), so that a linearisation can split where current noise enters.

The estimator object has the interface of ``imdrive_ros.core.observers.base``
(``correct(i_s_ab, w_m_meas)``, ``predict(v_s_ab)``, ``set_state``, ``gate``) and plugs into
``harness.replay`` / ``harness.closed_loop`` / ``harness.use_estimator``.
"""

from __future__ import annotations

import math

import numpy as np

from imdrive_ros.core import _kernels
from imdrive_ros.core._kernels import im_observer_heun, layout, smo_switch
from imdrive_ros.core.observers.base import ObserverBase
from imdrive_ros.core.params import Params

S = layout(
    "ProtoState",
    "i_re i_im p_re p_im z_re z_im zf_re zf_im x xc tau eta wr k2_re k2_im "
    "xi q_re q_im m_re m_im ti d_p d_i d_m d_c we epsw epsx ml_re ml_im e_re e_im s2 wb wef "
    "wg tef if_re if_im",
)
C = layout(
    "ProtoConst",
    "K1 Phi zf_a Lm kT psimin2 wn2 kpw kiw kix wfade tleak np J B mech ktau ktaux Ts "
    "lambda0 sched c binv a_s ktauhi ktaup wtlo wthi "
    "law wq wb adapt s2_a g_inv e_tgt k_n wb_min wb_max wef_a proj imin2 w_r tq0 tef_a "
    "idir if_a pmax d0",
)


def proto_correct_py(st, c, i_re, i_im, gate_open, iT_re, iT_im, iW_re, iW_im):
    """Correction of sample k; mutates ``st``. i = current for the switching term, iT for
    T_e_hat, iW for w_e_hat/w_sl (equal in normal use). Returns w_r_hat."""
    ih_re = st[S.i_re]
    ih_im = st[S.i_im]
    p_re = st[S.p_re]
    p_im = st[S.p_im]
    z_re, z_im = smo_switch(i_re, i_im, ih_re, ih_im, c[C.K1], c[C.Phi])
    st[S.z_re] = z_re
    st[S.z_im] = z_im
    eta = st[S.eta]
    w_r = st[S.wr]
    n_p = c[C.np]
    T_s = c[C.Ts]
    den = max(p_re * p_re + p_im * p_im, c[C.psimin2])
    cross_pw = p_re * iW_im - p_im * iW_re
    cross_pt = p_re * iT_im - p_im * iT_re
    w_e = w_r + eta * c[C.Lm] * cross_pw / den
    T_e = c[C.kT] * cross_pt
    st[S.we] = w_e
    if c[C.law] == 0.0:
        a = c[C.zf_a]
        zf_re = st[S.zf_re] + a * (z_re - st[S.zf_re])
        zf_im = st[S.zf_im] + a * (z_im - st[S.zf_im])
        st[S.zf_re] = zf_re
        st[S.zf_im] = zf_im
        if gate_open:
            wn2 = max(w_e * w_e, c[C.wn2])
            dot = zf_re * p_re + zf_im * p_im
            crs = zf_re * p_im - zf_im * p_re
            eps_w = dot * w_e / (den * wn2)
            eps_x = crs / den
            st[S.epsw] = eps_w
            st[S.epsx] = eps_x
            r = w_e / c[C.wfade]
            kx = c[C.kix] / (1.0 + r * r)
            k_tau = c[C.ktau]
            tau_p = 0.0
            if c[C.ktauhi] > 0.0 or c[C.ktaup] > 0.0:
                u = (abs(w_e) - c[C.wtlo]) / (c[C.wthi] - c[C.wtlo])
                u = 0.0 if u < 0.0 else (1.0 if u > 1.0 else u)
                f_tau = u * u * (3.0 - 2.0 * u)
                if c[C.ktauhi] > k_tau:
                    k_tau += (c[C.ktauhi] - k_tau) * f_tau
                tau_p = -c[C.ktaup] * f_tau * eps_w
            acc = 0.0
            if c[C.mech] != 0.0:
                acc = n_p * (T_e - st[S.tau] - tau_p - c[C.B] * w_r / n_p) / c[C.J]
            st[S.x] += T_s * (c[C.kiw] * eps_w + acc)
            st[S.xi] += T_s * (c[C.kiw] * eps_w)
            st[S.xc] += T_s * (kx * eps_x - st[S.xc] / c[C.tleak])
            fx = kx / c[C.kix] if c[C.kix] > 0.0 else 0.0
            st[S.tau] += T_s * (-k_tau * eps_w - c[C.ktaux] * fx * eps_x)
            w_r = c[C.kpw] * eps_w + st[S.x] + st[S.xc]
            st[S.wr] = w_r
            st[S.d_p] = c[C.kpw] * eps_w
            st[S.d_i] = st[S.xi]
            st[S.d_m] = st[S.x] - st[S.xi]
            st[S.d_c] = st[S.xc]
    else:
        # ---- the fix, docs/asmo_ripple.md §4 (equation numbers R1-R9 there) ----
        # (R1) sensor-noise level from the first difference of the SMO innovation:
        #      E|e_k - e_k-1|² = 2 G sigma_ab² inside the boundary layer
        e_re = i_re - ih_re
        e_im = i_im - ih_im
        d_re = e_re - st[S.e_re]
        d_im = e_im - st[S.e_im]
        st[S.e_re] = e_re
        st[S.e_im] = e_im
        st[S.s2] += c[C.s2_a] * ((d_re * d_re + d_im * d_im) * c[C.g_inv] - st[S.s2])
        # (R2) R_s-blind part of z at low f_e and light load: an R_s error adds
        #      -(dR_s/sigma L_s)·i_s to the equivalent control (g = 1), so the part of z
        #      along i_s is dropped with the weight pi
        wef = st[S.wef]
        pw = 0.0
        zq_re = z_re
        zq_im = z_im
        # the current direction of the projection: the measured current (idir = 0, phase 1)
        # or its component in the psi_hat frame low-passed at lambda0 and turned back
        # (idir = 1): the measured one is correlated with the noise of z in the same
        # sample, so Re{z conj(i)}·i has a mean (a bias along i_s, ~K1/Phi·sigma²/|i_s|)
        j_re = i_re
        j_im = i_im
        if c[C.idir] != 0.0:
            pa = math.sqrt(den)
            ia_re = (i_re * p_re + i_im * p_im) / pa  # i conj(psi_hat)/|psi_hat|
            ia_im = (i_im * p_re - i_re * p_im) / pa
            st[S.if_re] += c[C.if_a] * (ia_re - st[S.if_re])
            st[S.if_im] += c[C.if_a] * (ia_im - st[S.if_im])
            j_re = (st[S.if_re] * p_re - st[S.if_im] * p_im) / pa
            j_im = (st[S.if_re] * p_im + st[S.if_im] * p_re) / pa
        if c[C.proj] != 0.0:
            r4 = (wef / c[C.w_r]) ** 2
            st[S.tef] += c[C.tef_a] * (T_e - st[S.tef])
            tq = st[S.tef] / c[C.tq0]
            pw = c[C.pmax] / ((1.0 + r4 * r4) * (1.0 + tq * tq))
            i2 = max(j_re * j_re + j_im * j_im, c[C.imin2])
            pr = pw * (z_re * j_re + z_im * j_im) / i2
            zq_re = z_re - pr * j_re
            zq_im = z_im - pr * j_im
        # (R3) q: leaky integral of z in the stationary frame, dq/dt = z - w_q q
        q_re = st[S.q_re] + T_s * (zq_re - c[C.wq] * st[S.q_re])
        q_im = st[S.q_im] + T_s * (zq_im - c[C.wq] * st[S.q_im])
        st[S.q_re] = q_re
        st[S.q_im] = q_im
        # (R4) bandwidth: the largest that keeps the noise ripple at its target,
        #      w_b = (e_tgt/(K_n sigma_theta))^(2/3), sigma_theta = sigma_ab/(c|psi_hat|)
        w_b = c[C.wb]
        if c[C.adapt] != 0.0:
            sig_th = math.sqrt(max(st[S.s2], 1e-30)) / (c[C.c] * math.sqrt(den))
            w_b = (c[C.e_tgt] / (c[C.k_n] * sig_th)) ** (2.0 / 3.0)
            w_b = min(max(w_b, c[C.wb_min]), c[C.wb_max])
        st[S.wb] = w_b
        k1 = w_b
        k2 = w_b * w_b / 3.0
        a = 1.0 - math.exp(-3.0 * T_s * w_b)
        # (R5) m = j q conj(psi_hat)/(c |psi_hat|²): the flux-angle error (true minus
        #      estimate; in steady state m = Dw/(s + gamma)), low-passed at 3 w_b
        m_re = st[S.m_re] + a * (-(q_im * p_re - q_re * p_im) / (c[C.c] * den) - st[S.m_re])
        m_im = st[S.m_im] + a * ((q_re * p_re + q_im * p_im) / (c[C.c] * den) - st[S.m_im])
        st[S.m_re] = m_re
        st[S.m_im] = m_im
        # (R6) DC of m faded near f_e = 0 (a steady z is a bias there, not a speed error):
        #      m_u = m - fade·m_lp, m_lp = LPF_wq(m), fade = 1/(1 + (w_e/w_q)²); the
        #      schedules use w_e_hat low-passed at lambda0 (the instantaneous one would close
        #      a one-sample loop with the DC of m: a Nyquist-frequency oscillation, measured)
        b = T_s * c[C.wq]
        st[S.ml_re] += b * (m_re - st[S.ml_re])
        st[S.ml_im] += b * (m_im - st[S.ml_im])
        wef += c[C.wef_a] * (w_e - wef)
        st[S.wef] = wef
        r2 = wef / c[C.wq]
        fade = 1.0 / (1.0 + r2 * r2)
        mu_re = m_re - fade * st[S.ml_re]
        mu_im = m_im - fade * st[S.ml_im]
        if gate_open:
            # (R7) Dw = Re{(s + gamma) m}: gamma = alpha + j beta = j w_e + g (eta - j w_r) is
            #      the synchronous flux-error pole, g = 1 + c K2; reg = Re{gamma m_u}
            g_re = 1.0 + c[C.c] * st[S.k2_re]
            g_im = c[C.c] * st[S.k2_im]
            al = g_re * eta + g_im * w_r
            be = wef + g_im * eta - g_re * w_r
            reg = al * mu_re - be * mu_im
            u = mu_re
            if pw > 0.0:
                # (R8) with the projection: high-frequency part along the current
                #      direction iota, steady part across it (R_s-free, scaled to Dw)
                ia = math.sqrt(max(j_re * j_re + j_im * j_im, c[C.imin2]))
                pa = math.sqrt(den)
                io_r = (j_re * p_re + j_im * p_im) / (ia * pa)
                io_i = (j_im * p_re - j_re * p_im) / (ia * pa)
                h_re = m_re - st[S.ml_re]
                h_im = m_im - st[S.ml_im]
                u_p = (io_r * h_re + io_i * h_im) / max(io_r, 0.3)
                g2 = al * al + be * be
                dd = -(io_r * be + io_i * al) / g2  # Im{conj(iota)/gamma}
                d0 = c[C.d0] / math.sqrt(g2)
                u_dc = (io_r * st[S.ml_im] - io_i * st[S.ml_re]) * dd / (dd * dd + d0 * d0)
                reg = (1.0 - pw) * reg + pw * (al * u_p + (1.0 - fade) * u_dc)
                u = (1.0 - pw) * u + pw * u_p
            # (R9) speed and load-torque observer, triple pole at -w_b:
            #      w_r_hat = x + k1 u,  dx/dt = n_p (T_e_hat - tau_L_hat - B w_m_hat)/J + k1 reg,
            #      tau_L_hat = t_I - (J/n_p) k2 u,  dt_I/dt = -(J/n_p) k2 reg
            acc = 0.0
            if c[C.mech] != 0.0:
                acc = n_p * (T_e - st[S.tau] - c[C.B] * w_r / n_p) / c[C.J]
            jn = c[C.J] / n_p
            st[S.x] += T_s * (k1 * reg + acc)
            st[S.ti] -= T_s * k2 * reg * jn
            st[S.tau] = st[S.ti] - k2 * u * jn
            w_r = st[S.x] + k1 * u
            st[S.wr] = w_r
            st[S.d_p] = k1 * u
            st[S.d_m] = st[S.x]
    if not gate_open:
        st[S.k2_re] = 0.0
        st[S.k2_im] = 0.0
    elif c[C.sched] != 0.0:
        d = eta * eta + w_r * w_r
        g_re = (c[C.lambda0] * eta + w_e * w_r) / d
        g_im = (c[C.lambda0] * w_r - w_e * eta) / d
        if c[C.sched] == 2.0:
            w_sl = eta * c[C.Lm] * cross_pw / den
            sig2 = 0.04 * eta * eta
            u_p = 0.5 * (
                1.0 + math.tanh(w_e * w_sl / (0.01 * eta * eta) + sig2 / (w_sl * w_sl + sig2))
            )
            r2 = w_e / c[C.lambda0]
            r2 *= r2
            w_g = 1.0 - u_p / (1.0 + r2 * r2)
            st[S.wg] = w_g
            a_g = min(c[C.Ts] * c[C.lambda0], 1.0)
            st[S.k2_re] += a_g * (w_g * (g_re - 1.0) / c[C.c] - st[S.k2_re])
            st[S.k2_im] += a_g * (w_g * g_im / c[C.c] - st[S.k2_im])
        else:
            st[S.k2_re] = (g_re - 1.0) / c[C.c]
            st[S.k2_im] = g_im / c[C.c]
    return w_r


def proto_predict_py(st, c, v_re, v_im):
    """Heun/RK2 step of (9)-(10), as asmo_predict_py; returns |psi_hat|."""
    z_re = st[S.z_re]
    z_im = st[S.z_im]
    i_re, i_im, p_re, p_im = im_observer_heun(
        st[S.i_re],
        st[S.i_im],
        st[S.p_re],
        st[S.p_im],
        c[C.binv] * v_re + z_re,
        c[C.binv] * v_im + z_im,
        st[S.k2_re] * z_re - st[S.k2_im] * z_im,
        st[S.k2_re] * z_im + st[S.k2_im] * z_re,
        st[S.eta],
        st[S.wr],
        c[C.a_s],
        c[C.c],
        c[C.Lm],
        c[C.Ts],
    )
    st[S.i_re] = i_re
    st[S.i_im] = i_im
    st[S.p_re] = p_re
    st[S.p_im] = p_im
    return math.sqrt(p_re * p_re + p_im * p_im)


proto_correct = _kernels.jit(proto_correct_py)
proto_predict = _kernels.jit(proto_predict_py)

# defaults of the fix (docs/asmo_ripple.md §4); every other constant is a rule on the
# motor data, T_s and the SMO gains (fix_rules)
FIX_DEFAULTS = {
    "law": 1,
    "adapt": True,  # bandwidth from the measured noise level (False: from i_noise)
    "e_rpm": 0.5,  # target RMS of the noise ripple of w_m_hat, rpm
    "i_noise": 0.05,  # A rms per phase: prior of the noise estimate / the fixed design
    "w_b": None,  # fixed bandwidth, rad/s (overrides the rule and the adaptation)
    "w_q": None,  # leak of the integral of z and DC fade corner, rad/s; None = eta_nom/2
    "tau_s": 0.1,  # s, averaging time of the noise estimate
    "proj": True,  # R_s-blind projection at low f_e and light load (R2, R8)
    "tef_w": 1.0,  # light-load test on T_e_hat low-passed at tef_w·eta_nom
    "idir": 0,  # current direction of R2/R8: 0 measured, 1 psi-frame low-pass at idir_w
    "idir_w": None,  # rad/s, corner of that low-pass; None = lambda0
    "pmax": 1.0,  # largest weight of the R_s projection (exploration; 1 = the fix)
    "d0": 0.1,  # regularisation of D in (R8), times 1/|gamma| (exploration; 0.1 = the fix)
}


# the shipped speed law's own parameters (config/seed_motor.yaml before the port, design
# note §3.4/§3.7): no longer parameters of the product, whose law reads none of them
SHIPPED_LAW = {
    "alpha_w": 130.0,
    "K_ix": 100.0,
    "w_fade": 2.0 * math.pi * 5.0,
    "tau_leak": 0.05,
    "k_tau": 5.0,
    "k_taux": 2.0,
    "k_tau_hi": 80.0,
    "k_taup": 1.0,
    "w_tau_lo": 2.0 * math.pi * 5.0,
    "w_tau_hi": 2.0 * math.pi * 10.0,
}


def proto_constants(params: Params, **opt) -> np.ndarray:
    m, e = params.motor, params.asmo
    o = {**FIX_DEFAULTS, "law": 0, **opt}
    sl = {k: o.get(k, v) for k, v in SHIPPED_LAW.items()}
    T_s = params.drive.T_s
    psi_r_nom = params.psi_r_nom
    sLs = m.sigma_L_s
    cc = m.L_m / (sLs * m.L_r)
    eta_nom = m.eta
    lambda0 = e.lambda0_ratio * eta_nom
    K_pw = sl["alpha_w"] / cc
    k = np.zeros(len(C))
    k[C.K1] = e.K1
    k[C.Phi] = e.Phi
    k[C.zf_a] = 1.0 - math.exp(-T_s / e.tau_z)
    k[C.Lm] = m.L_m
    k[C.kT] = m.k_T
    k[C.psimin2] = (e.psi_min * psi_r_nom) ** 2
    k[C.wn2] = e.w_n**2
    k[C.kpw] = K_pw
    k[C.kiw] = lambda0 * K_pw
    k[C.kix] = sl["K_ix"]
    k[C.wfade] = sl["w_fade"]
    k[C.tleak] = sl["tau_leak"]
    k[C.np] = float(m.n_p)
    k[C.J] = m.J
    k[C.B] = m.B
    k[C.mech] = 1.0 if e.mech_ff else 0.0
    k[C.ktau] = sl["k_tau"]
    k[C.ktaux] = sl["k_taux"]
    k[C.Ts] = T_s
    k[C.lambda0] = lambda0
    k[C.sched] = {"unity": 0.0, "scheduled": 1.0, "hybrid": 2.0}[e.flux_gain]
    k[C.c] = cc
    k[C.binv] = 1.0 / sLs
    k[C.a_s] = m.R_s / sLs
    k[C.ktauhi] = sl["k_tau_hi"]
    k[C.ktaup] = sl["k_taup"]
    k[C.wtlo] = sl["w_tau_lo"]
    k[C.wthi] = sl["w_tau_hi"]
    if e.lambda_eta > 0.0 or e.lambda_Rs > 0.0:
        raise ValueError("asmo_proto: R_r / R_s adaptation not copied (keep them off)")
    k[C.law] = float(o["law"])
    if o["law"]:
        r = fix_rules(params, **o)
        for name in ("wq", "wb", "s2_a", "g_inv", "e_tgt", "k_n", "wb_min", "wb_max"):
            k[getattr(C, name)] = r[name]
        k[C.adapt] = 1.0 if r["adapt"] else 0.0
        k[C.wef_a] = min(T_s * lambda0, 1.0)
        k[C.proj] = 1.0 if o["proj"] else 0.0
        k[C.imin2] = (0.1 * params.controller.I_max) ** 2
        k[C.w_r] = e.w_n
        k[C.tq0] = 0.2 * m.T_rated
        k[C.tef_a] = min(T_s * o["tef_w"] * m.eta, 1.0)
        k[C.idir] = float(o["idir"])
        k[C.pmax] = float(o["pmax"])
        k[C.d0] = float(o["d0"])
        k[C.if_a] = min(T_s * (lambda0 if o["idir_w"] is None else o["idir_w"]), 1.0)
    return k


def fix_rules(params: Params, **opt) -> dict:
    """Every constant of the fix from the motor data, T_s, the SMO gains and the two
    design values e_rpm, i_noise (docs/asmo_ripple.md §4.3):

    sigma_ab = sqrt(2/3)·i_noise        per alpha-beta component (amplitude-invariant Clarke)
    sigma_theta = sigma_ab/(c·psi_r_nom) flux-angle noise per sample
    K_n = sqrt(7/4·T_s)                  e_rms = K_n·sigma_theta·w_b^1.5 (triple pole)
    w_b = (e_tgt/(K_n sigma_theta))^(2/3), e_tgt = e_rpm·n_p·pi/30, in [lambda0, K1/(4 Phi)]
    k1 = w_b, k2 = w_b²/3, m low-passed at 3 w_b (all three poles at -w_b)
    kappa = K1 T_s/Phi, G = 1 + (1 + kappa)² + kappa³/(2 - kappa), g_inv = 1/(2 G)
    w_q = eta_nom/2; schedules on w_e_hat low-passed at lambda0;
    R_s projection below w_n (4th order) and below 0.2 T_rated; i_s floor 0.1 I_max.
    """
    o = {**FIX_DEFAULTS, **opt}
    m, e = params.motor, params.asmo
    T_s = params.drive.T_s
    cc = m.L_m / (m.sigma_L_s * m.L_r)
    sig_ab = math.sqrt(2.0 / 3.0) * o["i_noise"]
    sig_th = sig_ab / (cc * params.psi_r_nom)
    k_n = math.sqrt(7.0 / 4.0 * T_s)
    e_tgt = o["e_rpm"] * m.n_p * math.pi / 30.0
    kappa = e.K1 * T_s / e.Phi
    G = 1.0 + (1.0 + kappa) ** 2 + kappa**3 / (2.0 - kappa)
    wb_min = e.lambda0_ratio * m.eta
    wb_max = e.K1 / (4.0 * e.Phi)
    w_b = o["w_b"]
    adapt = bool(o["adapt"]) and w_b is None
    if w_b is None:
        w_b = min(max((e_tgt / (k_n * sig_th)) ** (2.0 / 3.0), wb_min), wb_max)
    return {
        "sigma_ab": sig_ab,
        "sigma_theta": sig_th,
        "k_n": k_n,
        "e_tgt": e_tgt,
        "wb": w_b,
        "wb_min": wb_min,
        "wb_max": wb_max,
        "adapt": adapt,
        "g_inv": 1.0 / (2.0 * G),
        "s2_a": T_s / o["tau_s"],
        "wq": m.eta / 2.0 if o["w_q"] is None else o["w_q"],
        "k1": w_b,
        "k2": w_b * w_b / 3.0,
    }


class ProtoASMO(ObserverBase, name="asmo"):
    """The prototype behind the estimator interface (see the module docstring)."""

    def __init__(self, params: Params, **opt):
        super().__init__(params)
        self._c = proto_constants(params, **opt)
        self._st = np.zeros(len(S))
        self._st[S.eta] = params.motor.eta
        if self._c[C.law]:
            self._st[S.s2] = fix_rules(params, **opt)["sigma_ab"] ** 2  # prior
        self._psi_abs = 0.0
        self._rr = params.motor.R_r
        # injection into single uses of the current (linearisation checks): complex or 0
        self.add_T = 0j
        self.add_W = 0j
        self.add_Z = 0j

    def correct(self, i_s_ab: complex, w_m_meas: float = math.nan):
        self._check_current(i_s_ab)
        gate = self.gate.update(self._psi_abs)
        iz = i_s_ab + self.add_Z
        iT = i_s_ab + self.add_T
        iW = i_s_ab + self.add_W
        st = self._st
        p_re, p_im, ih_re, ih_im = st[S.p_re], st[S.p_im], st[S.i_re], st[S.i_im]
        w_r = proto_correct(st, self._c, iz.real, iz.imag, gate, iT.real, iT.imag, iW.real, iW.imag)
        T_e = self.k_T * (p_re * i_s_ab.imag - p_im * i_s_ab.real)
        return self._estimate(
            w_r / self.n_p,
            T_e,
            complex(p_re, p_im),
            complex(ih_re, ih_im),
            i_s_ab,
            self._rr,
            gate,
            self.gate.reason,
        )

    def predict(self, v_s_ab: complex) -> None:
        self._check_voltage(v_s_ab)
        self._psi_abs = proto_predict(self._st, self._c, v_s_ab.real, v_s_ab.imag)
        self._advance_theta()

    def set_state(self, *, psi_r_ab=None, i_s_ab=None, w_m=None) -> None:
        st = self._st
        if psi_r_ab is not None:
            st[S.p_re], st[S.p_im] = psi_r_ab.real, psi_r_ab.imag
            self._psi_abs = abs(psi_r_ab)
        if i_s_ab is not None:
            st[S.i_re], st[S.i_im] = i_s_ab.real, i_s_ab.imag
        if w_m is not None:
            w_r = w_m * self.n_p
            st[S.wr] = w_r
            if self._c[C.law] == 0.0:
                st[S.x] = w_r - st[S.xc]
            else:
                st[S.x] = w_r - st[S.d_p]
            self._w_m = w_m

    DIAG = ("d_p", "d_i", "d_m", "d_c", "we", "epsw", "epsx", "m_re", "m_im", "tau", "wb", "s2")

    def diag(self) -> tuple:
        st = self._st
        return tuple(st[getattr(S, n)] for n in self.DIAG)


def factory(**opt):
    """make(params) -> ProtoASMO(params, **opt) for harness.replay / closed_loop."""

    def make(p):
        return ProtoASMO(p, **opt)

    make.__name__ = "proto" + "".join(f"_{k}{v}" for k, v in opt.items())
    return make


def check_port(rec) -> float:
    """Replay ``rec`` with the product's ASMO (the port) and with law 1 of the prototype:
    max |difference| of w_m_hat (0.0 = bit-identical). Before the port, the same check of
    law 0 against the shipped ASMO gave 0.0 (phase 1)."""
    import harness as H

    a = H.replay(H.shipped("asmo")(rec.params), rec)["w_m_hat"]
    b = H.replay(ProtoASMO(rec.params, law=1), rec)["w_m_hat"]
    return float(np.max(np.abs(a - b)))
