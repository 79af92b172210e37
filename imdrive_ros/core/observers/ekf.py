"""Extended Kalman filter for speed and rotor flux, design note §4.3: a baseline.

State x = [i_sa, i_sb, psi_ra, psi_rb, w_r], input v_s (held over the period), measurement
y = i_s (H = [I_2 0]). Process model: eq. (1)-(2) with the speed a random walk,

    di_s/dt  = -(R_s/sigma L_s)·i_s + c·[eta·(psi_r - L_m·i_s) - j·w_r·psi_r] + b·v_s   (1)
    dpsi_r/dt = eta·(L_m·i_s - psi_r) + j·w_r·psi_r                                    (2)
    dw_r/dt  = 0  (+ noise q_w per sample)                                              (E1)

Jacobian A = df/dx (a_1 = R_s/sigma L_s + c·L_m·eta):

    [[-a_1, 0,    c·eta,  c·w,   c·psi_b],
     [0,    -a_1, -c·w,   c·eta, -c·psi_a],
     [eta L_m, 0, -eta,   -w,    -psi_b],
     [0, eta L_m, w,      -eta,  psi_a],
     [0,    0,    0,      0,     0]]                                                   (E2)

(the w_r column is [c·(-j)psi_r; j·psi_r], as in the note). Per sample, in the order of
the estimator interface:

correct (measurement i_k):  S = P_ii + R·I,  K = P·H'·S⁻¹,  x += K·(i_k - i_hat),
                            P = (I - K H)·P, symmetrised                               (E3)
predict (v_k over [t_k, t_{k+1})): x by Heun/RK2 of (1)-(2) (as the ASMO, §3.6; forward
    Euler would leave a ~10 % flux-magnitude error at 48 Hz, which would make the EKF look
    worse than its method is);  P = F·P·F' + Q with F = I + T·A + (T·A)²/2, the
    transition matrix of the same second order as the state step (A at the corrected x).  (E4)

Adaptation gate (§3.6, as every observer here): while it is closed the speed is held and
treated as known (its gain row, covariance row/column and process noise are zero); when it
opens P_ww starts at P0_W = 100 (rad/s)².

Tuning (how the defaults were chosen). R = 0.05² A² is the design note's measurement
variance (a 0.05 A rms sensor; a noise-free simulation still has model error, which the
process noise covers). Rule shared by every baseline: on the sensored closed-loop runs of
tests/test_baselines.py (1440 and 300 rpm with rated load, 150 rpm with rated
regenerating load) and the same runs with sigma = 0.05 A current noise per phase, sweep
and keep the set with the smallest transient error whose loaded RMS error with noise
stays near 1 rpm or below. Q per sample, swept over q_w = 0.01/0.03/0.1/1,
q_i = 1e-5/1e-4/3e-4/1e-3, q_psi = 1e-9/1e-8/1e-7 (the note's starting point is
q_i = 1e-3, q_psi = 1e-7, q_w = 1...10). q_w sets the speed bandwidth against noise: with
q_i = 1e-4, q_psi = 1e-9 the 1440 rpm transient max was 13/9/6/3 rpm and the noisy loaded
RMS 0.6/1.0/1.6/4.2 rpm for q_w = 0.01/0.03/0.1/1. A larger q_psi gave a larger loaded bias
(-0.12/-0.24/-0.37 rpm at 1440 rpm for 1e-9/1e-8/1e-7). Chosen: q_i = 1e-4, q_psi = 1e-9,
q_w = 0.01, which puts the EKF at the same noise level as the Luenberger observer.
"""

from __future__ import annotations

import math

import numpy as np

from .. import _kernels
from ..errors import check_finite
from ..params import Params
from .base import AdaptationGate, Estimate, ObserverBase

(EC_AS, EC_ETA, EC_LM, EC_C, EC_B, EC_TS, EC_R, EC_QI, EC_QP, EC_QW, EC_N) = range(11)
P0_W = 100.0  # (rad/s)²: speed variance when the gate opens


def ekf_f_py(x0, x1, x2, x3, w, c, v_re, v_im):
    """(1)-(2): derivatives of i_s and psi_r (real arithmetic)."""
    a_s = c[EC_AS]
    eta = c[EC_ETA]
    Lm = c[EC_LM]
    cc = c[EC_C]
    r_re = eta * (x2 - Lm * x0)
    r_im = eta * (x3 - Lm * x1)
    return (
        -a_s * x0 + cc * (r_re + w * x3) + c[EC_B] * v_re,
        -a_s * x1 + cc * (r_im - w * x2) + c[EC_B] * v_im,
        -r_re - w * x3,
        -r_im + w * x2,
    )


_f = _kernels.jit(ekf_f_py)


def ekf_correct_py(x, P, c, i_re, i_im, gate_open):
    """(E3); mutates x and P."""
    R = c[EC_R]
    s00 = P[0, 0] + R
    s01 = P[0, 1]
    s10 = P[1, 0]
    s11 = P[1, 1] + R
    det = s00 * s11 - s01 * s10
    i00 = s11 / det
    i01 = -s01 / det
    i10 = -s10 / det
    i11 = s00 / det
    y0 = i_re - x[0]
    y1 = i_im - x[1]
    K = np.empty((5, 2))
    n = 5 if gate_open else 4
    for r in range(5):
        K[r, 0] = P[r, 0] * i00 + P[r, 1] * i10
        K[r, 1] = P[r, 0] * i01 + P[r, 1] * i11
    if not gate_open:
        K[4, 0] = 0.0
        K[4, 1] = 0.0
    for r in range(n):
        x[r] += K[r, 0] * y0 + K[r, 1] * y1
    # P = (I - K H) P, then symmetrised
    Q = np.empty((5, 5))
    for r in range(5):
        for s in range(5):
            Q[r, s] = P[r, s] - K[r, 0] * P[0, s] - K[r, 1] * P[1, s]
    for r in range(5):
        for s in range(5):
            P[r, s] = 0.5 * (Q[r, s] + Q[s, r])
    if not gate_open:
        for r in range(5):
            P[4, r] = 0.0
            P[r, 4] = 0.0


