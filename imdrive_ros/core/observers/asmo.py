"""Adaptive sliding-mode observer (ASMO), docs/design.md §3.

Current SMO with boundary-layer switching (8)-(9), rotor-flux SMO with its own gain K2
(10), the projection speed law with cross channel and mechanical feed-forward (§3.4),
rotor-resistance adaptation (16b) and the adaptation gate (§3.6). Per sample, in the
order of §3.6:

correct (sample k, measured i_k; ``_kernels``-style function :func:`asmo_correct_py`):
    e_i = i_k - i_hat_k,  s = sat(e_i/Phi) per component,  z = K1·s                  (8)
    z_f: first-order low-pass of z (tau_z), adaptation path only
    w_e_hat = w_r_hat(k-1) + eta_hat·L_m·Im{conj(psi_hat)·i_s}/max(|psi_hat|², psi_min²)
    eps_w = Re{conj(z_f)·psi_hat}·w_e_hat/(max(|psi_hat|², psi_min²)·max(w_e_hat², w_n²))
    eps_x = Im{conj(z_f)·psi_hat}/max(|psi_hat|², psi_min²)
    k_x = K_ix/(1 + (w_e_hat/w_fade)²)
    dx/dt = K_iw·eps_w + n_p·(T_e_hat - tau_L_hat - B·w_m_hat)/J
    dx_c/dt = k_x·eps_x - x_c/tau_leak
    dtau_L_hat/dt = -k_tau·eps_w - k_taux·(k_x/K_ix)·eps_x
    deta_hat/dt = lambda_eta·Im{conj(z_f)·(L_m·i_s - psi_hat)}·w_e_hat/(max(|psi|², psi_min²)
                  ·max(w_e_hat², w_n²)), clamped to [eta_min, eta_max]·eta_nom        (16b)
    w_r_hat = K_pw·eps_w + x + x_c      (all of this only while the gate is open)
    g = (lambda0 - j·w_e_hat)/(eta_hat - j·w_r_hat)  (13), or g = 1
predict (Heun/RK2 over [t_k, t_{k+1}) with the voltage stamped t_k, z held):
    di_hat/dt  = -(R_s/sigma L_s)·i_hat + c·[eta_hat·(psi_hat - L_m·i_hat) - j·w_r_hat·psi_hat]
                 + b·v_s + z                                                           (9)
    dpsi_hat/dt = eta_hat·(L_m·i_hat - psi_hat) + j·w_r_hat·psi_hat + (g - 1)·z/c      (10)
    (K2·s = (g - 1)·K1·s/c = (g - 1)·z/c; the observer current i_hat stands for i_s inside
    the period, so the flux sees the current's variation within it, not a held sample.)

Options measured against the original design (docs/design.md §6; the evidence is in
docs/asmo_gain_choice.md and docs/asmo_adaptation.md; defaults in config/seed_motor.yaml):

* ``flux_gain``: ``scheduled`` = (13); ``unity`` = g = 1; ``hybrid`` (default) =
  g = 1 + w_g·(g13 - 1), w_g = 1 - u_P·u_w, with u_P a smooth sign of the air-gap power
  (w_e·w_sl: 1 motoring, 0 generating) and u_w = 1/(1 + (w_e/lambda0)^4): g = 1 at
  low-frequency motoring (accurate, noise-robust), (13) elsewhere (stable in
  regeneration); K2 is low-passed at lambda0. While the gate is closed K2 = 0.
* load-torque schedule: k_tau,eff = k_tau + (k_tau_hi - k_tau)·f(|w_e_hat|) and a
  proportional part tau_p = -k_taup·f·eps_w, f a smoothstep from w_tau_lo to w_tau_hi:
  a fast load estimate where the speed is observable, the slow one near f_e = 0.
* ``eta_law``: ``16b`` as written (did not converge in closed loop: keep lambda_eta = 0),
  or ``in_phase`` (only the part of L_m·i_s - psi_hat along psi_hat, excited by the flux
  ripple), with a slew limit ``eta_rate_max`` and the window |w_e_hat| >= eta_w_min.
* ``lambda_Rs``: an on-line R_s estimate at low speed (off; it did not fix G7).

Both functions run on real arithmetic so that the numba-compiled kernel and the Python
source give the same bits.
"""

