"""Direct stator-flux-oriented controller (DSFOC), design note §2.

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
6. start-up: psi_s_ref ramped over psi_ramp, T_e_ref held at zero for t_magnetise.

With ``delay = 1`` (default) the voltage returned from sample k is applied over
[t_{k+1}, t_{k+2}) (interfaces.md, Time); the caller stamps it.
"""

from __future__ import annotations

import cmath
import math

from .errors import check_finite
from .inverter import dead_time_compensation
from .params import Params
from .transforms import ab_to_abc


class DSFOC:
    """Stator-flux-oriented vector controller. One :meth:`step` per sample."""

    PSI_FLOOR = 0.05  # Wb, floor of |psi_s| in the divisions of §2 step 3

    def __init__(self, params: Params):
        m, c = params.motor, params.controller
        self.par = c
        self.T_s = T_s = params.drive.T_s
        self.R_s = m.R_s
        self.n_p = m.n_p
        self.Lm_Lr = m.L_m / m.L_r
        self.sLs = m.sigma_L_s
        self.eta_Lm = m.eta * m.L_m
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
        self.k_ic = c.alpha_c * (m.R_s + m.R_r * self.Lm_Lr**2)
        self.V_max = params.inverter.V_max
        self.I_max = c.I_max
        self.ramp_samples = max(1, int(round(c.psi_ramp / T_s)))
        self.mag_samples = int(round(c.t_magnetise / T_s))
        self.advance = c.angle_advance * T_s
        inv = params.inverter
        self.dv_dead = inv.V_dc * inv.t_d / T_s if c.dead_time_comp else 0.0
        self.i_band = inv.i_band
        # states
        self.k = 0
        self.tau_i = 0.0
        self.x_psi = 0.0
        self.x_d = 0.0
        self.x_q = 0.0
        # last sample's internal signals (telemetry and tests)
        self.T_ref = 0.0
        self.i_dq_ref = 0j
        self.i_dq = 0j
        self.psi_s_abs = 0.0
        self.psi_s_ref = 0.0
        self.w_e = 0.0
        self.v_limited = False
        self.i_limited = False

    def step(self, i_s_ab: complex, w_m_ref: float, w_m: float, psi_r_hat_ab: complex,
             T_ref: float | None = None) -> complex:
        """One control period: measured current of sample k, speed reference and speed
        feedback (measured or estimated, rad/s mechanical), observer rotor flux. Returns
        the stator-voltage reference (alpha-beta). ``T_ref`` bypasses the speed loop
        (torque control, used by tests and by a torque-mode drive)."""
        if not math.isfinite(i_s_ab.real + i_s_ab.imag + w_m + w_m_ref + psi_r_hat_ab.real
                             + psi_r_hat_ab.imag):
            check_finite("controller input i_s_ab", i_s_ab.real, i_s_ab.imag)
            check_finite("controller input w_m (speed feedback)", w_m)
            check_finite("controller input w_m_ref", w_m_ref)
            check_finite("controller input psi_r_hat", psi_r_hat_ab.real, psi_r_hat_ab.imag)
        c = self.par
        k = self.k
        self.k = k + 1
        # 1. orientation
        psi_s = self.Lm_Lr * psi_r_hat_ab + self.sLs * i_s_ab
        psi_abs = abs(psi_s)
        u = psi_s / psi_abs if psi_abs > 1e-9 else 1.0 + 0j
        i_dq = i_s_ab * u.conjugate()
        i_d, i_q = i_dq.real, i_dq.imag
        pr2 = psi_r_hat_ab.real**2 + psi_r_hat_ab.imag**2
        w_sl = self.eta_Lm * (psi_r_hat_ab.real * i_s_ab.imag - psi_r_hat_ab.imag * i_s_ab.real) \
            / max(pr2, self.PSI_FLOOR * self.PSI_FLOOR)
        w_e = self.n_p * w_m + w_sl
        # 6. start-up flux ramp; 4. optional field weakening
        psi_ref = c.psi_s_nom * min(1.0, k / self.ramp_samples)
        if c.field_weakening and w_e:
            psi_ref = min(psi_ref, c.k_u * self.V_max / abs(w_e))
        # 2. speed loop
        freeze_speed = False
        if T_ref is None:
            if k < self.mag_samples:
                T_ref = 0.0
                freeze_speed = True
            else:
                T_ref = self.k_t * w_m_ref - self.k_p * w_m + self.tau_i
        if T_ref > self.T_lim:
            T_ref, freeze_speed = self.T_lim, True
        elif T_ref < -self.T_lim:
            T_ref, freeze_speed = -self.T_lim, True
        # 3. flux loop with decoupling
        psi_floor = max(psi_abs, self.PSI_FLOOR)
        e_psi = psi_ref - psi_abs
        den = max(psi_abs - self.sLs * i_d, self.PSI_FLOOR)
        i_d_ref = self.k_ppsi * e_psi + self.x_psi + self.sLs * i_q * i_q / den
        I_max = self.I_max
        if i_d_ref > I_max:
            i_d_ref = I_max
        elif i_d_ref < -I_max:
            i_d_ref = -I_max
        else:
            self.x_psi += self.T_s * self.k_ipsi * e_psi
        i_q_ref = T_ref / (1.5 * self.n_p * psi_floor)
        i_q_lim = math.sqrt(max(I_max * I_max - i_d_ref * i_d_ref, 0.0))
        self.i_limited = abs(i_q_ref) > i_q_lim
        if self.i_limited:
            i_q_ref = math.copysign(i_q_lim, i_q_ref)
            freeze_speed = True
        if not freeze_speed and k >= self.mag_samples:
            self.tau_i += self.T_s * self.k_i * (w_m_ref - w_m)
        # 5. current PIs with back-EMF feed-forward
        e_d = i_d_ref - i_d
        e_q = i_q_ref - i_q
        v_d = self.k_pc * e_d + self.x_d + self.R_s * i_d
        v_q = self.k_pc * e_q + self.x_q + self.R_s * i_q + w_e * psi_abs
        v_abs = math.hypot(v_d, v_q)
        self.v_limited = v_abs > self.V_max
        if self.v_limited:
            s = self.V_max / v_abs
            v_d *= s
            v_q *= s
        else:
            self.x_d += self.T_s * self.k_ic * e_d
            self.x_q += self.T_s * self.k_ic * e_q
        v_ab = complex(v_d, v_q) * u * cmath.exp(1j * self.advance * w_e)
        # telemetry
        self.T_ref = T_ref
        self.i_dq_ref = complex(i_d_ref, i_q_ref)
        self.i_dq = i_dq
        self.psi_s_abs = psi_abs
        self.psi_s_ref = psi_ref
        self.w_e = w_e
        return v_ab

    def step_abc(self, i_meas_abc: tuple[float, float, float], i_s_ab: complex, w_m_ref: float,
                 w_m: float, psi_r_hat_ab: complex) -> tuple[float, float, float]:
        """:meth:`step` with the phase-voltage command out, dead-time compensation added."""
        va, vb, vc = ab_to_abc(self.step(i_s_ab, w_m_ref, w_m, psi_r_hat_ab))
        if self.dv_dead:
            ca, cb, cc = dead_time_compensation(i_meas_abc, self.dv_dead, self.i_band)
            va, vb, vc = va + ca, vb + cb, vc + cc
        return (va, vb, vc)
