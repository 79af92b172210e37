"""Rotor-flux MRAS (Schauder), design note §4.1: a baseline beside the ASMO.

Reference model (voltage model, stator equation (5) solved for the rotor flux), with the
pure integrator replaced by the low-pass integrator LPI = 1/(s + w_c):

    psi_r^v = (L_r/L_m)·LPI{v_s - R_s·i_s - sigma L_s·di_s/dt}                     (V)

Adjustable model (current model, eq. (2) on the estimated speed):

    dpsi_r^i/dt = eta·(L_m·i_s - psi_r^i) + j·w_r_hat·psi_r^i                     (C)

and the same high-pass s/(s + w_c) on it, written as the LPI of its derivative:
psi_h = LPI{dpsi_r^i/dt}. Speed law (Schauder's error, normalised to sin(delta)):

    eps   = Im{conj(psi_h)·psi_r^v}/max(|psi_h|·|psi_r^v|, psi_min²)  (= sin of the angle
            delta by which psi^v leads psi_h; the note's /|psi_r^v|² is the same at delta -> 0)
    w_r_hat = K_p·eps + K_i·∫eps dt,     K_i = eta·K_p,   K_p = alpha_w                (S)

The angle error obeys delta ~ Dw/(s + eta), so K_p(1 + eta/s)/(s + eta) = K_p/s: a
first-order speed loop of bandwidth K_p.

Known fixes built in:

* The LPI replaces the drifting pure integrator (the textbook fix), and the current model
  goes through the *same* high-pass, so at any one frequency both fluxes are multiplied by
  the same complex factor jw_e/(jw_e + w_c) and eps has no steady-state phase bias.
* The high-pass is applied to the whole rotor flux, sigma L_s·i_s included: (V) is
  (L_r/L_m)·(LPI{v - R_s i} - sigma L_s·HP{i_s}). The note's (L_r/L_m)(LPI{v - R_s i}
  - sigma L_s i_s) leaves the leakage term unfiltered and the two models then differ by
  (L_r/L_m)·sigma L_s·w_c/(s + w_c)·i_s, a phase bias that grows as f_e falls toward f_c.
* Exact sampling of the integrals. A voltage stamped t_k is applied over [t_k, t_{k+1});
  the period is integrated in ``correct`` of sample k+1, when i_{k+1} is known too, with
  i_s linear between the two samples:  int(v - R_s i - sigma L_s di/dt) over the period =
  T·v_k - R_s·T·(i_k + i_{k+1})/2 - sigma L_s·(i_{k+1} - i_k);  psi_r^v(k+1) =
  a·psi_r^v(k) + (L_r/L_m)·phi·(that), a = exp(-w_c T), phi = (1 - a)/(w_c T). (C) is
  advanced exactly for that linear current with w_r_hat held (as in current_model.py):
  psi(k+1) = e^{AT}·psi(k) + eta L_m·(G0·i_k + G1·(i_{k+1} - i_k)/T), A = -eta + j w_r_hat.
  So the sample-k estimate uses i_k itself, not a one-sample-old flux.
* Adaptation gate of §3.6 (the PI freezes while it is closed), the same gate and level
  as the ASMO.
* The error is normalised to sin(delta) (by |psi_h|·|psi_r^v|, floored), not by |psi_r^v|²:
  with a lagging w_r_hat the current-model flux shrinks (its apparent slip grows) and a
  |psi^v|²-normalised eps collapses with it. In the 0.5 s ramp to 1440 rpm that made the
  MRAS lose lock (the lag grew to 700 rpm). For the same reason the gate looks at the
  larger of |psi_r^i| and |psi_r^v|: on |psi_r^i| alone it closed during that lag and froze it.

Tuning (how the defaults were chosen). Rule shared by every baseline: on the sensored
closed-loop runs of tests/test_baselines.py (0 -> 1440 rpm in 0.5 s then rated load; 300 rpm
with rated load; 150 rpm with rated regenerating load) and on the same runs with
sigma = 0.05 A current noise per phase, sweep the gains and keep the set with the smallest
transient error whose loaded RMS error with noise stays near 1 rpm. Here:
f_c = 1/2/3 Hz x K_p = 60/100/150/200/300 s⁻¹. f_c hardly mattered (it only changes how
long the start-up transient of the filters lasts: noload max 41/27/29 rpm at 1440 rpm,
K_p = 100); the loaded error fell as 1/K_p (-1.7/-0.9/-0.55 rpm mean at 1440 rpm for
K_p = 60/100/150, a lag behind the slowly recovering speed) while the noisy RMS rose
(1.1/1.3/1.8 rpm at 150/200/300). Chosen: f_c = 2 Hz, K_p = 150 s⁻¹ (top of the note's
60-150 s⁻¹).

Expected weaknesses (not fixed, they are the method): the LPI degrades below ~2-3·f_c, the
current model is R_r-sensitive, the voltage model R_s-sensitive at low speed, and at
f_e -> 0 the voltage model carries no information at all.
"""

