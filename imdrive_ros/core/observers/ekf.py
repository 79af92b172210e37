"""Extended Kalman filter for speed, rotor flux (and R_r, (E6)), docs/design.md §4.3: a baseline.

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

(the w_r column is [c·(-j)psi_r; j·psi_r], as in the original design). Per sample, in the order of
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

Noise covariances from physical noise levels and the motor data (per sample, T = T_s):

    R     = i_noise²                       (a current sensor of i_noise A rms)
    q_i   = (b·T·v_noise)²                 (a stator-voltage error v_noise held over a sample)
    q_psi = (eta_noise·eta·psi_r_nom·T)²   (a relative error eta_noise of eta, nominal flux)
    q_w   = (a_noise·n_p·T_rated·T/J)²     (a_noise times the rated acceleration)        (E5)

(``estimator.ekf_i_noise``, ``ekf_v_noise``, ``ekf_eta_noise``, ``ekf_a_noise``). Only the
ratios Q/R set the gain, so ``ekf_i_noise`` is the sensor's datum and the other three are
the tuning. The forms are per sample, like the filter: at another T_s they keep the
physical errors, not the continuous-time intensities.

R_r in the state (the baseline's standard adaptive form, ``estimator.ekf_eta_rate`` > 0;
off by default, and then the filter above is run bit for bit). As commonly written, the
sixth-order EKF of speed and rotor resistance (e.g. Kim, Sul and Park, IEEE TIA 1994, and
Barut, Bogosyan and Gokasan, IEEE TIE 2007, who estimate R_r with the speed; the exact
forms differ: here the textbook one) takes x = [i_sa, i_sb, psi_ra, psi_rb, w_r, eta],
eta = R_r/L_r a random walk like the speed, (1)-(2) at eta_hat, and adds to (E2) the column

    d(di_s/dt)/d eta = c·(psi_r - L_m·i_s),  d(dpsi_r/dt)/d eta = L_m·i_s - psi_r,
    deta/dt = 0  (+ noise q_eta = (eta_rate·eta_nom·T)² per sample)                   (E6)

eta_rate: the relative rate of change of R_r per second the random walk allows, a thermal
datum like the other noise levels (its rule, docs/asmo_robustness.md §13: R_r's whole
thermal range, ±30 %, within a minute, the fastest a small motor's rotor heats: 0.005/s).
While the gate is closed eta is held like the speed (its gain row, covariance row/column
and q_eta zero); when it opens P_ee starts at (P0_ETA_REL·eta_nom)², the thermal range.
eta_hat is clamped to ETA_CLAMP = 0.5-2 x eta_nom: a rotor between -40 and +200 °C is
within about 0.75-1.6 x its 20 °C resistance, so outside the clamp the estimate has left
the physics (along the direction a steady state cannot observe, below) and would drag the
flux model (time constant 1/eta) with it. The published R_r is L_r·eta_hat. In a steady
state eta and w_r are not separable (only the slip's R_r/s enters the impedance): what the
filter learns of eta comes from transients (docs/asmo_robustness.md §13 measures it).

Tuning (how the defaults were chosen). R = 0.05² A² is the design's measurement
variance (a 0.05 A rms sensor; a noise-free simulation still has model error, which the
process noise covers). Rule shared by every baseline: on the sensored closed-loop runs of
tests/test_baselines.py (1440 and 300 rpm with rated load, 150 rpm with rated
regenerating load) and the same runs with sigma = 0.05 A current noise per phase, sweep
and keep the set with the smallest transient error whose loaded RMS error with noise
stays near 1 rpm or below. Q per sample, swept over q_w = 0.01/0.03/0.1/1,
q_i = 1e-5/1e-4/3e-4/1e-3, q_psi = 1e-9/1e-8/1e-7 (the original design's starting point is
q_i = 1e-3, q_psi = 1e-7, q_w = 1...10). q_w sets the speed bandwidth against noise: with
q_i = 1e-4, q_psi = 1e-9 the 1440 rpm transient max was 13/9/6/3 rpm and the noisy loaded
RMS 0.6/1.0/1.6/4.2 rpm for q_w = 0.01/0.03/0.1/1. A larger q_psi gave a larger loaded bias
(-0.12/-0.24/-0.37 rpm at 1440 rpm for 1e-9/1e-8/1e-7). Chosen: q_i = 1e-4, q_psi = 1e-9,
q_w = 0.01, which puts the EKF at the same noise level as the Luenberger observer; in (E5)
v_noise = 1.4 V, eta_noise = 0.04724, a_noise = 1.042 (on the seed motor q_i = 1.0001e-4,
q_psi = 0.99986e-9, q_w = 1.0006e-2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .. import _kernels
from .._kernels import new_vector
from ..errors import check_finite
from ..groups import Group, nonneg, pos
from ..params import Params
from .base import (
    BASE_CONST,
    BASE_STATE,
    NONFINITE,
    ObserverBase,
    advance_theta,
    estimate_out,
    gate_update,
)
from .spec import Field, ObserverSpec, dim


# State x: current, rotor flux, w_r. The covariance P, the gain K and the Jacobian A are
# matrices over x in this order (their indices are numbers in the loops below, as in (E2)).
# Constants: motor data, T_s and the noise covariances R, Q = diag(q_i, q_i, q_psi, q_psi,
# q_w).
class EkfState(NamedTuple):
    i_re: int = 0
    i_im: int = 1
    psi_re: int = 2
    psi_im: int = 3
    w_r: int = 4


EKF_STATE = EkfState()


class EkfConst(NamedTuple):
    a_s: int = 0
    eta: int = 1
    L_m: int = 2
    cc: int = 3
    b: int = 4
    T_s: int = 5
    R: int = 6
    q_i: int = 7
    q_psi: int = 8
    q_w: int = 9
    n: int = 10  # states: 5, or 6 with R_r in the state (E6)
    q_eta: int = 11
    eta_min: int = 12
    eta_max: int = 13


EKF_CONST = EkfConst()


P0_W = 100.0  # (rad/s)²: speed variance when the gate opens
ETA = 5  # (E6): the index of eta in x (after the layout's five states)
P0_ETA_REL = 0.3  # (E6): eta's standard deviation when the gate opens, x eta_nom
ETA_CLAMP = (0.5, 2.0)  # (E6): eta_hat within these multiples of eta_nom


def ekf_f_py(x0, x1, x2, x3, w, eta, c, v_re, v_im):
    """(1)-(2): derivatives of i_s and psi_r (real arithmetic) at this eta."""
    a_s = c[EKF_CONST.a_s]
    Lm = c[EKF_CONST.L_m]
    cc = c[EKF_CONST.cc]
    r_re = eta * (x2 - Lm * x0)
    r_im = eta * (x3 - Lm * x1)
    return (
        -a_s * x0 + cc * (r_re + w * x3) + c[EKF_CONST.b] * v_re,
        -a_s * x1 + cc * (r_im - w * x2) + c[EKF_CONST.b] * v_im,
        -r_re - w * x3,
        -r_im + w * x2,
    )


_f = _kernels.jit(ekf_f_py)


def ekf_correct_py(x, P, c, i_re, i_im, gate_open):
    """(E3); mutates x and P (n = len(x): 5, or 6 with eta (E6)). With the gate closed
    the speed (and eta) are held: gain rows, covariance rows and columns zero."""
    N = x.shape[0]
    R = c[EKF_CONST.R]
    s00 = P[0, 0] + R
    s01 = P[0, 1]
    s10 = P[1, 0]
    s11 = P[1, 1] + R
    det = s00 * s11 - s01 * s10
    i00 = s11 / det
    i01 = -s01 / det
    i10 = -s10 / det
    i11 = s00 / det
    y0 = i_re - x[EKF_STATE.i_re]
    y1 = i_im - x[EKF_STATE.i_im]
    K = np.empty((N, 2))
    n = N if gate_open else 4
    for r in range(N):
        K[r, 0] = P[r, 0] * i00 + P[r, 1] * i10
        K[r, 1] = P[r, 0] * i01 + P[r, 1] * i11
    if not gate_open:
        for r in range(4, N):
            K[r, 0] = 0.0
            K[r, 1] = 0.0
    for r in range(n):
        x[r] += K[r, 0] * y0 + K[r, 1] * y1
    if N > ETA:  # (E6): eta_hat within the clamps
        x[ETA] = min(max(x[ETA], c[EKF_CONST.eta_min]), c[EKF_CONST.eta_max])
    # P = (I - K H) P, then symmetrised
    Q = np.empty((N, N))
    for r in range(N):
        for s in range(N):
            Q[r, s] = P[r, s] - K[r, 0] * P[0, s] - K[r, 1] * P[1, s]
    for r in range(N):
        for s in range(N):
            P[r, s] = 0.5 * (Q[r, s] + Q[s, r])
    if not gate_open:
        for k in range(4, N):
            for r in range(N):
                P[k, r] = 0.0
                P[r, k] = 0.0


def ekf_predict_py(x, P, c, v_re, v_im, gate_open):
    """(E4) with the Heun/RK2 state step; mutates x and P (n = len(x): 5, or 6 with eta
    (E6), whose column of A is zero while the gate is closed, as the speed's)."""
    N = x.shape[0]
    h = c[EKF_CONST.T_s]
    i_re = x[EKF_STATE.i_re]
    i_im = x[EKF_STATE.i_im]
    p_re = x[EKF_STATE.psi_re]
    p_im = x[EKF_STATE.psi_im]
    w = x[EKF_STATE.w_r]
    eta = x[ETA] if N > ETA else c[EKF_CONST.eta]
    a1, a2, a3, a4 = _f(i_re, i_im, p_re, p_im, w, eta, c, v_re, v_im)
    b1, b2, b3, b4 = _f(
        i_re + h * a1, i_im + h * a2, p_re + h * a3, p_im + h * a4, w, eta, c, v_re, v_im
    )
    # Jacobian (E2) at the corrected state, times h
    cc = c[EKF_CONST.cc]
    Lm = c[EKF_CONST.L_m]
    a_1 = c[EKF_CONST.a_s] + cc * Lm * eta
    eLm = eta * Lm
    A = np.zeros((N, N))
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
        A[0, 4] = cc * p_im
        A[1, 4] = -cc * p_re
        A[2, 4] = -p_im
        A[3, 4] = p_re
        if N > ETA:  # (E6): the eta column, d f/d eta
            d_re = p_re - Lm * i_re
            d_im = p_im - Lm * i_im
            A[0, ETA] = cc * d_re
            A[1, ETA] = cc * d_im
            A[2, ETA] = -d_re
            A[3, ETA] = -d_im
    hh = 0.5 * h
    x[EKF_STATE.i_re] = i_re + hh * (a1 + b1)
    x[EKF_STATE.i_im] = i_im + hh * (a2 + b2)
    x[EKF_STATE.psi_re] = p_re + hh * (a3 + b3)
    x[EKF_STATE.psi_im] = p_im + hh * (a4 + b4)
    # F = I + hA + (hA)²/2
    F = np.empty((N, N))
    for r in range(N):
        for s in range(N):
            acc = 0.0
            for k in range(N):
                acc += A[r, k] * A[k, s]
            F[r, s] = h * A[r, s] + hh * h * acc
        F[r, r] += 1.0
    # P = F P F' + Q
    FP = np.empty((N, N))
    for r in range(N):
        for s in range(N):
            acc = 0.0
            for k in range(N):
                acc += F[r, k] * P[k, s]
            FP[r, s] = acc
    for r in range(N):
        for s in range(r, N):
            acc = 0.0
            for k in range(N):
                acc += FP[r, k] * F[s, k]
            P[r, s] = acc
            P[s, r] = acc
    P[0, 0] += c[EKF_CONST.q_i]
    P[1, 1] += c[EKF_CONST.q_i]
    P[2, 2] += c[EKF_CONST.q_psi]
    P[3, 3] += c[EKF_CONST.q_psi]
    if gate_open:
        P[4, 4] += c[EKF_CONST.q_w]
        if N > ETA:
            P[ETA, ETA] += c[EKF_CONST.q_eta]


ekf_correct = _kernels.jit(ekf_correct_py)
ekf_predict = _kernels.jit(ekf_predict_py)
N_X = len(EKF_STATE)  # the state vector of the blocks: x, then P row by row (n = N_X)
N_X_ETA = N_X + 1  # ... with R_r in the state (E6): x = [.., w_r, eta], P 6 x 6


def ekf_correct_block_py(st, c, g, gc, i_re, i_im, w_m_meas, o):
    """The estimator interface's correct: the gate on |psi_hat| (P_ww starts at P0_W when
    it opens; P_ee at (P0_ETA_REL eta_nom)² with eta (E6)), (E3), the estimate. Returns
    NONFINITE when the state is no longer finite, else 0."""
    n = int(c[EKF_CONST.n])
    x = st[:n]
    P = st[n:].reshape((n, n))
    p_re = x[EKF_STATE.psi_re]
    p_im = x[EKF_STATE.psi_im]
    was_open = g[BASE_STATE.gate_open] != 0.0
    gate = gate_update(g, gc, math.sqrt(p_re * p_re + p_im * p_im))
    if gate and not was_open:
        P[4, 4] = P0_W
        if n > ETA:
            s_eta = P0_ETA_REL * c[EKF_CONST.eta]
            P[ETA, ETA] = s_eta * s_eta
    ekf_correct(x, P, c, i_re, i_im, gate)
    w_r = x[EKF_STATE.w_r]
    p_re = x[EKF_STATE.psi_re]
    p_im = x[EKF_STATE.psi_im]
    T_e = gc[BASE_CONST.k_T] * (p_re * i_im - p_im * i_re)
    ih_re = x[EKF_STATE.i_re]
    ih_im = x[EKF_STATE.i_im]
    estimate_out(
        o,
        g,
        gc,
        w_r / gc[BASE_CONST.n_p],
        T_e,
        p_re,
        p_im,
        ih_re,
        ih_im,
        i_re,
        i_im,
        gc[BASE_CONST.L_r] * x[ETA] if n > ETA else gc[BASE_CONST.R_r],
        gate,
    )
    return 0 if math.isfinite(w_r + p_re + p_im) else NONFINITE


def ekf_predict_block_py(st, c, g, gc, v_re, v_im):
    """(E4) and the angle."""
    n = int(c[EKF_CONST.n])
    x = st[:n]
    P = st[n:].reshape((n, n))
    ekf_predict(x, P, c, v_re, v_im, g[BASE_STATE.gate_open] != 0.0)
    advance_theta(g, gc)


ekf_correct_block = _kernels.jit(ekf_correct_block_py)
ekf_predict_block = _kernels.jit(ekf_predict_block_py)


def noise_covariances(params: Params) -> tuple[float, float, float, float]:
    """(R, q_i, q_psi, q_w) of (E5) from the physical noise levels and the motor data."""
    m, e, T = params.motor, params.ekf, params.drive.T_s
    return (
        e.i_noise**2,
        (m.b * T * e.v_noise) ** 2,
        (e.eta_noise * m.eta * params.psi_r_nom * T) ** 2,
        (e.a_noise * m.n_p * m.T_rated * T / m.J) ** 2,
    )


def eta_noise_covariance(params: Params) -> float:
    """q_eta of (E6), per sample: (eta_rate·eta_nom·T_s)² (0: R_r not in the state)."""
    m, e, T = params.motor, params.ekf, params.drive.T_s
    return (e.eta_rate * m.eta * T) ** 2


def ekf_dynamic_fields(p: Params) -> tuple[list[Field], dict[str, str]]:
    """The state fields the linearised map perturbs (+ the covariance P, upper triangle,
    R·P·R': analysis/stability/linear.py's ObserverMap)."""
    wr = p.motor.n_p * p.motor.w_m_rated
    f = [
        Field("i", "vec", p.controller.I_max),
        Field("psi", "vec", p.psi_r_nom),
        Field("w_r", "real", wr),
    ]
    return f, {}


# ------------------------------------------------------------------- the parameters


@dataclass(frozen=True)
class EkfParams(Group):
    """EKF (§4.3): R and Q from physical noise levels and the motor data (ekf.noise_covariances)."""

    prefix = "estimator.ekf_"
    i_noise: float = pos("EKF: current-sensor noise, A rms: R = i_noise^2 (E5)")
    v_noise: float = pos(
        "EKF: stator-voltage model error, V rms held over a sample: q_i = (b T_s v_noise)^2 (E5)"
    )
    eta_noise: float = pos(
        "EKF: rotor-flux model error as a relative error of eta over a sample at the nominal "
        "flux: q_psi = (eta_noise eta psi_r_nom T_s)^2 (E5)"
    )
    a_noise: float = pos(
        "EKF: speed random walk, fraction of the rated acceleration n_p T_rated/J over a "
        "sample: q_w = (a_noise n_p T_rated T_s/J)^2 (E5)"
    )
    eta_rate: float = nonneg(
        "EKF: R_r in the state (E6), the relative rate of change of R_r per second its random "
        "walk allows: q_eta = (eta_rate eta T_s)^2 per sample; 0 = off (the 5-state EKF)"
    )


SPEC = ObserverSpec(
    name="ekf",
    label="EKF",
    needs_speed=False,
    compared=True,
    cls="EKF",
    state_layout=EKF_STATE,
    const_layout=EKF_CONST,
    correct_block=ekf_correct_block,
    predict_block=ekf_predict_block,
    dynamic_fields=ekf_dynamic_fields,
    no_closed_loop="the closed-loop map does not carry its covariance",
    tune=(
        dim("ekf_v_noise", 0.1, 20.0, "voltage model error over a sample (E5), V rms"),
        dim("ekf_eta_noise", 0.002, 1.0, "flux model error as a relative eta error (E5)"),
        dim("ekf_a_noise", 0.05, 20.0, "speed random walk, x rated acceleration (E5)"),
    ),
    params=EkfParams,
    covariance=True,
)


class EKF(ObserverBase, spec=SPEC):
    """Speed/flux EKF behind the estimator interface (sensorless)."""

    def __init__(self, params: Params):
        m = params.motor
        T_s = params.drive.T_s
        super().__init__(params)
        R, q_i, q_psi, q_w = noise_covariances(params)
        q_eta = eta_noise_covariance(params)
        n = N_X_ETA if params.ekf.eta_rate > 0.0 else N_X  # (E6): R_r in the state
        self._c = new_vector(
            EKF_CONST,
            a_s=m.a_s,
            eta=m.eta,
            L_m=m.L_m,
            cc=m.c,
            b=m.b,
            T_s=T_s,
            R=R,
            q_i=q_i,
            q_psi=q_psi,
            q_w=q_w,
            n=float(n),
            q_eta=q_eta,
            eta_min=ETA_CLAMP[0] * m.eta,
            eta_max=ETA_CLAMP[1] * m.eta,
        )
        x0 = new_vector(EKF_STATE, i_re=0.0, i_im=0.0, psi_re=0.0, psi_im=0.0, w_r=0.0)
        P0 = [1.0, 1.0, 1e-2, 1e-2, 0.0]
        if n == N_X_ETA:  # eta starts at the nameplate, held (P_ee = 0) until the gate opens
            x0 = np.append(x0, m.eta)
            P0.append(0.0)
        self._st = np.concatenate([x0, np.diag(P0).ravel()])
        self._x = self._st[:n]  # views: the state and the covariance
        self._P = self._st[n:].reshape((n, n))

    @property
    def covariance(self) -> np.ndarray:
        return self._P.copy()

    def _diverged(self) -> None:
        ih_re, ih_im, p_re, p_im, w_r = self._x[:N_X].tolist()  # in the order of EX
        check_finite("EKF state (diverged)", w_r, p_re, p_im)