from __future__ import annotations

import math

import numpy as np

from .. import _kernels
from .._kernels import im_observer_heun, layout, new_vector, smo_switch
from ..params import Params
from .base import EO, FAULT, OB, OBC, ObserverBase, advance_theta, estimate_out, gate_update

# State: observer current and flux, z and its low-pass z_f, the speed-law integrators
# x, x_c, the load-torque estimate tau_L, eta_hat, w_r_hat, the flux gain K2 and a_s, the
# on-line R_s estimate as R_s_hat/(sigma L_s) (the form the prediction uses).
AS = layout(
    "AsmoState", "i_re i_im psi_re psi_im z_re z_im zf_re zf_im x x_c tau_L eta w_r K2_re K2_im a_s"
)
# Constants (asmo_constants): gains of §3.7 and their derived forms, motor data, T_s.
AC = layout(
    "AsmoConst",
    "K1 Phi zf_a L_m k_T psi_min2 w_n2 K_pw K_iw K_ix w_fade tau_leak n_p J B mech_ff k_tau "
    "k_taux lambda_eta eta_min eta_max T_s lambda0 flux_gain cc b k_tau_hi k_taup w_tau_lo "
    "w_tau_hi eta_w_min eta_T_min eta_law eta_eps_max eta_rate_max lambda_Rs Rs_w_max "
    "phi_min2 a_s_min a_s_max",
)
# codes of the flux_gain and eta_law options in the constant vector
UNITY, SCHEDULED, HYBRID = 0.0, 1.0, 2.0
FLUX_GAINS = {"unity": UNITY, "scheduled": SCHEDULED, "hybrid": HYBRID}
ETA_16B, ETA_IN_PHASE = 0.0, 1.0


