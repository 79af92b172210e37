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

import math
from typing import NamedTuple

import numpy as np

from .._kernels import c_div, c_mul, jit
from ..errors import INPUT, check_finite
from ..params import Params
from .base import (
    ABS_OVERFLOW,
    BASE_CONST,
    ObserverBase,
    abs_overflows,
    advance_theta,
    estimate_out,
    gate_update,
)
from .spec import ObserverSpec


# State: the flux, the current of this sample and of the last, w_r = n_p·w_m (measured).
class CurrentModelState(NamedTuple):
    psi_re: int = 0
    psi_im: int = 1
    i_re: int = 2
    i_im: int = 3
    ip_re: int = 4
    ip_im: int = 5
    w_r: int = 6


CM_STATE = CurrentModelState()


class CurrentModelConst(NamedTuple):
    eta: int = 0
    L_m: int = 1


CM_CONST = CurrentModelConst()


def cm_correct_block_py(st, c, g, gc, i_re, i_im, w_m_meas, o):
    """Sample k: keep i_k and w_r, the gate on |psi_r_hat|, the estimate (psi_r_hat of
    the last prediction). Returns 0 (or ABS_OVERFLOW, observers/base.py)."""
    st[CM_STATE.i_re] = i_re
    st[CM_STATE.i_im] = i_im
    st[CM_STATE.w_r] = gc[BASE_CONST.n_p] * w_m_meas
    p_re = st[CM_STATE.psi_re]
    p_im = st[CM_STATE.psi_im]
    psi_abs, bad = abs_overflows(p_re, p_im)  # abs: libm hypot, as CPython's
    if bad:
        return ABS_OVERFLOW
    gate = gate_update(g, gc, psi_abs)
    T_e = gc[BASE_CONST.k_T] * (p_re * i_im - p_im * i_re)
    estimate_out(
        o, g, gc, w_m_meas, T_e, p_re, p_im, i_re, i_im, i_re, i_im, gc[BASE_CONST.R_r], gate
    )
    return 0


def cm_predict_block_py(st, c, g, gc, v_re, v_im):
    """The exact step of the module docstring over [t_k, t_{k+1}), in the operations of
    CPython's complex arithmetic (:func:`.._kernels.c_mul`, :func:`.._kernels.c_div`,
    cmath.exp = exp(re)·(cos, sin)) on which it was first written."""
    T = gc[BASE_CONST.T_s]
    eta = c[CM_CONST.eta]
    A_re = -eta
    A_im = st[CM_STATE.w_r]
    at_re, at_im = c_mul(A_re, A_im, T, 0.0)  # A*T
    ex = math.exp(at_re)
    ph_re = ex * math.cos(at_im)  # phi = exp(A T)
    ph_im = ex * math.sin(at_im)
    n_re = ph_re - 1.0  # phi - 1
    n_im = ph_im - 0.0
    G0_re, G0_im = c_div(n_re, n_im, A_re, A_im)
    aa_re, aa_im = c_mul(A_re, A_im, A_re, A_im)
    G1_re, G1_im = c_div(n_re - at_re, n_im - at_im, aa_re, aa_im)
    i_re = st[CM_STATE.i_re]
    i_im = st[CM_STATE.i_im]
    s_re, s_im = c_div(i_re - st[CM_STATE.ip_re], i_im - st[CM_STATE.ip_im], T, 0.0)  # slope
    st[CM_STATE.ip_re] = i_re
    st[CM_STATE.ip_im] = i_im
    t0_re, t0_im = c_mul(G0_re, G0_im, i_re, i_im)
    t1_re, t1_im = c_mul(G1_re, G1_im, s_re, s_im)
    u_re, u_im = c_mul(eta * c[CM_CONST.L_m], 0.0, t0_re + t1_re, t0_im + t1_im)
    q_re, q_im = c_mul(ph_re, ph_im, st[CM_STATE.psi_re], st[CM_STATE.psi_im])
    st[CM_STATE.psi_re] = q_re + u_re
    st[CM_STATE.psi_im] = q_im + u_im
    advance_theta(g, gc)


cm_correct_block = jit(cm_correct_block_py)
cm_predict_block = jit(cm_predict_block_py)


SPEC = ObserverSpec(
    name="current_model",
    label="current model (sensored)",
    needs_speed=True,
    compared=False,
    cls="CurrentModelObserver",
    state_layout=CM_STATE,
    const_layout=CM_CONST,
    correct_block=cm_correct_block,
    predict_block=cm_predict_block,
)


class CurrentModelObserver(ObserverBase, spec=SPEC):
    def __init__(self, params: Params):
        super().__init__(params)
        self.eta = params.motor.eta
        self._st = np.zeros(len(CM_STATE))
        self._c = np.array([self.eta, self.L_m])

    @property
    def psi_r_ab(self) -> complex:
        return complex(self._st[CM_STATE.psi_re], self._st[CM_STATE.psi_im])

    def _check_inputs(self, i_s_ab: complex, w_m_meas: float) -> None:
        if not math.isfinite(i_s_ab.real + i_s_ab.imag + w_m_meas):
            check_finite(INPUT.est_i, i_s_ab.real, i_s_ab.imag)
            check_finite(INPUT.est_w, w_m_meas)

    def _check_voltage(self, v_s_ab: complex) -> None:
        """The voltage is not used."""
