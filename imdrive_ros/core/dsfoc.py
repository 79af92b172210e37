"""Direct stator-flux-oriented controller (DSFOC), docs/design.md §2.

Per sample, in this order:

1. orientation: psi_s_hat = (L_m/L_r)·psi_r_hat + sigma·L_s·i_s (the observer's rotor
   flux and the measured current), theta_s = arg psi_s_hat, i_dq = i_s·e^{-j theta_s},
   w_e_hat = w_r_hat + eta·L_m·Im{conj(psi_r_hat)·i_s}/|psi_r_hat|²;
2. speed loop, 2-DOF PI: T_e_ref = k_t·w_m_ref - k_p·w_m + tau_i,
   dtau_i/dt = k_i·(w_m_ref - w_m), k_t = a_s·J, k_p = (a_s + a_i)·J, k_i = a_s·a_i·J,
   clamped to ±min(T_max_pu·T_rated, margin·T_pullout), integration stopped while the
   torque or the current limit binds (anti-windup);
3. flux loop: i_d_ref = PI_psi(psi_s_ref - |psi_s_hat|) + sigma·L_s·i_q²/(|psi_s_hat| -
   sigma·L_s·i_d) (Xu-Novotny decoupling, denominator floored at 0.05 Wb), PI zero at
   1/T_r: k_p = a_psi·T_r/L_s, k_i = k_p/T_r; torque current i_q_ref = T_e_ref/((3/2)·n_p·|psi_s|);
4. limits: |i_ref| <= I_max with flux priority; |v_ref| <= V_dc/sqrt(3), integrators
   of the current PIs frozen while the voltage is limited; optional field weakening
   psi_s_ref = min(psi_s_nom, k_u·V_max/|w_e|);
5. current PIs in the psi_s frame with back-EMF feed-forward:
   v_d = PI(i_d_ref - i_d) + R_s·i_d,  v_q = PI(i_q_ref - i_q) + R_s·i_q + w_e·|psi_s|,
   k_p = a_c·sigma·L_s, k_i = a_c·(R_s + R_r·L_m²/L_r²);
   v_ref_ab = v_dq·e^{j(theta_s + angle_advance·T_s·w_e)} (the advance compensates the
   one-sample delay and the zero-order hold);
6. start-up: psi_s_ref ramped over psi_ramp, T_e_ref held at zero for t_magnetise;
7. optional flux excitation (R_r identification, §3.5): psi_s_ref·(1 + psi_ripple·sin(2π·f·t))
   from the end of the magnetisation on.

With ``delay = 1`` (default) the voltage returned from sample k is applied over
[t_{k+1}, t_{k+2}) (docs/design.md §7.1); the caller stamps it.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ._kernels import clarke, inv_clarke, jit, new_vector
from .errors import INPUT, check_finite
from .inverter import dead_time_comp
from .params import Params


# DSFOC state and constants (the constants are built by :class:`DSFOC`)
class DsfocState(NamedTuple):
    k: int = 0
    tau_i: int = 1
    x_psi: int = 2
    x_d: int = 3
    x_q: int = 4


DSFOC_STATE = DsfocState()


class DsfocConst(NamedTuple):
    Lm_Lr: int = 0
    sigma_L_s: int = 1
    eta_L_m: int = 2
    n_p: int = 3
    psi_s_nom: int = 4
    ramp_samples: int = 5
    field_weakening: int = 6
    k_u: int = 7
    V_max: int = 8
    magnetise_samples: int = 9
    k_t: int = 10
    k_p: int = 11
    T_lim: int = 12
    k_ppsi: int = 13
    k_ipsi: int = 14
    I_max: int = 15
    k_i: int = 16
    k_pc: int = 17
    k_ic: int = 18
    R_s: int = 19
    advance: int = 20
    T_s: int = 21
    psi_floor: int = 22
    psi_ripple: int = 23
    w_ripple: int = 24
    dv_dead: int = 25
    i_band: int = 26


DSFOC_CONST = DsfocConst()


# DSFOC telemetry of the last period (the DSFOC's attributes read it)
class DsfocTelemetry(NamedTuple):
    T_ref: int = 0
    i_d_ref: int = 1
    i_q_ref: int = 2
    i_d: int = 3
    i_q: int = 4
    psi_s_abs: int = 5
    psi_s_ref: int = 6
    w_e: int = 7
    v_limited: int = 8
    i_limited: int = 9


DSFOC_TELEMETRY = DsfocTelemetry()


def orientation_py(c, i_re, i_im, w_m, p_re, p_im):
    """Step 1: the stator flux psi_s = (L_m/L_r)·psi_r + sigma·L_s·i_s from the rotor-flux
    estimate, its magnitude and direction (u_re, u_im), the currents i_d, i_q along and
    across it, and the stator frequency w_e = n_p·w_m + eta·L_m·Im{conj(psi_r) i_s}/|psi_r|²."""
    floor = c[DSFOC_CONST.psi_floor]
    ps_re = c[DSFOC_CONST.Lm_Lr] * p_re + c[DSFOC_CONST.sigma_L_s] * i_re
    ps_im = c[DSFOC_CONST.Lm_Lr] * p_im + c[DSFOC_CONST.sigma_L_s] * i_im
    psi_abs = math.sqrt(ps_re * ps_re + ps_im * ps_im)  # not hypot: numba and CPython differ
    if psi_abs > 1e-9:
        u_re = ps_re / psi_abs
        u_im = ps_im / psi_abs
    else:
        u_re = 1.0
        u_im = 0.0
    i_d = i_re * u_re + i_im * u_im
    i_q = i_im * u_re - i_re * u_im
    pr2 = max(p_re * p_re + p_im * p_im, floor * floor)
    w_e = c[DSFOC_CONST.n_p] * w_m + c[DSFOC_CONST.eta_L_m] * (p_re * i_im - p_im * i_re) / pr2
    return psi_abs, u_re, u_im, i_d, i_q, w_e


orientation = jit(orientation_py, inline=True)


def current_loops_py(st, c, i_d, i_q, i_d_ref, i_q_ref, w_e, psi_abs):
    """Step 5: the current PIs with the back-EMF feed-forward; at the voltage limit the
    voltage is scaled to it and the integrators frozen. Returns (v_d, v_q, limited)."""
    e_d = i_d_ref - i_d
    e_q = i_q_ref - i_q
    v_d = c[DSFOC_CONST.k_pc] * e_d + st[DSFOC_STATE.x_d] + c[DSFOC_CONST.R_s] * i_d
    v_q = c[DSFOC_CONST.k_pc] * e_q + st[DSFOC_STATE.x_q] + c[DSFOC_CONST.R_s] * i_q + w_e * psi_abs
    v_abs = math.sqrt(v_d * v_d + v_q * v_q)
    v_limited = v_abs > c[DSFOC_CONST.V_max]
    if v_limited:
        sc = c[DSFOC_CONST.V_max] / v_abs
        v_d *= sc
        v_q *= sc
    else:
        st[DSFOC_STATE.x_d] += c[DSFOC_CONST.T_s] * c[DSFOC_CONST.k_ic] * e_d
        st[DSFOC_STATE.x_q] += c[DSFOC_CONST.T_s] * c[DSFOC_CONST.k_ic] * e_q
    return v_d, v_q, v_limited


current_loops = jit(current_loops_py, inline=True)


def dsfoc_step_py(st, c, i_re, i_im, w_ref, w_m, p_re, p_im, T_in, use_T_in):
    """One DSFOC period (steps 1-7 of the module docstring) on real arithmetic; mutates the state ``st``.

    Returns (v_re, v_im, T_ref, i_d_ref, i_q_ref, i_d, i_q, |psi_s|, psi_s_ref, w_e,
    v_limited, i_limited).
    """
    k = st[DSFOC_STATE.k]
    st[DSFOC_STATE.k] = k + 1.0
    floor = c[DSFOC_CONST.psi_floor]
    psi_abs, u_re, u_im, i_d, i_q, w_e = orientation(c, i_re, i_im, w_m, p_re, p_im)  # 1.
    # 6. start-up flux ramp; 4. optional field weakening
    psi_ref = c[DSFOC_CONST.psi_s_nom] * min(1.0, k / c[DSFOC_CONST.ramp_samples])
    if c[DSFOC_CONST.field_weakening] != 0.0 and w_e != 0.0:
        psi_ref = min(psi_ref, c[DSFOC_CONST.k_u] * c[DSFOC_CONST.V_max] / abs(w_e))
    # 7. flux excitation for R_r identification
    k_mag = c[DSFOC_CONST.magnetise_samples]
    if c[DSFOC_CONST.psi_ripple] != 0.0 and k >= k_mag:
        psi_ref *= 1.0 + c[DSFOC_CONST.psi_ripple] * math.sin(
            c[DSFOC_CONST.w_ripple] * (k - k_mag) * c[DSFOC_CONST.T_s]
        )
    # 2. speed loop (2-DOF PI)
    magnetising = k < k_mag
    freeze = False
    if use_T_in:
        T_ref = T_in
    elif magnetising:
        T_ref = 0.0
        freeze = True
    else:
        T_ref = c[DSFOC_CONST.k_t] * w_ref - c[DSFOC_CONST.k_p] * w_m + st[DSFOC_STATE.tau_i]
    T_lim = c[DSFOC_CONST.T_lim]
    if T_ref > T_lim:
        T_ref = T_lim
        freeze = True
    elif T_ref < -T_lim:
        T_ref = -T_lim
        freeze = True
    # 3. flux loop with decoupling
    e_psi = psi_ref - psi_abs
    den = max(psi_abs - c[DSFOC_CONST.sigma_L_s] * i_d, floor)
    i_d_ref = (
        c[DSFOC_CONST.k_ppsi] * e_psi
        + st[DSFOC_STATE.x_psi]
        + c[DSFOC_CONST.sigma_L_s] * i_q * i_q / den
    )
    I_max = c[DSFOC_CONST.I_max]
    if i_d_ref > I_max:
        i_d_ref = I_max
    elif i_d_ref < -I_max:
        i_d_ref = -I_max
    else:
        st[DSFOC_STATE.x_psi] += c[DSFOC_CONST.T_s] * c[DSFOC_CONST.k_ipsi] * e_psi
    i_q_ref = T_ref / (1.5 * c[DSFOC_CONST.n_p] * max(psi_abs, floor))
    i_q_lim = math.sqrt(max(I_max * I_max - i_d_ref * i_d_ref, 0.0))
    i_limited = abs(i_q_ref) > i_q_lim
    if i_limited:
        i_q_ref = math.copysign(i_q_lim, i_q_ref)
        freeze = True
    if not freeze and not magnetising:
        st[DSFOC_STATE.tau_i] += c[DSFOC_CONST.T_s] * c[DSFOC_CONST.k_i] * (w_ref - w_m)
    v_d, v_q, v_limited = current_loops(st, c, i_d, i_q, i_d_ref, i_q_ref, w_e, psi_abs)  # 5.
    # back to alpha-beta, advanced by angle_advance*T_s*w_e
    ang = c[DSFOC_CONST.advance] * w_e
    ca = math.cos(ang)
    sa = math.sin(ang)
    r_re = u_re * ca - u_im * sa
    r_im = u_re * sa + u_im * ca
    v_re = v_d * r_re - v_q * r_im
    v_im = v_d * r_im + v_q * r_re
    return (
        v_re,
        v_im,
        T_ref,
        i_d_ref,
        i_q_ref,
        i_d,
        i_q,
        psi_abs,
        psi_ref,
        w_e,
        v_limited,
        i_limited,
    )


dsfoc_step = jit(dsfoc_step_py)


def dsfoc_period_py(st, c, tele, i_re, i_im, w_ref, w_m, p_re, p_im, T_in, use_T_in):
    """:func:`dsfoc_step` with its telemetry stored in ``tele`` (layout DSFOC_TELEMETRY);
    returns the voltage reference (v_re, v_im)."""
    (
        v_re,
        v_im,
        tele[DSFOC_TELEMETRY.T_ref],
        tele[DSFOC_TELEMETRY.i_d_ref],
        tele[DSFOC_TELEMETRY.i_q_ref],
        tele[DSFOC_TELEMETRY.i_d],
        tele[DSFOC_TELEMETRY.i_q],
        tele[DSFOC_TELEMETRY.psi_s_abs],
        tele[DSFOC_TELEMETRY.psi_s_ref],
        tele[DSFOC_TELEMETRY.w_e],
        v_lim,
        i_lim,
    ) = dsfoc_step(st, c, i_re, i_im, w_ref, w_m, p_re, p_im, T_in, use_T_in)
    tele[DSFOC_TELEMETRY.v_limited] = 1.0 if v_lim else 0.0
    tele[DSFOC_TELEMETRY.i_limited] = 1.0 if i_lim else 0.0
    return v_re, v_im


dsfoc_period = jit(dsfoc_period_py)


def controller_step_py(st, c, tele, ia, ib, ic, w_ref, w_fb, p_re, p_im):
    """The controller on the wire: measured phase currents, speed reference and feedback,
    the orientation flux -> phase-voltage command (dead-time compensation added when
    ``c[DC.dv_dead]`` is set). One DSFOC period; mutates ``st`` and ``tele``."""
    i_re, i_im = clarke(ia, ib, ic)
    v_re, v_im = dsfoc_period(st, c, tele, i_re, i_im, w_ref, w_fb, p_re, p_im, 0.0, False)
    va, vb, vc = inv_clarke(v_re, v_im)
    dv = c[DSFOC_CONST.dv_dead]
    if dv != 0.0:
        ca, cb, cc = dead_time_comp(ia, ib, ic, dv, c[DSFOC_CONST.i_band])
        va = va + ca
        vb = vb + cb
        vc = vc + cc
    return va, vb, vc


controller_step = jit(controller_step_py)


class DsfocVectors(NamedTuple):
    """The float64 vectors the controller's kernel runs on (the same arrays, not copies)."""

    st: np.ndarray  # the integrators (layout :data:`DSFOC_STATE`)
    c: np.ndarray  # the constants (:data:`DSFOC_CONST`)
    tele: np.ndarray  # the last sample's telemetry (:data:`DSFOC_TELEMETRY`)