def asmo_correct_py(st, c, i_re, i_im, gate_open):
    """Correction of sample k (see module docstring); mutates ``st``.

    Returns (w_r_hat, T_e_hat, w_e_hat, eps_w, eps_x, i_hat_re, i_hat_im, psi_re, psi_im, eta_hat).
    """
    ih_re = st[AS.i_re]
    ih_im = st[AS.i_im]
    p_re = st[AS.psi_re]
    p_im = st[AS.psi_im]
    z_re, z_im = smo_switch(i_re, i_im, ih_re, ih_im, c[AC.K1], c[AC.Phi])
    st[AS.z_re] = z_re
    st[AS.z_im] = z_im
    a = c[AC.zf_a]
    zf_re = st[AS.zf_re] + a * (z_re - st[AS.zf_re])
    zf_im = st[AS.zf_im] + a * (z_im - st[AS.zf_im])
    st[AS.zf_re] = zf_re
    st[AS.zf_im] = zf_im
    eta = st[AS.eta]
    w_r = st[AS.w_r]
    n_p = c[AC.n_p]
    den = max(p_re * p_re + p_im * p_im, c[AC.psi_min2])
    cross_pi = p_re * i_im - p_im * i_re  # Im{conj(psi_hat) i_s}
    w_e = w_r + eta * c[AC.L_m] * cross_pi / den
    T_e = c[AC.k_T] * cross_pi
    eps_w = 0.0
    eps_x = 0.0
    if gate_open:
        T_s = c[AC.T_s]
        wn2 = max(w_e * w_e, c[AC.w_n2])
        dot = zf_re * p_re + zf_im * p_im  # Re{conj(z_f) psi_hat}
        crs = zf_re * p_im - zf_im * p_re  # Im{conj(z_f) psi_hat}
        eps_w = dot * w_e / (den * wn2)
        eps_x = crs / den
        r = w_e / c[AC.w_fade]
        kx = c[AC.K_ix] / (1.0 + r * r)
        # load-torque schedule f(|w_e|): smoothstep from 0 at w_tau_lo to 1 at w_tau_hi
        k_tau = c[AC.k_tau]
        tau_p = 0.0
        if c[AC.k_tau_hi] > 0.0 or c[AC.k_taup] > 0.0:
            u = (abs(w_e) - c[AC.w_tau_lo]) / (c[AC.w_tau_hi] - c[AC.w_tau_lo])
            u = 0.0 if u < 0.0 else (1.0 if u > 1.0 else u)
            f_tau = u * u * (3.0 - 2.0 * u)
            if c[AC.k_tau_hi] > k_tau:
                k_tau += (c[AC.k_tau_hi] - k_tau) * f_tau
            tau_p = -c[AC.k_taup] * f_tau * eps_w  # proportional part of tau_L_hat
        acc = 0.0
        if c[AC.mech_ff] != 0.0:
            acc = n_p * (T_e - st[AS.tau_L] - tau_p - c[AC.B] * w_r / n_p) / c[AC.J]
        st[AS.x] += T_s * (c[AC.K_iw] * eps_w + acc)
        st[AS.x_c] += T_s * (kx * eps_x - st[AS.x_c] / c[AC.tau_leak])
        fx = kx / c[AC.K_ix] if c[AC.K_ix] > 0.0 else 0.0
        st[AS.tau_L] += T_s * (-k_tau * eps_w - c[AC.k_taux] * fx * eps_x)
        if (
            c[AC.lambda_eta] > 0.0
            and abs(w_e) >= c[AC.eta_w_min]
            and abs(T_e) >= c[AC.eta_T_min]
            and (c[AC.eta_eps_max] <= 0.0 or abs(eps_w) <= c[AC.eta_eps_max])
        ):
            d_re = c[AC.L_m] * i_re - p_re
            d_im = c[AC.L_m] * i_im - p_im
            if c[AC.eta_law] == ETA_IN_PHASE:
                # in_phase: only the part of (L_m i_s - psi_hat) along psi_hat (the
                # magnetising transient of the flux ripple) times the cross product; the
                # quadrature (steady-slip) part is confounded with the speed error
                reg = (d_re * p_re + d_im * p_im) / den * crs
            else:
                reg = zf_re * d_im - zf_im * d_re  # Im{conj(z_f)(L_m i_s - psi_hat)}
            if c[AC.eta_rate_max] > 0.0:  # slew limit of eta_hat (1/s²)
                d_eta = c[AC.lambda_eta] * reg * w_e / (den * wn2)
                d_eta = min(max(d_eta, -c[AC.eta_rate_max]), c[AC.eta_rate_max])
                eta += T_s * d_eta
            else:
                eta += T_s * c[AC.lambda_eta] * reg * w_e / (den * wn2)
            eta = min(max(eta, c[AC.eta_min]), c[AC.eta_max])
            st[AS.eta] = eta
        if c[AC.lambda_Rs] > 0.0 and abs(w_e) <= c[AC.Rs_w_max]:
            # R_s estimate (docs/asmo_adaptation.md): a stator-resistance error dR_s adds
            # z_R = -(dR_s/(sigma L_s))·h, h = i_s·(1 + j w_e (g - 1)/lambda0)/g, to z in
            # steady state; the speed law nulls its part along psi_hat, the part across
            # psi_hat stays in eps_x. Normalised gradient on eps_x:
            # dR_s_hat/dt = lambda_Rs·eps_x·phi/(phi² + phi_min²),
            # phi = Im{conj(-h/(sigma L_s)) psi_hat}/|psi_hat|²
            g_re = 1.0 + c[AC.cc] * st[AS.K2_re]
            g_im = c[AC.cc] * st[AS.K2_im]
            q_re = 1.0 - w_e * g_im / c[AC.lambda0]
            q_im = w_e * (g_re - 1.0) / c[AC.lambda0]
            qi_re = q_re * i_re - q_im * i_im
            qi_im = q_re * i_im + q_im * i_re
            g2 = g_re * g_re + g_im * g_im
            h_re = (qi_re * g_re + qi_im * g_im) / g2
            h_im = (qi_im * g_re - qi_re * g_im) / g2
            phi = -c[AC.b] * (h_re * p_im - h_im * p_re) / den
            d_rs = c[AC.lambda_Rs] * eps_x * phi / (phi * phi + c[AC.phi_min2])
            a_s = st[AS.a_s] + T_s * c[AC.b] * d_rs  # a_s = R_s_hat/(sigma L_s)
            st[AS.a_s] = min(max(a_s, c[AC.a_s_min]), c[AC.a_s_max])
        w_r = c[AC.K_pw] * eps_w + st[AS.x] + st[AS.x_c]
        st[AS.w_r] = w_r
    # K2 = (g - 1)/c of eq. (13), used by the prediction. While the gate is closed w_r_hat
    # is frozen (possibly far from the truth), and a gain scheduled on it can inflate the
    # flux estimate until the gate opens on a false flux (measured: 20 Wb at 600 rpm with
    # a drive held at 0.3 psi_s_nom); so the flux observer runs with g = 1 (K2 = 0) then.
    if not gate_open:
        st[AS.K2_re] = 0.0
        st[AS.K2_im] = 0.0
    elif c[AC.flux_gain] != UNITY:
        # g = (lambda0 - j w_e)/(eta - j w_r) = (lambda0 - j w_e)(eta + j w_r)/(eta² + w_r²)
        d = eta * eta + w_r * w_r
        g_re = (c[AC.lambda0] * eta + w_e * w_r) / d
        g_im = (c[AC.lambda0] * w_r - w_e * eta) / d
        if c[AC.flux_gain] == HYBRID:
            # hybrid (docs/asmo_gain_choice.md): g = 1 + w_g·(g13 - 1), w_g = 1 - u_P·u_w,
            #   u_P = (1 + tanh(w_e·w_sl/(kappa·eta²) + b·sig²/(w_sl² + sig²)))/2
            #         -> 1 motoring, 0 generating (sign of the air-gap power T_e·w_e, i.e.
            #         of w_e·w_sl; the bias b leans to g = 1 near no load and fades once
            #         |w_sl| >> sig), kappa = 0.01, b = 1, sig = 0.2·eta,
            #   u_w = 1/(1 + (w_e/lambda0)^4)   -> 1 at low stator frequency,
            # so g = 1 only at low-frequency motoring and (13) elsewhere. K2 follows its
            # target through a first-order low-pass at lambda0 (a smooth gain, not
            # correlated sample by sample with the current noise in z).
            w_sl = eta * c[AC.L_m] * cross_pi / den
            sig2 = 0.04 * eta * eta
            u_p = 0.5 * (
                1.0 + math.tanh(w_e * w_sl / (0.01 * eta * eta) + sig2 / (w_sl * w_sl + sig2))
            )
            r2 = w_e / c[AC.lambda0]
            r2 *= r2
            w_g = 1.0 - u_p / (1.0 + r2 * r2)
            a_g = min(c[AC.T_s] * c[AC.lambda0], 1.0)
            st[AS.K2_re] += a_g * (w_g * (g_re - 1.0) / c[AC.cc] - st[AS.K2_re])
            st[AS.K2_im] += a_g * (w_g * g_im / c[AC.cc] - st[AS.K2_im])
        else:
            st[AS.K2_re] = (g_re - 1.0) / c[AC.cc]
            st[AS.K2_im] = g_im / c[AC.cc]
    return (w_r, T_e, w_e, eps_w, eps_x, ih_re, ih_im, p_re, p_im, eta)