from __future__ import annotations

import math

import numpy as np

from .. import _kernels
from ..params import Params
from .base import AdaptationGate, Estimate, ObserverBase

# state vector
(
    M_PV_RE,
    M_PV_IM,
    M_PI_RE,
    M_PI_IM,
    M_PH_RE,
    M_PH_IM,
    M_XI,
    M_WR,
    M_IP_RE,
    M_IP_IM,
    M_V_RE,
    M_V_IM,
    M_STARTED,
    M_N,
) = range(14)
# constant vector
(MC_A, MC_PHI, MC_LR_LM, MC_RS, MC_SLS, MC_TS, MC_ETA, MC_ETALM, MC_KP, MC_KI, MC_PSIMIN2, MC_N) = (
    range(12)
)


def mras_correct_py(st, c, i_re, i_im, gate_open):
    """Integrate the period that ended at this sample, then the speed law; mutates ``st``.

    Returns (w_r_hat, eps, psi_i_re, psi_i_im).
    """
    T = c[MC_TS]
    if st[M_STARTED] != 0.0:
        ip_re = st[M_IP_RE]
        ip_im = st[M_IP_IM]
        a = c[MC_A]
        phi = c[MC_PHI]
        # (V): LPI of the increment of v - R_s i - sigma L_s di/dt over the period
        rt = c[MC_RS] * T * 0.5
        du_re = T * st[M_V_RE] - rt * (ip_re + i_re) - c[MC_SLS] * (i_re - ip_re)
        du_im = T * st[M_V_IM] - rt * (ip_im + i_im) - c[MC_SLS] * (i_im - ip_im)
        k = c[MC_LR_LM] * phi
        st[M_PV_RE] = a * st[M_PV_RE] + k * du_re
        st[M_PV_IM] = a * st[M_PV_IM] + k * du_im
        # (C): exact step for a linear current, w_r_hat held; A = -eta + j w_r
        eta = c[MC_ETA]
        w = st[M_WR]
        ex = math.exp(-eta * T)
        E_re = ex * math.cos(w * T)
        E_im = ex * math.sin(w * T)
        d = eta * eta + w * w
        # G0 = (E - 1)/A,  1/A = (-eta - j w)/d
        n_re = E_re - 1.0
        n_im = E_im
        G0_re = (-eta * n_re + w * n_im) / d
        G0_im = (-eta * n_im - w * n_re) / d
        # G1 = (E - 1 - A T)/A² = (G0 - T)/A
        g_re = G0_re - T
        G1_re = (-eta * g_re + w * G0_im) / d
        G1_im = (-eta * G0_im - w * g_re) / d
        s_re = (i_re - ip_re) / T
        s_im = (i_im - ip_im) / T
        u_re = G0_re * ip_re - G0_im * ip_im + G1_re * s_re - G1_im * s_im
        u_im = G0_re * ip_im + G0_im * ip_re + G1_re * s_im + G1_im * s_re
        p_re = st[M_PI_RE]
        p_im = st[M_PI_IM]
        q_re = E_re * p_re - E_im * p_im + c[MC_ETALM] * u_re
        q_im = E_re * p_im + E_im * p_re + c[MC_ETALM] * u_im
        # the same high-pass on the current model: LPI of its increment
        st[M_PH_RE] = a * st[M_PH_RE] + phi * (q_re - p_re)
        st[M_PH_IM] = a * st[M_PH_IM] + phi * (q_im - p_im)
        st[M_PI_RE] = q_re
        st[M_PI_IM] = q_im
    st[M_STARTED] = 1.0
    st[M_IP_RE] = i_re
    st[M_IP_IM] = i_im
    eps = 0.0
    if gate_open:
        v_re = st[M_PV_RE]
        v_im = st[M_PV_IM]
        h_re = st[M_PH_RE]
        h_im = st[M_PH_IM]
        den = max(
            math.sqrt((v_re * v_re + v_im * v_im) * (h_re * h_re + h_im * h_im)), c[MC_PSIMIN2]
        )
        eps = (h_re * v_im - h_im * v_re) / den  # (S): sin(delta)
        st[M_XI] += T * c[MC_KI] * eps
        st[M_WR] = c[MC_KP] * eps + st[M_XI]
    return st[M_WR], eps, st[M_PI_RE], st[M_PI_IM]


