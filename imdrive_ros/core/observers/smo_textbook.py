"""Textbook adaptive sliding-mode observer, docs/design.md §3.3: a baseline for the ASMO.

The same current SMO as the ASMO (eq. (8)-(9) and the z_f filter; its own K1, Phi, tau_z:
``estimator.smo_K1``, ``smo_Phi``, ``smo_tau_z``, the ASMO's values by default),
but the flux SMO (10) with a *fixed real* gain g and the *cross-product* speed law:

    s = sat(e_i/Phi),  e_i = i_s - i_hat,  z = K1·s                                    (8)
    di_hat/dt  = -(R_s/sigma L_s)·i_hat + c·[eta·(psi_hat - L_m·i_hat) - j·w_r_hat·psi_hat]
                 + b·v_s + z                                                           (9)
    dpsi_hat/dt = eta·(L_m·i_hat - psi_hat) + j·w_r_hat·psi_hat + (g - 1)·z/c          (10)
    eps = (z_fa·psi_b - z_fb·psi_a)/max(|psi_hat|², psi_min²) = Im{conj(z_f)·psi_hat}/...
    w_r_hat = (K_p + K_i/s)·eps                                                        (T)

z_f is z through the first-order low-pass tau_z (the equivalent control), as in the ASMO.
Normalising by |psi_hat|² only fixes the scale of K_p, K_i (the law is the original design's
w = (K_p + K_i/s)(z_a psi_b - z_b psi_a) times 1/|psi_hat|²).

What the ASMO changes, and why this is the baseline: in sliding, with a speed error Dw,
the equivalent control in steady state is z_eq = c·w_e·Dw·psi_r/(g·eta + j((1-g)w_e + g
w_sl)) (derived from (11)-(12)), so the cross product has the DC gain

    eps/Dw = c·w_e·[(1 - g)·w_e + g·w_sl]/(g²eta² + [(1 - g)w_e + g w_sl]²)

With g = 1 (the textbook choice: K2 = 0, the flux SMO is the open current model) it is
proportional to w_e·w_sl: positive when motoring under load, ~0 at no load (only friction
keeps it alive) and negative in regeneration. A fixed g > 1 (faster flux convergence)
turns the no-load gain negative. The ASMO's projection law Re{conj(z_f)·psi_hat}·w_e with
the scheduled gain (13) has a DC gain proportional to w_e² instead.

Measured (eps per rad/s of imposed speed error, offline on the sensored runs of the tests,
g = 1): +760 at 1440 rpm and +206 at 300 rpm with rated load (the formula gives ~800 and
~190), +195 at 1000 rpm with half-rated *regenerating* load, -180 at 600 rpm and -45 at
150 rpm with rated regenerating load. So the sign change in regeneration is real but sits
at lower speed / higher slip than the ideal-sliding formula says: with K1/Phi·T_s = 0.5
the current SMO works as a high-gain discrete linear observer, not an ideal sliding mode.
The offline runs diverge exactly where the measured gain is negative (150, 300 and 600 rpm
with rated regenerating load) and track at 1000 rpm / half load.

Gains from the motor data (the law's two scales). The proportional path closes a
one-sample algebraic loop of gain K_p·c·(K1/Phi)·T_s (w_r_hat moves z within the sample
through the current SMO's linear gain K1/Phi), and the integral acts on the DC gain above,
which for g = 1 at the rated point (w_sl of rated torque at the nominal flux,
w_sl = R_r·T_rated/((3/2)·p·psi_r_nom²), w_e = p·w_m_rated + w_sl) is
G_T = c·w_e·w_sl/(eta² + w_sl²) (790.5 for the seed motor, 780.4 for the 2.2 kW motor):

    K_p = rho_p·Phi/(c·K1·T_s)   (rho_p < 1),     K_i = w_i/G_T                         (T2)

(``estimator.smo_rho_p``, ``estimator.smo_w_i``; rho_p is a loop gain, w_i a rate in rad/s).

Discretisation: as the ASMO, Heun/RK2 over [t_k, t_{k+1}) with v_s (stamped t_k) and z
held, i_hat standing for i_s inside the period.

Tuning (how the defaults were chosen). Rule shared by every baseline: on the sensored
closed-loop runs of tests/test_baselines.py (1440 and 300 rpm with rated load, 150 rpm
with rated regenerating load) and the same runs with sigma = 0.05 A current noise per phase,
sweep the gains and keep the set with the smallest transient error whose loaded RMS error
with noise stays near 1 rpm or below. g = 1 (textbook); g = 2 and 4 diverged already at
no load (loaded-window errors -2450 and -540 rpm at 1440 rpm), as the DC gain above
predicts, and g = 0.7 was worse everywhere except in regeneration. K_p is bounded by the one-sample algebraic loop
K_p·c·(K1/Phi)·T_s < 1 (K_p < 0.03, §3.4) and only added noise (noisy RMS 0.60/0.76 rpm
for K_p = 0/0.005 at K_i = 5; 1.15 rpm at K_p = 0.01, K_i = 3): K_p = 0. K_i = 0.3 could
not follow the 0.5 s ramp to 1440 rpm (lost it: -1350 rpm); at K_p = 0, K_i = 1/3/5/10
gave transient max 87/18/14/9 rpm and noisy RMS 3.6/0.5/0.6/0.8 rpm at 1440 rpm. Chosen: K_i = 5 s⁻¹,
i.e. (T2) rho_p = 0, w_i = 3953 rad/s (K_i = 5.0003 on the seed motor). In regeneration (150 rpm, rated
regenerating load) every gain set diverged, as the sign of the DC gain says it must.
Shipped since issue 12: the values ``imdrive tune`` (ES-PSO, the fair comparison) found on
low-frequency noisy cases, g = 0.835, rho_p = 0.112, w_i = 7250 rad/s (K_p = 0.00332,
K_i = 9.17 on the seed motor): validation objective 155 -> 77 rpm, diverged cases of the
tuning sets 19 -> 5 (docs/tuning.md). With g < 1 the bracket (1 - g)·w_e + g·w_sl of the
DC gain above is less negative in regeneration; the values of before are the overlay
``{smo_g: 1.0, smo_rho_p: 0.0, smo_w_i: 3953.0}``.
Adaptation gate of §3.6 as for every observer here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from .. import _kernels
from .._kernels import im_observer_heun, new_vector, smo_switch
from ..groups import Group, ParamSet, condition_2, nonneg, par, pos
from ..params import Params
from .base import (
    ESTIMATE_OUT,
    POW_OVERFLOW,
    ObserverBase,
    advance_theta,
    flux_estimate_out,
    flux_gate,
)
from .spec import Field, ObserverSpec, dim


# State: observer current and flux, z and its low-pass z_f, the speed-law integrator xi
# and w_r_hat.
class SmoState(NamedTuple):
    i_re: int = 0
    i_im: int = 1
    psi_re: int = 2
    psi_im: int = 3
    z_re: int = 4
    z_im: int = 5
    zf_re: int = 6
    zf_im: int = 7
    xi: int = 8
    w_r: int = 9


SMO_STATE = SmoState()


# Constants: the current SMO's K1, Phi and z_f filter (shared with the ASMO), motor data,
# T_s, the fixed flux gain K2 = (g - 1)/c, the PI gains.
class SmoConst(NamedTuple):
    K1: int = 0
    Phi: int = 1
    zf_a: int = 2
    a_s: int = 3
    eta: int = 4
    L_m: int = 5
    cc: int = 6
    b: int = 7
    T_s: int = 8
    K2: int = 9
    K_p: int = 10
    K_i: int = 11
    psi_min2: int = 12


SMO_CONST = SmoConst()


def smo_correct_py(st, c, i_re, i_im, gate_open):
    """(8), z_f, the cross-product law (T); mutates ``st``.

    Returns (w_r_hat, eps, i_hat_re, i_hat_im, psi_re, psi_im).
    """
    ih_re = st[SMO_STATE.i_re]
    ih_im = st[SMO_STATE.i_im]
    p_re = st[SMO_STATE.psi_re]
    p_im = st[SMO_STATE.psi_im]
    z_re, z_im = smo_switch(i_re, i_im, ih_re, ih_im, c[SMO_CONST.K1], c[SMO_CONST.Phi])
    st[SMO_STATE.z_re] = z_re
    st[SMO_STATE.z_im] = z_im
    a = c[SMO_CONST.zf_a]
    zf_re = st[SMO_STATE.zf_re] + a * (z_re - st[SMO_STATE.zf_re])
    zf_im = st[SMO_STATE.zf_im] + a * (z_im - st[SMO_STATE.zf_im])
    st[SMO_STATE.zf_re] = zf_re
    st[SMO_STATE.zf_im] = zf_im
    eps = 0.0
    if gate_open:
        den = max(p_re * p_re + p_im * p_im, c[SMO_CONST.psi_min2])
        eps = (zf_re * p_im - zf_im * p_re) / den  # (T)
        st[SMO_STATE.xi] += c[SMO_CONST.T_s] * c[SMO_CONST.K_i] * eps
        st[SMO_STATE.w_r] = c[SMO_CONST.K_p] * eps + st[SMO_STATE.xi]
    return st[SMO_STATE.w_r], eps, ih_re, ih_im, p_re, p_im


def smo_predict_py(st, c, v_re, v_im):
    """Heun/RK2 step of (9)-(10) over one period with v, z and w_r_hat held
    (u = b·v + z, q = (g - 1)·z/c)."""
    z_re = st[SMO_STATE.z_re]
    z_im = st[SMO_STATE.z_im]
    i_re, i_im, p_re, p_im = im_observer_heun(
        st[SMO_STATE.i_re],
        st[SMO_STATE.i_im],
        st[SMO_STATE.psi_re],
        st[SMO_STATE.psi_im],
        c[SMO_CONST.b] * v_re + z_re,
        c[SMO_CONST.b] * v_im + z_im,
        c[SMO_CONST.K2] * z_re,
        c[SMO_CONST.K2] * z_im,
        c[SMO_CONST.eta],
        st[SMO_STATE.w_r],
        c[SMO_CONST.a_s],
        c[SMO_CONST.cc],
        c[SMO_CONST.L_m],
        c[SMO_CONST.T_s],
    )
    st[SMO_STATE.i_re] = i_re
    st[SMO_STATE.i_im] = i_im
    st[SMO_STATE.psi_re] = p_re
    st[SMO_STATE.psi_im] = p_im


smo_correct = _kernels.jit(smo_correct_py)
smo_predict = _kernels.jit(smo_predict_py)


def smo_correct_block_py(st, c, g, gc, i_re, i_im, w_m_meas, o):
    """The estimator interface's correct: the gate on |psi_hat| (:func:`.base.flux_gate`),
    :func:`smo_correct`, the estimate. Returns 0 (or POW_OVERFLOW, observers/base.py)."""
    gate, overflow = flux_gate(g, gc, st[SMO_STATE.psi_re], st[SMO_STATE.psi_im])
    if overflow:
        return POW_OVERFLOW
    w_r, eps, ih_re, ih_im, p_re, p_im = smo_correct(st, c, i_re, i_im, gate)
    flux_estimate_out(o, g, gc, w_r, eps, p_re, p_im, ih_re, ih_im, i_re, i_im, gate)
    return 0


def smo_predict_block_py(st, c, g, gc, v_re, v_im):
    """:func:`smo_predict` and the angle."""
    smo_predict(st, c, v_re, v_im)
    advance_theta(g, gc)


smo_correct_block = _kernels.jit(smo_correct_block_py)
smo_predict_block = _kernels.jit(smo_predict_block_py)


def speed_law_gains(params: Params) -> tuple[float, float]:
    """(K_p, K_i) of the law (T) from (T2)."""
    m, s = params.motor, params.smo
    w_sl = m.R_r * m.T_rated / (1.5 * m.n_p * params.psi_r_nom**2)
    w_e = m.n_p * m.w_m_rated + w_sl
    G_T = m.c * w_e * w_sl / (m.eta**2 + w_sl**2)
    return s.rho_p * s.Phi / (m.c * s.K1 * params.drive.T_s), s.w_i / G_T


def smo_dynamic_fields(p: Params) -> tuple[list[Field], dict[str, str]]:
    """The state fields the linearised map perturbs, and why the others are left out."""
    wr = p.motor.n_p * p.motor.w_m_rated
    f = [
        Field("i", "vec", p.controller.I_max),
        Field("psi", "vec", p.psi_r_nom),
        Field("zf", "vec", p.smo.K1),
        Field("xi", "real", wr),
    ]
    over = "overwritten by the correction before the prediction reads it"
    return f, {"z_re": over, "z_im": over, "w_r": over}


# ------------------------------------------------------------------- the parameters


@dataclass(frozen=True)
class SmoParams(Group):
    """Textbook SMO (§3.3): fixed flux gain g; K_p and K_i from a loop gain and a rated-point
    rate (smo_textbook.speed_law_gains)."""

    prefix = "estimator.smo_"
    g: float = pos("textbook SMO: fixed real flux gain g (K2 = (g - 1) K1/c)")
    rho_p: float = par(
        "textbook SMO: one-sample loop gain of the law's proportional path, "
        "K_p = rho_p Phi/(c K1 T_s) (the algebraic loop needs rho_p < 1)",
        lo=0.0,
        hi=1.0,
        hi_open=True,
    )
    w_i: float = nonneg(
        "textbook SMO: integral gain of the law at the rated point, rad/s: K_i = w_i/G_T, "
        "G_T = c w_e w_sl/(eta^2 + w_sl^2) the law's DC gain there (g = 1)"
    )
    # its current SMO, like the ASMO's (§3.1) but its own values
    K1: float = pos("textbook SMO: current-SMO switching gain K1, A/s (condition 1: >~3e3)")
    Phi: float = pos("textbook SMO: boundary layer Phi, A (condition 2: 0 < K1/Phi*T_s < 1)")
    tau_z: float = pos("textbook SMO: low-pass of z in the law (z_f), s")
    psi_min: float = par(
        "textbook SMO: flux floor of the speed law, fraction of the nominal rotor flux",
        lo=0.05,
        hi=1.0,
    )

    def check(self, params: ParamSet) -> None:
        """Gain condition 2 of its current SMO."""
        condition_2("estimator.smo_", self.K1, self.Phi, params.drive.T_s)


SPEC = ObserverSpec(
    name="smo",
    label="textbook SMO",
    needs_speed=False,
    compared=True,
    cls="TextbookSMO",
    state_layout=SMO_STATE,
    const_layout=SMO_CONST,
    correct_block=smo_correct_block,
    predict_block=smo_predict_block,
    dynamic_fields=smo_dynamic_fields,
    tune=(
        dim("smo_g", 0.5, 2.0, "fixed flux gain g (10)"),
        dim("smo_w_i", 300.0, 50000.0, "integral rate at the rated point (T2), rad/s"),
        dim("smo_rho_p", 0.0, 0.5, "one-sample loop gain of K_p (T2)", log=False),
    ),
    params=SmoParams,
)


class TextbookSMO(ObserverBase, spec=SPEC):
    """Fixed-gain adaptive SMO with the cross-product speed law (sensorless)."""

    def __init__(self, params: Params):
        m = params.motor
        T_s = params.drive.T_s
        super().__init__(params)
        a = params.smo  # its current SMO (K1, Phi, z_f): the ASMO's equations, its own values
        K_p, K_i = speed_law_gains(params)
        self._c = new_vector(
            SMO_CONST,
            K1=a.K1,
            Phi=a.Phi,
            zf_a=1.0 - math.exp(-T_s / a.tau_z),
            a_s=m.a_s,
            eta=m.eta,
            L_m=m.L_m,
            cc=m.c,
            b=m.b,
            T_s=T_s,
            K2=(params.smo.g - 1.0) / m.c,
            K_p=K_p,
            K_i=K_i,
            psi_min2=params.flux_floor2(a.psi_min),
        )
        z = 0.0
        self._st = new_vector(
            SMO_STATE,
            i_re=z,
            i_im=z,
            psi_re=z,
            psi_im=z,
            z_re=z,
            z_im=z,
            zf_re=z,
            zf_im=z,
            xi=z,
            w_r=z,
        )

    eps = property(
        lambda self: float(self._o[ESTIMATE_OUT.d0])
    )  # speed-law error of the last sample
