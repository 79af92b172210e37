"""Current-model rotor-flux observer on the measured speed (sensored; docs/design.md eq. 2).

    dpsi_r_hat/dt = eta·(L_m·i_s - psi_r_hat) + j·w_r·psi_r_hat,    w_r = n_p·w_m (measured)

With w_r held over the period the equation is linear with constant coefficients
A = -eta + j·w_r. The current is only sampled, so over [t_k, t_{k+1}) it is taken as the
line through i_{k-1} and i_k extrapolated (i(t) = i_k + s·(t - t_k), s = (i_k - i_{k-1})/T_s)
and the flux advanced exactly for that input:

    psi(k+1) = e^{A T}·psi(k) + eta·L_m·(G0·i_k + G1·s),
    G0 = (e^{A T} - 1)/A,   G1 = (e^{A T} - 1 - A T)/A²

Holding i_k instead (zero-order hold) lags the flux by half a sample, w_e·T_s/2 rad, which
a test measured as a 1 % torque error at 32 Hz in closed loop; the extrapolation removes
it to second order. It is the sensored member of the estimator interface (``estimator.type
= current_model``) and the controller's own orientation observer with
``controller.flux_source = internal``: exact up to O(T_s²) with exact parameters, biased by
R_r detuning as the theory says (slip-gain error).
"""

from __future__ import annotations

import cmath
import math

from ..errors import check_finite
from ..params import Params
from .base import Estimate, ObserverBase


class CurrentModelObserver(ObserverBase, name="current_model"):
    def __init__(self, params: Params):
        super().__init__(params)
        self.eta = params.motor.eta
        self.psi_r_ab = 0j
        self._i = 0j
        self._i_prev = 0j
        self._w_r = 0.0

    def correct(self, i_s_ab: complex, w_m_meas: float) -> Estimate:
        if not math.isfinite(i_s_ab.real + i_s_ab.imag + w_m_meas):
            check_finite("estimator input i_s_ab", i_s_ab.real, i_s_ab.imag)
            check_finite(
                "estimator input w_m (measured speed; this observer needs a sensor)", w_m_meas
            )
        self._i = i_s_ab
        self._w_r = self.n_p * w_m_meas
        p = self.psi_r_ab
        gate = self.gate.update(abs(p))
        return self._estimate(
            w_m_meas,
            self.k_T * (p.real * i_s_ab.imag - p.imag * i_s_ab.real),
            p,
            i_s_ab,
            i_s_ab,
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
        self._advance_theta()
