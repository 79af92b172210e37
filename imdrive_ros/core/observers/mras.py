"""Rotor-flux MRAS (Schauder), docs/design.md §4.1: a baseline beside the ASMO.

Reference model (voltage model, stator equation (5) solved for the rotor flux), with the
pure integrator replaced by the low-pass integrator LPI = 1/(s + w_c):

    psi_r^v = (L_r/L_m)·LPI{v_s - R_s·i_s - sigma L_s·di_s/dt}                     (V)

Adjustable model (current model, eq. (2) on the estimated speed):

    dpsi_r^i/dt = eta·(L_m·i_s - psi_r^i) + j·w_r_hat·psi_r^i                     (C)

and the same high-pass s/(s + w_c) on it, written as the LPI of its derivative:
psi_h = LPI{dpsi_r^i/dt}. Speed law (Schauder's error, normalised to sin(delta)):

    eps   = Im{conj(psi_h)·psi_r^v}/max(|psi_h|·|psi_r^v|, psi_min²)  (= sin of the angle
            delta by which psi^v leads psi_h; the original /|psi_r^v|² is the same at delta -> 0)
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
(1.1/1.3/1.8 rpm at 150/200/300). Chosen: f_c = 2 Hz, K_p = 150 s⁻¹ (top of the original design's
60-150 s⁻¹).

Expected weaknesses (not fixed, they are the method): the LPI degrades below ~2-3·f_c, the
current model is R_r-sensitive, the voltage model R_s-sensitive at low speed, and at
f_e -> 0 the voltage model carries no information at all.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .. import _kernels
from .._kernels import new_vector
from ..groups import Group, par, pos
from ..params import Params
from .base import (
    BASE_CONST,
    ESTIMATE_OUT,
    POW_OVERFLOW,
    ObserverBase,
    advance_theta,
    flux_estimate_out,
    gate_update,
    sq_overflows,
)
from .spec import Field, ObserverSpec, dim


# State: voltage-model flux psi_v, current-model flux psi_i and its high-passed form psi_h,
# the speed-law integrator xi, w_r_hat, the previous current and the voltage held over
# the period (integrated at the next sample), started (0 before the first sample).
class MrasState(NamedTuple):
    psi_v_re: int = 0
    psi_v_im: int = 1
    psi_i_re: int = 2
    psi_i_im: int = 3
    psi_h_re: int = 4
    psi_h_im: int = 5
    xi: int = 6
    w_r: int = 7
    i_prev_re: int = 8
    i_prev_im: int = 9
    v_re: int = 10
    v_im: int = 11
    started: int = 12


MRAS_STATE = MrasState()


# Constants: a = exp(-w_c T_s), phi = (1 - a)/(w_c T_s), motor data, T_s, the PI gains.
class MrasConst(NamedTuple):
    a: int = 0
    phi: int = 1
    Lr_Lm: int = 2
    R_s: int = 3
    sigma_L_s: int = 4
    T_s: int = 5
    eta: int = 6
    eta_L_m: int = 7
    K_p: int = 8
    K_i: int = 9
    psi_min2: int = 10


MRAS_CONST = MrasConst()


def mras_correct_py(st, c, i_re, i_im, gate_open):
    """Integrate the period that ended at this sample, then the speed law; mutates ``st``.

    Returns (w_r_hat, eps, psi_i_re, psi_i_im).
    """
    T = c[MRAS_CONST.T_s]
    if st[MRAS_STATE.started] != 0.0:
        ip_re = st[MRAS_STATE.i_prev_re]
        ip_im = st[MRAS_STATE.i_prev_im]
        a = c[MRAS_CONST.a]
        phi = c[MRAS_CONST.phi]
        # (V): LPI of the increment of v - R_s i - sigma L_s di/dt over the period
        rt = c[MRAS_CONST.R_s] * T * 0.5
        du_re = (
            T * st[MRAS_STATE.v_re] - rt * (ip_re + i_re) - c[MRAS_CONST.sigma_L_s] * (i_re - ip_re)
        )
        du_im = (
            T * st[MRAS_STATE.v_im] - rt * (ip_im + i_im) - c[MRAS_CONST.sigma_L_s] * (i_im - ip_im)
        )
        k = c[MRAS_CONST.Lr_Lm] * phi
        st[MRAS_STATE.psi_v_re] = a * st[MRAS_STATE.psi_v_re] + k * du_re
        st[MRAS_STATE.psi_v_im] = a * st[MRAS_STATE.psi_v_im] + k * du_im
        # (C): exact step for a linear current, w_r_hat held; A = -eta + j w_r
        eta = c[MRAS_CONST.eta]
        w = st[MRAS_STATE.w_r]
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
        p_re = st[MRAS_STATE.psi_i_re]
        p_im = st[MRAS_STATE.psi_i_im]
        q_re = E_re * p_re - E_im * p_im + c[MRAS_CONST.eta_L_m] * u_re
        q_im = E_re * p_im + E_im * p_re + c[MRAS_CONST.eta_L_m] * u_im
        # the same high-pass on the current model: LPI of its increment
        st[MRAS_STATE.psi_h_re] = a * st[MRAS_STATE.psi_h_re] + phi * (q_re - p_re)
        st[MRAS_STATE.psi_h_im] = a * st[MRAS_STATE.psi_h_im] + phi * (q_im - p_im)
        st[MRAS_STATE.psi_i_re] = q_re
        st[MRAS_STATE.psi_i_im] = q_im
    st[MRAS_STATE.started] = 1.0
    st[MRAS_STATE.i_prev_re] = i_re
    st[MRAS_STATE.i_prev_im] = i_im
    eps = 0.0
    if gate_open:
        v_re = st[MRAS_STATE.psi_v_re]
        v_im = st[MRAS_STATE.psi_v_im]
        h_re = st[MRAS_STATE.psi_h_re]
        h_im = st[MRAS_STATE.psi_h_im]
        den = max(
            math.sqrt((v_re * v_re + v_im * v_im) * (h_re * h_re + h_im * h_im)),
            c[MRAS_CONST.psi_min2],
        )
        eps = (h_re * v_im - h_im * v_re) / den  # (S): sin(delta)
        st[MRAS_STATE.xi] += T * c[MRAS_CONST.K_i] * eps
        st[MRAS_STATE.w_r] = c[MRAS_CONST.K_p] * eps + st[MRAS_STATE.xi]
    return st[MRAS_STATE.w_r], eps, st[MRAS_STATE.psi_i_re], st[MRAS_STATE.psi_i_im]


mras_correct = _kernels.jit(mras_correct_py)


def mras_correct_block_py(st, c, g, gc, i_re, i_im, w_m_meas, o):
    """The estimator interface's correct: the gate on the larger of |psi_r^i| and
    |psi_r^v| (the current model's alone collapses when w_r_hat lags: apparent slip, which
    would close the gate and freeze the lag in), :func:`mras_correct`, the estimate.
    Returns 0 (or POW_OVERFLOW, observers/base.py)."""
    two = gc[BASE_CONST.two]  # x ** 2 as CPython computes it (libm pow), see OBC
    a0, bad0 = sq_overflows(st[MRAS_STATE.psi_i_re], two)
    a1, bad1 = sq_overflows(st[MRAS_STATE.psi_i_im], two)
    b0, bad2 = sq_overflows(st[MRAS_STATE.psi_v_re], two)
    b1, bad3 = sq_overflows(st[MRAS_STATE.psi_v_im], two)
    if bad0 or bad1 or bad2 or bad3:
        return POW_OVERFLOW
    a = a0 + a1
    b = b0 + b1
    gate = gate_update(g, gc, math.sqrt(b if b > a else a))  # max(a, b) as CPython's
    w_r, eps, p_re, p_im = mras_correct(st, c, i_re, i_im, gate)
    flux_estimate_out(o, g, gc, w_r, eps, p_re, p_im, i_re, i_im, i_re, i_im, gate)
    return 0


def mras_predict_block_py(st, c, g, gc, v_re, v_im):
    """Keep the voltage: applied over [t_k, t_{k+1}), integrated at sample k+1."""
    st[MRAS_STATE.v_re] = v_re
    st[MRAS_STATE.v_im] = v_im
    advance_theta(g, gc)


mras_correct_block = _kernels.jit(mras_correct_block_py)
mras_predict_block = _kernels.jit(mras_predict_block_py)


def mras_dynamic_fields(p: Params) -> tuple[list[Field], dict[str, str]]:
    """The state fields the linearised map perturbs, and why the others are left out."""
    psi, imax = p.psi_r_nom, p.controller.I_max
    wr = p.motor.n_p * p.motor.w_m_rated
    f = [
        Field("psi_v", "vec", psi),
        Field("psi_i", "vec", psi),
        Field("psi_h", "vec", psi),
        Field("i_prev", "vec", imax),  # the last sample's current and voltage (delays)
        Field("v", "vec", p.inverter.V_max),
        Field("xi", "real", wr),
        Field("w_r", "real", wr),
    ]
    return f, {"started": "1 after the first sample: a constant"}


def mras_steady_state(st: np.ndarray, p: Params, w_e: float, psi_r: complex) -> dict[str, complex]:
    """The stability maps' start (ObserverSpec.steady_state): the observer marked started,
    and both flux models' high-passed flux at a steady point, psi_r·jw_e/(jw_e + w_c) (the
    common high-pass of the voltage and current models, synchronous frame)."""
    st[MRAS_STATE.started] = 1.0
    hp = 1j * w_e / (1j * w_e + p.mras.w_c)
    return {"psi_v": psi_r * hp, "psi_h": psi_r * hp}


# ------------------------------------------------------------------- the parameters


@dataclass(frozen=True)
class MrasParams(Group):
    """MRAS (§4.1): already bandwidths; K_i = eta*K_p follows from the motor data."""

    prefix = "estimator.mras_"
    w_c: float = pos("MRAS: corner of the low-pass integrator and high-pass, rad/s")
    alpha_w: float = pos("MRAS: speed-law bandwidth K_p = alpha_w, 1/s (K_i = eta*K_p)")
    psi_min: float = par(
        "MRAS: flux floor of the speed law, fraction of the nominal rotor flux", lo=0.05, hi=1.0
    )


SPEC = ObserverSpec(
    name="mras",
    label="MRAS (Schauder)",
    needs_speed=False,
    compared=True,
    cls="MRAS",
    state_layout=MRAS_STATE,
    const_layout=MRAS_CONST,
    correct_block=mras_correct_block,
    predict_block=mras_predict_block,
    dynamic_fields=mras_dynamic_fields,
    steady_state=mras_steady_state,
    tune=(
        dim("mras_w_c", 2.0 * math.pi * 0.2, 2.0 * math.pi * 10.0, "LPI / high-pass corner, rad/s"),
        dim("mras_alpha_w", 15.0, 1500.0, "speed-loop bandwidth K_p, 1/s"),
    ),
    params=MrasParams,
)


class MRAS(ObserverBase, spec=SPEC):
    """Rotor-flux MRAS behind the estimator interface (sensorless)."""

    def __init__(self, params: Params):
        m = params.motor
        T_s = params.drive.T_s
        super().__init__(params)
        w_c, alpha_w = params.mras.w_c, params.mras.alpha_w
        self._c = new_vector(
            MRAS_CONST,
            a=math.exp(-w_c * T_s),
            phi=-math.expm1(-w_c * T_s) / (w_c * T_s),
            Lr_Lm=m.L_r / m.L_m,
            R_s=m.R_s,
            sigma_L_s=m.sigma_L_s,
            T_s=T_s,
            eta=m.eta,
            eta_L_m=m.eta * m.L_m,
            K_p=alpha_w,
            K_i=m.eta * alpha_w,
            psi_min2=params.flux_floor2(params.mras.psi_min),
        )
        z = 0.0
        self._st = new_vector(
            MRAS_STATE,
            psi_v_re=z,
            psi_v_im=z,
            psi_i_re=z,
            psi_i_im=z,
            psi_h_re=z,
            psi_h_im=z,
            xi=z,
            w_r=z,
            i_prev_re=z,
            i_prev_im=z,
            v_re=z,
            v_im=z,
            started=z,
        )

    eps = property(
        lambda self: float(self._o[ESTIMATE_OUT.d0])
    )  # speed-law error of the last sample

    @property
    def state(self) -> dict[str, object]:
        st = self._st
        return {
            "psi_v": complex(st[MRAS_STATE.psi_v_re], st[MRAS_STATE.psi_v_im]),
            "psi_i": complex(st[MRAS_STATE.psi_i_re], st[MRAS_STATE.psi_i_im]),
            "psi_h": complex(st[MRAS_STATE.psi_h_re], st[MRAS_STATE.psi_h_im]),
            "w_r": float(st[MRAS_STATE.w_r]),
        }