class DSFOC:
    """Stator-flux-oriented vector controller. One :meth:`step` per sample.

    The arithmetic of a period is :func:`dsfoc_step` (plain Python compiled by
    numba when available; :func:`controller_step` adds the transforms and the dead-time
    compensation); this class holds the parameters, the state and the telemetry vectors.
    """

    PSI_FLOOR = 0.05  # Wb, floor of |psi_s| in the divisions of §2 step 3

    def __init__(self, params: Params):
        m, c = params.motor, params.controller
        self.par = c
        self.T_s = T_s = params.drive.T_s
        J = m.J
        self.k_t = c.alpha_s * J
        self.k_p = (c.alpha_s + c.alpha_i) * J
        self.k_i = c.alpha_s * c.alpha_i * J
        T_pullout = 1.5 * m.n_p * (1.0 - m.sigma) * c.psi_s_nom**2 / (2.0 * m.sigma_L_s)
        self.T_lim = min(c.T_max_pu * m.T_rated, c.pullout_margin * T_pullout)
        T_r = m.L_r / m.R_r
        self.k_ppsi = c.alpha_psi * T_r / m.L_s
        self.k_ipsi = self.k_ppsi / T_r
        self.k_pc = c.alpha_c * m.sigma_L_s
        self.k_ic = c.alpha_c * (m.R_s + m.R_r * (m.L_m / m.L_r) ** 2)
        self.V_max = params.inverter.V_max
        self.I_max = c.I_max
        inv = params.inverter
        self.dv_dead = inv.V_dc * inv.t_d / T_s if c.dead_time_comp else 0.0
        self.i_band = inv.i_band
        self._c = new_vector(
            DSFOC_CONST,
            Lm_Lr=m.L_m / m.L_r,
            sigma_L_s=m.sigma_L_s,
            eta_L_m=m.eta * m.L_m,
            n_p=m.n_p,
            psi_s_nom=c.psi_s_nom,
            ramp_samples=max(1, int(round(c.psi_ramp / T_s))),
            field_weakening=1.0 if c.field_weakening else 0.0,
            k_u=c.k_u,
            V_max=self.V_max,
            magnetise_samples=int(round(c.t_magnetise / T_s)),
            k_t=self.k_t,
            k_p=self.k_p,
            T_lim=self.T_lim,
            k_ppsi=self.k_ppsi,
            k_ipsi=self.k_ipsi,
            I_max=c.I_max,
            k_i=self.k_i,
            k_pc=self.k_pc,
            k_ic=self.k_ic,
            R_s=m.R_s,
            advance=c.angle_advance * T_s,
            T_s=T_s,
            psi_floor=self.PSI_FLOOR,
            psi_ripple=c.psi_ripple,
            w_ripple=2.0 * math.pi * c.psi_ripple_hz,
            dv_dead=self.dv_dead,
            i_band=self.i_band,
        )
        self._st = new_vector(DSFOC_STATE, k=0.0, tau_i=0.0, x_psi=0.0, x_d=0.0, x_q=0.0)
        # last sample's internal signals (telemetry and tests: the properties below)
        self._tele = np.zeros(len(DSFOC_TELEMETRY))
        self._period, self._step_abc = dsfoc_period, controller_step

    @property
    def state(self) -> np.ndarray:
        """The integrators' vector (layout :data:`DSFOC_STATE`), the array itself (writing an
        entry changes the controller: analysis/stability/closed.py sets and restores it)."""
        return self._st

    def vectors(self) -> DsfocVectors:
        """The vectors its kernel runs on (the controller's own arrays; the fused loop's)."""
        return DsfocVectors(self._st, self._c, self._tele)

    @property
    def telemetry(self) -> np.ndarray:
        """The last period's internal signals, the vector of layout :data:`DSFOC_TELEMETRY`
        (the array itself; the row of the recorded signals, :func:`.lockstep.sample_row`)."""
        return self._tele

    T_ref = property(lambda self: float(self._tele[DSFOC_TELEMETRY.T_ref]))
    i_d_ref = property(lambda self: float(self._tele[DSFOC_TELEMETRY.i_d_ref]))  # psi_s frame, A
    i_q_ref = property(lambda self: float(self._tele[DSFOC_TELEMETRY.i_q_ref]))
    i_d = property(lambda self: float(self._tele[DSFOC_TELEMETRY.i_d]))  # measured, psi_s frame, A
    i_q = property(lambda self: float(self._tele[DSFOC_TELEMETRY.i_q]))
    psi_s_abs = property(lambda self: float(self._tele[DSFOC_TELEMETRY.psi_s_abs]))
    psi_s_ref = property(lambda self: float(self._tele[DSFOC_TELEMETRY.psi_s_ref]))
    w_e = property(lambda self: float(self._tele[DSFOC_TELEMETRY.w_e]))
    v_limited = property(lambda self: bool(self._tele[DSFOC_TELEMETRY.v_limited]))
    i_limited = property(lambda self: bool(self._tele[DSFOC_TELEMETRY.i_limited]))

    @staticmethod
    def _check(i_s_ab: complex, w_m_ref: float, w_m: float, psi_r_hat_ab: complex) -> None:
        check_finite(INPUT.ctl_i, i_s_ab.real, i_s_ab.imag)
        check_finite(INPUT.ctl_w, w_m)
        check_finite(INPUT.ctl_w_ref, w_m_ref)
        check_finite(INPUT.ctl_psi, psi_r_hat_ab.real, psi_r_hat_ab.imag)

    @property
    def tau_i(self) -> float:
        """Speed-PI integrator state, N m."""
        return float(self._st[DSFOC_STATE.tau_i])

    def step(
        self,
        i_s_ab: complex,
        w_m_ref: float,
        w_m: float,
        psi_r_hat_ab: complex,
        T_ref: float | None = None,
    ) -> complex:
        """One control period: measured current of sample k, speed reference and speed
        feedback (measured or estimated, rad/s mechanical), observer rotor flux. Returns
        the stator-voltage reference (alpha-beta). ``T_ref`` bypasses the speed loop
        (torque control, used by tests and by a torque-mode drive)."""
        if not math.isfinite(
            i_s_ab.real + i_s_ab.imag + w_m + w_m_ref + psi_r_hat_ab.real + psi_r_hat_ab.imag
        ):
            self._check(i_s_ab, w_m_ref, w_m, psi_r_hat_ab)
        use_T = T_ref is not None
        v_re, v_im = self._period(
            self._st,
            self._c,
            self._tele,
            i_s_ab.real,
            i_s_ab.imag,
            w_m_ref,
            w_m,
            psi_r_hat_ab.real,
            psi_r_hat_ab.imag,
            T_ref if use_T else 0.0,
            use_T,
        )
        return complex(v_re, v_im)

    def step_abc(
        self,
        i_meas_abc: tuple[float, float, float],
        i_s_ab: complex,
        w_m_ref: float,
        w_m: float,
        psi_r_hat_ab: complex,
    ) -> tuple[float, float, float]:
        """:meth:`step` with the phase-voltage command out, dead-time compensation added
        (:func:`controller_step`; ``i_s_ab`` is the Clarke vector of ``i_meas_abc``)."""
        if not math.isfinite(
            i_s_ab.real + i_s_ab.imag + w_m + w_m_ref + psi_r_hat_ab.real + psi_r_hat_ab.imag
        ):
            self._check(i_s_ab, w_m_ref, w_m, psi_r_hat_ab)
        return self._step_abc(
            self._st,
            self._c,
            self._tele,
            *i_meas_abc,
            w_m_ref,
            w_m,
            psi_r_hat_ab.real,
            psi_r_hat_ab.imag,
        )
