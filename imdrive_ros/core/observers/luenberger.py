"""Speed-adaptive full-order (Luenberger) observer (Kubota), docs/design.md §4.2: a baseline.

Observer (eq. (1)-(2) with hatted quantities plus a linear correction on e_i = i_s - i_hat):

    di_hat/dt  = -(R_s/sigma L_s)·i_hat + c·[eta·(psi_hat - L_m·i_hat) - j·w_r_hat·psi_hat]
                 + b·v_s + g_i·e_i                                                  (L1)
    dpsi_hat/dt = eta·(L_m·i_hat - psi_hat) + j·w_r_hat·psi_hat + g_psi·e_i          (L2)

Speed law (Kubota's current-error x flux), normalised by the flux magnitude:

    eps = Im{conj(e_i)·psi_hat}/max(|psi_hat|², psi_min²) = (e_ia·psi_b - e_ib·psi_a)/...
    w_r_hat = K_p·eps + K_i·∫eps dt                                                   (L3)

Gains. Write a_s = R_s/(sigma L_s), so a_1 = a_s + c·L_m·eta. The error dynamics
d/dt[e_i; e_psi] = [[-a_1 - g_i, c(eta - j w)], [eta L_m - g_psi, -(eta - j w)]]·[e_i; e_psi]
have the characteristic polynomial

    P(s) = s² + (a_1 + eta - j w + g_i)·s + (eta - j w)·R,     R = a_s + g_i + c·g_psi

(the motor's own is R = a_s, g_i = 0). Kubota's pole placement at k times the motor poles:

    g_i = (k - 1)·(a_1 + eta - j·w_r_hat),    R = k²·a_s,
    i.e. g_psi = [(k² - 1)·R_s/(sigma L_s) - g_i]/c                                   (L4)

Low-speed regeneration (derived here, checked numerically in tests/test_baselines.py).
Linearise about a steady state at stator frequency w_e with a speed error Dw = w_r - w_r_hat:
from (1)-(2) minus (L1)-(L2) with d/dt = j w_e,

    e_i/(Dw·psi_r) = c·w_e/P(j w_e)     (the numerator is independent of the gains), so
    eps_DC/Dw = c·w_e·Im{P(j w_e)}/|P(j w_e)|²,
    Im{P(j w_e)} = (a_1 + eta + Re g_i)·w_e + eta·Im R - w_r·Re R.

The speed loop needs eps_DC/Dw > 0 at every operating point. With Kubota's real R = k² a_s
the sign term is w_e·[k(a_1 + eta)·w_e - k² a_s·w_r]: it is negative in regeneration
whenever 0 < w_e/w_r < k·a_s/(a_1 + eta) (0.80 for the seed motor at k = 1.5), i.e. below
about five times the slip frequency: the known unstable region. The term eta·Im R - w_r·Re R
vanishes for every w_e if arg R = atan(w_r/eta); then w_e·Im{P} = (a_1 + eta + Re g_i)·w_e²
> 0 at all w_e, both quadrants and through w_e = 0. This is the Hinkkanen/Harnefors idea
(shape the gain so the speed-adaptation's steady-state gain cannot change sign) in the
variables of this model. What is implemented keeps |R| = k² a_s and g_i of (L4) and only
rotates R:

    R = k²·a_s·e^{j·phi},   phi = atan(sat(w_r_hat, ±w_lambda)/eta),
    g_psi = [R - a_s - g_i]/c                                                       (L5)

At w_r_hat = 0 it equals Kubota's gain. The rotation is saturated at w_lambda = 2π·10 Hz
(electrical) so the gain stays moderate at speed; there the sign condition still holds,
because it reads k(a_1 + eta)(|w_r| - w_sl) > k² a_s·cos(phi_max)·(|w_r| - w_lambda), true
for w_lambda > w_sl and k < (a_1 + eta)/a_s = 1.87. The observer poles stay stable (at
1440 rpm -67-104j and -242+556j s⁻¹ instead of Kubota's -168+51j and -141+402j; at 300 rpm
-52-23j and -258+118j instead of -19+51j and -290+43j).
``estimator.luen_w_lambda = 0`` gives plain Kubota gains (the test shows that form diverge
at 150 rpm with rated regenerating load, where the modified one holds).

Speed-law gains from the motor data (L6). A speed error Dw drives the current error at
-j·c·psi_r·Dw (eq. (1) minus (L1)), and with (L4) the current error alone decays at the
real part of the (1,1) entry of the error matrix, p_i = k·a_1 + (k - 1)·eta. Below p_i the
law's error is therefore eps ~ G·Dw with

    G = c/(k·a_1 + (k - 1)·eta),    K_i = w_s/G,    K_p = rho_p/G                      (L6)

so (L3) is a PI loop on Dw with integral rate w_s (rad/s) and proportional share rho_p,
the same for every motor (``estimator.luen_w_s``, ``estimator.luen_rho_p``). G is
0.2284 A/(Wb·rad/s) for the seed motor at k = 1.5 and 0.1137 for the 2.2 kW motor.

Discretisation: as the ASMO (§3.6), Heun/RK2 over [t_k, t_{k+1}) with v_s (stamped t_k),
e_i, the gains and w_r_hat held; the correction uses the predicted i_hat at t_k.

Tuning (how the defaults were chosen). Rule shared by every baseline: on the sensored
closed-loop runs of tests/test_baselines.py (1440 and 300 rpm with rated load, 150 rpm
with rated regenerating load) and the same runs with sigma = 0.05 A current noise per phase,
sweep the gains and keep the set with the smallest transient error whose loaded RMS error
with noise stays near 1 rpm or below. k = 1.5 (the original design's 1.2-2; k < 1.87 for the sign
condition at speed). K_p passes the current noise straight to w_r_hat (loaded RMS with
noise 0.5/0.6/1.0/2.1/4.1 rpm for K_p = 0.5/1/2/5/10 at K_i = 2000), so it is small;
K_i sets the bandwidth (at K_p = 0.5: transient max at 1440 rpm 16/12/8/5 rpm and noisy
RMS 0.53/0.65/0.92/1.65 rpm for K_i = 2000/3000/5000/10000; K_i = 500 and 1000 left
63 and 32 rpm). Chosen: K_p = 0.5, K_i = 3000, i.e. (L6) w_s = 685.2 rad/s,
rho_p = 0.1142 (the normalised defaults give K_i = 2999.9, K_p = 0.49998 on the seed
motor).
w_lambda = 2π·5, 10, 20 Hz gave the same errors (within 0.1 rpm)
at 60, 150, 300 and 1440 rpm; 10 Hz is kept. Plain Kubota (w_lambda = 0) with the same
PI: -14 rpm at 60 rpm and diverged (-173 rpm mean, 438 rpm max) at 150 rpm regenerating.
The adaptation gate of §3.6 freezes (L3) during magnetisation, like every observer here.
The R_r law of Kubota & Matsuse (needs flux excitation) is not implemented.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from .. import _kernels
from .._kernels import im_observer_heun, new_vector
from ..groups import Group, nonneg, par, pos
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


# State: observer current and flux, the current error e_i of the last correction, the
# speed-law integrator xi, w_r_hat, and the gains g_i, g_psi for the next period.
class LuenbergerState(NamedTuple):
    i_re: int = 0
    i_im: int = 1
    psi_re: int = 2
    psi_im: int = 3
    e_re: int = 4
    e_im: int = 5
    xi: int = 6
    w_r: int = 7
    g_i_re: int = 8
    g_i_im: int = 9
    g_psi_re: int = 10
    g_psi_im: int = 11


LUENBERGER_STATE = LuenbergerState()


# Constants: a_s = R_s/(sigma L_s), a_1, motor data, T_s, k, w_lambda, the PI gains.
class LuenbergerConst(NamedTuple):
    a_s: int = 0
    a1: int = 1
    eta: int = 2
    L_m: int = 3
    cc: int = 4
    b: int = 5
    T_s: int = 6
    k: int = 7
    w_lambda: int = 8
    K_p: int = 9
    K_i: int = 10
    psi_min2: int = 11


LUENBERGER_CONST = LuenbergerConst()


def luenberger_correct_py(st, c, i_re, i_im, gate_open):
    """e_i, speed law (L3), gains (L4)-(L5) for the next period; mutates ``st``.

    Returns (w_r_hat, eps, i_hat_re, i_hat_im, psi_re, psi_im).
    """
    ih_re = st[LUENBERGER_STATE.i_re]
    ih_im = st[LUENBERGER_STATE.i_im]
    p_re = st[LUENBERGER_STATE.psi_re]
    p_im = st[LUENBERGER_STATE.psi_im]
    e_re = i_re - ih_re
    e_im = i_im - ih_im
    st[LUENBERGER_STATE.e_re] = e_re
    st[LUENBERGER_STATE.e_im] = e_im
    eps = 0.0
    if gate_open:
        den = max(p_re * p_re + p_im * p_im, c[LUENBERGER_CONST.psi_min2])
        eps = (e_re * p_im - e_im * p_re) / den  # Im{conj(e_i) psi_hat}
        st[LUENBERGER_STATE.xi] += c[LUENBERGER_CONST.T_s] * c[LUENBERGER_CONST.K_i] * eps
        st[LUENBERGER_STATE.w_r] = c[LUENBERGER_CONST.K_p] * eps + st[LUENBERGER_STATE.xi]
    w = st[LUENBERGER_STATE.w_r]
    k = c[LUENBERGER_CONST.k]
    eta = c[LUENBERGER_CONST.eta]
    a_s = c[LUENBERGER_CONST.a_s]
    gi_re = (k - 1.0) * (c[LUENBERGER_CONST.a1] + eta)  # (L4)
    gi_im = -(k - 1.0) * w
    R_re = k * k * a_s
    R_im = 0.0
    wl = c[LUENBERGER_CONST.w_lambda]
    if wl > 0.0:  # (L5)
        ws = w if abs(w) < wl else math.copysign(wl, w)
        r = math.sqrt(eta * eta + ws * ws)
        R_re = k * k * a_s * eta / r
        R_im = k * k * a_s * ws / r
    st[LUENBERGER_STATE.g_i_re] = gi_re
    st[LUENBERGER_STATE.g_i_im] = gi_im
    st[LUENBERGER_STATE.g_psi_re] = (R_re - a_s - gi_re) / c[LUENBERGER_CONST.cc]
    st[LUENBERGER_STATE.g_psi_im] = (R_im - gi_im) / c[LUENBERGER_CONST.cc]
    return w, eps, ih_re, ih_im, p_re, p_im


def luenberger_predict_py(st, c, v_re, v_im):
    """Heun/RK2 step of (L1)-(L2) over one period, v, e_i, gains and w_r_hat held
    (u = b·v + g_i·e_i, q = g_psi·e_i)."""
    e_re = st[LUENBERGER_STATE.e_re]
    e_im = st[LUENBERGER_STATE.e_im]
    i_re, i_im, p_re, p_im = im_observer_heun(
        st[LUENBERGER_STATE.i_re],
        st[LUENBERGER_STATE.i_im],
        st[LUENBERGER_STATE.psi_re],
        st[LUENBERGER_STATE.psi_im],
        c[LUENBERGER_CONST.b] * v_re
        + st[LUENBERGER_STATE.g_i_re] * e_re
        - st[LUENBERGER_STATE.g_i_im] * e_im,
        c[LUENBERGER_CONST.b] * v_im
        + st[LUENBERGER_STATE.g_i_re] * e_im
        + st[LUENBERGER_STATE.g_i_im] * e_re,
        st[LUENBERGER_STATE.g_psi_re] * e_re - st[LUENBERGER_STATE.g_psi_im] * e_im,
        st[LUENBERGER_STATE.g_psi_re] * e_im + st[LUENBERGER_STATE.g_psi_im] * e_re,
        c[LUENBERGER_CONST.eta],
        st[LUENBERGER_STATE.w_r],
        c[LUENBERGER_CONST.a_s],
        c[LUENBERGER_CONST.cc],
        c[LUENBERGER_CONST.L_m],
        c[LUENBERGER_CONST.T_s],
    )
    st[LUENBERGER_STATE.i_re] = i_re
    st[LUENBERGER_STATE.i_im] = i_im
    st[LUENBERGER_STATE.psi_re] = p_re
    st[LUENBERGER_STATE.psi_im] = p_im


luenberger_correct = _kernels.jit(luenberger_correct_py)
luenberger_predict = _kernels.jit(luenberger_predict_py)


def luenberger_correct_block_py(st, c, g, gc, i_re, i_im, w_m_meas, o):
    """The estimator interface's correct: the gate on |psi_hat| (:func:`.base.flux_gate`),
    :func:`luenberger_correct`, the estimate. Returns 0 (or POW_OVERFLOW, observers/base.py)."""
    gate, overflow = flux_gate(g, gc, st[LUENBERGER_STATE.psi_re], st[LUENBERGER_STATE.psi_im])
    if overflow:
        return POW_OVERFLOW
    w_r, eps, ih_re, ih_im, p_re, p_im = luenberger_correct(st, c, i_re, i_im, gate)
    flux_estimate_out(o, g, gc, w_r, eps, p_re, p_im, ih_re, ih_im, i_re, i_im, gate)
    return 0


def luenberger_predict_block_py(st, c, g, gc, v_re, v_im):
    """:func:`luenberger_predict` and the angle."""
    luenberger_predict(st, c, v_re, v_im)
    advance_theta(g, gc)


luenberger_correct_block = _kernels.jit(luenberger_correct_block_py)
luenberger_predict_block = _kernels.jit(luenberger_predict_block_py)


def speed_law_gains(params: Params) -> tuple[float, float]:
    """(K_p, K_i) of the speed law (L3) from (L6): rho_p/G and w_s/G,
    G = c/(k·a_1 + (k - 1)·eta)."""
    m, lu = params.motor, params.luenberger
    G = m.c / (lu.k * m.a1 + (lu.k - 1.0) * m.eta)
    return lu.rho_p / G, lu.w_s / G


def luenberger_dynamic_fields(p: Params) -> tuple[list[Field], dict[str, str]]:
    """The state fields the linearised map perturbs, and why the others are left out."""
    wr = p.motor.n_p * p.motor.w_m_rated
    f = [
        Field("i", "vec", p.controller.I_max),
        Field("psi", "vec", p.psi_r_nom),
        Field("xi", "real", wr),
    ]
    over = "overwritten by the correction before the prediction reads it"
    left = {n: over for n in ("e_re", "e_im", "w_r", "g_i_re", "g_i_im", "g_psi_re", "g_psi_im")}
    return f, left


def luenberger_tune_rule(p: Params) -> str | None:
    """k < (a_1 + eta)/a_s, the sign condition of the speed law's DC gain at speed, and
    w_lambda > the rated slip frequency (both (L5))."""
    m, lu = p.motor, p.luenberger
    k_max = (m.a1 + m.eta) / m.a_s
    if not lu.k < k_max:
        return (
            f"Luenberger sign condition (L5): k = {lu.k:.4g} must be < (a_1 + eta)/a_s = "
            f"{k_max:.4g} for this motor"
        )
    w_sl = m.R_r * m.T_rated / (1.5 * m.n_p * p.psi_r_nom**2)
    if not lu.w_lambda > w_sl:
        return (
            f"Luenberger sign condition (L5): w_lambda = {lu.w_lambda:.4g} rad/s must exceed "
            f"the rated slip frequency {w_sl:.4g} rad/s"
        )
    return None


# ------------------------------------------------------------------- the parameters


@dataclass(frozen=True)
class LuenbergerParams(Group):
    """Kubota observer (§4.2): pole ratio k, the regeneration rotation, and the speed law as a
    bandwidth and a ratio, K_p and K_i from the motor data (luenberger.speed_law_gains)."""

    prefix = "estimator.luen_"
    k: float = par("Luenberger: observer poles at k times the motor poles", lo=1.0, hi=1.85)
    w_lambda: float = nonneg(
        "Luenberger: regeneration gain modification, rotation "
        "angle atan(sat(w_r_hat, w_lambda)/eta), rad/s "
        "(electrical; 0 = plain Kubota gains)"
    )
    w_s: float = pos(
        "Luenberger: speed-law bandwidth w_s, rad/s: K_i = w_s/G, G = c/(k a_1 + (k - 1) eta) "
        "the gain from a speed error to the law's error eps below the current-error pole (L6)"
    )
    rho_p: float = nonneg(
        "Luenberger: proportional share of the speed law, K_p = rho_p/G (dimensionless, L6)"
    )
    psi_min: float = par(
        "Luenberger: flux floor of the speed law, fraction of the nominal rotor flux",
        lo=0.05,
        hi=1.0,
    )


SPEC = ObserverSpec(
    name="luenberger",
    label="Luenberger (Kubota, mod.)",
    needs_speed=False,
    compared=True,
    cls="Luenberger",
    state_layout=LUENBERGER_STATE,
    const_layout=LUENBERGER_CONST,
    correct_block=luenberger_correct_block,
    predict_block=luenberger_predict_block,
    dynamic_fields=luenberger_dynamic_fields,
    tune=(
        dim("luen_k", 1.05, 1.85, "observer poles at k x the motor's (L4)"),
        dim(
            "luen_w_lambda",
            2.0 * math.pi * 2.5,
            2.0 * math.pi * 40.0,
            "saturation of the rotation (L5)",
        ),
        dim("luen_w_s", 100.0, 5000.0, "speed-law rate (L6), rad/s"),
        dim("luen_rho_p", 0.005, 2.0, "speed-law proportional share (L6)"),
    ),
    tune_rule=luenberger_tune_rule,
    params=LuenbergerParams,
)


class Luenberger(ObserverBase, spec=SPEC):
    """Speed-adaptive full-order observer behind the estimator interface (sensorless)."""

    def __init__(self, params: Params):
        m = params.motor
        T_s = params.drive.T_s
        super().__init__(params)
        lu = params.luenberger
        K_p, K_i = speed_law_gains(params)
        self._c = new_vector(
            LUENBERGER_CONST,
            a_s=m.a_s,
            a1=m.a1,
            eta=m.eta,
            L_m=m.L_m,
            cc=m.c,
            b=m.b,
            T_s=T_s,
            k=lu.k,
            w_lambda=lu.w_lambda,
            K_p=K_p,
            K_i=K_i,
            psi_min2=params.flux_floor2(params.luenberger.psi_min),
        )
        z = 0.0
        self._st = new_vector(
            LUENBERGER_STATE,
            i_re=z,
            i_im=z,
            psi_re=z,
            psi_im=z,
            e_re=z,
            e_im=z,
            xi=z,
            w_r=z,
            g_i_re=z,
            g_i_im=z,
            g_psi_re=z,
            g_psi_im=z,
        )

    eps = property(
        lambda self: float(self._o[ESTIMATE_OUT.d0])
    )  # speed-law error of the last sample

    @property
    def gains(self) -> tuple[complex, complex]:
        """(g_i, g_psi) of the last correction."""
        st = self._st
        return complex(st[LUENBERGER_STATE.g_i_re], st[LUENBERGER_STATE.g_i_im]), complex(
            st[LUENBERGER_STATE.g_psi_re], st[LUENBERGER_STATE.g_psi_im]
        )