def ekf_predict_py(x, P, c, v_re, v_im, gate_open):
    """(E4) with the Heun/RK2 state step; mutates x and P."""
    h = c[EC_TS]
    w = x[4]
    a1, a2, a3, a4 = _f(x[0], x[1], x[2], x[3], w, c, v_re, v_im)
    b1, b2, b3, b4 = _f(
        x[0] + h * a1, x[1] + h * a2, x[2] + h * a3, x[3] + h * a4, w, c, v_re, v_im
    )
    # Jacobian (E2) at the corrected state, times h
    eta = c[EC_ETA]
    cc = c[EC_C]
    a_1 = c[EC_AS] + cc * c[EC_LM] * eta
    eLm = eta * c[EC_LM]
    A = np.zeros((5, 5))
    A[0, 0] = -a_1
    A[0, 2] = cc * eta
    A[0, 3] = cc * w
    A[1, 1] = -a_1
    A[1, 2] = -cc * w
    A[1, 3] = cc * eta
    A[2, 0] = eLm
    A[2, 2] = -eta
    A[2, 3] = -w
    A[3, 1] = eLm
    A[3, 2] = w
    A[3, 3] = -eta
    if gate_open:
        A[0, 4] = cc * x[3]
        A[1, 4] = -cc * x[2]
        A[2, 4] = -x[3]
        A[3, 4] = x[2]
    hh = 0.5 * h
    x[0] += hh * (a1 + b1)
    x[1] += hh * (a2 + b2)
    x[2] += hh * (a3 + b3)
    x[3] += hh * (a4 + b4)
    # F = I + hA + (hA)²/2
    F = np.empty((5, 5))
    for r in range(5):
        for s in range(5):
            acc = 0.0
            for k in range(5):
                acc += A[r, k] * A[k, s]
            F[r, s] = h * A[r, s] + hh * h * acc
        F[r, r] += 1.0
    # P = F P F' + Q
    FP = np.empty((5, 5))
    for r in range(5):
        for s in range(5):
            acc = 0.0
            for k in range(5):
                acc += F[r, k] * P[k, s]
            FP[r, s] = acc
    for r in range(5):
        for s in range(r, 5):
            acc = 0.0
            for k in range(5):
                acc += FP[r, k] * F[s, k]
            P[r, s] = acc
            P[s, r] = acc
    P[0, 0] += c[EC_QI]
    P[1, 1] += c[EC_QI]
    P[2, 2] += c[EC_QP]
    P[3, 3] += c[EC_QP]
    if gate_open:
        P[4, 4] += c[EC_QW]


ekf_correct = _kernels.jit(ekf_correct_py)
ekf_predict = _kernels.jit(ekf_predict_py)


class EKF(ObserverBase):
    """Speed/flux EKF behind the estimator interface (sensorless)."""

    name = "ekf"

    def __init__(self, params: Params, kernels=None):
        m, e = params.motor, params.estimator
        T_s = params.drive.T_s
        self._init_model(params)
        sLs = m.sigma_L_s
        c = np.zeros(EC_N)
        c[EC_AS] = m.R_s / sLs
        c[EC_ETA] = m.eta
        c[EC_LM] = m.L_m
        c[EC_C] = m.L_m / (sLs * m.L_r)
        c[EC_B] = 1.0 / sLs
        c[EC_TS] = T_s
        c[EC_R] = params.ekf.R
        c[EC_QI] = params.ekf.q_i
        c[EC_QP] = params.ekf.q_psi
        c[EC_QW] = params.ekf.q_w
        self._c = c
        self._x = np.zeros(5)
        self._P = np.diag([1.0, 1.0, 1e-2, 1e-2, 0.0])
        self.gate = AdaptationGate(
            params.psi_r_nom, e.psi_gate, e.gate_hysteresis, e.gate_hold, T_s
        )
        self._gate = False
        self._correct, self._predict = kernels or (ekf_correct, ekf_predict)

    @property
    def covariance(self) -> np.ndarray:
        return self._P.copy()

    def correct(self, i_s_ab: complex, w_m_meas: float = math.nan) -> Estimate:
        self._check_current(i_s_ab)
        i_re, i_im = i_s_ab.real, i_s_ab.imag
        x = self._x
        gate = self.gate.update(math.sqrt(x[2] * x[2] + x[3] * x[3]))
        if gate and not self._gate:
            self._P[4, 4] = P0_W
        self._gate = gate
        self._correct(x, self._P, self._c, i_re, i_im, gate)
        ih_re, ih_im, p_re, p_im, w_r = x.tolist()
        if not math.isfinite(w_r + p_re + p_im):
            check_finite("EKF state (diverged)", w_r, p_re, p_im)
        return self._estimate(
            w_r,
            self.k_T * (p_re * i_im - p_im * i_re),
            complex(p_re, p_im),
            complex(ih_re, ih_im),
            i_s_ab,
            self.R_r,
            gate,
            self.gate.reason,
        )

    def predict(self, v_s_ab: complex) -> None:
        self._check_voltage(v_s_ab)
        self._predict(self._x, self._P, self._c, v_s_ab.real, v_s_ab.imag, self._gate)
        self._advance_theta()