def asmo_predict_py(st, c, v_re, v_im):
    """Heun/RK2 step of (9)-(10) over one period with v, z, w_r_hat, eta_hat held
    (u = b·v + z, q = K2·z); returns the new |psi_hat|."""
    z_re = st[AS.z_re]
    z_im = st[AS.z_im]
    i_re, i_im, p_re, p_im = im_observer_heun(
        st[AS.i_re],
        st[AS.i_im],
        st[AS.psi_re],
        st[AS.psi_im],
        c[AC.b] * v_re + z_re,
        c[AC.b] * v_im + z_im,
        st[AS.K2_re] * z_re - st[AS.K2_im] * z_im,
        st[AS.K2_re] * z_im + st[AS.K2_im] * z_re,
        st[AS.eta],
        st[AS.w_r],
        st[AS.a_s],
        c[AC.cc],
        c[AC.L_m],
        c[AC.T_s],
    )
    st[AS.i_re] = i_re
    st[AS.i_im] = i_im
    st[AS.psi_re] = p_re
    st[AS.psi_im] = p_im
    return math.sqrt(p_re * p_re + p_im * p_im)  # |psi_hat| for the next sample's gate


asmo_correct = _kernels.jit(asmo_correct_py)
asmo_predict = _kernels.jit(asmo_predict_py)