mras_correct = _kernels.jit(mras_correct_py)


class MRAS(ObserverBase):
    """Rotor-flux MRAS behind the estimator interface (sensorless)."""

    name = "mras"

    def __init__(self, params: Params, kernels=None):
        m, e = params.motor, params.estimator
        T_s = params.drive.T_s
        self._init_model(params)
        c = np.zeros(MC_N)
        w_c = params.mras.w_c
        c[MC_A] = math.exp(-w_c * T_s)
        c[MC_PHI] = -math.expm1(-w_c * T_s) / (w_c * T_s)
        c[MC_LR_LM] = m.L_r / m.L_m
        c[MC_RS] = m.R_s
        c[MC_SLS] = m.sigma_L_s
        c[MC_TS] = T_s
        c[MC_ETA] = m.eta
        c[MC_ETALM] = m.eta * m.L_m
        c[MC_KP] = params.mras.alpha_w
        c[MC_KI] = m.eta * params.mras.alpha_w
        c[MC_PSIMIN2] = (params.asmo.psi_min * params.psi_r_nom) ** 2
        self._c = c
        self._st = np.zeros(M_N)
        self.gate = AdaptationGate(
            params.psi_r_nom, e.psi_gate, e.gate_hysteresis, e.gate_hold, T_s
        )
        self._correct = kernels or mras_correct
        self.eps = 0.0

    @property
    def state(self) -> dict[str, object]:
        st = self._st
        return {
            "psi_v": complex(st[M_PV_RE], st[M_PV_IM]),
            "psi_i": complex(st[M_PI_RE], st[M_PI_IM]),
            "psi_h": complex(st[M_PH_RE], st[M_PH_IM]),
            "w_r": float(st[M_WR]),
        }

    def correct(self, i_s_ab: complex, w_m_meas: float = math.nan) -> Estimate:
        self._check_current(i_s_ab)
        i_re, i_im = i_s_ab.real, i_s_ab.imag
        st = self._st
        # gate on the larger of the two fluxes: the current model's alone collapses when
        # w_r_hat lags (apparent slip), which would close the gate and freeze the lag in
        gate = self.gate.update(
            math.sqrt(max(st[M_PI_RE] ** 2 + st[M_PI_IM] ** 2, st[M_PV_RE] ** 2 + st[M_PV_IM] ** 2))
        )
        w_r, self.eps, p_re, p_im = self._correct(st, self._c, i_re, i_im, gate)
        return self._estimate(
            w_r,
            self.k_T * (p_re * i_im - p_im * i_re),
            complex(p_re, p_im),
            i_s_ab,
            i_s_ab,
            self.R_r,
            gate,
            self.gate.reason,
        )

    def predict(self, v_s_ab: complex) -> None:
        self._check_voltage(v_s_ab)
        st = self._st
        st[M_V_RE] = v_s_ab.real  # applied over [t_k, t_{k+1}): integrated at sample k+1
        st[M_V_IM] = v_s_ab.imag
        self._advance_theta()
