"""Current-model rotor-flux observer on the measured speed (sensored; design note eq. 2).

    dpsi_r_hat/dt = eta·(L_m·i_s - psi_r_hat) + j·w_r·psi_r_hat,    w_r = n_p·w_m (measured)

With w_r held over the period the equation is linear with constant coefficients
A = -eta + j·w_r. The current is only sampled, so over [t_k, t_{k+1}) it is taken as the
line through i_{k-1} and i_k extrapolated (i(t) = i_k + s·(t - t_k), s = (i_k - i_{k-1})/T_s)
and the flux advanced exactly for that input:

    psi(k+1) = e^{A T}·psi(k) + eta·L_m·(G0·i_k + G1·s),
    G0 = (e^{A T} - 1)/A,   G1 = (e^{A T} - 1 - A T)/A²

Holding i_k instead (zero-order hold) lags the flux by half a sample, w_e·T_s/2 rad, which
a test measured as a 1 % torque error at 32 Hz in closed loop; the extrapolation removes
it to second order. It is the trivial-but-correct member of the estimator interface and
the controller's orientation observer until the ASMO lands: exact up to O(T_s²) with exact
parameters, biased by R_r detuning as the theory says (slip-gain error).
"""

from __future__ import annotations

import cmath
import math

from ..errors import check_finite
from ..machine import wrap_angle
from ..params import Params
from .base import AdaptationGate, Estimate


class CurrentModelObserver:
    name = "current_model"
    needs_speed = True

    def __init__(self, params: Params):
        m = params.motor
        self.T_s = params.drive.T_s
        self.L_m, self.L_r, self.sLs = m.L_m, m.L_r, m.sigma_L_s
        self.Lm_Lr = m.L_m / m.L_r
        self.eta = m.eta
        self.n_p = m.n_p
        self.k_T = m.k_T
        self.R_r = m.R_r
        e = params.estimator
        self.gate = AdaptationGate(
            params.psi_r_nom, e.psi_gate, e.gate_hysteresis, e.gate_hold, self.T_s
        )
        self.psi_r_ab = 0j
        self.theta_m = 0.0
        self._i = 0j
        self._i_prev = 0j
        self._w_r = 0.0
        self._w_m = 0.0

    def correct(self, i_s_ab: complex, w_m_meas: float) -> Estimate:
        if not math.isfinite(i_s_ab.real + i_s_ab.imag + w_m_meas):
            check_finite("estimator input i_s_ab", i_s_ab.real, i_s_ab.imag)
            check_finite(
                "estimator input w_m (measured speed; this observer needs a sensor)", w_m_meas
            )
        self._i = i_s_ab
        self._w_m = w_m_meas
        self._w_r = self.n_p * w_m_meas
        p = self.psi_r_ab
        gate = self.gate.update(abs(p))
        return Estimate(
            w_m_meas,
            self.theta_m,
            self.k_T * (p.real * i_s_ab.imag - p.imag * i_s_ab.real),
            p,
            i_s_ab,
            (p - self.L_m * i_s_ab) / self.L_r,
            self.Lm_Lr * p + self.sLs * i_s_ab,
            self.R_r,
            gate,
            self.gate.reason,
        )

    def predict(self, v_s_ab: complex) -> None:
        T = self.T_s
        A = complex(-self.eta, self._w_r)
        phi = cmath.exp(A * T)
        G0 = (phi - 1.0) / A
        G1 = (phi - 1.0 - A * T) / (A * A)
        slope = (self._i - self._i_prev) / T
        self._i_prev = self._i
        self.psi_r_ab = phi * self.psi_r_ab + self.eta * self.L_m * (G0 * self._i + G1 * slope)
        self.theta_m = wrap_angle(self.theta_m + self.T_s * self._w_m)