def asmo_correct_block_py(st, c, g, gc, i_re, i_im, w_m_meas, o):
    """The estimator interface's correct (observers/base.py): the gate on the |psi_hat| of
    the last prediction, :func:`asmo_correct`, the estimate; a gate still closed
    ``fault_samples`` after the start is the fault. Returns 0."""
    psi_abs = g[OB.psi_gate]
    gate = gate_update(g, gc, psi_abs)
    w_r, T_e, w_e, eps_w, eps_x, ih_re, ih_im, p_re, p_im, eta = asmo_correct(
        st, c, i_re, i_im, gate
    )
    g[OB.k] += 1.0
    R_r = gc[OBC.L_r] * eta
    estimate_out(o, g, gc, w_r / gc[OBC.n_p], T_e, p_re, p_im, ih_re, ih_im, i_re, i_im, R_r, gate)
    if not gate and g[OB.k] > gc[OBC.fault_samples]:
        o[EO.health] = FAULT
        o[EO.health_a] = psi_abs
        o[EO.health_b] = g[OB.k] * gc[OBC.T_s]
    o[EO.d0] = w_e
    o[EO.d1] = eps_w
    o[EO.d2] = eps_x
    return 0


def asmo_predict_block_py(st, c, g, gc, v_re, v_im):
    """:func:`asmo_predict`; keeps |psi_hat| for the next sample's gate."""
    g[OB.psi_gate] = asmo_predict(st, c, v_re, v_im)
    advance_theta(g, gc)


asmo_correct_block = _kernels.jit(asmo_correct_block_py)
asmo_predict_block = _kernels.jit(asmo_predict_block_py)


def asmo_constants(params: Params) -> np.ndarray:
    """The ASMO's constant vector (gains of §3.7, motor data, T_s) from a validated
    parameter set (its cross rules are checked when the :class:`Params` is made)."""
    m, e = params.motor, params.asmo
    T_s = params.drive.T_s
    psi_r_nom = params.psi_r_nom
    sLs = m.sigma_L_s
    cc = m.c
    eta_nom = m.eta
    lambda0 = e.lambda0_ratio * eta_nom
    K_pw = e.alpha_w / cc
    return new_vector(
        AC,
        K1=e.K1,
        Phi=e.Phi,
        zf_a=1.0 - math.exp(-T_s / e.tau_z),
        L_m=m.L_m,
        k_T=m.k_T,
        psi_min2=params.psi_min2,
        w_n2=e.w_n**2,
        K_pw=K_pw,
        K_iw=lambda0 * K_pw,
        K_ix=e.K_ix,
        w_fade=e.w_fade,
        tau_leak=e.tau_leak,
        n_p=m.n_p,
        J=m.J,
        B=m.B,
        mech_ff=1.0 if e.mech_ff else 0.0,
        k_tau=e.k_tau,
        k_taux=e.k_taux,
        lambda_eta=e.lambda_eta,
        eta_min=e.eta_min * eta_nom,
        eta_max=e.eta_max * eta_nom,
        T_s=T_s,
        lambda0=lambda0,
        flux_gain=FLUX_GAINS[e.flux_gain],
        cc=cc,
        b=m.b,
        k_tau_hi=e.k_tau_hi,
        k_taup=e.k_taup,
        w_tau_lo=e.w_tau_lo,
        w_tau_hi=e.w_tau_hi,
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
    )


class ASMO(ObserverBase, name="asmo"):
    """The adaptive sliding-mode observer behind the estimator interface (sensorless)."""

    FAULT_AFTER = 1.0  # s: a gate still closed this long after the start is reported as a fault

    def __init__(self, params: Params):
        m = params.motor
        T_s = params.drive.T_s
        super().__init__(params)
        self._c = asmo_constants(params)
        z = 0.0
        self._st = new_vector(
            AS,
            i_re=z,
            i_im=z,
            psi_re=z,
            psi_im=z,
            z_re=z,
            z_im=z,
            zf_re=z,
            zf_im=z,
            x=z,
            x_c=z,
            tau_L=z,
            eta=m.eta,
            w_r=z,
            K2_re=z,
            K2_im=z,
            a_s=m.a_s,
        )
        self._gc[OBC.fault_samples] = int(round(self.FAULT_AFTER / T_s))
        self._correct_block, self._predict_block = asmo_correct_block, asmo_predict_block

    # diagnostics of the last correction
    w_e = property(lambda self: float(self._o[EO.d0]))
    eps_w = property(lambda self: float(self._o[EO.d1]))
    eps_x = property(lambda self: float(self._o[EO.d2]))

    def set_params(self, params: Params) -> None:
        """New gains while running (at a sample boundary: between ``predict`` and the next
        ``correct``): the constant vector is rebuilt from ``params``, the gate takes the new
        levels and hold; every state (currents, flux, speed, integrators, eta_hat, the gate's
        open/count, the on-line R_s estimate) is kept. ``motor`` and ``drive`` must not
        change (the states are in their units)."""
        const = asmo_constants(params)
        st = self._st  # the R_s estimate within the new clamps
        st[AS.a_s] = min(max(st[AS.a_s], const[AC.a_s_min]), const[AC.a_s_max])
        e = params.estimator
        self.gate.set_levels(
            params.psi_r_nom, e.psi_gate, e.gate_hysteresis, e.gate_hold, params.drive.T_s
        )
        self._c = const

    # state views for tests and analysis
    @property
    def state(self) -> dict[str, float | complex]:
        st = self._st
        return {
            "i_hat": complex(st[AS.i_re], st[AS.i_im]),
            "psi_hat": complex(st[AS.psi_re], st[AS.psi_im]),
            "x": float(st[AS.x]),
            "x_c": float(st[AS.x_c]),
            "tau_L": float(st[AS.tau_L]),
            "eta": float(st[AS.eta]),
            "w_r": float(st[AS.w_r]),
            "K2": complex(st[AS.K2_re], st[AS.K2_im]),
            "R_s": float(st[AS.a_s]) * self.sLs,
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
            st[AS.psi_re], st[AS.psi_im] = psi_r_ab.real, psi_r_ab.imag
            self._g[OB.psi_gate] = abs(psi_r_ab)
        if i_s_ab is not None:
            st[AS.i_re], st[AS.i_im] = i_s_ab.real, i_s_ab.imag
        if w_m is not None:
            w_r = w_m * self.n_p
            st[AS.w_r] = w_r
            st[AS.x] = w_r - st[AS.x_c]
            self._w_m = w_m
